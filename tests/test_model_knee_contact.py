"""Tests of the subject-specific tibiofemoral contact points option."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from musclecontrib.cli import app
from musclecontrib.errors import ModelError
from musclecontrib.io import read_trial
from musclecontrib.model.joints import JointParameters
from musclecontrib.model.knee_contact import knee_contact_parameters
from musclecontrib.pipeline import KinematicsSettings, run_kinematics

METHOD_POINTS = {
    "tibia_medial_contact_mm": [-5.0, -20.2, -22.3],
    "tibia_lateral_contact_mm": [5.0, -20.2, 22.3],
    "femur_medial_condyle_mm": [-5.0, 0.6, -22.3],
    "femur_lateral_condyle_mm": [5.0, -0.6, 22.3],
}


def _write(tmp_path: Path, points: dict, name: str = "knee.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps({"description": "test", "source": "METHOD.md §3", **points}))
    return path


def test_method_points_give_the_default_parameters(tmp_path: Path) -> None:
    params = knee_contact_parameters(_write(tmp_path, METHOD_POINTS))
    default = JointParameters()
    for field in ("tibia_medial_contact", "tibia_lateral_contact", "femur_medial_condyle", "femur_lateral_condyle"):
        np.testing.assert_allclose(getattr(params, field), getattr(default, field), atol=1e-12)
    assert params.medial_radius_m == pytest.approx(0.0208, abs=2e-4)


def test_other_points_move_the_contacts_and_radii(tmp_path: Path) -> None:
    points = dict(
        METHOD_POINTS, tibia_medial_contact_mm=[-2.0, -25.2, -25.0], femur_medial_condyle_mm=[-2.0, 0.0, -25.0]
    )
    params = knee_contact_parameters(_write(tmp_path, points))
    assert params.tibia_medial_contact == pytest.approx((-0.002, -0.0252, -0.025))
    assert params.medial_radius_m == pytest.approx(0.0252)
    assert params.lateral_radius_m == pytest.approx(JointParameters().lateral_radius_m)
    assert params.tibia_acl == JointParameters().tibia_acl  # the ligaments keep METHOD.md's


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"tibia_medial_contact_mm": None}, "'tibia_medial_contact_mm' is missing"),
        ({"tibia_medial_contact_mm": [1.0, 2.0]}, "three finite numbers"),
        ({"femur_lateral_condyle_mm": [5.0, "x", 22.3]}, "three finite numbers"),
        ({"tibia_lateral_contact_mm": [5.0, -20.2, -22.3]}, "lateral Z > 0"),
        ({"femur_medial_condyle_mm": [-5.0, 200.0, -22.3]}, "expected 1-100 mm"),
    ],
)
def test_bad_files_are_named(tmp_path: Path, change: dict, message: str) -> None:
    points = {k: v for k, v in {**METHOD_POINTS, **change}.items() if v is not None}
    with pytest.raises(ModelError, match=rf"bad\.json: .*{message}"):
        knee_contact_parameters(_write(tmp_path, points, "bad.json"))
    with pytest.raises(ModelError, match="not found"):
        knee_contact_parameters(tmp_path / "absent.json")


def test_the_model_uses_the_points(tmp_path: Path, moissenet_gait: Path) -> None:
    points = dict(
        METHOD_POINTS, tibia_lateral_contact_mm=[5.0, -20.2, 26.0], femur_lateral_condyle_mm=[5.0, -0.6, 26.0]
    )
    settings = KinematicsSettings(knee_contact_points=str(_write(tmp_path, points)))
    kin = run_kinematics(read_trial(moissenet_gait), settings=settings)
    params = kin.subject.model.parameters
    assert params.tibia_lateral_contact == pytest.approx((0.005, -0.0202, 0.026))
    assert kin.result.converged.all()
    assert settings.to_dict()["knee_contact_points"] == settings.knee_contact_points


def test_cli_refuses_a_bad_file_in_one_line(tmp_path: Path, moissenet_gait: Path) -> None:
    bad = _write(tmp_path, {k: v for k, v in METHOD_POINTS.items() if k != "femur_medial_condyle_mm"}, "bad.json")
    result = CliRunner().invoke(app, ["kinematics", str(moissenet_gait), "--knee-contact-points", str(bad)])
    assert result.exit_code == 2
    assert (
        "bad.json" in result.output and "femur_medial_condyle_mm" in result.output and "Traceback" not in result.output
    )


# --------------------------------------------------------------------------------------
# Flexion-dependent contact points (the authors' subject-specific definition)

import scipy.io  # noqa: E402
from conftest import shared_data_dir  # noqa: E402

from musclecontrib.model.contact_trajectories import CONTACT_POINTS  # noqa: E402
from musclecontrib.model.knee_contact import POLYNOMIAL_NAMES, read_contact_polynomials  # noqa: E402
from musclecontrib.model.segments import segment_slice  # noqa: E402

DOCS = Path(__file__).resolve().parents[1] / "docs" / "knee_contact_points"
IDENTITY = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
#: Made-up cubic trajectories (m, polyval order) near METHOD.md's contact points: the
#: femoral points roll back with flexion (FE < 0), the tibial ones move a little.
SYNTHETIC = {
    "pCM3x": [0.0, 0.0, -5e-5, -0.005],
    "pCM3y": [0.0, 0.0, 0.0, -0.0202],
    "pCM3z": [0.0, 0.0, 0.0, -0.0223],
    "pCL3x": [0.0, 1e-7, -8e-5, 0.005],
    "pCL3y": [0.0, 0.0, 0.0, -0.0202],
    "pCL3z": [0.0, 0.0, 0.0, 0.0223],
    "pCM5x": [1e-9, 0.0, 4e-4, -0.004],
    "pCM5y": [0.0, 2e-6, 0.0, -0.0199],
    "pCM5z": [0.0, 0.0, 0.0, -0.0223],
    "pCL5x": [0.0, 2e-7, 5e-4, 0.006],
    "pCL5y": [0.0, 3e-6, 0.0, -0.0201],
    "pCL5z": [0.0, 0.0, 1e-5, 0.0223],
}


def _poly_file(tmp_path: Path, mat: dict | None = None, **fields) -> Path:
    scipy.io.savemat(tmp_path / "p_test.mat", {k: np.array([v]) for k, v in (mat or SYNTHETIC).items()})
    data = {
        "description": "test",
        "source": "synthetic",
        "polynomials": "p_test.mat",
        "tibia_implant_to_bone": IDENTITY,
        "femur_implant_to_bone": IDENTITY,
    }
    data.update(fields)
    path = tmp_path / "knee_poly.json"
    path.write_text(json.dumps({k: v for k, v in data.items() if v is not None}))
    return path


def test_polynomial_points_are_the_mapped_polynomials(tmp_path: Path) -> None:
    rot = np.array([[0.9947, 0.0212, -0.1002], [-0.0200, 0.9997, 0.0134], [0.1004, -0.0114, 0.9949]])
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = rot, (-0.0029, -0.0070, 0.0)
    poly = read_contact_polynomials(_poly_file(tmp_path, tibia_implant_to_bone=t.tolist()))
    fe = np.array([5.0, 0.0, -20.0, -65.0])
    points = poly.points(fe)
    for name, names in POLYNOMIAL_NAMES.items():
        implant = np.stack([np.polyval(SYNTHETIC[v], fe) for v in names], axis=1)
        transform = t if CONTACT_POINTS[name][0] == "shank" else np.eye(4)
        expected = (np.linalg.inv(transform) @ np.c_[implant, np.ones(len(fe))].T).T[:, :3]
        np.testing.assert_allclose(points[name], expected, atol=1e-12)
    np.testing.assert_allclose(
        poly.tibia_normal, np.linalg.inv(rot) @ [0, 1, 0] / np.linalg.norm(np.linalg.inv(rot) @ [0, 1, 0])
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"polynomials": "absent.mat"}, r"'polynomials' file .*absent\.mat not found"),
        ({"femur_implant_to_bone": None}, "'femur_implant_to_bone' is missing"),
        (
            {"tibia_implant_to_bone": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
            "'tibia_implant_to_bone' is not a rigid",
        ),
        ({"tibia_implant_to_bone": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}, "'tibia_implant_to_bone' must be a 4x4"),
        ({"scale": 7}, "'scale' must be"),
    ],
)
def test_bad_polynomial_files_are_named(tmp_path: Path, change: dict, message: str) -> None:
    with pytest.raises(ModelError, match=rf"knee_poly\.json: {message}"):
        knee_contact_parameters(_poly_file(tmp_path, **change))


def test_a_missing_or_wrong_sided_polynomial_is_named(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"knee_poly\.json: polynomial 'pCL5y' is missing from .*p_test\.mat"):
        knee_contact_parameters(_poly_file(tmp_path, {k: v for k, v in SYNTHETIC.items() if k != "pCL5y"}))
    with pytest.raises(ModelError, match=r"knee_poly\.json: 'pCM3z' gives Z = \+?22\.3 mm .*medial Z < 0"):
        knee_contact_parameters(_poly_file(tmp_path, dict(SYNTHETIC, pCM3z=[0.0, 0.0, 0.0, 0.0223])))


@pytest.fixture(scope="module")
def poly_kinematics(tmp_path_factory: pytest.TempPathFactory, moissenet_gait: Path):
    path = _poly_file(tmp_path_factory.mktemp("poly"))
    return run_kinematics(read_trial(moissenet_gait), settings=KinematicsSettings(knee_contact_points=str(path)))


def test_the_mechanism_is_satisfied_with_moving_points(poly_kinematics) -> None:
    kin = poly_kinematics
    assert kin.subject.model.constraints.flexion is not None
    assert kin.result.converged.all()
    assert np.nanmax(kin.result.constraint_residual) < 1e-9
    phi = kin.subject.model.phi(kin.result.q, kin.pelvis_q)
    assert np.abs(phi).max() < 1e-9
    # the angle of the rows is the knee flexion of the model's angles, sign flipped (FE: extension +)
    fe = kin.subject.model.constraints.flexion.evaluate(kin.result.q, kin.pelvis_q)["theta"]
    from musclecontrib.model.angles import joint_angle_jacobian

    flexion, _ = joint_angle_jacobian(kin.subject.model, kin.result.q, kin.pelvis_q, ["knee_flexion"])
    np.testing.assert_allclose(fe, -np.degrees(flexion[:, 0]), atol=1e-9)
    assert fe.min() < -40.0  # swing: the trajectories are used over their range


def test_jacobian_hessian_and_second_derivative_match_finite_differences(poly_kinematics) -> None:
    cons = poly_kinematics.subject.model.constraints
    q, p = poly_kinematics.result.q[::15], poly_kinematics.pelvis_q[::15]
    rng = np.random.default_rng(3)
    dq = rng.normal(size=q.shape)
    h = 1e-6
    fd = (cons.phi(q + h * dq, p) - cons.phi(q - h * dq, p)) / (2 * h)
    np.testing.assert_allclose(np.einsum("nmq,nq->nm", cons.jacobian(q, p), dq), fd, atol=1e-7)
    lam = rng.normal(size=(len(q), cons.n_rows))
    fd_h = (
        np.einsum("nm,nmq->nq", lam, cons.jacobian(q + h * dq, p))
        - np.einsum("nm,nmq->nq", lam, cons.jacobian(q - h * dq, p))
    ) / (2 * h)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", cons.hessian_sum(lam, q, p), dq), fd_h, atol=1e-6)
    h2 = 1e-4
    fd_2 = (cons.phi(q + h2 * dq, p) - 2 * cons.phi(q, p) + cons.phi(q - h2 * dq, p)) / h2**2
    rows = cons.flexion.rows
    np.testing.assert_allclose(cons.velocity_product(dq, None, q, p)[:, rows], fd_2[:, rows], atol=1e-5)
    np.testing.assert_allclose(cons.jdot_qdot(dq, None, q, p), cons.velocity_product(dq, None, q, p), atol=1e-9)
    # the θ-term is there: the fixed-point Jacobian (K without ∂φ/∂θ·∂θ/∂Q) differs
    e = cons.flexion.evaluate(q, p)
    assert np.abs(e["g"]).max() > 1e-6
    with pytest.raises(ModelError, match="hessian_sum: the flexion-dependent rows need q and p"):
        cons.hessian_sum(lam)


def test_contact_multipliers_are_forces_along_the_plateau_normal(poly_kinematics) -> None:
    """A translation of the shank (or thigh) by δ does virtual work ∓λ n·δ: the multiplier
    is a force in N along the plateau normal; the flexion term does no work then."""
    model = poly_kinematics.subject.model
    q, p = poly_kinematics.result.q[::20], poly_kinematics.pelvis_q[::20]
    k = model.jacobian(q, p)
    rows = model.select(["knee.medial_contact", "knee.lateral_contact"])
    shank_axes = model.scs_axes(q, "shank")
    poly = model.parameters.tibiofemoral_polynomials
    normal = np.einsum("nij,j->ni", shank_axes, poly.tibia_normal)
    for segment, sign in (("shank", -1.0), ("thigh", 1.0)):
        sl = segment_slice(segment)
        for axis in range(3):
            move = np.zeros(48)
            move[sl.start + 3 + axis] = move[sl.start + 6 + axis] = 1.0  # rP and rD
            work = k[:, rows] @ move
            np.testing.assert_allclose(work, sign * normal[:, axis, None].repeat(2, 1), atol=1e-9)


def test_the_grand_challenge_files() -> None:
    if not (shared_data_dir() / "grand_challenge" / "contact_points" / "p_JW.mat").exists():
        pytest.skip("the Grand Challenge contact points are absent (../shared/data/grand_challenge/contact_points)")
    generic = JointParameters()
    for name in ("GC1_JW", "GC2_DM"):
        poly = knee_contact_parameters(DOCS / f"{name}.json").tibiofemoral_polynomials
        points = poly.points([0.0])
        # near METHOD.md's tibial contact points (within 2 cm), right limb
        for side in ("medial", "lateral"):
            tib = points[f"tibia_{side}"][0]
            assert np.linalg.norm(tib - np.asarray(getattr(generic, f"tibia_{side}_contact"))) < 0.02
            assert (tib[2] < 0) == (side == "medial")
            # at extension the femoral and tibial points nearly coincide (≤ 11 mm)
            assert np.linalg.norm(points[f"femur_{side}"][0] - tib) < 0.011
        assert poly.tibia_normal[1] > 0.99


def test_a_grand_challenge_trial_with_its_implant_points() -> None:
    """Regression: JW_GC1_ngait2 analysed with GC1_JW.json (docs/knee_contact_points.md)."""
    from musclecontrib.pipeline import AnalysisSettings, run_static_optimisation
    from musclecontrib.results import static_dataset
    from musclecontrib.validation import compare_dataset

    trial = shared_data_dir() / "grand_challenge" / "JW_GC1_ngait2.mat"
    if not (trial.exists() and (shared_data_dir() / "grand_challenge" / "contact_points" / "p_JW.mat").exists()):
        pytest.skip("the Grand Challenge trial or its contact points are absent (../shared/data/grand_challenge)")
    settings = AnalysisSettings(kinematics=KinematicsSettings(knee_contact_points=str(DOCS / "GC1_JW.json")))
    kin = run_kinematics(read_trial(trial), settings=settings.kinematics)
    dyn = run_static_optimisation(kin, settings)
    ds = static_dataset(dyn, settings)
    metrics = compare_dataset(ds)
    assert metrics["failed_frames"] == 0
    # cycle RMSE, stance RMSE (BW), r, first- and second-peak errors (BW), measured with
    # the defaults of docs/default_choice.md (ankle points auto → tlem_talocrural, grf
    # filter consistent, muscle cost muscle). Before the defaults changed (METHOD.md's
    # points, grf filter paper, cost lines: still what --preset moissenet2017 gives):
    # medial (0.447, 0.522, 0.836, -0.103, -0.851), lateral (0.310, 0.342, 0.482, 0.471, -0.211)
    measured = {
        "medial": (0.469, 0.551, 0.817, -0.197, -0.919),
        "lateral": (0.327, 0.366, 0.566, 0.590, 0.003),
    }
    for contact, expected in measured.items():
        entry = metrics["contacts"][contact]
        got = (
            entry["cycle"]["rmse_bw"],
            entry["stance"]["rmse_bw"],
            entry["cycle"]["r"],
            entry["first_peak"]["error_bw"],
            entry["second_peak"]["error_bw"],
        )
        np.testing.assert_allclose(
            got, expected, rtol=0.05, atol=0.03, err_msg=f"{contact}: update docs/knee_contact_points.md"
        )
