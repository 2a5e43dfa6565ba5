"""Body segment inertial parameters (Dumas 2007) and the authors' gait2.mat values."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

from musclecontrib.errors import MissingSubjectDataError, ModelError
from musclecontrib.model.inertia import PATELLA_MASS_KG, segment_inertia


def test_male_thigh_by_hand() -> None:
    s = segment_inertia("thigh", "male", 65.0, 0.36)
    assert s.mass_kg == pytest.approx(0.123 * 65)
    assert np.allclose(s.com_scs_m, [-0.041 * 0.36, -0.429 * 0.36, 0.033 * 0.36])
    m, L = s.mass_kg, 0.36
    assert s.inertia_com_scs_kgm2[0, 0] == pytest.approx(m * (0.29 * L) ** 2)
    assert s.inertia_com_scs_kgm2[0, 1] == pytest.approx(+m * (0.07 * L) ** 2)  # "7"
    assert s.inertia_com_scs_kgm2[0, 2] == pytest.approx(-m * (0.02 * L) ** 2)  # "2(−)"
    assert s.inertia_com_scs_kgm2[1, 2] == pytest.approx(-m * (0.07 * L) ** 2)  # "7(−)"
    assert np.allclose(s.inertia_com_scs_kgm2, s.inertia_com_scs_kgm2.T)


@pytest.mark.parametrize("sex", ["male", "female"])
@pytest.mark.parametrize("segment", ["pelvis", "thigh", "shank", "foot"])
def test_tensors_are_symmetric_positive_definite(sex: str, segment: str) -> None:
    s = segment_inertia(segment, sex, 70.0, 0.3)
    eig = np.linalg.eigvalsh(s.inertia_com_scs_kgm2)
    assert np.all(eig > 0)
    # triangle inequality of principal moments of a real body
    assert eig[0] + eig[1] >= eig[2] * 0.999


def test_female_signs_and_leg_alias() -> None:
    s = segment_inertia("leg", "female", 60.0, 0.4)
    assert s.mass_kg == pytest.approx(0.045 * 60)
    assert np.all(s.inertia_com_scs_kgm2 >= 0)  # female leg: no "(−)"
    f = segment_inertia("foot", "female", 60.0, 0.2)
    assert f.inertia_com_scs_kgm2[0, 1] < 0 and f.inertia_com_scs_kgm2[0, 2] > 0
    assert f.inertia_com_scs_kgm2[1, 2] < 0


def test_patella_point_mass_and_errors() -> None:
    p = segment_inertia("patella", "male", 65.0, 0.021)
    assert p.mass_kg == PATELLA_MASS_KG == 0.0975
    assert not p.com_scs_m.any() and not p.inertia_com_scs_kgm2.any()
    with pytest.raises(MissingSubjectDataError):
        segment_inertia("thigh", "male", 0.0, 0.3)
    with pytest.raises(ModelError, match="arm"):
        segment_inertia("arm", "male", 65.0, 0.3)
    with pytest.raises(ModelError, match="sex"):
        segment_inertia("thigh", "other", 65.0, 0.3)  # type: ignore[arg-type]


def test_comparison_with_the_authors_gait_cycle(moissenet_gait) -> None:
    """What matches gait2.mat (65 kg male; L = 0.122, 0.372, 0.360 m) and what does not."""
    seg = scipy.io.loadmat(moissenet_gait, struct_as_record=False)["Segment"][0]
    mat = {name: seg[k] for k, name in ((1, "foot"), (2, "shank"), (3, "thigh"), (4, "pelvis"))}
    lengths = {
        name: float(np.mean(np.linalg.norm(mat[name].Q[3:6, 0, :] - mat[name].Q[6:9, 0, :], axis=0))) for name in mat
    }
    ours = {name: segment_inertia(name, "male", 65.0, lengths[name]) for name in mat}
    for name in mat:  # masses: Dumas male percentages of 65 kg
        assert ours[name].mass_kg == pytest.approx(float(mat[name].m[0, 0]), rel=1e-3)
    # thigh: CoM and full tensor match
    assert np.allclose(ours["thigh"].com_scs_m, mat["thigh"].rCs[:, 0], rtol=1e-3)
    assert np.allclose(ours["thigh"].inertia_com_scs_kgm2, mat["thigh"].Is, rtol=2e-3, atol=1e-6)
    # shank: all but I_yz, which gait2.mat gives with r_yz = 5 % (METHOD.md: 4 %)
    sh, ref = ours["shank"].inertia_com_scs_kgm2, mat["shank"].Is
    assert np.allclose(ours["shank"].com_scs_m, mat["shank"].rCs[:, 0], rtol=1e-3)
    mask = np.ones((3, 3), bool)
    mask[1, 2] = mask[2, 1] = False
    assert np.allclose(sh[mask], ref[mask], rtol=2e-3)
    r_yz = np.sqrt(ref[1, 2] / ours["shank"].mass_kg) / lengths["shank"] * 100
    assert r_yz == pytest.approx(5.0, abs=0.01)
    # foot: the CoM is scaled by ≈ 0.763 (an effective foot length ≈ 0.093 m, not 0.122)
    ratio = mat["foot"].rCs[:, 0] / ours["foot"].com_scs_m
    assert np.allclose(ratio, 0.763, atol=0.01)
    # pelvis: mass and tensor sign pattern match; the CoM differs in X (+2.8 % vs −0.2 %)
    assert np.all(np.sign(mat["pelvis"].Is) == np.sign(ours["pelvis"].inertia_com_scs_kgm2))
    assert mat["pelvis"].rCs[0, 0] > 0 > ours["pelvis"].com_scs_m[0]
