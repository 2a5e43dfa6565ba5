"""What every command shares: the clean one-line errors, JSON on standard output, the
check of a choice option and the reading of a trial with the command-line overrides."""

from __future__ import annotations

import json
import sys
from functools import wraps
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Optional

import click

from musclecontrib.errors import MuscleContribError

if TYPE_CHECKING:
    from musclecontrib.trial import Trial


def _clean_errors(command: Callable[..., Any]) -> Callable[..., Any]:
    """Turn a MuscleContribError into a one-line message and exit status 2."""

    @wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except MuscleContribError as error:
            click.echo(f"musclecontrib: error: {error}", err=True)
            raise click.exceptions.Exit(2) from None

    return wrapper


def _print_json(data: dict[str, Any]) -> None:
    """Print as ``write_json`` writes: NaN and ±inf as null, listed under ``null_values``."""
    from musclecontrib.io.writers import json_document

    json.dump(json_document(data), sys.stdout, indent=2, sort_keys=False, allow_nan=False)
    sys.stdout.write("\n")


def _check_choice(value: str, choices: tuple[str, ...], option: str) -> None:
    if value not in choices:
        raise MuscleContribError(f"{option} must be one of {', '.join(choices)}, got {value!r}")


def _opensim_options(trial: Path, grf: Optional[Path], loads: Optional[Path], osim: Optional[Path]) -> dict[str, Any]:
    """The reader options of an OpenSim .trc trial (refused for other files)."""
    given = {k: v for k, v in (("grf", grf), ("external_loads", loads), ("osim", osim)) if v is not None}
    if given and Path(trial).suffix.lower() != ".trc":
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        raise MuscleContribError(f"{trial}: {flags} apply to OpenSim .trc trials only")
    return given


def _load(
    trial: Path,
    mass: Optional[float],
    height: Optional[float],
    marker_map: Optional[Path],
    emg: Optional[Path] = None,
    sex: Optional[str] = None,
    opensim: Optional[dict[str, Any]] = None,
) -> Trial:
    from musclecontrib.io import read_trial
    from musclecontrib.protocol import read_label_mapping, rename_markers

    options: dict[str, Any] = {"mass_kg": mass, "height_m": height, **(opensim or {})}
    if sex is not None:
        _check_choice(sex, ("male", "female"), "--sex")
        options["sex"] = sex
    if emg is not None:
        options["emg_path"] = emg
    loaded = read_trial(trial, **options)
    if opensim and opensim.get("osim") is not None:
        click.echo(
            f"musclecontrib: body mass {loaded.subject.mass_kg:.1f} kg"
            + (" (--mass)" if mass is not None else f" from {opensim['osim']} (sum of its bodies' masses)"),
            err=True,
        )
    if marker_map is not None:
        loaded = rename_markers(loaded, read_label_mapping(marker_map))
    for name, why in loaded.subject.implausible.items():
        # a set-aside mass is named by the error of any step that needs it (one line)
        if name != "mass_kg":
            click.echo(f"musclecontrib: warning: {trial}: {why}: not used", err=True)
    return loaded
