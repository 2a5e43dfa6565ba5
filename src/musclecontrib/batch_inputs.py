"""What a batch analyses: the subjects CSV, each trial's static trial, the output folders.

The inputs side of :mod:`musclecontrib.batch` (which runs the analyses): cheap to
compute before any task starts, and pure functions of the files given, so that a rerun
finds the same folders and static trials.

- :func:`read_subjects`: the subjects CSV (``file,mass_kg,height_m,sex,static,side``;
  only ``file`` is required; empty cells keep the file's values);
- :func:`static_for` / :func:`find_static`: a trial's static trial, from the CSV's
  ``static`` cell or a glob in the trial's folder;
- :func:`output_names`: one folder name per trial, from the file stems.
"""

from __future__ import annotations

import csv
import math
import os
from collections import Counter
from pathlib import Path
from typing import Any

from musclecontrib.errors import MuscleContribError

#: Columns of the subjects CSV that override the trial file's subject data.
SUBJECT_COLUMNS: tuple[str, ...] = ("mass_kg", "height_m", "sex")
#: Column of the subjects CSV naming the trial's static trial.
STATIC_COLUMN = "static"
#: Column of the subjects CSV naming the limb(s) to analyse: right, left or both.
SIDE_COLUMN = "side"
#: The values of a side: one limb, or both (one analysis each).
SIDE_CHOICES: tuple[str, ...] = ("right", "left", "both")


def output_names(paths: list[Path]) -> list[str]:
    """Unique output folder names for ``paths``, from their stems.

    A stem shared by several files is prefixed with the parent folder's name
    (``subjectA_walk01``); names still equal are numbered (``walk01-2``) in input order.
    The result depends only on the list, so a rerun finds the same folders.
    """
    stems = [p.stem for p in paths]
    counts = Counter(stems)
    names = [f"{p.parent.name}_{p.stem}" if counts[p.stem] > 1 and p.parent.name else p.stem for p in paths]
    seen: Counter[str] = Counter()
    unique = []
    for name in names:
        seen[name] += 1
        unique.append(name if seen[name] == 1 else f"{name}-{seen[name]}")
    # A numbered name may itself collide with a genuine stem: number further.
    taken: set[str] = set()
    result = []
    for name in unique:
        candidate, k = name, 2
        while candidate in taken:
            candidate, k = f"{name}-{k}", k + 1
        taken.add(candidate)
        result.append(candidate)
    return result


def read_subjects(path: str | Path) -> dict[str, dict[str, Any]]:
    """Subject overrides from a CSV with columns ``file,mass_kg,height_m,sex,static,side``.

    Returns
    -------
    dict
        ``{file: {"mass_kg": float, "height_m": float, "sex": str, "static": Path,
        "side": "right"|"left"|"both"}}``
        with only the non-empty cells; ``file`` as written in the CSV (matched against
        a trial's full path, its name, or its stem); ``static`` (the static trial) made
        absolute: a relative cell is relative to the CSV's folder. The static file's
        existence is not checked here (a missing one fails its trial only).

    Raises
    ------
    MuscleContribError
        Missing file, no ``file`` column, a number that does not parse or a side that
        is not right, left or both (naming the row and column).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as error:
        raise MuscleContribError(f"{path}: cannot read the subjects CSV ({error.strerror or error})") from None
    reader = csv.DictReader(text.splitlines())
    fields = [f.strip() for f in (reader.fieldnames or [])]
    if "file" not in fields:
        raise MuscleContribError(
            f"{path}: the subjects CSV needs a 'file' column (found {', '.join(fields) or 'none'})"
        )
    subjects: dict[str, dict[str, Any]] = {}
    for row_number, row in enumerate(reader, start=2):
        row = {str(k).strip(): (v or "").strip() for k, v in row.items() if k is not None}
        name = row.get("file", "")
        if not name:
            continue
        values: dict[str, Any] = {}
        for column in ("mass_kg", "height_m"):
            cell = row.get(column, "")
            if cell:
                try:
                    number = float(cell)
                except ValueError:
                    raise MuscleContribError(
                        f"{path}: row {row_number}, column {column}: {cell!r} is not a number"
                    ) from None
                if not math.isfinite(number) or number <= 0:
                    raise MuscleContribError(f"{path}: row {row_number}, column {column}: {cell!r} must be positive")
                values[column] = number
        if row.get("sex"):
            values["sex"] = row["sex"]
        if row.get(STATIC_COLUMN):
            values[STATIC_COLUMN] = absolute_path(path.parent / Path(row[STATIC_COLUMN]).expanduser())
        if row.get(SIDE_COLUMN):
            side = row[SIDE_COLUMN].lower()
            if side not in SIDE_CHOICES:
                raise MuscleContribError(
                    f"{path}: row {row_number}, column {SIDE_COLUMN}: {row[SIDE_COLUMN]!r} is not one of "
                    f"{', '.join(SIDE_CHOICES)}"
                )
            values[SIDE_COLUMN] = side
        subjects[name] = values
    return subjects


def absolute_path(path: Path) -> Path:
    """``path`` made absolute and normalised (``..`` removed; links not followed)."""
    return Path(os.path.normpath(path.absolute()))


def overrides_for(path: Path, subjects: dict[str, dict[str, Any]]) -> dict[str, Any]:
    for key in (str(path), str(path.resolve()), path.name, path.stem):
        if key in subjects:
            return dict(subjects[key])
    return {}


def find_static(trial: str | Path, pattern: str) -> Path:
    """The static trial of ``trial``: the one file of its folder matching ``pattern``.

    Parameters
    ----------
    trial
        The walking trial file.
    pattern
        A glob relative to the trial's folder (``"*_ST.c3d"``; ``"static/*.c3d"`` looks
        in a sub-folder); the trial itself never counts as a match.

    Returns
    -------
    Path
        The matching file, absolute.

    Raises
    ------
    MuscleContribError
        No file, or several files, match (naming the trial, the pattern and the folder).
    """
    trial = absolute_path(Path(trial))
    folder = trial.parent
    matches = sorted(absolute_path(p) for p in folder.glob(pattern) if p.is_file() and absolute_path(p) != trial)
    if not matches:
        raise MuscleContribError(f"{trial}: no static trial matches {pattern!r} in {folder}")
    if len(matches) > 1:
        names = ", ".join(p.name for p in matches[:5]) + (", ..." if len(matches) > 5 else "")
        raise MuscleContribError(
            f"{trial}: {len(matches)} files match the static pattern {pattern!r} in {folder} ({names}); "
            f"name the static trial in the subjects CSV's '{STATIC_COLUMN}' column"
        )
    return matches[0]


def static_for(trial: str | Path, overrides: dict[str, Any], static_pattern: str | None = None) -> Path | None:
    """The static trial of ``trial``: the subjects CSV's ``static`` cell (in
    ``overrides``), else the file matching ``static_pattern`` (:func:`find_static`),
    else None.

    Raises
    ------
    MuscleContribError
        The pattern matches no file or several, or the static trial is the trial itself.
    """
    static = overrides.get(STATIC_COLUMN)
    if static is not None:
        static = absolute_path(Path(static))
        if static == absolute_path(Path(trial)):
            raise MuscleContribError(f"{trial}: the subjects CSV names the trial as its own static trial")
        return static
    if static_pattern:
        return find_static(trial, static_pattern)
    return None


def check_static_pattern(pattern: str | None) -> None:
    if pattern is None:
        return
    if not pattern.strip():
        raise MuscleContribError("batch: the static pattern is empty")
    if Path(pattern).is_absolute():
        raise MuscleContribError(
            f"batch: the static pattern {pattern!r} must be relative to each trial's folder (e.g. '*_ST.c3d')"
        )
