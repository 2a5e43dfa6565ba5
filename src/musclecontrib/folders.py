"""What an output folder of musclecontrib holds, and the exports of any of them.

``musclecontrib`` writes three kinds of folder; :func:`describe_folder` tells which one
a folder is (the ``report`` and ``export`` commands dispatch on it):

``trial``
    One analysis: ``DIR/results.nc`` and ``DIR/summary.json`` (``analyse TRIAL --out
    DIR``; also each trial folder of a batch).
``limbs``
    Both limbs of one trial: ``DIR/right/`` and ``DIR/left/``, each a ``trial`` folder
    (``analyse TRIAL --side both --out DIR``; one of them is missing when that limb
    could not be analysed).
``batch``
    Many analyses: ``DIR/batch.json`` and/or ``DIR/group_summary.json``, one ``trial``
    folder per analysis (``DIR/<trial>``, or ``DIR/<trial>_right`` and
    ``DIR/<trial>_left`` on both sides) and the pooled ``DIR/group_results.nc``
    (``batch PATTERN --out DIR``).

A folder that is none of these is refused with a message naming what was looked for.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from musclecontrib.errors import MuscleContribError

__all__ = ["FolderKind", "OutputFolder", "describe_folder", "export_folder", "export_trial"]

FolderKind = Literal["trial", "limbs", "batch"]

#: The limb sub-folders of ``analyse --side both``, in report order.
LIMBS: tuple[str, ...] = ("right", "left")
#: Files that make a folder a batch's.
BATCH_FILES: tuple[str, ...] = ("batch.json", "group_summary.json")


@dataclass(frozen=True)
class OutputFolder:
    """An output folder and what it holds.

    Attributes
    ----------
    path
        The folder.
    kind
        ``"trial"``, ``"limbs"`` or ``"batch"`` (module docstring).
    members
        The ``trial`` folders it holds, by name, in order: ``{}`` for a trial folder;
        ``{"right": DIR/right, "left": DIR/left}`` (those present) for both limbs; for a
        batch, each analysed trial's folder (it has ``summary.json`` or ``results.nc``)
        by folder name, in ``batch.json``'s order.
    failed
        A batch's trials that failed: ``{folder name: one-line error}`` (from
        ``batch.json``); empty otherwise.
    """

    path: Path
    kind: FolderKind
    members: dict[str, Path] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)


def _is_trial(path: Path) -> bool:
    return (path / "results.nc").is_file() or (path / "summary.json").is_file()


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise MuscleContribError(f"{path}: not a readable JSON file ({error})") from None


def _batch_members(path: Path) -> tuple[dict[str, Path], dict[str, str]]:
    """The analysed and the failed trial folders of a batch folder. The names come from
    ``batch.json`` (its trials' output folders, looked for inside ``path`` so that the
    folder may have been moved), else from ``group_summary.json``'s trials, else from
    the sub-folders that hold an analysis."""
    names: list[str] = []
    failed: dict[str, str] = {}
    if (path / "batch.json").is_file():
        data = _read_json(path / "batch.json")
        for trial in data.get("trials", []) if isinstance(data, dict) else []:
            name = Path(str(trial.get("output", ""))).name
            if not name:
                continue
            if trial.get("status") == "failed":
                failed[name] = str(trial.get("error") or "failed")
            else:
                names.append(name)
    elif (path / "group_summary.json").is_file():
        data = _read_json(path / "group_summary.json")
        names = [str(n) for n in (data.get("trials", []) if isinstance(data, dict) else [])]
    else:  # pragma: no cover - describe_folder only calls this with one of the files
        names = sorted(p.name for p in path.iterdir() if p.is_dir())
    members = {name: path / name for name in names if _is_trial(path / name)}
    return members, failed


def describe_folder(path: str | Path) -> OutputFolder:
    """What ``path`` holds: one trial, both limbs of a trial, or a batch.

    Parameters
    ----------
    path
        A folder written by ``musclecontrib analyse`` (with or without ``--side
        both``) or ``musclecontrib batch``.

    Returns
    -------
    OutputFolder

    Raises
    ------
    MuscleContribError
        ``path`` is not a folder, or holds none of ``results.nc``/``summary.json``,
        ``right/``/``left/`` with one of them, ``batch.json``/``group_summary.json``
        (the message names each, and the command that writes it).
    """
    path = Path(path)
    if not path.is_dir():
        raise MuscleContribError(
            f"{path}: no such folder (an output folder holds results.nc and summary.json: run musclecontrib "
            f"analyse TRIAL --out {path}, or musclecontrib batch PATTERN --out {path}, first)"
        )
    if _is_trial(path):
        return OutputFolder(path, "trial")
    if any((path / name).is_file() for name in BATCH_FILES):
        members, failed = _batch_members(path)
        return OutputFolder(path, "batch", members, failed)
    limbs = {limb: path / limb for limb in LIMBS if _is_trial(path / limb)}
    if limbs:
        return OutputFolder(path, "limbs", limbs)
    raise MuscleContribError(
        f"{path}: not a musclecontrib output folder: looked for {path / 'results.nc'} or summary.json "
        f"(musclecontrib analyse TRIAL --out {path}), {path / 'right'}/ or {path / 'left'}/ with one "
        f"(analyse --side both), and {path / 'batch.json'} or group_summary.json (musclecontrib batch "
        f"PATTERN --out {path})"
    )


def export_trial(
    folder: str | Path, *, quantities: str | None = None, per_line: bool = False, sto: bool = True, digits: int = 7
) -> list[Path]:
    """Export one trial folder's ``results.nc`` into the folder
    (:func:`musclecontrib.io.exports.export_results`: CSV tables, one column per muscle
    or force, and with ``sto`` OpenSim ``.sto`` files). Returns the files written."""
    from musclecontrib.io.exports import export_results

    folder = Path(folder)
    source = folder / "results.nc"
    if not source.is_file():
        raise MuscleContribError(f"{source}: no such file (run musclecontrib analyse TRIAL --out {folder} first)")
    return list(
        export_results(folder, folder, quantities=quantities, per_line=per_line, sto=sto, digits=digits).values()
    )


def export_folder(
    path: str | Path, *, quantities: str | None = None, per_line: bool = False, sto: bool = True, digits: int = 7
) -> list[Path]:
    """Export any output folder (:func:`describe_folder`): a trial folder's
    ``results.nc`` into it (:func:`export_trial`); each limb of a ``--side both``
    folder into its own sub-folder; each analysed trial of a batch into its own
    folder. Returns every file written.

    Raises
    ------
    MuscleContribError
        The folder is not an output folder, a member has no ``results.nc``, or a
        batch folder has no analysed trial (the message names ``batch.json``).
    """
    folder = describe_folder(path)
    if folder.kind == "trial":
        return export_trial(folder.path, quantities=quantities, per_line=per_line, sto=sto, digits=digits)
    if not folder.members:
        raise MuscleContribError(
            f"{folder.path}: no analysed trial to export (all {len(folder.failed)} failed; see "
            f"{folder.path / 'batch.json'})"
        )
    written: list[Path] = []
    for member in folder.members.values():
        written += export_trial(member, quantities=quantities, per_line=per_line, sto=sto, digits=digits)
    return written
