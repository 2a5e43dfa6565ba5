"""A static-optimisation output expressed in another unit of length (issue 14's invariance test).

:func:`millimetre_dynamics` re-expresses a :class:`~musclecontrib.pipeline.DynamicsOutput`
in the consistent system (kg, mm, s): every length × k (k = 1000), masses unchanged, so
forces are in mN (× k) and moments in mN·mm (× k²). What the package computes from
geometry is recomputed by the package from the scaled inputs: the mass matrix
(:func:`~musclecontrib.dynamics.mass_matrix`), gravity
(:func:`~musclecontrib.dynamics.gravity_forces`), and, inside the contributions, ``H``,
``LG`` and the metric's lengths; the null-space basis is re-orthonormalised. The
constraint rows and the lever arms, whose model (contact points, ligaments, muscle
paths) is not rebuilt here, are transformed by the virtual-work rule: with natural
coordinates ``q' = D·q`` (``D`` = 1 on ``u``, ``w``; k on ``rP``, ``rD``), energies × k²,
so generalised forces ``b' = k²·D⁻¹·b``, ``L' = k·D⁻¹·L`` (``f' = k·f``) and
``K1' = k·K1·D⁻¹`` (``λ' = k·λ``). :func:`reduced_residual` checks that the result
still satisfies the equations of motion.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import numpy as np

from musclecontrib.dynamics import gravity_forces, mass_matrix
from musclecontrib.model.inertia import SegmentInertia
from musclecontrib.model.segments import DYNAMIC_SEGMENTS

MILLIMETRES_PER_METRE = 1000.0


def coordinate_scale(k: float) -> np.ndarray:
    """``(48,)`` diagonal of ``D`` for the four dynamic segments ``[u, rP, rD, w]``."""
    one = np.concatenate([np.ones(3), np.full(6, k), np.ones(3)])
    return np.tile(one, len(DYNAMIC_SEGMENTS))


def millimetre_dynamics(dyn: Any, k: float = MILLIMETRES_PER_METRE) -> Any:
    """``dyn`` with every length multiplied by ``k`` (masses and times unchanged)."""
    d = coordinate_scale(k)
    kin = dyn.kinematics
    subject = kin.subject
    segments = {name: replace(g, length_m=k * g.length_m) for name, g in subject.model.segments.items()}
    inertia = {
        name: SegmentInertia(
            mass_kg=i.mass_kg,
            com_scs_m=k * np.asarray(i.com_scs_m, dtype=float),
            inertia_com_scs_kgm2=k**2 * np.asarray(i.inertia_com_scs_kgm2, dtype=float),
        )
        for name, i in subject.inertia.items()
    }
    model = SimpleNamespace(segments=segments)
    leg = None if subject.leg_length_m is None else k * subject.leg_length_m
    subject_mm = replace(subject, model=model, inertia=inertia, leg_length_m=leg)
    q = np.asarray(kin.result.q, dtype=float) * d
    kin_mm = replace(
        kin,
        subject=subject_mm,
        result=replace(kin.result, q=q),
        qddot=np.asarray(kin.qddot, dtype=float) * d,
        qdot=np.asarray(kin.qdot, dtype=float) * d,
    )
    z = d[None, :, None] * np.asarray(dyn.z, dtype=float)
    z = np.linalg.qr(z)[0]  # another orthonormal basis of the same null space
    wrench = np.asarray(dyn.wrench, dtype=float) * np.concatenate([np.full(3, k), np.full(3, k**2)])
    gravity = gravity_forces(segments, inertia, k * np.asarray(kin.trial.gravity_m_s2, dtype=float))
    result = replace(
        dyn.result,
        muscle_forces_n=k * np.asarray(dyn.result.muscle_forces_n, dtype=float),
        forces_n=k * np.asarray(dyn.result.forces_n, dtype=float),
    )
    return replace(
        dyn,
        kinematics=kin_mm,
        lever_arms=k * np.asarray(dyn.lever_arms, dtype=float) / d[None, :, None],
        mass_matrix=mass_matrix(segments, inertia),
        gravity=gravity,
        ground=k**2 * np.asarray(dyn.ground, dtype=float) / d[None, :],
        wrench=wrench,
        cop_m=k * np.asarray(dyn.cop_m, dtype=float),
        k1=k * np.asarray(dyn.k1, dtype=float) / d[None, None, :],
        z=z,
        result=result,
        body_weight_n=k * float(dyn.body_weight_n),
    )


def reduced_residual(dyn: Any) -> np.ndarray:
    """``(n,)`` max |Zᵀ(G·Q̈ − P − R − L·f − K1ᵀλ1)| per analysed frame (the optimisation's
    equality, in the output's own units); ``R = H·W`` recomputed from the CoP."""
    from musclecontrib.dynamics import cop_wrench_matrix

    frames = np.asarray(dyn.frames)
    q = np.asarray(dyn.kinematics.result.q, dtype=float)[frames]
    qddot = np.asarray(dyn.kinematics.qddot, dtype=float)[frames]
    h = np.zeros((frames.size, 48, 6))
    st = np.asarray(dyn.stance, dtype=bool)
    h[st] = cop_wrench_matrix(q[st], np.asarray(dyn.cop_m, dtype=float)[st])
    r = np.einsum("nij,nj->ni", h, np.where(st[:, None], dyn.wrench, 0.0))
    lf = np.einsum("nij,nj->ni", dyn.lever_arms, dyn.result.muscle_forces_n)
    k1l = np.einsum("nji,nj->ni", dyn.k1, dyn.result.forces_n)
    v = qddot @ np.asarray(dyn.mass_matrix).T - dyn.gravity - r - lf - k1l
    return np.max(np.abs(np.einsum("nij,ni->nj", dyn.z, v)), axis=1)
