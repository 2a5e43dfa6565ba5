"""Figures of the contributions (musclecontrib.report.figures; METHOD.md §§7–8)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from musclecontrib.contributions import (
    GRAVITY,
    MOTION,
    ContributionSettings,
    compute_contributions,
    mean_cycle,
    muscle_contributions,
    top_contributors,
)
from musclecontrib.errors import MuscleContribError
from musclecontrib.io import read_trial
from musclecontrib.optimisation import FORCE_LABELS
from musclecontrib.pipeline import (
    AnalysisSettings,
    run_kinematics,
    run_static_optimisation,
)
from musclecontrib.report.figures import (
    COMPARISON_FORCES,
    FIGURE_GROUPS,
    MOTION_LABEL,
    SUPPORT_LABEL,
    _assign_styles,
    available_forces,
    force_curves,
    legend_labels,
    plot_comparison_panels,
    plot_contribution_panels,
    plot_force_contributions,
    save_figure,
)
from musclecontrib.results import contribution_summary, static_dataset
from musclecontrib.synthetic import make_walking_trial

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def gait2(moissenet_gait: Path):
    dyn = run_static_optimisation(run_kinematics(read_trial(moissenet_gait)))
    contrib = compute_contributions(dyn)
    return dyn, contrib, muscle_contributions(contrib, dyn)


@pytest.fixture(scope="module")
def synthetic():
    dyn = run_static_optimisation(run_kinematics(make_walking_trial()))
    contrib = compute_contributions(dyn)
    return dyn, contrib, muscle_contributions(contrib, dyn)


@pytest.fixture(params=["gait2", "synthetic"])
def case(request: pytest.FixtureRequest):
    return request.getfixturevalue(request.param)


def _legend_texts(ax) -> list[str]:
    """The panel's legend (drawn beside the axes by the module, not with Axes.legend:
    its box layout took half the drawing time)."""
    assert ax.get_legend() is None
    labels = legend_labels(ax)
    assert labels
    return labels


def _line(ax, gid: str):
    found = [line for line in ax.get_lines() if line.get_gid() == gid]
    assert len(found) == 1, f"{gid}: {len(found)} lines"
    return found[0]


def _grey_area_points(ax) -> np.ndarray:
    areas = [c for c in ax.collections if c.get_gid() == "total"]
    assert len(areas) == 1
    return np.concatenate([p.vertices for p in areas[0].get_paths()])


_DATASETS: dict[int, object] = {}


def _independent_mean(dyn, force: str) -> np.ndarray:
    """The force's mean curve computed without the figures module: the static dataset
    for joint forces, the measured wrench for the ground reaction."""
    bw = dyn.body_weight_n
    if force == "grf_vertical":
        up = np.where(dyn.stance, dyn.wrench[:, :3] @ np.asarray(dyn.kinematics.trial.vertical, float), 0.0)
        return mean_cycle(up / bw, dyn.frames, dyn.cycles)
    if force.startswith("grf_"):
        k = "xyz".index(force[-1])
        return mean_cycle(np.where(dyn.stance, dyn.wrench[:, k], 0.0) / bw, dyn.frames, dyn.cycles)
    if id(dyn) not in _DATASETS:
        _DATASETS[id(dyn)] = static_dataset(dyn, AnalysisSettings())
    ds = _DATASETS[id(dyn)]
    mean = ds["joint_force_mean_bw"]
    if force == "tibiofemoral_total":
        return (mean.sel(force="tibiofemoral_medial") + mean.sel(force="tibiofemoral_lateral")).values
    return mean.sel(force=force).values


def _independent_support_mean(dyn, pooled, force: str) -> np.ndarray:
    """The support part's mean curve from the Contributions arrays directly, in BW."""
    bw = dyn.body_weight_n
    if force == "grf_vertical":
        return mean_cycle(pooled.support_wrench[:, :3] @ pooled.vertical / bw, dyn.frames, dyn.cycles)
    if force.startswith("grf_"):
        return mean_cycle(pooled.support_wrench[:, "xyz".index(force[-1])] / bw, dyn.frames, dyn.cycles)
    rows = [FORCE_LABELS.get(r, r) for r in pooled.force_names]
    if force == "tibiofemoral_total":
        ks = [rows.index("tibiofemoral_medial"), rows.index("tibiofemoral_lateral")]
        return mean_cycle(pooled.support_forces_n[:, ks].sum(axis=1) / bw, dyn.frames, dyn.cycles)
    return mean_cycle(pooled.support_forces_n[:, rows.index(force)] / bw, dyn.frames, dyn.cycles)


# ------------------------------------------------------------------- single force
@pytest.mark.parametrize(
    "force",
    ["grf_vertical", "grf_x", "tibiofemoral_medial", "hip_contact_superior_inferior", "patellar_tendon", "tibia_bone"],
)
def test_force_figure_content(case, force: str) -> None:
    dyn, _, pooled = case
    fig = plot_force_contributions(pooled, dyn, force)
    assert isinstance(fig, Figure) and isinstance(fig.canvas, FigureCanvasAgg)
    assert len(fig.axes) == 1
    ax = fig.axes[0]

    # The grey area is the force's mean curve, computed independently.
    expected = _independent_mean(dyn, force)
    x = np.linspace(0.0, 100.0, expected.size)
    points = _grey_area_points(ax)
    finite = np.isfinite(expected)
    for xi, yi in zip(x[finite], expected[finite], strict=True):
        at = np.isclose(points[:, 0], xi, atol=1e-9)
        assert np.any(np.isclose(points[at, 1], yi, rtol=1e-9, atol=1e-9)), (force, xi, yi)

    # The main contributors are top_contributors' (muscles and gravity, not motion),
    # against the maximum of the sum of the contributions.
    fc = force_curves(pooled, dyn, force)
    keep = [i for i, k in enumerate(pooled.contributor_kinds) if k != "motion"]
    curves = fc.curves
    ranked = top_contributors(
        curves[:, keep],
        [pooled.contributor_names[i] for i in keep],
        float(np.nanmax(np.abs(np.nansum(curves, axis=1)))),
    )
    names = [e["name"] for e in ranked["positive"]]
    names += [e["name"] for e in ranked["negative"] if e["name"] not in names]
    assert names, f"{force}: no main contributor"
    assert MOTION not in names
    legend = _legend_texts(ax)
    assert legend[0].startswith("force, ")
    assert legend[1:-2] == [n.replace("_", " ") for n in names]
    assert legend[-2:] == [MOTION_LABEL, SUPPORT_LABEL]
    # Each drawn curve is that contributor's mean cycle; the dashed line the motion.
    for name in names:
        line = _line(ax, f"contributor:{name}")
        assert np.allclose(line.get_ydata(), fc.curve(name), equal_nan=True)
    motion = _line(ax, "motion")
    assert motion.get_linestyle() == "--"
    assert np.allclose(motion.get_ydata(), fc.curves[:, pooled.contributor_names.index(MOTION)], equal_nan=True)
    # The dotted line is the support part of the motion, computed here independently.
    support = _line(ax, "support")
    assert np.allclose(support.get_ydata(), _independent_support_mean(dyn, pooled, force), equal_nan=True)
    # Closure: the grey area is also the sum of all contributions, motion included.
    assert np.nanmax(np.abs(np.nansum(fc.curves, axis=1) - fc.total)) < 1e-6
    # Foot-off line at the cycle's foot-off.
    c = dyn.cycles[0]
    foot_off = _line(ax, "foot_off")
    percent = 100.0 * (c.foot_off_frame - c.start_frame) / (c.end_frame - c.start_frame)
    assert foot_off.get_xdata()[0] == pytest.approx(percent)
    assert ax.get_ylabel() == "BW"
    # Distinct colours or line styles within the panel.
    styles = [
        (str(_line(ax, f"contributor:{n}").get_color()), str(_line(ax, f"contributor:{n}").get_linestyle()))
        for n in names
    ]
    assert len(set(styles)) == len(styles)


def test_main_contributors_match_the_summary(gait2) -> None:
    """The figures rank exactly as ``contribution_summary`` (every force it lists)."""
    dyn, contrib, pooled = gait2
    top = contribution_summary(dyn, contrib)["top_contributors"]
    assert len(top) == 28  # 6 wrench components, vertical GRF, free moment, 19 forces, tibiofemoral total
    for force, entry in top.items():
        fc = force_curves(pooled, dyn, force)
        assert [e["name"] for e in fc.top["positive"]] == entry["positive"], force
        assert [e["name"] for e in fc.top["negative"]] == entry["negative"], force


def test_all_forces_at_once_equal_one_force_at_a_time(case) -> None:
    """``all_force_curves`` normalises every force's series together: the same numbers,
    bit for bit, as one ``force_curves`` call per force (and any subset, in its order)."""
    from musclecontrib.force_curves import all_force_curves

    dyn, contrib, pooled = case
    together = all_force_curves(pooled, dyn)
    assert tuple(together) == available_forces(pooled)
    subset = all_force_curves(contrib, dyn, ("acl", "grf_vertical"))  # per-line input is pooled
    assert tuple(subset) == ("acl", "grf_vertical")
    for force, fc in together.items():
        alone = force_curves(pooled, dyn, force)
        for field in ("curves", "curves_sd", "total", "support", "percent"):
            assert np.array_equal(getattr(fc, field), getattr(alone, field), equal_nan=True), (force, field)
        assert fc.top == alone.top and fc.force_max == alone.force_max and fc.unit == alone.unit, force
        if force in subset:
            assert np.array_equal(subset[force].curves, fc.curves, equal_nan=True), force


def test_lines_are_pooled_and_gravity_and_units(gait2) -> None:
    dyn, contrib, pooled = gait2
    from_lines = force_curves(contrib, dyn, "grf_vertical")  # per-line input is pooled
    from_muscles = force_curves(pooled, dyn, "grf_vertical")
    assert from_lines.main == from_muscles.main
    assert np.allclose(from_lines.curves, from_muscles.curves, equal_nan=True)
    # Gravity is drawn in its own style. With the N·m metric, measured on gait2.mat with
    # the defaults of docs/default_choice.md, it is among the main contributors of the
    # lab-X GRF (grf_x, horizontal) but no longer of the vertical GRF (soleus, the vasti,
    # tensor fasciae latae, rectus femoris... come first). Before the defaults changed
    # (--preset moissenet2017: METHOD.md's ankle points, Σ f² over lines) it was among
    # the vertical GRF's, 10th, and this test drew grf_vertical.
    pooled = muscle_contributions(compute_contributions(dyn, ContributionSettings(metric="newton_metre")), dyn)
    assert GRAVITY not in force_curves(pooled, dyn, "grf_vertical").main
    assert GRAVITY in force_curves(pooled, dyn, "grf_x").main
    fig = plot_force_contributions(pooled, dyn, "grf_x")
    assert _line(fig.axes[0], f"contributor:{GRAVITY}").get_linestyle() == "-."
    # Moments: BW·LL, or BW·m without a leg length (gait2.mat has none).
    leg = dyn.kinematics.subject.leg_length_m
    assert force_curves(pooled, dyn, "grm_x").unit == ("BW·LL" if leg else "BW·m")
    free = force_curves(pooled, dyn, "free_moment")
    scale = dyn.body_weight_n * (leg if leg else 1.0)
    expected = mean_cycle(pooled.free_moment_nm / scale, pooled.frames, dyn.cycles)
    assert np.allclose(free.curves, expected, equal_nan=True)


def test_synthetic_units_and_mark(synthetic, gait2) -> None:
    dyn, _, pooled = synthetic
    assert dyn.kinematics.subject.leg_length_m
    assert force_curves(pooled, dyn, "grm_y").unit == "BW·LL"
    for fig in (
        plot_force_contributions(pooled, dyn, "grf_vertical"),
        plot_contribution_panels(pooled, dyn, "hip"),
        plot_comparison_panels(pooled, dyn),
    ):
        assert "synthetic data" in [t.get_text() for t in fig.texts]
    dyn2, _, pooled2 = gait2
    fig = plot_contribution_panels(pooled2, dyn2, "hip")
    assert "synthetic data" not in [t.get_text() for t in fig.texts]
    assert "synthetic" not in fig.get_suptitle()
    assert "gait2.mat" in fig.get_suptitle()


def test_draws_into_given_axes(gait2) -> None:
    dyn, _, pooled = gait2
    fig = Figure(layout="constrained")
    FigureCanvasAgg(fig)
    sub = fig.subfigures(1, 2)
    ax = sub[1].subplots()
    out = plot_force_contributions(pooled, dyn, "acl", ax=ax)
    assert out is fig
    assert ax.get_title(loc="left").startswith("Anterior cruciate ligament")
    assert len(fig.axes) == 1


def test_bad_input(gait2, synthetic) -> None:
    dyn, _, pooled = gait2
    with pytest.raises(MuscleContribError, match="unknown force 'knee_flexion'"):
        plot_force_contributions(pooled, dyn, "knee_flexion")
    with pytest.raises(MuscleContribError, match="n_top"):
        force_curves(pooled, dyn, "acl", n_top=0)
    with pytest.raises(MuscleContribError, match="not computed from this DynamicsOutput"):
        force_curves(synthetic[2], dyn, "acl")
    with pytest.raises(MuscleContribError, match="paper curves"):
        plot_comparison_panels(pooled, dyn, paper={"ankle": np.zeros(101)})
    with pytest.raises(MuscleContribError, match="equal lengths"):
        plot_comparison_panels(pooled, dyn, paper={"grf_vertical": (np.arange(3.0), np.zeros(4))})
    with pytest.raises(MuscleContribError, match="empty"):
        plot_contribution_panels(pooled, dyn, [])


# ------------------------------------------------------------------------- panels
def test_panels(case) -> None:
    dyn, _, pooled = case
    fig = plot_contribution_panels(pooled, dyn)
    forces = [f for _, names in FIGURE_GROUPS.values() for f in names]
    assert len(forces) == 25 and set(forces) <= set(available_forces(pooled))
    assert len(fig.axes) == 25
    assert fig.get_figwidth() == pytest.approx(8.27)
    colour: dict[str, tuple[str, str]] = {}
    for ax, force in zip(fig.axes, forces, strict=True):
        fc = force_curves(pooled, dyn, force)
        assert _legend_texts(ax)[1:-2] == [n.replace("_", " ") for n in fc.main]
        seen = set()
        for name in fc.main:
            line = _line(ax, f"contributor:{name}")
            style = (str(line.get_color()), str(line.get_linestyle()))
            assert colour.setdefault(name, style) == style, f"{name} changes style"  # same in every panel
            seen.add(style)
        assert len(seen) == len(fc.main)  # distinct within a panel
    assert len(plot_contribution_panels(pooled, dyn, "knee").axes) == 4
    three = plot_contribution_panels(
        pooled, dyn, ["grf_vertical", "free_moment", "tibiofemoral_total"], ncols=3, title="three"
    )
    assert len(three.axes) == 3 and three.get_suptitle().startswith("three")


def test_style_assignment_is_a_proper_colouring() -> None:
    panels = [[f"m{i}" for i in range(k, k + 13)] for k in range(0, 40, 3)] + [["m0", GRAVITY, "m39"]]
    styles = _assign_styles(panels)
    assert styles[GRAVITY] == ("black", "-.")
    for names in panels:
        chosen = [styles[n] for n in names]
        assert len(set(chosen)) == len(chosen)
    # The most frequent muscles get the first colours.
    assert styles["m12"][1] == "-"


def test_comparison_panels(gait2) -> None:
    dyn, _, pooled = gait2
    reference = 1.2 * np.sin(np.linspace(0.0, np.pi, 61))
    fig = plot_comparison_panels(
        pooled,
        dyn,
        paper={"grf_vertical": (np.linspace(0.0, 60.0, 61), reference)},
        paper_label="Moissenet et al. 2017",
    )
    assert len(fig.axes) == len(COMPARISON_FORCES) == 3
    for ax, force in zip(fig.axes, COMPARISON_FORCES, strict=True):
        total = _line(ax, "total").get_ydata()
        assigned = _line(ax, "assigned").get_ydata()
        motion = _line(ax, "motion").get_ydata()
        assert np.allclose(total, _independent_mean(dyn, force), equal_nan=True)
        assert np.nanmax(np.abs(assigned + motion - total)) < 1e-6  # closure
        # The method does not assign all of these forces (the remainder is real).
        assert np.nanmax(np.abs(motion)) > 0.05 * np.nanmax(np.abs(total))
        assert np.allclose(
            _line(ax, "support").get_ydata(), _independent_support_mean(dyn, pooled, force), equal_nan=True
        )
    assert np.allclose(_line(fig.axes[0], "paper").get_ydata(), reference)
    assert not [line for line in fig.axes[1].get_lines() if line.get_gid() == "paper"]
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[-1] == "Moissenet et al. 2017" and MOTION_LABEL in legend
    fig.canvas.draw()  # the layout renders without warnings


# -------------------------------------------------------------------------- saving
def test_save_figure(gait2, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    dyn, _, pooled = gait2
    fig = plot_force_contributions(pooled, dyn, "grf_vertical")
    png = save_figure(fig, tmp_path / "out" / "grf.PNG", dpi=60)
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    svg = save_figure(fig, tmp_path / "out" / "grf.svg")
    assert b"<svg" in svg.read_bytes()[:2000]
    pdf = save_figure(fig, tmp_path / "out" / "grf.pdf")
    assert pdf.read_bytes()[:5] == b"%PDF-"
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["grf.PNG", "grf.pdf", "grf.svg"]
    with pytest.raises(MuscleContribError, match=r"unknown suffix '\.jpg'"):
        save_figure(fig, tmp_path / "out" / "grf.jpg")

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        save_figure(fig, tmp_path / "out" / "again.png")
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["grf.PNG", "grf.pdf", "grf.svg"]


def test_curves_sd_over_cycles(gait2) -> None:
    """With two (overlapping, artificial) cycles the SD is the sample SD of the two
    cycles' normalised curves, computed here with NumPy; zero for one cycle."""
    from dataclasses import replace

    from musclecontrib.signals import Cycle

    dyn, _, pooled = gait2
    one = force_curves(pooled, dyn, "grf_vertical")
    assert np.all(one.curves_sd == 0.0)
    two = [Cycle("right", 0, 80, 50, None, "file"), Cycle("right", 20, 100, 70, None, "file")]
    dyn2 = replace(dyn, cycles=two)
    fc = force_curves(pooled, dyn2, "tibia_bone")
    k = pooled.force_names.index("shank.rigid.vv")
    values = pooled.forces_n[:, :, k] / dyn.body_weight_n
    x = np.linspace(0.0, 1.0, 101)
    per = np.stack(
        [
            np.stack(
                [
                    np.interp(
                        x,
                        np.linspace(0.0, 1.0, c.end_frame - c.start_frame + 1),
                        values[c.start_frame : c.end_frame + 1, j],
                    )
                    for j in range(values.shape[1])
                ],
                axis=1,
            )
            for c in two
        ]
    )
    assert np.allclose(fc.curves, per.mean(axis=0), atol=1e-12)
    assert np.allclose(fc.curves_sd, per.std(axis=0, ddof=1), atol=1e-12)
    assert fc.curves_sd.max() > 0.0


# --------------------------------------------------------------- layout and speed
def _png_pixels(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGB"), dtype=np.int16)


def test_write_paper_figures_reuses_one_figure_with_the_same_pixels(gait2, tmp_path: Path) -> None:
    """The set ``analyse --figures`` writes: comparison + the six groups; the groups are
    drawn into one reused figure and come out pixel for pixel as separate figures."""
    from musclecontrib.report.figures import plot_paper_figures, write_paper_figures

    dyn, _, pooled = gait2
    written = write_paper_figures(pooled, dyn, tmp_path / "set")
    assert list(written) == ["comparison", *FIGURE_GROUPS]
    for key, fig in plot_paper_figures(pooled, dyn).items():
        alone = save_figure(fig, tmp_path / "alone" / f"{key}.png", dpi=120)
        assert np.array_equal(_png_pixels(written[key]), _png_pixels(alone)), key
    assert written["comparison"].read_bytes()[:8] == PNG_SIGNATURE


def test_fixed_layout_keeps_every_text_inside_and_apart(case) -> None:
    """Without a layout engine: every text is inside the figure, and no legend label or
    axis label runs into another panel."""
    dyn, _, pooled = case
    for fig in (
        plot_contribution_panels(pooled, dyn),
        plot_contribution_panels(pooled, dyn, "knee"),
        plot_comparison_panels(pooled, dyn),
        plot_force_contributions(pooled, dyn, "acl"),
    ):
        assert fig.get_layout_engine() is None
        renderer = fig.canvas.get_renderer()
        fig.canvas.draw()
        page = fig.bbox
        for ax in fig.axes:
            texts = [t for t in ax.texts if t.get_gid() == "legend"]
            texts += [ax.xaxis.label, ax.yaxis.label, ax.title, ax._left_title]
            texts += [t for t in ax.get_yticklabels() + ax.get_xticklabels() if t.get_visible() and t.get_text()]
            for text in texts:
                if not text.get_text():
                    continue
                box = text.get_window_extent(renderer)
                assert page.x0 - 1 <= box.x0 and box.x1 <= page.x1 + 1, text.get_text()
                assert page.y0 - 1 <= box.y0 and box.y1 <= page.y1 + 1, text.get_text()
                for other in fig.axes:
                    if other is not ax:
                        assert not box.overlaps(other.get_window_extent(renderer)), (
                            text.get_text(),
                            other.get_title(loc="left"),
                        )


def test_whole_string_text_renderer_draws_like_matplotlib(gait2) -> None:
    """The module's text renderer (one FreeType call per string, cached) puts the same
    texts where matplotlib's own Agg renderer puts them: the two images differ only by
    the glyphs' anti-aliasing and sub-pixel placement."""
    import io

    from musclecontrib.report import drawing

    dyn, _, pooled = gait2
    fig = plot_contribution_panels(pooled, dyn, "bones")
    assert isinstance(fig.canvas.get_renderer(), drawing._WholeStringTextRenderer)

    def pixels(canvas_class) -> np.ndarray:
        canvas_class(fig)
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=120)
        from PIL import Image

        return np.asarray(Image.open(buffer).convert("L"), dtype=np.int16)

    ours, standard = pixels(drawing._Canvas), pixels(FigureCanvasAgg)
    assert ours.shape == standard.shape
    # The same ink (the same glyphs), in the same places: on 16-pixel blocks (a text
    # missing or moved by a line would change a block by tens of grey levels).
    assert (255 - ours).sum() == pytest.approx((255 - standard).sum(), rel=0.01)
    k = 16
    h, w = (ours.shape[0] // k) * k, (ours.shape[1] // k) * k

    def blocks(a: np.ndarray) -> np.ndarray:
        return a[:h, :w].reshape(h // k, k, w // k, k).mean(axis=(1, 3))

    assert np.abs(blocks(ours) - blocks(standard)).max() < 20
