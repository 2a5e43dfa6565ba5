"""Strength of the lines of action: maximal isometric force per line and its share of
the muscle.

- **Delp et al. (1990)** (OpenSim gait2392) gives each line its maximal isometric force
  (``LineOfAction.max_isometric_force_n``): used as given.
- **TLEM 2.0** (Carbone et al. 2015, Table A7) gives a physiological cross-sectional
  area per muscle *element* (line; ``LineOfAction.pcsa_m2``), the same value for every
  element of a part. It is the element's share of the part's PCSA, not the part's PCSA
  repeated: summed over the elements, the muscles' PCSAs are those of whole muscles
  (gluteus maximus 30.0 cm² over 12 elements, gluteus medius 53.5 cm² over 12, soleus
  106 cm² over 6, vastus lateralis 67.9 cm² over 8; Ward et al. 2009, Clin Orthop Relat
  Res 467:1074, measured 33.4, 33.8, 51.8 and 35.1 cm²), where the repeated reading would
  give 5.0, 8.9, 35 and 25 cm²; the single-element muscles keep the same ratio to Ward's
  (gastrocnemius medialis 20.1 vs 21.1, biceps femoris long head 13.4 vs 11.3 cm²). So a
  line's force is ``F_max = σ · PCSA_line`` and a muscle's is the sum over its lines.

The specific tension (maximal isometric stress) σ is
:data:`DEFAULT_SPECIFIC_TENSION_N_PER_CM2` = 60 N/cm², the value of Rajagopal et al.
(2016, IEEE Trans Biomed Eng 63:2068) for their full-body OpenSim model (Arnold et al.
2010, Ann Biomed Eng 38:269, used 61 N/cm²); published values span roughly 20–100 N/cm²
and the caller may choose another. A cost that uses only ratios of strengths
(``activation2`` of :mod:`musclecontrib.optimisation`, the line shares) does not depend on
σ; one that compares activations with joint forces (``activation3``) does.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from musclecontrib.errors import ModelError
from musclecontrib.model.geometry import MuscleGeometry
from musclecontrib.model.muscles.paths import MusclePaths

__all__ = ["DEFAULT_SPECIFIC_TENSION_N_PER_CM2", "line_max_isometric_force_n", "line_strength_shares"]

#: Specific tension σ, N/cm² (Rajagopal et al. 2016; see the module docstring).
DEFAULT_SPECIFIC_TENSION_N_PER_CM2: float = 60.0


def _geometry(paths_or_geometry: MusclePaths | MuscleGeometry) -> MuscleGeometry:
    if isinstance(paths_or_geometry, MusclePaths):
        return paths_or_geometry.geometry
    if isinstance(paths_or_geometry, MuscleGeometry):
        return paths_or_geometry
    raise TypeError(f"expected MusclePaths or MuscleGeometry, got {type(paths_or_geometry).__name__}")


def line_max_isometric_force_n(
    paths_or_geometry: MusclePaths | MuscleGeometry,
    stress_n_per_cm2: float = DEFAULT_SPECIFIC_TENSION_N_PER_CM2,
) -> NDArray[np.float64]:
    """Maximal isometric force of every line of action, N.

    Parameters
    ----------
    paths_or_geometry
        Compiled paths (their ``geometry``) or a source geometry.
    stress_n_per_cm2
        Specific tension σ, N/cm², applied to a line's PCSA (TLEM 2.0). A line that
        carries its own maximal isometric force (Delp) keeps it.

    Returns
    -------
    ndarray
        ``(n_lines,)`` in the geometry's line order, > 0.

    Raises
    ------
    ModelError
        σ is not a positive number, or a line has neither a maximal isometric force nor
        a PCSA (the message names it).
    """
    sigma = float(stress_n_per_cm2)
    if not np.isfinite(sigma) or sigma <= 0:
        raise ModelError(
            f"muscle strength: specific tension must be a positive number of N/cm², got {stress_n_per_cm2!r}"
        )
    geometry = _geometry(paths_or_geometry)
    out = np.empty(geometry.n_lines)
    for k, line in enumerate(geometry.lines):
        if line.max_isometric_force_n is not None and line.max_isometric_force_n > 0:
            out[k] = float(line.max_isometric_force_n)
        elif line.pcsa_m2 is not None and line.pcsa_m2 > 0:
            out[k] = sigma * float(line.pcsa_m2) * 1e4  # m² → cm²
        else:
            raise ModelError(
                f"muscle strength: line {line.name!r} of geometry {geometry.name!r} has no maximal "
                "isometric force and no PCSA"
            )
    return out


def line_strength_shares(max_force_n: NDArray[np.float64], line_muscle_index: NDArray[np.intp]) -> NDArray[np.float64]:
    """Each line's share of its muscle's strength, ``F_max,line / Σ_muscle F_max``.

    Parameters
    ----------
    max_force_n
        ``(n_lines,)`` maximal isometric forces (:func:`line_max_isometric_force_n`), N.
    line_muscle_index
        ``(n_lines,)`` muscle of each line (``MuscleGeometry.line_muscle_index``).

    Returns
    -------
    ndarray
        ``(n_lines,)`` in (0, 1]; the shares of a muscle's lines sum to 1. Splitting a
        line into two lines of half its strength halves its share.
    """
    fmax = np.asarray(max_force_n, dtype=float)
    index = np.asarray(line_muscle_index, dtype=np.intp)
    if fmax.shape != index.shape or fmax.ndim != 1:
        raise ModelError(f"muscle strength: {fmax.shape} forces and {index.shape} muscle indices differ")
    if not np.all(np.isfinite(fmax) & (fmax > 0)):
        raise ModelError("muscle strength: every maximal isometric force must be finite and positive")
    totals = np.bincount(index, weights=fmax)
    return fmax / totals[index]
