"""Tests of the lines' maximal isometric forces and strength shares (model.muscles.strength)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry import load_geometry
from musclecontrib.model.muscles.strength import (
    DEFAULT_SPECIFIC_TENSION_N_PER_CM2,
    line_max_isometric_force_n,
    line_strength_shares,
)


def test_tlem_force_is_stress_times_element_pcsa() -> None:
    geometry = load_geometry("tlem2")
    fmax = line_max_isometric_force_n(geometry)
    assert fmax.shape == (166,) and np.all(fmax > 0)
    soleus = [k for k, line in enumerate(geometry.lines) if line.muscle == "soleus"]
    # A7: soleus lateralis 22.326 cm² and medialis 13.079 cm² per element, three each;
    # the elements' PCSAs add up to the muscle's.
    assert fmax[soleus].sum() == pytest.approx(60.0 * 3 * (22.326 + 13.079), rel=1e-4)
    assert DEFAULT_SPECIFIC_TENSION_N_PER_CM2 == 60.0
    np.testing.assert_allclose(line_max_isometric_force_n(geometry, stress_n_per_cm2=30.0), fmax / 2)


def test_delp_keeps_its_forces_and_stress_is_ignored() -> None:
    geometry = load_geometry("delp1990")
    fmax = line_max_isometric_force_n(geometry, stress_n_per_cm2=25.0)
    assert fmax[geometry.line_names.index("soleus")] == 3549.0
    np.testing.assert_array_equal(fmax, line_max_isometric_force_n(geometry))


def test_shares_sum_to_one_and_halve_on_a_split() -> None:
    geometry = load_geometry("tlem2")
    fmax = line_max_isometric_force_n(geometry)
    shares = line_strength_shares(fmax, geometry.line_muscle_index)
    np.testing.assert_allclose(geometry.pooling_matrix("muscle") @ shares, 1.0)
    # Splitting line 0 into two halves of its strength halves its share, others unchanged.
    split = line_strength_shares(
        np.concatenate([[fmax[0] / 2, fmax[0] / 2], fmax[1:]]),
        np.concatenate([[geometry.line_muscle_index[0]], geometry.line_muscle_index]),
    )
    np.testing.assert_allclose(split[:2], shares[0] / 2)
    np.testing.assert_allclose(split[2:], shares[1:])


def test_errors_name_the_line() -> None:
    geometry = load_geometry("tlem2")
    broken = dataclasses.replace(
        geometry, lines=(dataclasses.replace(geometry.lines[0], pcsa_m2=None), *geometry.lines[1:])
    )
    with pytest.raises(ModelError, match=geometry.lines[0].name):
        line_max_isometric_force_n(broken)
    with pytest.raises(ModelError, match="positive"):
        line_max_isometric_force_n(geometry, stress_n_per_cm2=0.0)
    with pytest.raises(ModelError, match="positive"):
        line_strength_shares(np.array([1.0, 0.0]), np.array([0, 0]))
    with pytest.raises(TypeError):
        line_max_isometric_force_n("tlem2")  # type: ignore[arg-type]
