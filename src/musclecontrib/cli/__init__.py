"""Command-line interface: a thin layer over the library API.

Every command catches :class:`~musclecontrib.errors.MuscleContribError`, prints its
one-line message to standard error and exits with status 2.

The commands are registered here, in the order ``musclecontrib --help`` lists them; each
lives with the others of its topic:

- :mod:`musclecontrib.cli.inspection`: ``inspect``, ``geometry`` (a trial, the model);
- :mod:`musclecontrib.cli.analysis`: ``kinematics``, ``analyse``, ``demo`` (one trial);
- :mod:`musclecontrib.cli.batching`: ``batch`` (many trials);
- :mod:`musclecontrib.cli.outputs`: ``export``, ``report`` (an output folder);

with what they share: :mod:`~musclecontrib.cli.options` (the shared options),
:mod:`~musclecontrib.cli.settings` (the settings from the options, a preset and a
settings file), :mod:`~musclecontrib.cli.printing` (the printed tables) and
:mod:`~musclecontrib.cli.common` (errors, JSON, reading a trial). Names with a leading
underscore are private to this package. At start-up only Typer and these modules are
imported; a command imports the library modules it uses when it runs.
"""

from __future__ import annotations

import typer

from musclecontrib.cli.analysis import analyse, demo, kinematics
from musclecontrib.cli.batching import batch
from musclecontrib.cli.inspection import geometry, inspect
from musclecontrib.cli.outputs import export, report_command

app = typer.Typer(
    name="musclecontrib",
    help="Individual muscle contributions to ground reaction and to joint contact, "
    "ligament and bone forces during gait (Moissenet, Chèze & Dumas 2017).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

app.command()(inspect)
app.command()(kinematics)
app.command()(analyse)
app.command()(batch)
app.command()(export)
app.command("report")(report_command)
app.command()(geometry)
app.command()(demo)


def main() -> None:
    """Entry point of the ``musclecontrib`` console script."""
    from musclecontrib.process import keep_freed_memory, skip_exit_collection

    keep_freed_memory()  # a one-shot process: reuse freed memory rather than fault it in anew
    try:
        app()
    finally:
        skip_exit_collection()  # the process exits now: no cycle collection over everything at teardown
