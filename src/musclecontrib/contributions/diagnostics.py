"""Closure, motion remainder and cancellation of the contributions (METHOD.md §7 step 3).

:func:`closure_errors` checks that the shares add up to the measured ground reaction and
to the optimisation's forces of interest, and reports the size of the motion remainder
per force and its two parts (support and inertial, :class:`~musclecontrib.contributions.core.Contributions`);
:func:`cancellation_ratios` says how much the shares of each force cancel. Units: BW
(body weight), BW·m for the moments about the CoP.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from musclecontrib.contributions.core import Contributions
from musclecontrib.dynamics import COP_WRENCH_COLUMNS

if TYPE_CHECKING:
    from musclecontrib.stage_data import DynamicsOutput

__all__ = ["cancellation_ratios", "closure_errors"]


def closure_errors(contrib: Contributions, dyn: DynamicsOutput) -> dict[str, Any]:
    """Closure of the contributions and the size of the motion remainder (METHOD.md §7).

    Parameters
    ----------
    contrib
        :func:`compute_contributions`'s output (lines or pooled: sums are unchanged).
    dyn
        The static optimisation output it was computed from.

    Returns
    -------
    dict
        - ``grf_max_abs_error_bw``: max over computed frames and force components of
          ``|Σ_c F_c − F_measured|``, BW;
        - ``grf_moment_max_abs_error_bw_m``: the same for the moment about the CoP,
          BW·m;
        - ``lambda1_max_abs_error_bw``: max |Σ_c λ1_c − λ1| (the optimisation's), BW;
        - ``equation_residual_max_n``: max of :attr:`Contributions.equation_residual_n`;
        - ``remainder_peak_bw``: ``{name: max over frames of |motion's share|}``, BW,
          for the 19 forces (readable names) and the six ground-wrench components
          (``grf.force.x`` …; moments in BW·m);
        - ``remainder_peak_fraction``: that peak over the peak of |force| (measured
          wrench component or λ1), i.e. the share the method cannot assign to a
          muscle or to gravity at worst (NaN when that peak is below 1e-6 BW, e.g. a
          ligament the optimisation leaves slack);
        - ``remainder_support_peak_bw`` and ``remainder_inertial_peak_bw``: the same
          peaks for the motion's two parts, the support
          (:attr:`Contributions.support_wrench`, ``support_forces_n``) and the rest
          (motion − support); they need not add up (peaks at different frames);
        - ``frames_computed`` and ``frames_not_computed`` (trial frame indices).
    """
    from musclecontrib.optimisation import FORCE_LABELS

    bw = float(dyn.body_weight_n)
    idx = np.flatnonzero(contrib.computed)
    out: dict[str, Any] = {
        "frames_computed": int(idx.size),
        "frames_not_computed": [int(f) for f in contrib.frames[~contrib.computed]],
    }
    if idx.size == 0:
        out.update(
            grf_max_abs_error_bw=float("nan"),
            grf_moment_max_abs_error_bw_m=float("nan"),
            lambda1_max_abs_error_bw=float("nan"),
            equation_residual_max_n=float("nan"),
            remainder_peak_bw={},
            remainder_peak_fraction={},
            remainder_support_peak_bw={},
            remainder_inertial_peak_bw={},
        )
        return out
    measured = np.where(contrib.stance[:, None], np.asarray(dyn.wrench, dtype=float), 0.0)[idx]
    grf_err = np.abs(contrib.total_wrench()[idx] - measured)
    lam = np.asarray(dyn.result.forces_n, dtype=float)[idx]
    lam_err = np.abs(contrib.total_forces()[idx] - lam)
    motion = contrib.contributor_kinds.index("motion")
    rem_w = np.max(np.abs(contrib.wrench[idx, motion]), axis=0)
    rem_l = np.max(np.abs(contrib.forces_n[idx, motion]), axis=0)
    sup_w = np.max(np.abs(contrib.support_wrench[idx]), axis=0)
    sup_l = np.max(np.abs(contrib.support_forces_n[idx]), axis=0)
    rest_w = np.max(np.abs(contrib.wrench[idx, motion] - contrib.support_wrench[idx]), axis=0)
    rest_l = np.max(np.abs(contrib.forces_n[idx, motion] - contrib.support_forces_n[idx]), axis=0)
    peak_w = np.max(np.abs(measured), axis=0)
    peak_l = np.max(np.abs(lam), axis=0)
    names_w = [f"grf.{c}" for c in COP_WRENCH_COLUMNS]
    names_l = [FORCE_LABELS.get(k, k) for k in contrib.force_names]

    def ratio(a: float, b: float) -> float:
        # A force that the optimisation leaves at zero (peak ≤ 1e-6 BW) has no fraction.
        return float(a / b) if b > 1e-6 * bw else float("nan")

    out.update(
        grf_max_abs_error_bw=float(np.max(grf_err[:, :3]) / bw),
        grf_moment_max_abs_error_bw_m=float(np.max(grf_err[:, 3:]) / bw),
        lambda1_max_abs_error_bw=float(np.max(lam_err) / bw),
        equation_residual_max_n=float(np.max(contrib.equation_residual_n[idx])),
        remainder_peak_bw={
            **{k: float(v / bw) for k, v in zip(names_w, rem_w, strict=True)},
            **{k: float(v / bw) for k, v in zip(names_l, rem_l, strict=True)},
        },
        remainder_peak_fraction={
            **{k: ratio(a, b) for k, a, b in zip(names_w, rem_w, peak_w, strict=True)},
            **{k: ratio(a, b) for k, a, b in zip(names_l, rem_l, peak_l, strict=True)},
        },
        remainder_support_peak_bw={
            **{k: float(v / bw) for k, v in zip(names_w, sup_w, strict=True)},
            **{k: float(v / bw) for k, v in zip(names_l, sup_l, strict=True)},
        },
        remainder_inertial_peak_bw={
            **{k: float(v / bw) for k, v in zip(names_w, rest_w, strict=True)},
            **{k: float(v / bw) for k, v in zip(names_l, rest_l, strict=True)},
        },
    )
    return out


#: Frames per chunk of :func:`cancellation_ratios` (memory, not results).
DIAGNOSTIC_CHUNK_FRAMES = 4096


def _chunks(idx: NDArray[np.intp]) -> list[NDArray[np.intp]]:
    """``idx`` in consecutive pieces of :data:`DIAGNOSTIC_CHUNK_FRAMES`."""
    return [idx[b : b + DIAGNOSTIC_CHUNK_FRAMES] for b in range(0, idx.size, DIAGNOSTIC_CHUNK_FRAMES)]


def cancellation_ratios(contrib: Contributions, dyn: DynamicsOutput) -> dict[str, float]:
    """How much the shares of each force cancel: ``max_t Σ_c |C_c(t)| / max_t |Σ_c C_c(t)|``.

    Both peaks are over the computed frames (not necessarily the same frame). 1 when
    no shares cancel (all of one sign at every frame); 10 means that the shares
    (muscles, gravity and motion, as given: lines or pooled muscles) reach ten times the
    force's peak in magnitude and cancel. NaN for a force whose peak is below 1e-6 BW.

    Parameters
    ----------
    contrib
        Contributions (per line, or pooled: the ratio depends on the pooling).
    dyn
        The static optimisation output they were computed from.

    Returns
    -------
    dict
        ``{name: ratio}`` for the six ground-wrench components (``grf.force.x`` …)
        and the 19 forces (readable names), as :func:`closure_errors`.
    """
    from musclecontrib.optimisation import FORCE_LABELS

    bw = float(dyn.body_weight_n)
    idx = np.flatnonzero(contrib.computed)
    names = [f"grf.{c}" for c in COP_WRENCH_COLUMNS] + [FORCE_LABELS.get(k, k) for k in contrib.force_names]
    if idx.size == 0:
        return {k: float("nan") for k in names}
    gross = np.zeros(len(names))
    net = np.zeros(len(names))
    for rows in _chunks(idx):  # (m, n_c, 6 + 19) a chunk of frames at a time: memory, not results
        values = np.concatenate([contrib.wrench[rows], contrib.forces_n[rows]], axis=2)
        gross = np.maximum(gross, np.max(np.sum(np.abs(values), axis=1), axis=0))
        net = np.maximum(net, np.max(np.abs(np.sum(values, axis=1)), axis=0))
    return {k: float(g / v) if v > 1e-6 * bw else float("nan") for k, g, v in zip(names, gross, net, strict=True)}
