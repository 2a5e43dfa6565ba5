"""Why the motion remainder is large and single-muscle shares cancel (README, contributions).

Run from the repository root (reads ../shared/data/moissenet_example/gait2.mat):

    python examples/contribution_diagnostics.py

Prints, for the paper's participant with TLEM 2.0 and METHOD.md's settings:

1. the *support* direction of each stance frame — the ground wrench ``w0`` with
   ``Z_KᵀH·w0 = 0``, which no muscle can take (``Contributions.support_wrench``) — as
   a line of action: its distance to the hip centre (≈ 0: a force through the hip),
   to the ankle centre, and the measured vertical force carried along it;
2. the stiffness of the ankle and knee mechanisms against moments they do not let
   through: the forces of interest needed per N·m of a couple between the two
   segments about an axis that does no work on the joint's degree of freedom;
3. the cancellation ratio of each force (``cancellation_ratios``).
"""

# %% One trial through the static optimisation and the contributions.
from pathlib import Path

import numpy as np

from musclecontrib.contributions import (
    cancellation_ratios,
    closure_errors,
    compute_contributions,
    contribution_operator,
    muscle_contributions,
    support_direction,
)
from musclecontrib.io import read_trial
from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation

data = Path(__file__).resolve().parents[1].parent / "shared" / "data"
trial = read_trial(data / "moissenet_example" / "gait2.mat")
settings = AnalysisSettings(geometry="tlem2")
dyn = run_static_optimisation(run_kinematics(trial, settings=settings.kinematics), settings)
contrib = compute_contributions(dyn)
op = contribution_operator(dyn)
bw = dyn.body_weight_n
up = contrib.vertical

# %% 1. The support direction as a line of action (pure force: no moment about it).
q = np.asarray(dyn.kinematics.result.q, dtype=float)[dyn.frames][op.index]
cop = np.asarray(dyn.cop_m, dtype=float)[op.index]
w0 = support_direction(op)
support = contrib.support_wrench[op.index]
stance = np.flatnonzero(op.stance)


def distance_to_line(point: np.ndarray, k: int) -> float:
    """Distance (m) from ``point`` to the central axis of the wrench ``w0[k]`` (at the CoP)."""
    force, moment = w0[k, :3], w0[k, 3:] + np.cross(cop[k] - point, w0[k, :3])
    return float(np.linalg.norm(np.cross(force, moment)) / (force @ force))


rows = []
for k in stance:
    pitch = abs(w0[k, :3] @ w0[k, 3:]) / (w0[k, :3] @ w0[k, :3])
    rows.append(
        (
            distance_to_line(q[k, 39:42], k),
            distance_to_line(q[k, 3:6], k),
            pitch,
            support[k, :3] @ up / bw,
            dyn.wrench[op.index[k], :3] @ up / bw,
        )
    )
rows = np.array(rows)
print(f"contribution metric: {contrib.settings.metric} (docs/contribution_metric.md)")
print("support line over stance (min / median / max):")
print(
    f"  distance to the hip centre    {1e3 * rows[:, 0].min():7.2f} / {1e3 * np.median(rows[:, 0]):7.2f} / "
    f"{1e3 * rows[:, 0].max():7.2f} mm"
)
print(
    f"  distance to the ankle centre  {1e3 * rows[:, 1].min():7.0f} / {1e3 * np.median(rows[:, 1]):7.0f} / "
    f"{1e3 * rows[:, 1].max():7.0f} mm"
)
print(f"  pitch |F·M|/|F|²              {1e3 * rows[:, 2].max():7.2f} mm at most")
k_peak = int(np.argmax(rows[:, 3]))
print(
    f"  vertical force along it       {rows[:, 3].max():.2f} BW at most (frame {op.index[stance[k_peak]]}: "
    f"measured {rows[k_peak, 4]:.2f} BW)"
)

# %% 2. Forces of interest per N·m of a couple the joint must resist.
names = list(dyn.result.force_names)
ankle = [names.index(n) for n in ("ankle.contact.y", "ankle.tical", "ankle.cafil")]
knee = [names.index(n) for n in ("knee.medial_contact", "knee.lateral_contact", "knee.acl", "knee.pcl")]


def couple_gain(k: int, distal: int, proximal: int, rows_of_interest: list[int]) -> float:
    """Largest force of interest (N) per N·m of a couple (distal +M, proximal −M) about
    an axis that does no work on the limb's degrees of freedom, at analysed frame k."""
    b = op.lg[k][:, 6 * distal + 3 : 6 * distal + 6] - op.lg[k][:, 6 * proximal + 3 : 6 * proximal + 6]
    _, s, vt = np.linalg.svd(op.z_k[k].T @ b)
    gains = []
    for axis in vt[int(np.sum(s > 1e-9 * s[0])) :]:
        lam = op.zt_k1t_pinv[k] @ (-(op.zt[k] @ (b @ axis)))
        gains.append(np.max(np.abs(lam[rows_of_interest])))
    return float(max(gains))


ankle_gain = np.array([couple_gain(k, 0, 1, ankle) for k in range(op.index.size)])  # foot vs shank
knee_gain = np.array([couple_gain(k, 1, 3, knee) for k in range(op.index.size)])  # shank vs thigh
print("largest force of interest per N·m of a couple the joint does not let through (min–max over frames):")
print(
    f"  ankle (contact normal, TiCaL, CaFiL)  {ankle_gain.min():4.0f}–{ankle_gain.max():4.0f} N per N·m"
    f"  (an equivalent lever arm of {1e3 / ankle_gain.max():.0f}–{1e3 / ankle_gain.min():.0f} mm)"
)
print(
    f"  knee (contacts, ACL, PCL)             {knee_gain.min():4.0f}–{knee_gain.max():4.0f} N per N·m"
    f"  (an equivalent lever arm of {1e3 / knee_gain.max():.0f}–{1e3 / knee_gain.min():.0f} mm)"
)

# %% 3. Remainder split and cancellation, per force.
closure = closure_errors(contrib, dyn)
ratios = cancellation_ratios(muscle_contributions(contrib, dyn), dyn)
print(f"{'force':34s} {'motion':>7s} {'support':>8s} {'rest':>6s} {'cancel':>7s}   (peaks, BW; ratio)")
for name in (
    "grf.force.y",
    "ankle_contact_superior_inferior",
    "tical",
    "tibiofemoral_medial",
    "tibiofemoral_lateral",
    "acl",
    "pcl",
    "hip_contact_superior_inferior",
    "femur_bone",
    "tibia_bone",
):
    print(
        f"{name:34s} {closure['remainder_peak_bw'][name]:7.2f} {closure['remainder_support_peak_bw'][name]:8.2f} "
        f"{closure['remainder_inertial_peak_bw'][name]:6.2f} {ratios[name]:7.1f}"
    )

# %% 4. One muscle's share of the ground reaction as a line of action.
muscles = muscle_contributions(contrib, dyn)
print(
    "share of the ground reaction as a line of action: |F|, vertical, distance of its line to the hip "
    "and ankle centres, |moment about the CoP|"
)
for name in ("iliacus", "soleus"):
    j = muscles.index(name)
    for k in (30, 40, 49):  # analysed frames (gait2.mat: one cycle, frame ≈ % of the cycle)
        force, moment = muscles.wrench[k, j, :3], muscles.wrench[k, j, 3:]
        if not force @ force:  # the muscle is silent (its force at its bound, 0 N): no line
            print(f"  {name:8s} frame {dyn.frames[k]:3d}: silent (0 N), no share")
            continue

        def line_distance(
            point: np.ndarray, force: np.ndarray = force, moment: np.ndarray = moment, k: int = k
        ) -> float:
            """Distance (m) from ``point`` to the line of action of this frame's share."""
            m = moment + np.cross(cop[k] - point, force)
            return float(np.linalg.norm(np.cross(force, m)) / (force @ force))

        print(
            f"  {name:8s} frame {dyn.frames[k]:3d}: |F| {np.linalg.norm(force) / bw:4.2f} BW, vertical "
            f"{force @ up / bw:5.2f} BW, hip {1e3 * line_distance(q[k, 39:42]):4.0f} mm, ankle "
            f"{1e3 * line_distance(q[k, 3:6]):4.0f} mm, |M| {np.linalg.norm(moment):4.0f} N·m"
        )

# %% 5. Why the gastrocnemii are nearly silent: lines per muscle and moment arms.
from musclecontrib.model.muscles import moment_arms  # noqa: E402

kin = dyn.kinematics
frames = [10, 30, 45, 50]
arms = moment_arms(kin.result.q[dyn.frames[frames]], kin.pelvis_q[dyn.frames[frames]], dyn.paths)
knee, ankle = arms.angles.index("knee_flexion"), arms.angles.index("ankle_dorsiflexion")
print("plantarflexors: lines, mean moment arm of their lines (knee flexion, ankle dorsiflexion; mm) and force (BW)")
for name in ("soleus", "gastrocnemius_medialis", "gastrocnemius_lateralis"):
    lines = [
        j for j, m in enumerate(dyn.paths.geometry.line_muscle_index) if dyn.paths.geometry.muscle_names[m] == name
    ]
    cells = ", ".join(
        f"frame {f}: {1e3 * arms.values[i][knee, lines].mean():5.1f} / "
        f"{1e3 * arms.values[i][ankle, lines].mean():5.1f} mm, "
        f"{dyn.result.muscle_forces_n[f, lines].sum() / bw:4.2f} BW"
        for i, f in enumerate(frames)
    )
    print(f"  {name:24s} {len(lines)} lines; {cells}")
