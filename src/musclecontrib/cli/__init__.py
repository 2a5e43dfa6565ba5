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
underscore are private to this package. The commands are plain click commands (click
parses the command line; no pydantic, no Typer); at start-up only click and these modules
are imported; a command imports the library modules it uses when it runs.
"""

from __future__ import annotations

import click

from musclecontrib.cli.analysis import analyse, demo, kinematics
from musclecontrib.cli.batching import batch
from musclecontrib.cli.inspection import geometry, inspect
from musclecontrib.cli.outputs import export, report_command


class _Group(click.Group):
    """A group that lists its commands in the order they were added (click sorts them),
    each with the first paragraph of its help in full (click cuts it to the line)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(self.commands)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [
            (name, command.get_short_help_str(limit=10_000))
            for name in self.list_commands(ctx)
            if (command := self.get_command(ctx, name)) is not None and not command.hidden
        ]
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


#: The ``musclecontrib`` command group (``musclecontrib`` alone prints its help).
app = _Group(
    name="musclecontrib",
    help="Individual muscle contributions to ground reaction and to joint contact, "
    "ligament and bone forces during gait (Moissenet, Chèze & Dumas 2017).",
    no_args_is_help=True,
    context_settings={"max_content_width": 120},  # --help as wide as the terminal, up to 120
    commands=[inspect, kinematics, analyse, batch, export, report_command, geometry, demo],
)


#: The commands that run dask work (a cluster): every other one runs without dask.
DASK_COMMANDS = frozenset({"batch"})


def main() -> None:
    """Entry point of the ``musclecontrib`` console script."""
    import sys

    from musclecontrib.process import keep_freed_memory, skip_exit_collection, without_dask

    keep_freed_memory()  # a one-shot process: reuse freed memory rather than fault it in anew
    # the group has no options of its own: the first word that is not an option names the command
    command = next((word for word in sys.argv[1:] if not word.startswith("-")), None)
    if command not in DASK_COMMANDS:
        without_dask()  # xarray would import dask and distributed (~0.7 s) for nothing
    try:
        app()
    finally:
        skip_exit_collection()  # the process exits now: no cycle collection over everything at teardown
