"""Exports of an analysis' ``results.nc`` that a lab opens in a spreadsheet or in OpenSim.

:func:`export_results` is the entry point (the ``musclecontrib export`` command): it
reads a results folder (or a ``results.nc``, or takes the dataset) and writes the
chosen *quantities* as CSV files and, optionally, OpenSim ``.sto`` files. Every file is
written atomically (:func:`musclecontrib.io.writers.write_atomic`): a failure never
leaves a partial file behind.

CSV layout
----------
Wide tables: one row per frame (or per point of the mean cycle), one column per muscle
or force, and **one unit per column, in its header** (``soleus [N]``,
``acl mean [BW]``, ``grm_x sd [BW LL]``). A unit's ``·`` is written as a space
(``BW LL``, ``N m``) so that the header is ASCII. Empty cells are values that are not
numbers (a frame whose optimisation failed; an SD that results.nc does not hold).
Numbers have ``digits`` significant digits (default 7: a relative rounding of at most
5e-7, far below the method's accuracy; times have 10). Separator ``,``, decimal
point ``.``, UTF-8, ``\\n`` line ends.

:data:`QUANTITIES` lists the choices (``--quantities``; :data:`DEFAULT_QUANTITIES` by
default, ``all`` for every one):

``muscle_forces`` → ``muscle_forces.csv``
    ``frame``, ``time_s [s]``, then one column per muscle (38 with TLEM 2.0; the sum of
    its lines of action), N. With ``per_line`` also ``line_forces.csv``: one column per
    line of action (166 with TLEM 2.0), N.
``joint_forces`` → ``joint_forces.csv``
    ``frame``, ``time_s [s]``, the 19 joint contact, ligament and bone forces in N
    (``acl [N]`` …), then the same in body weights (``acl [BW]`` …). Their signs and
    segment frames are results.nc's ``force_description``.
``ground_reaction`` → ``ground_reaction.csv``
    ``frame``, ``time_s [s]``, ``stance`` (1 on a plate), the ground-on-foot force
    ``grf_x/y/z [N]``, moment at the CoP ``grm_x/y/z [N m]`` and centre of pressure
    ``cop_x/y/z [m]`` (empty in swing), lab frame of the file.
``cycle_means`` → ``cycle_means.csv``
    One row per point of the mean cycle: ``cycle_percent [%]``, ``n_cycles``, then for
    each joint force and then each muscle ``<name> mean [BW]`` and ``<name> sd [BW]``
    (SD over the cycles: 0 for one cycle).
``contributions`` → ``contributions.csv``
    The paper's answer (Figs. 2–7): the mean-cycle contribution of each contributor to
    each force. One row per contributor × point of the cycle (each contributor's curve
    is a block of 101 rows): ``contributor``, ``contributor_kind`` (``muscle``,
    ``gravity``, ``motion``), ``cycle_percent [%]``, ``n_cycles``, then for every force
    the figures draw (ground reaction ``grf_x/y/z``, ``grf_vertical``, the 19 joint
    forces, ``tibiofemoral_total``) ``<force> mean [BW]`` and ``<force> sd [BW]``, and
    for the ground-reaction moments about the CoP and the free moment
    (``grm_x/y/z``, ``free_moment``) the same in ``BW LL`` (``BW m`` without a leg
    length). Two more blocks of rows: contributor ``force`` (kind ``total``: the force
    itself, measured ground reaction or estimated joint force) and ``support`` (kind
    ``support``: the part of the motion that no contributor can take, *already inside
    the motion*, not to be added). Closure: muscles + gravity + motion = force. SD
    columns are empty for those two blocks.
``frame_contributions`` → ``frame_contributions.csv`` (not by default: large)
    The same per analysed frame, SI units: one row per contributor × frame
    (``contributor``, ``contributor_kind``, ``frame``, ``time_s [s]``), then
    ``<force> [N]`` for the 19 joint forces, ``grf_x/y/z [N]`` and ``grm_x/y/z [N m]``
    (contribution to the ground-on-foot force at the CoP and moment about it, lab
    frame) and ``free_moment [N m]``; plus the ``support`` block (no free moment:
    empty).

Contributions are those of the muscles (results.nc pools the lines of action into
muscles, METHOD.md §8); ``per_line`` applies to the muscle forces only.

OpenSim storage layout (:func:`export_sto`)
-------------------------------------------
``<prefix>muscle_forces.sto`` (like OpenSim's StaticOptimization ``_force.sto``, one
column per muscle, N; with ``per_line`` also ``<prefix>line_forces.sto``, one column
per line of action) and ``<prefix>joint_forces.sto`` (one column per force of
interest, N, in the segment frames named in results.nc's ``force_description``).
Each file is::

    <name>
    version=1
    nRows=<frames>
    nColumns=<1 + columns>
    inDegrees=no
    <free-text description lines>
    endheader
    time<TAB>col_1<TAB>...<TAB>col_n
    <time_s><TAB><value>...

Times are the dataset's ``time_s`` (s); numbers with ``repr`` precision. A frame
with a value that is not a number (its optimisation failed) is left out and its frame
listed in the header (OpenSim 4.6's ``Storage``, which the GUI uses, stops reading at
the first ``NaN``); ``failed_frames="nan"`` keeps it as ``NaN``. OpenSim 4.6 reads
these files with ``TimeSeriesTable`` and ``Storage`` (tests/test_exports.py, skipped
without ``opensim``).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr

from musclecontrib.errors import MuscleContribError
from musclecontrib.io.writers import write_atomic

#: The CSV quantities of :func:`export_csv` (``--quantities``): name → file written.
QUANTITIES: dict[str, str] = {
    "muscle_forces": "muscle_forces.csv",
    "joint_forces": "joint_forces.csv",
    "ground_reaction": "ground_reaction.csv",
    "cycle_means": "cycle_means.csv",
    "contributions": "contributions.csv",
    "frame_contributions": "frame_contributions.csv",
}
#: What ``musclecontrib export`` writes without ``--quantities``: all but the
#: per-frame contributions, whose size grows with the trial (≈ 6 kB per frame with
#: TLEM 2.0: 1.6 MB for Schreiber's 249 frames, where the default set is 1.2 MB).
DEFAULT_QUANTITIES: tuple[str, ...] = (
    "muscle_forces",
    "joint_forces",
    "ground_reaction",
    "cycle_means",
    "contributions",
)
#: The file of the per-line muscle forces (``per_line``).
LINE_FORCES_FILE = "line_forces.csv"
#: Significant digits of the CSV numbers (times: :data:`_TIME_DIGITS`).
DEFAULT_DIGITS = 7
_TIME_DIGITS = 10

#: Variables each quantity needs (checked before anything is written).
_NEEDS: dict[str, tuple[str, ...]] = {
    "muscle_forces": ("frame", "time_s", "muscle_force"),
    "joint_forces": ("frame", "time_s", "joint_force", "joint_force_bw"),
    "ground_reaction": (
        "frame",
        "time_s",
        "stance",
        "ground_reaction_force",
        "ground_reaction_moment",
        "centre_of_pressure",
    ),
    "cycle_means": (
        "cycle_percent",
        "joint_force_mean_bw",
        "joint_force_sd_bw",
        "muscle_force_mean_bw",
        "muscle_force_sd_bw",
    ),
    "contributions": (
        "cycle_percent",
        "contributor_kind",
        "contribution_mean_bw",
        "contribution_sd_bw",
        "target_mean_bw",
        "support_mean_bw",
        "contribution_moment_mean",
        "contribution_moment_sd",
        "target_moment_mean",
        "support_moment_mean",
    ),
    "frame_contributions": (
        "frame",
        "time_s",
        "contributor_kind",
        "contribution_force",
        "contribution_ground_wrench",
        "contribution_free_moment",
        "support_force",
        "support_ground_wrench",
    ),
}
#: Column names of the ground wrench components (results.nc's ``wrench_component``).
_WRENCH_NAMES = {
    "force.x": "grf_x",
    "force.y": "grf_y",
    "force.z": "grf_z",
    "moment.x": "grm_x",
    "moment.y": "grm_y",
    "moment.z": "grm_z",
}


# ----------------------------------------------------------------------------- helpers
def _source(ds: xr.Dataset) -> str:
    return str(ds.attrs.get("source", "dataset"))


def _require(ds: xr.Dataset, names: Iterable[str], what: str = "") -> None:
    missing = [n for n in dict.fromkeys(names) if n not in ds.variables]
    if missing:
        why = f" (needed by {what})" if what else ""
        raise MuscleContribError(
            f"{_source(ds)}: the results dataset has no {', '.join(missing)}{why}; is it a musclecontrib "
            "results.nc? (--quantities chooses what to export)"
        )


def _unit(var: xr.DataArray) -> str:
    """The variable's unit as a header: ASCII, ``·`` as a space (``BW·LL`` → ``BW LL``)."""
    return str(var.attrs.get("units", "")).replace("·", " ").strip()


def _column(name: str, unit: str, stat: str = "") -> str:
    label = f"{name} {stat}" if stat else name
    return f"{label} [{unit}]" if unit else label


def _text(values: np.ndarray, digits: int) -> np.ndarray:
    """Floats as text with ``digits`` significant digits; empty where not finite."""
    values = np.asarray(values, dtype=float)
    out = np.char.mod(f"%.{digits}g", values).astype(object)
    out[~np.isfinite(values)] = ""
    return out


def _names(ds: xr.Dataset, dim: str) -> list[str]:
    return [str(v) for v in ds[dim].values]


def _write_table(path: Path, header: Sequence[str], columns: Sequence[np.ndarray]) -> Path:
    """A CSV of equal-length text columns (object arrays), atomically."""
    if len(set(header)) != len(header):
        dup = sorted({h for h in header if list(header).count(h) > 1})
        raise MuscleContribError(f"{path}: two columns would have the same name: {dup[:5]}")
    table = np.column_stack(columns) if columns else np.empty((0, 0), dtype=object)

    def _write(tmp: Path) -> None:
        with tmp.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.writer(handle, lineterminator="\n")
            writer.writerow(header)
            writer.writerows(table.tolist())

    return write_atomic(path, _write)


# ------------------------------------------------------------------------------ tables
def _frame_columns(ds: xr.Dataset) -> tuple[list[str], list[np.ndarray]]:
    frames = np.array([str(int(f)) for f in ds["frame"].values], dtype=object)
    return ["frame", _column("time_s", "s")], [frames, _text(ds["time_s"].values, _TIME_DIGITS)]


def _wide(
    ds: xr.Dataset, variable: str, dim: str, lead: str, digits: int, stat: str = ""
) -> tuple[list[str], list[np.ndarray]]:
    """One column per name of ``dim`` of a 2-D variable ``(lead, dim)``."""
    var = ds[variable].transpose(lead, dim)
    unit = _unit(var)
    text = _text(var.values, digits)
    return [_column(n, unit, stat) for n in _names(ds, dim)], list(text.T)


def _per_frame_table(
    ds: xr.Dataset, parts: Sequence[tuple[str, str]], digits: int
) -> tuple[list[str], list[np.ndarray]]:
    header, columns = _frame_columns(ds)
    for variable, dim in parts:
        h, c = _wide(ds, variable, dim, "frame", digits)
        header += h
        columns += c
    return header, columns


def _ground_reaction(ds: xr.Dataset, digits: int) -> tuple[list[str], list[np.ndarray]]:
    header, columns = _frame_columns(ds)
    header.append("stance")
    columns.append(np.array([str(int(s)) for s in ds["stance"].values], dtype=object))
    for variable, short in (
        ("ground_reaction_force", "grf"),
        ("ground_reaction_moment", "grm"),
        ("centre_of_pressure", "cop"),
    ):
        var = ds[variable].transpose("frame", "component")
        unit = _unit(var)
        header += [_column(f"{short}_{c}", unit) for c in _names(ds, "component")]
        columns += list(_text(var.values, digits).T)
    return header, columns


def _n_cycles(ds: xr.Dataset, n_rows: int) -> np.ndarray:
    return np.full(n_rows, str(int(ds.sizes.get("cycle", 1))), dtype=object)


def _cycle_means(ds: xr.Dataset, digits: int) -> tuple[list[str], list[np.ndarray]]:
    n = ds.sizes["cycle_percent"]
    header = [_column("cycle_percent", "%"), "n_cycles"]
    columns = [_text(ds["cycle_percent"].values, digits), _n_cycles(ds, n)]
    for mean, sd, dim in (
        ("joint_force_mean_bw", "joint_force_sd_bw", "force"),
        ("muscle_force_mean_bw", "muscle_force_sd_bw", "muscle"),
    ):
        m = ds[mean].transpose("cycle_percent", dim)
        s = ds[sd].transpose("cycle_percent", dim)
        m_text, s_text, unit = _text(m.values, digits), _text(s.values, digits), _unit(m)
        for k, name in enumerate(_names(ds, dim)):
            header += [_column(name, unit, "mean"), _column(name, unit, "sd")]
            columns += [m_text[:, k], s_text[:, k]]
    return header, columns


def _blocks(
    ds: xr.Dataset,
    lead: str,
    lead_columns: tuple[list[str], list[np.ndarray]],
    groups: Sequence[tuple[str, str, str | None, str | None, str | None]],
    digits: int,
) -> tuple[list[str], list[np.ndarray]]:
    """Rows = contributor blocks (then ``force``/``support`` blocks) × ``lead`` points.

    ``groups``: ``(contribution variable (lead, contributor, dim), dim, SD variable or
    None, total variable (lead, dim) or None, support variable (lead, dim))``; a
    ``dim`` of ``""`` means a 2-D ``(lead, contributor)`` variable (one column).
    """
    contributors = _names(ds, "contributor")
    kinds = _names(ds, "contributor_kind")
    n_c, n_p = len(contributors), ds.sizes[lead]
    extra = [("force", "total"), ("support", "support")]
    lead_header, lead_values = lead_columns
    header = ["contributor", "contributor_kind", *lead_header]
    columns = [
        np.repeat(np.array(contributors + [e[0] for e in extra], dtype=object), n_p),
        np.repeat(np.array(kinds + [e[1] for e in extra], dtype=object), n_p),
        *[np.tile(v, n_c + len(extra)) for v in lead_values],
    ]
    for variable, dim, sd, total, support in groups:
        var = ds[variable]
        unit = _unit(var)
        if dim:
            values = var.transpose(lead, "contributor", dim).values  # (p, c, k)
            names = _names(ds, dim)
        else:
            values = var.transpose(lead, "contributor").values[:, :, None]
            names = [variable.removeprefix("contribution_")]
        k_n = len(names)

        def stack(blocks: list[np.ndarray], k_n: int = k_n) -> np.ndarray:  # each (p, c, k) → rows (c·p, k)
            return np.concatenate([b.transpose(1, 0, 2).reshape(-1, k_n) for b in blocks], axis=0)

        empty = np.full((n_p, 1, k_n), np.nan)
        tot = ds[total].transpose(lead, dim).values[:, None, :] if total else empty
        sup = ds[support].transpose(lead, dim).values[:, None, :] if support and dim else empty
        mean_text = _text(stack([values, tot, sup]), digits)
        sd_text = None
        if sd is not None:
            sd_values = ds[sd].transpose(lead, "contributor", dim).values
            sd_text = _text(stack([sd_values, empty, empty]), digits)
        for k, name in enumerate(names):
            header.append(_column(name, unit, "mean" if sd is not None else ""))
            columns.append(mean_text[:, k])
            if sd_text is not None:
                header.append(_column(name, unit, "sd"))
                columns.append(sd_text[:, k])
    return header, columns


def _contributions(ds: xr.Dataset, digits: int) -> tuple[list[str], list[np.ndarray]]:
    n = ds.sizes["cycle_percent"]
    lead = ([_column("cycle_percent", "%"), "n_cycles"], [_text(ds["cycle_percent"].values, digits), _n_cycles(ds, n)])
    return _blocks(
        ds,
        "cycle_percent",
        lead,
        [
            ("contribution_mean_bw", "target", "contribution_sd_bw", "target_mean_bw", "support_mean_bw"),
            (
                "contribution_moment_mean",
                "moment_target",
                "contribution_moment_sd",
                "target_moment_mean",
                "support_moment_mean",
            ),
        ],
        digits,
    )


def _frame_contributions(ds: xr.Dataset, digits: int) -> tuple[list[str], list[np.ndarray]]:
    wrench = ds["contribution_ground_wrench"]
    unknown = [c for c in _names(ds, "wrench_component") if c not in _WRENCH_NAMES]
    if unknown:
        raise MuscleContribError(f"{_source(ds)}: unknown wrench components {unknown} in contribution_ground_wrench")
    # One unit per column: the wrench's force and moment parts as two variables.
    names = [_WRENCH_NAMES[c] for c in _names(ds, "wrench_component")]
    is_force = np.array([n.startswith("grf") for n in names])
    split = xr.Dataset(
        coords={"frame": ds["frame"], "contributor": ds["contributor"], "contributor_kind": ds["contributor_kind"]}
    )
    for part, mask, unit in (("ground_force", is_force, "N"), ("ground_moment", ~is_force, "N m")):
        dim = f"{part}_component"
        split = split.assign_coords({dim: [n for n, m in zip(names, mask, strict=True) if m]})
        values = wrench.transpose("frame", "contributor", "wrench_component").values[:, :, mask]
        split[part] = (("frame", "contributor", dim), values, {"units": unit})
        support = ds["support_ground_wrench"].transpose("frame", "wrench_component").values[:, mask]
        split[f"support_{part}"] = (("frame", dim), support, {"units": unit})
    for name in ("contribution_force", "contribution_free_moment", "support_force"):
        split[name] = ds[name]
    split = split.assign_coords(force=ds["force"])
    return _blocks(
        split,
        "frame",
        _frame_columns(ds),
        [
            ("contribution_force", "force", None, None, "support_force"),
            ("ground_force", "ground_force_component", None, None, "support_ground_force"),
            ("ground_moment", "ground_moment_component", None, None, "support_ground_moment"),
            ("contribution_free_moment", "", None, None, None),
        ],
        digits,
    )


# --------------------------------------------------------------------------------- API
def parse_quantities(quantities: str | Iterable[str] | None) -> tuple[str, ...]:
    """``"muscle_forces,cycle_means"``, a list of names, ``"all"`` or ``None``
    (:data:`DEFAULT_QUANTITIES`) → the names, in :data:`QUANTITIES` order."""
    if quantities is None:
        return DEFAULT_QUANTITIES
    names = [q.strip() for q in (quantities.split(",") if isinstance(quantities, str) else quantities)]
    names = [q for q in names if q]
    if names == ["all"]:
        return tuple(QUANTITIES)
    unknown = [q for q in names if q not in QUANTITIES]
    if unknown or not names:
        raise MuscleContribError(
            f"export: unknown quantit{'ies' if len(unknown) > 1 else 'y'} "
            f"{', '.join(map(repr, unknown)) or '(none given)'}; "
            f"choose among {', '.join(QUANTITIES)} (comma-separated) or 'all'"
        )
    return tuple(q for q in QUANTITIES if q in names)


def export_csv(
    ds: xr.Dataset,
    path: str | Path,
    *,
    quantities: str | Iterable[str] | None = None,
    per_line: bool = False,
    digits: int = DEFAULT_DIGITS,
) -> dict[str, Path]:
    """Write the chosen quantities of a results dataset as wide CSV files in ``path``.

    Parameters
    ----------
    ds
        A ``results.nc`` dataset (:func:`musclecontrib.results.static_dataset` with
        :func:`~musclecontrib.results.with_contributions`).
    path
        Output folder (created if needed).
    quantities
        Names of :data:`QUANTITIES` (list or comma-separated), ``"all"``, or ``None``
        for :data:`DEFAULT_QUANTITIES`. Layouts: this module's docstring.
    per_line
        Also write ``line_forces.csv`` (one column per line of action) with
        ``muscle_forces``.
    digits
        Significant digits of the numbers (1–17; 17 round-trips a float64 exactly).

    Returns
    -------
    dict
        Quantity (``"line_forces"`` for the per-line file) → path written.

    Raises
    ------
    MuscleContribError
        An unknown quantity, bad ``digits``, or a variable the chosen quantities need
        is missing (checked before anything is written).
    """
    chosen = parse_quantities(quantities)
    if not isinstance(digits, (int, np.integer)) or not 1 <= digits <= 17:
        raise MuscleContribError(f"export: digits must be an integer from 1 to 17, got {digits!r}")
    for q in chosen:
        _require(ds, _NEEDS[q] + (("line_force",) if q == "muscle_forces" and per_line else ()), q)
    folder = Path(path)
    builders = {
        "muscle_forces": lambda: _per_frame_table(ds, [("muscle_force", "muscle")], digits),
        "joint_forces": lambda: _per_frame_table(ds, [("joint_force", "force"), ("joint_force_bw", "force")], digits),
        "ground_reaction": lambda: _ground_reaction(ds, digits),
        "cycle_means": lambda: _cycle_means(ds, digits),
        "contributions": lambda: _contributions(ds, digits),
        "frame_contributions": lambda: _frame_contributions(ds, digits),
    }
    written: dict[str, Path] = {}
    for q in chosen:
        written[q] = _write_table(folder / QUANTITIES[q], *builders[q]())
        if q == "muscle_forces" and per_line:
            written["line_forces"] = _write_table(
                folder / LINE_FORCES_FILE, *_per_frame_table(ds, [("line_force", "line")], digits)
            )
    return written


def _ranges(frames: Sequence[int]) -> str:
    """``[3, 4, 5, 9]`` → ``"3–5, 9"``."""
    runs: list[list[int]] = []
    for f in frames:
        if runs and f == runs[-1][1] + 1:
            runs[-1][1] = f
        else:
            runs.append([f, f])
    return ", ".join(str(a) if a == b else f"{a}–{b}" for a, b in runs)


def _write_sto(
    path: Path,
    name: str,
    times: np.ndarray,
    frames: np.ndarray,
    columns: Sequence[str],
    values: np.ndarray,
    notes: Sequence[str],
    failed_frames: str,
) -> Path:
    """One OpenSim storage file: ``values`` is ``(n_rows, len(columns))``."""
    bad = [c for c in columns if not c or any(ch.isspace() for ch in c)]
    if bad:
        raise MuscleContribError(f"{path}: .sto column names may not be empty or contain spaces: {bad[:5]}")
    table = np.column_stack([np.asarray(times, dtype=float), np.asarray(values, dtype=float)])
    notes = list(notes)
    missing = ~np.isfinite(table).all(axis=1)
    if failed_frames == "drop" and missing.any():
        notes.append(
            f"Frames without a value left out ({int(missing.sum())}): {_ranges([int(f) for f in frames[missing]])}"
        )
        table = table[~missing]

    def _write(tmp: Path) -> None:
        with tmp.open("w", encoding="utf-8", newline="\n") as handle:
            handle.write(f"{name}\nversion=1\nnRows={table.shape[0]}\nnColumns={table.shape[1]}\ninDegrees=no\n")
            for note in notes:
                handle.write(f"{note}\n")
            handle.write("endheader\n")
            handle.write("\t".join(["time", *columns]) + "\n")
            for row in table:
                handle.write("\t".join("NaN" if not math.isfinite(v) else repr(float(v)) for v in row) + "\n")

    return write_atomic(path, _write)


def export_sto(
    ds: xr.Dataset,
    path: str | Path,
    *,
    prefix: str = "",
    muscle_level: Literal["line", "muscle"] = "muscle",
    per_line: bool = False,
    failed_frames: Literal["drop", "nan"] = "drop",
) -> dict[str, Path]:
    """Write the muscle and joint forces of a results dataset as OpenSim ``.sto`` files.

    Parameters
    ----------
    ds
        A ``results.nc`` dataset.
    path
        Output folder (created if needed).
    prefix
        Prepended to the file names (e.g. ``"trial01_"``).
    muscle_level
        ``"muscle"`` (default; ``<prefix>muscle_forces.sto``, one column per muscle,
        ``muscle_force``) or ``"line"`` (``<prefix>line_forces.sto`` instead, one
        column per line of action, ``line_force``, as OpenSim's actuators).
    per_line
        With ``muscle_level="muscle"``, also write ``<prefix>line_forces.sto``.
    failed_frames
        Rows with a value that is not a number (a frame whose optimisation failed):
        ``"drop"`` (default) leaves them out and lists their frames in the header,
        because OpenSim 4.6's ``Storage`` (the GUI's reader) stops reading at the
        first ``NaN``; ``"nan"`` writes them as ``NaN`` (read by ``TimeSeriesTable``).

    Returns
    -------
    dict
        ``{"muscle_forces" and/or "line_forces": Path, "joint_forces": Path}``: forces
        in N over the analysed frames, time in s.

    Raises
    ------
    MuscleContribError
        The dataset lacks a variable, or ``muscle_level`` or ``failed_frames`` is
        unknown.
    """
    if muscle_level not in ("line", "muscle"):
        raise MuscleContribError(f"export_sto: muscle_level must be 'line' or 'muscle', got {muscle_level!r}")
    if failed_frames not in ("drop", "nan"):
        raise MuscleContribError(f"export_sto: failed_frames must be 'drop' or 'nan', got {failed_frames!r}")
    levels = ["line"] if muscle_level == "line" else (["muscle", "line"] if per_line else ["muscle"])
    variables = {"muscle": ("muscle_force", "muscle", "muscle_forces"), "line": ("line_force", "line", "line_forces")}
    _require(ds, ["frame", "time_s", "joint_force", *(variables[level][0] for level in levels)], "the .sto export")
    folder = Path(path)
    times = np.asarray(ds["time_s"].values, dtype=float)
    frames = np.asarray(ds["frame"].values)
    source = ds.attrs.get("source", "")
    common = [
        f"Source: {source}" if source else "Source: musclecontrib",
        "Units are S.I. units (second, meters, Newtons, ...)",
        f"Body weight: {float(ds.attrs.get('body_weight_n', float('nan'))):.6g} N",
    ]
    written: dict[str, Path] = {}
    for level in levels:
        variable, dim, key = variables[level]
        what = "line of action" if dim == "line" else "muscle (sum of its lines of action)"
        written[key] = _write_sto(
            folder / f"{prefix}{key}.sto",
            "Static Optimization",
            times,
            frames,
            _names(ds, dim),
            ds[variable].transpose("frame", dim).values,
            [f"musculo-tendon forces (N), one column per {what}", *common],
            failed_frames,
        )
    written["joint_forces"] = _write_sto(
        folder / f"{prefix}joint_forces.sto",
        "Joint Forces",
        times,
        frames,
        _names(ds, "force"),
        ds["joint_force"].transpose("frame", "force").values,
        [
            "joint contact, ligament and bone forces (N) in the segment frames of results.nc's force_description",
            *common,
        ],
        failed_frames,
    )
    return written


def export_results(
    source: str | Path | xr.Dataset,
    out_dir: str | Path | None = None,
    *,
    quantities: str | Iterable[str] | None = None,
    per_line: bool = False,
    sto: bool = True,
    digits: int = DEFAULT_DIGITS,
) -> dict[str, Path]:
    """Export one analysis: the chosen CSV quantities and, with ``sto``, the ``.sto`` files.

    Parameters
    ----------
    source
        An analyse output folder (holding ``results.nc``), a ``results.nc`` file, or
        the dataset itself.
    out_dir
        Output folder; default the folder of ``source`` (required for a dataset).
    quantities, per_line, digits
        As :func:`export_csv` (``per_line`` also writes ``line_forces.sto``).
    sto
        Also write ``muscle_forces.sto`` and ``joint_forces.sto`` (:func:`export_sto`).

    Returns
    -------
    dict
        Name → path of every file written (:func:`export_csv`'s keys, then
        :func:`export_sto`'s with ``_sto`` appended).

    Raises
    ------
    MuscleContribError
        No ``results.nc`` where ``source`` points, an unreadable one, or as
        :func:`export_csv`.
    """
    if isinstance(source, xr.Dataset):
        if out_dir is None:
            raise MuscleContribError("export: give the output folder when exporting a dataset")
        return _export_dataset(source, Path(out_dir), quantities, per_line, sto, digits)
    path = Path(source)
    nc = path if path.suffix == ".nc" and not path.is_dir() else path / "results.nc"
    if not nc.is_file():
        raise MuscleContribError(f"{nc}: no such file (run musclecontrib analyse TRIAL --out {nc.parent} first)")
    try:
        ds = xr.open_dataset(nc, engine="h5netcdf")
    except (OSError, ValueError) as error:
        raise MuscleContribError(f"{nc}: cannot read it as netCDF ({error})") from None
    with ds:
        ds.load()
    return _export_dataset(ds, Path(out_dir) if out_dir is not None else nc.parent, quantities, per_line, sto, digits)


def _export_dataset(
    ds: xr.Dataset, out: Path, quantities: str | Iterable[str] | None, per_line: bool, sto: bool, digits: int
) -> dict[str, Path]:
    written = export_csv(ds, out, quantities=quantities, per_line=per_line, digits=digits)
    if sto:
        written |= {f"{k}_sto": p for k, p in export_sto(ds, out, per_line=per_line).items()}
    return written


def read_sto(path: str | Path) -> tuple[dict[str, str], list[str], np.ndarray]:
    """Read an OpenSim storage file written by :func:`export_sto` (or OpenSim).

    Returns
    -------
    tuple
        ``(header, columns, table)``: ``header`` maps ``key`` → ``value`` of the
        ``key=value`` lines (plus ``"name"``: the first line), ``columns`` the column
        labels (``"time"`` first), ``table`` the ``(nRows, nColumns)`` float array.

    Raises
    ------
    MuscleContribError
        No ``endheader`` line, or a table whose size disagrees with the header.
    """
    path = Path(path)
    lines = path.read_text(encoding="utf-8").splitlines()
    try:
        end = lines.index("endheader")
    except ValueError:
        raise MuscleContribError(f"{path}: not an OpenSim storage file (no 'endheader' line)") from None
    header = {"name": lines[0]} if lines else {}
    for line in lines[1:end]:
        if "=" in line:
            key, _, value = line.partition("=")
            header[key.strip()] = value.strip()
    columns = lines[end + 1].split("\t")
    rows = [line.split("\t") for line in lines[end + 2 :] if line.strip()]
    table = np.array(rows, dtype=float).reshape(len(rows), len(columns))
    if "nRows" in header and int(header["nRows"]) != table.shape[0]:
        raise MuscleContribError(f"{path}: header says nRows={header['nRows']} but the table has {table.shape[0]} rows")
    if "nColumns" in header and int(header["nColumns"]) != len(columns):
        raise MuscleContribError(
            f"{path}: header says nColumns={header['nColumns']} but there are {len(columns)} columns"
        )
    return header, columns, table


__all__ = [
    "DEFAULT_QUANTITIES",
    "LINE_FORCES_FILE",
    "QUANTITIES",
    "export_csv",
    "export_results",
    "export_sto",
    "parse_quantities",
    "read_sto",
]
