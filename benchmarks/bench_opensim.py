"""Benchmark: OpenSim's StaticOptimization beside musclecontrib's static optimisation.

Run on demand (not a test; OpenSim is an optional dependency, ``pip install opensim``):

    python benchmarks/bench_opensim.py [--data ../shared/data] [--repeats 3]

What it measures, in one process:

* OpenSim (if importable): an ``AnalyzeTool`` with a ``StaticOptimization`` analysis on
  the OpenSim example walking trial (``opensim_gait2392/``: scaled gait2392, 92
  muscles), the reserve actuators appended to the model's force set, the ground
  reactions as ExternalLoads, the inverse-kinematics motion as coordinates low-pass
  filtered at 6 Hz, t = 0.5-1.5 s (the example's settings: activation exponent 2,
  muscle force-length-velocity used, convergence 1e-4, 100 iterations). It reports
  the time to build the tool (model, force set, inputs), the time of ``run()`` divided
  by the frames solved, and the marginal cost of one frame: a second run over a
  two-frame window gives the fixed cost inside ``run()`` (system initialisation,
  filtering, splines), so ``(T_full - T_two) / (N_full - 2)`` is the cost of a frame
  without it. Everything is written into a temporary folder (the ExternalLoads file is
  rewritten there with the absolute path of its data file); ``../shared/data`` is only
  read.
* musclecontrib: ``run_kinematics`` on ``moissenet_example/gait2.mat`` once, then
  ``run_static_optimisation`` ``--repeats`` times per geometry (``tlem2``,
  ``delp1990``). It reports the QP solve time per frame (``dyn.result.solve_time_s``
  over all analysed frames: median, and mean = sum / frames, which differ because
  swing frames solve about ten times faster than stance ones; the count of frames
  the solver reported solved is shown beside them), and the whole stage (lever arms,
  dynamics, null spaces, QP build and solves) divided by the analysed frames, for the
  first call (cold: geometry loading and first-use costs included) and for the
  median of the later calls (warm). All the analysed frames of the trial (103) are
  used, not the first N of OpenSim's count: the costs are compared per frame.

The table's ratio columns are OpenSim's per-frame time (``run()`` / frames, and the
marginal one) divided by each musclecontrib time. Timings are wall-clock and depend on
the machine's load (printed first): run it more than once.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
T_START, T_END = 0.5, 1.5
IK_RATE_HZ = 60.0


@dataclass(frozen=True)
class OpenSimTiming:
    """Timings of OpenSim's StaticOptimization on one window (seconds)."""

    build_s: float
    run_s: float
    frames: int
    two_frame_run_s: float
    two_frame_frames: int
    n_muscles: int
    n_other_actuators: int

    @property
    def per_frame_s(self) -> float:
        """``run()`` time over the frames solved (fixed in-run cost included)."""
        return self.run_s / self.frames

    @property
    def marginal_per_frame_s(self) -> float:
        """Cost of one more frame, without the fixed in-run cost."""
        return (self.run_s - self.two_frame_run_s) / (self.frames - self.two_frame_frames)

    @property
    def in_run_setup_s(self) -> float:
        """Fixed cost inside ``run()`` (initialisation, filtering, splines)."""
        return self.run_s - self.frames * self.marginal_per_frame_s


@dataclass(frozen=True)
class OursTiming:
    """Timings of musclecontrib's static optimisation stage for one geometry."""

    geometry: str
    n_lines: int
    n_muscles: int
    frames: int
    solved: int
    qp_median_s: float
    qp_mean_s: float
    stage_cold_s: float
    stage_warm_s: float | None


# ------------------------------------------------------------------------------- OpenSim
def _analyze_setup(osim, folder: Path, work: Path, name: str, t_end: float) -> Path:  # type: ignore[no-untyped-def]
    """Write an AnalyzeTool setup file with one StaticOptimization analysis into ``work``."""
    loads = osim.ExternalLoads(str(folder / "subject01_walk1_grf.xml"), True)
    loads.setDataFileName(str(folder / "subject01_walk1_grf.mot"))
    loads_file = work / "subject01_walk1_grf.xml"
    loads.printToXML(str(loads_file))

    tool = osim.AnalyzeTool()
    tool.setName(name)
    tool.setModelFilename(str(folder / "subject01.osim"))
    force_sets = osim.ArrayStr()
    force_sets.append(str(folder / "reserve_actuators.xml"))
    tool.setForceSetFiles(force_sets)
    tool.setReplaceForceSet(False)
    tool.setResultsDir(str(work / "results"))
    tool.setInitialTime(T_START)
    tool.setFinalTime(t_end)
    tool.setSolveForEquilibrium(True)
    tool.setExternalLoadsFileName(str(loads_file))
    tool.setCoordinatesFileName(str(folder / "subject01_walk1_ik.mot"))
    tool.setLowpassCutoffFrequency(6.0)

    so = osim.StaticOptimization()
    so.setName("StaticOptimization")
    so.setStartTime(T_START)
    so.setEndTime(t_end)
    so.setStepInterval(1)
    so.setUseModelForceSet(True)
    so.setActivationExponent(2.0)
    so.setUseMusclePhysiology(True)
    so.setConvergenceCriterion(1e-4)
    so.setMaxIterations(100)
    tool.getAnalysisSet().cloneAndAppend(so)

    setup = work / f"{name}_setup.xml"
    tool.printToXML(str(setup))
    return setup


def _run_window(osim, folder: Path, work: Path, name: str, t_end: float) -> tuple[float, float, int, int, int]:  # type: ignore[no-untyped-def]
    """Build and run one AnalyzeTool; returns build s, run s, frames, muscles, actuators."""
    setup = _analyze_setup(osim, folder, work, name, t_end)
    tic = time.perf_counter()
    tool = osim.AnalyzeTool(str(setup), True)  # loads the model, force set and inputs
    built = time.perf_counter()
    model = tool.getModel()
    n_muscles, n_actuators = model.getMuscles().getSize(), model.getActuators().getSize()
    ok = tool.run()
    done = time.perf_counter()
    if not ok:
        raise RuntimeError(f"OpenSim AnalyzeTool '{name}' failed (t = {T_START}-{t_end} s)")
    activations = work / "results" / f"{name}_StaticOptimization_activation.sto"
    frames = osim.Storage(str(activations)).getSize()
    return built - tic, done - built, frames, n_muscles, n_actuators


def bench_opensim(osim, folder: Path) -> OpenSimTiming:  # type: ignore[no-untyped-def]
    """Time StaticOptimization over t = 0.5-1.5 s, and over two frames for the fixed cost."""
    with tempfile.TemporaryDirectory(prefix="bench_opensim_") as tmp, contextlib.chdir(tmp):
        work = Path(tmp)
        build, run, frames, n_muscles, n_actuators = _run_window(osim, folder, work, "full", T_END)
        _, run2, frames2, _, _ = _run_window(osim, folder, work, "two", T_START + 1.0 / IK_RATE_HZ)
    if frames <= frames2:
        raise RuntimeError(f"OpenSim solved {frames} frames over t = {T_START}-{T_END} s: too few to time")
    return OpenSimTiming(build, run, frames, run2, frames2, n_muscles, n_actuators - n_muscles)


# -------------------------------------------------------------------------- musclecontrib
def bench_ours(gait2: Path, geometries: tuple[str, ...], repeats: int) -> tuple[float, list[OursTiming]]:
    """Time ``run_static_optimisation`` per geometry; returns kinematics s and the timings."""
    from musclecontrib.io import read_trial
    from musclecontrib.pipeline import AnalysisSettings, run_kinematics, run_static_optimisation

    tic = time.perf_counter()
    kin = run_kinematics(read_trial(gait2))
    t_kin = time.perf_counter() - tic
    out = []
    for geometry in geometries:
        settings = AnalysisSettings(geometry=geometry)
        stage, qp, qp_mean, dyn = [], [], [], None
        for _ in range(max(repeats, 1)):
            tic = time.perf_counter()
            dyn = run_static_optimisation(kin, settings)
            stage.append(time.perf_counter() - tic)
            qp.append(float(np.median(dyn.result.solve_time_s)))
            qp_mean.append(float(np.mean(dyn.result.solve_time_s)))
        assert dyn is not None
        n = int(dyn.frames.size)
        out.append(
            OursTiming(
                geometry=geometry,
                n_lines=int(dyn.paths.n_lines),
                n_muscles=len(dyn.paths.muscle_names),
                frames=n,
                solved=int(dyn.result.status.size - dyn.result.failed_frames.size),
                qp_median_s=statistics.median(qp[1:] or qp),
                qp_mean_s=statistics.median(qp_mean[1:] or qp_mean),
                stage_cold_s=stage[0] / n,
                stage_warm_s=statistics.median(stage[1:]) / n if len(stage) > 1 else None,
            )
        )
    return t_kin, out


# ---------------------------------------------------------------------------------- table
def _row(what: str, model: str, frames: str, seconds: float | None, opensim: OpenSimTiming | None) -> str:
    if seconds is None:
        return f"  {what:<34} {model:<24} {frames:>9} {'-':>10}"
    text = f"  {what:<34} {model:<24} {frames:>9} {1e3 * seconds:>10.3f}"
    if opensim is not None:
        text += f" {opensim.per_frame_s / seconds:>9.1f}x {opensim.marginal_per_frame_s / seconds:>9.1f}x"
    return text


def print_table(opensim: OpenSimTiming, ours: list[OursTiming]) -> None:
    """The side-by-side table (ms per frame and OpenSim / this ratios)."""
    print(f"  {'what':<34} {'model':<24} {'frames':>9} {'ms/frame':>10} {'OS run÷':>10} {'OS marg÷':>10}")
    os_model = f"{opensim.n_muscles} muscles+{opensim.n_other_actuators} res."
    os_frames = f"{opensim.frames}"
    print(_row("OpenSim SO, run() / frames", os_model, os_frames, opensim.per_frame_s, opensim))
    print(_row("OpenSim SO, marginal frame", os_model, os_frames, opensim.marginal_per_frame_s, opensim))
    for t in ours:
        model = f"{t.n_muscles} muscles, {t.n_lines} lines"
        frames = f"{t.solved}/{t.frames}"
        print(_row(f"musclecontrib {t.geometry} QP (median)", model, frames, t.qp_median_s, opensim))
        print(_row(f"musclecontrib {t.geometry} QP (mean)", model, frames, t.qp_mean_s, opensim))
        print(_row(f"musclecontrib {t.geometry} stage, warm", model, frames, t.stage_warm_s, opensim))
        print(_row(f"musclecontrib {t.geometry} stage, cold", model, frames, t.stage_cold_s, opensim))
    print(
        f"  OpenSim setup: building the AnalyzeTool (model, reserves, inputs) {opensim.build_s:.3f} s; "
        f"fixed cost inside run() {opensim.in_run_setup_s:.3f} s "
        f"(two-frame run {opensim.two_frame_run_s:.3f} s for {opensim.two_frame_frames} frames)"
    )
    print(
        "  frames: OpenSim = frames solved over t = 0.5-1.5 s; musclecontrib = solved/analysed frames of "
        "gait2.mat (all of them, not the first N). QP median and mean over all analysed frames "
        "(swing frames are much faster than stance ones); 'stage' = run_static_optimisation time / "
        "analysed frames (warm = median of the repeated calls, cold = first call)."
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data")
    parser.add_argument("--repeats", type=int, default=3, help="calls of run_static_optimisation per geometry")
    args = parser.parse_args(argv)

    folder = args.data / "opensim_gait2392"
    gait2 = args.data / "moissenet_example" / "gait2.mat"
    needed = [
        folder / name
        for name in (
            "subject01.osim",
            "subject01_walk1_ik.mot",
            "subject01_walk1_grf.mot",
            "subject01_walk1_grf.xml",
            "reserve_actuators.xml",
        )
    ] + [gait2]
    missing = [str(p.relative_to(args.data)) for p in needed if not p.exists()]
    if missing:
        print(f"reference data absent under {args.data} ({', '.join(missing)}): nothing to benchmark")
        return 0
    try:
        import opensim as osim
    except ImportError:
        print("opensim not installed: skipped (pip install opensim to run this benchmark)")
        return 0
    osim.Logger.setLevelString("error")

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"OpenSim {osim.__version__} vs musclecontrib; {os.cpu_count()} CPUs, load average {load}")
    opensim = bench_opensim(osim, folder)
    t_kin, ours = bench_ours(gait2, ("tlem2", "delp1990"), args.repeats)
    print(f"  (musclecontrib kinematics of gait2.mat, not in the table: {t_kin:.3f} s)")
    print_table(opensim, ours)
    return 0


if __name__ == "__main__":
    sys.exit(main())
