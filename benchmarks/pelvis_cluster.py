"""Check: a walking trial whose pelvis landmarks are replaced by a cluster the protocol
does not name (issue 20.2), analysed beside the original.

    python benchmarks/pelvis_cluster.py [--data ../shared/data]

From Schreiber & Moissenet's ``2014001_C1_01.c3d`` and its static ``2014001_ST.c3d``
(IOR protocol): four markers ``PC1..PC4`` are placed on a rigid sacral plate, 2–5 cm
behind and around the PSIS midpoint, moving with the pelvis frame built from the four
spines in every frame of both trials (x forward from the PSIS to the ASIS midpoints,
z from the left to the right ASIS, y = z × x); then the four spines are removed from the
walking trial. The analysis must find that ``PC1..PC4`` track the pelvis (assigned in
the static trial, rigid in the walking trial), rebuild the spines from them, and give
the original's forces. Printed: the assignment, the rebuilt spines' distance from the
measured ones, the reconstruction residual, and the peaks of both analyses.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: Cluster markers in the pelvis frame, relative to the PSIS midpoint (m): x forward,
#: y up, z right.
CLUSTER_OFFSETS_M = {
    "PC1": (-0.03, 0.04, 0.04),
    "PC2": (-0.03, 0.04, -0.04),
    "PC3": (-0.05, -0.02, 0.03),
    "PC4": (-0.04, -0.03, -0.035),
}
SPINES = ("R_IAS", "L_IAS", "R_IPS", "L_IPS")


def _pelvis_frames(trial) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    """Per frame: rotation (n, 3, 3) with columns x, y, z, and the PSIS midpoint (n, 3)."""
    ar, al, pr, pl = (trial.marker(label) for label in SPINES)
    mid_asis, mid_psis = 0.5 * (ar + al), 0.5 * (pr + pl)
    z = ar - al
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    x = mid_asis - mid_psis
    x -= np.sum(x * z, axis=1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2), mid_psis


def with_pelvis_cluster(trial, drop_spines: bool):  # type: ignore[no-untyped-def]
    """The trial with PC1..PC4 on the pelvis (and without its spines)."""
    rotation, origin = _pelvis_frames(trial)
    added = np.stack(
        [origin + np.einsum("nij,j->ni", rotation, np.asarray(v)) for v in CLUSTER_OFFSETS_M.values()], axis=1
    )
    keep = [k for k, label in enumerate(trial.marker_labels) if not (drop_spines and label in SPINES)]
    return trial.replace(
        marker_labels=tuple(trial.marker_labels[k] for k in keep) + tuple(CLUSTER_OFFSETS_M),
        markers_m=np.concatenate([trial.markers_m[:, keep], added], axis=1),
    )


def main() -> None:
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings, analyse

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    args = parser.parse_args()
    folder = args.data / "schreiber2019"
    walk, static = read_trial(folder / "2014001_C1_01.c3d"), read_trial(folder / "2014001_ST.c3d")
    derived_walk = with_pelvis_cluster(walk, drop_spines=True)
    derived_static = with_pelvis_cluster(static, drop_spines=False)
    with tempfile.TemporaryDirectory() as tmp:
        original = analyse(walk, static, AnalysisSettings(), Path(tmp) / "original")
        derived = analyse(derived_walk, derived_static, AnalysisSettings(), Path(tmp) / "derived")
    report = derived["kinematics"]["landmarks"]
    for entry in report["unnamed_markers"]:
        if entry["status"] != "far":
            print(
                f"{entry['marker']:<12} {entry['status']:<10} segment {entry['segment']}, nearest "
                f"{entry['nearest_segment']} at {entry['static_distance_mm']} mm, "
                f"rigidity RMS {entry['rigidity_rms_mm']} mm"
            )
    far = [e["marker"] for e in report["unnamed_markers"] if e["status"] == "far"]
    print(f"far from every segment: {', '.join(far) or 'none'}")
    for r in report["reconstructed_from_static"]:
        print(
            f"rebuilt {', '.join(r['reconstructed'])} through {', '.join(r['from'])}: residual "
            f"{r['residual_mm']['mean']} mm mean, {r['residual_mm']['max']} mm max, "
            f"{r['frames_without_fit']} frames without fit"
        )
    print(
        f"QP: original {original['qp']['frames']} frames, {len(original['qp']['failed'])} failed; "
        f"derived {derived['qp']['frames']} frames, {len(derived['qp']['failed'])} failed"
    )
    print("| peak (BW, mean cycle) | original (spines measured) | derived (spines from the cluster) |")
    print("|---|---|---|")
    for key in (
        "hip_contact_superior_inferior",
        "tibiofemoral_total",
        "patellofemoral_anterior_posterior",
        "patellar_tendon",
    ):
        print(f"| {key} | {original['peaks_bw'][key]['value']:+.3f} | {derived['peaks_bw'][key]['value']:+.3f} |")


if __name__ == "__main__":
    main()
