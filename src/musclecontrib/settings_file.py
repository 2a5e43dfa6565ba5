"""``settings.toml``: a run's whole settings as a file a lab keeps and replays.

Every analysis writes ``DIR/settings.toml`` (:func:`write_settings_file`): the
:class:`~musclecontrib.settings.AnalysisSettings` of the run, one TOML table per stage
(``[kinematics]``, ``[optimisation]``, ``[contributions]``) and the top-level
``geometry``, ``emg_mapping`` and ``preset``. TOML has no null: the settings that are
None are listed by their dotted names in the top-level ``unset`` array, so that the
file holds every setting and reads back to the same value. ``--config FILE``
(``analyse``, ``kinematics``, ``batch``) starts from such a file; options given on the
command line override it; ``analyse --config DIR/settings.toml`` reproduces the run.

A lab writes one by hand, too: any subset of the fields (the others keep the package's
defaults), e.g.::

    [kinematics]
    protocol = "plug-in-gait"
    marker_cutoff_hz = 8.0

    [optimisation]
    muscle_cost = "muscle"
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from musclecontrib.errors import MuscleContribError
from musclecontrib.io.writers import write_atomic
from musclecontrib.settings import AnalysisSettings

__all__ = ["SETTINGS_FILE", "read_settings_file", "settings_document", "write_settings_file"]

#: The name of the file every analysis writes beside its results.
SETTINGS_FILE = "settings.toml"

_STAGES = ("kinematics", "optimisation", "contributions")
_TOP = ("geometry", "emg_mapping", "preset")


def settings_document(settings: AnalysisSettings) -> dict[str, Any]:
    """The TOML document of ``settings``: their :meth:`~AnalysisSettings.to_dict`
    without its None values, which ``unset`` names (``"kinematics.knee_contact_points"``)."""
    data = settings.to_dict()
    unset: list[str] = []
    doc: dict[str, Any] = {}
    for key in _TOP:
        if data.get(key) is None:
            unset.append(key)
        else:
            doc[key] = data[key]
    doc["unset"] = unset  # filled below; a plain array before the tables
    for stage in _STAGES:
        table: dict[str, Any] = {}
        for name, value in data[stage].items():
            if value is None:
                unset.append(f"{stage}.{name}")
            else:
                table[name] = list(value) if isinstance(value, tuple) else value
        doc[stage] = table
    return doc


def write_settings_file(settings: AnalysisSettings, path: str | Path) -> Path:
    """Write ``settings`` as TOML, atomically (see the module docstring)."""
    header = (
        "# musclecontrib settings: every setting of the run (docs/usage.md). Replay it with\n"
        "# `musclecontrib analyse TRIAL --config settings.toml`; options given on the command line override it.\n"
    )
    text = header + tomli_w.dumps(settings_document(settings))
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def read_settings_file(path: str | Path) -> dict[str, Any]:
    """The settings a ``settings.toml`` gives, as ``{stage: {field: value}, "geometry":
    …}`` over :meth:`AnalysisSettings.to_dict` (the ``unset`` names as None), checked
    by building :class:`AnalysisSettings` from them with the defaults for the rest.

    Raises
    ------
    MuscleContribError
        Missing or unreadable file, invalid TOML, an unknown table or field, a value of
        the wrong kind: one line naming the file.
    """
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise MuscleContribError(f"--config {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise MuscleContribError(f"--config {path}: cannot be read ({error})") from None
    except tomllib.TOMLDecodeError as error:
        raise MuscleContribError(f"--config {path}: not valid TOML ({error})") from None
    known = set(_STAGES) | set(_TOP) | {"unset"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise MuscleContribError(
            f"--config {path}: unknown entries {', '.join(unknown)}; known: {', '.join(sorted(known))}"
        )
    given: dict[str, Any] = {stage: dict(raw.get(stage) or {}) for stage in _STAGES}
    for key in _TOP:
        if key in raw:
            given[key] = raw[key]
    for name in raw.get("unset") or []:
        stage, _, field = str(name).partition(".")
        if field:
            if stage not in _STAGES:
                raise MuscleContribError(f"--config {path}: unset names {name!r}, not a field of a stage")
            given[stage][field] = None
        elif stage in _TOP:
            given[stage] = None
        else:
            raise MuscleContribError(f"--config {path}: unset names {name!r}, not a setting")
    defaults = AnalysisSettings().to_dict()
    for stage in _STAGES:
        fields = set(defaults[stage])
        wrong = sorted(set(given[stage]) - fields)
        if wrong:
            raise MuscleContribError(f"--config {path}: [{stage}] has no setting {', '.join(wrong)}")
    try:
        AnalysisSettings.from_dict(
            {stage: given[stage] for stage in _STAGES} | {k: given[k] for k in _TOP if k in given}
        )
    except (TypeError, ValueError) as error:
        raise MuscleContribError(f"--config {path}: {error}") from None
    return given
