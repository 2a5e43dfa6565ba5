"""The commands that work on an output folder: ``export`` (CSV tables and OpenSim .sto
files) and ``report`` (the HTML report)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import click

from musclecontrib.cli.common import _clean_errors
from musclecontrib.cli.options import PATH, Command, HelpArgument, option


@click.command(cls=Command)
@click.argument(
    "out",
    cls=HelpArgument,
    type=PATH,
    help="An output folder: of analyse (results.nc), of analyse --side both (right/, left/) or of batch.",
)
@option(
    "--quantities",
    type=click.STRING,
    help="Comma-separated CSV tables to write: muscle_forces, joint_forces, ground_reaction, cycle_means, "
    "contributions, frame_contributions, or 'all' (default: all but frame_contributions). See docs/usage.md.",
)
@option(
    "--per-line",
    is_flag=True,
    help="Also write the forces per line of action (166 with TLEM 2.0): line_forces.csv and line_forces.sto.",
)
@option(
    "--sto/--no-sto",
    default=True,
    help="Also write OpenSim .sto files (muscle_forces.sto, joint_forces.sto).",
)
@option(
    "--digits",
    type=click.INT,
    default=7,
    help="Significant digits of the CSV numbers (17: exact).",
)
@_clean_errors
def export(out: Path, quantities: Optional[str], per_line: bool, sto: bool, digits: int) -> None:
    """Export results.nc as CSV tables (one column per muscle or force, the unit in each header) and OpenSim .sto
    files, into the folder of each analysis: DIR; DIR/right and DIR/left (--side both); every analysed trial's
    folder of a batch."""
    from musclecontrib.folders import export_folder

    written = export_folder(out, quantities=quantities, per_line=per_line, sto=sto, digits=digits)
    click.echo("wrote " + ", ".join(str(p) for p in written))


@click.command("report", cls=Command)
@click.argument(
    "out",
    cls=HelpArgument,
    type=PATH,
    help="An output folder: of analyse (summary.json), of analyse --side both (right/, left/) or of batch.",
)
@option(
    "--path",
    type=PATH,
    help="Where to write the folder's report (default DIR/report.html).",
)
@_clean_errors
def report_command(out: Path, path: Optional[Path]) -> None:
    """Write one self-contained HTML report (figures embedded) of an output folder: one analysis; both limbs
    side by side (--side both); a batch's group report (mean ± SD curves, peaks, contributors, measured
    against estimated forces) plus each trial's own report."""
    from musclecontrib.report.folders import write_folder_report

    written = write_folder_report(out, target=path)
    click.echo("wrote " + ", ".join(str(p) for p in written))
