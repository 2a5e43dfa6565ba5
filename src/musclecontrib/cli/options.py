"""The options that several commands share (their flags, defaults and help texts), and
the click classes of the commands (a positional argument with a help text).

Each is a click decorator; a command stacks them in the order ``--help`` shows them;
the options of one command only stay beside it. Every option is made by :func:`option`:
it shows its default (``[default: ...]``) when it has one and names its type as
``<str>``, ``<int>``, ``<float>`` or ``<path>``; a path (:data:`PATH`) is given to the
command as a :class:`pathlib.Path`. The options that several commands list together in
the same order are one decorator each (:func:`stacked`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TypeVar

import click

from musclecontrib.constants import DEFAULT_MAX_GAP_FRAMES

#: A path option's or argument's type: given to the command as a :class:`pathlib.Path`.
PATH = click.Path(path_type=Path)

_F = TypeVar("_F", bound=Callable[..., Any])


def _type_metavar(kind: object) -> str | None:
    """``<str>``, ``<int>``, ``<float>`` or ``<path>`` for the types the commands use."""
    for cls, name in (
        (click.Path, "path"),
        (click.types.FloatParamType, "float"),
        (click.types.IntParamType, "int"),
        (click.types.StringParamType, "str"),
    ):
        if isinstance(kind, cls):
            return f"<{name}>"
    return None


class _Option(click.Option):
    """An option that shows its default when it has one and names its type (``<int>``)."""

    def __init__(self, param_decls: Sequence[str], **attrs: Any) -> None:
        attrs.setdefault("show_default", "default" in attrs)
        super().__init__(param_decls, **attrs)
        if self.metavar is None and not self.is_flag:
            self.metavar = _type_metavar(self.type)


def option(*param_decls: str, **attrs: Any) -> Callable[[_F], _F]:
    """:func:`click.option` with this package's option class (see the module docstring)."""
    return click.option(*param_decls, cls=_Option, **attrs)


def stacked(*decorators: Callable[[_F], _F]) -> Callable[[_F], _F]:
    """One decorator that applies ``decorators`` as if stacked in this order above a
    function (the first one's option listed first by ``--help``)."""

    def apply(function: _F) -> _F:
        for decorator in reversed(decorators):
            function = decorator(function)
        return function

    return apply


class HelpArgument(click.Argument):
    """A positional argument with a help text, listed by ``--help`` under "Arguments"
    (click's own arguments have none)."""

    def __init__(self, param_decls: Sequence[str], *, help: str | None = None, **attrs: Any) -> None:
        super().__init__(param_decls, **attrs)
        self.help = help

    def get_help_record(self, ctx: click.Context) -> tuple[str, str]:
        text = self.help or ""
        if self.required:
            text = f"{text}  [required]" if text else "[required]"
        return self.make_metavar(ctx), text


class Command(click.Command):
    """A command whose ``--help`` lists its arguments (with their help) before its options."""

    def format_options(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        sections: dict[str, list[tuple[str, str]]] = {"Arguments": [], "Options": []}
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx)
            if record is not None:
                sections["Arguments" if isinstance(param, click.Argument) else "Options"].append(record)
        for title, records in sections.items():
            if records:
                with formatter.section(title):
                    formatter.write_dl(records)


trial_argument = click.argument(
    "trial", cls=HelpArgument, type=PATH, help="Trial file: .c3d, the authors' toolbox .mat, or OpenSim's .trc."
)
grf_option = option("--grf", type=PATH, help="OpenSim .trc trial: its ground reactions (.mot/.sto).")
external_loads_option = option(
    "--external-loads",
    type=PATH,
    help="OpenSim .trc trial: ExternalLoads XML saying which columns load which foot (calcn_r: right); names the "
    "data file when --grf is not given.",
)
osim_option = option(
    "--osim",
    type=PATH,
    help="OpenSim model (.osim): body mass = the sum of its bodies' masses (--mass overrides).",
)
mass_option = option("--mass", type=click.FLOAT, help="Body mass, kg (overrides the file).")
height_option = option("--height", type=click.FLOAT, help="Standing height, m (overrides the file).")
marker_map_option = option(
    "--marker-map",
    type=PATH,
    help="CSV or JSON file renaming the file's marker labels to the protocol's.",
)
protocol_option = option(
    "--protocol",
    type=click.STRING,
    default="ior",
    help="Marker protocol: a packaged name (ior, plug-in-gait) or a JSON file.",
)
emg_option = option("--emg", type=PATH, help="EMG envelopes (.mat) of a toolbox-format trial.")
emg_map_option = option(
    "--emg-map",
    type=PATH,
    help='JSON table of EMG channel labels to model muscles for the EMG concordance ({"channels": {label: muscle}}; '
    "labels matched case-insensitively without an R_/L_ prefix); default: the packaged table.",
)
emg_informed_option = option(
    "--emg-informed",
    is_flag=True,
    help="Let the measured EMG envelopes enter the static optimisation: the trial's frames solved as one QP with a "
    "tracking term and one gain per measured muscle (docs/emg_informed.md).",
)
emg_weight_option = option(
    "--emg-weight",
    type=click.FLOAT,
    default=1.0,
    help="With --emg-informed: weight of the EMG tracking relative to the muscle cost.",
)
emg_delay_option = option(
    "--emg-delay",
    type=click.FLOAT,
    default=0.05,
    help="With --emg-informed: electromechanical delay, s (force at t follows EMG at t − delay).",
)
emg_loo_option = option(
    "--emg-loo/--no-emg-loo",
    default=True,
    help="With --emg-informed: leave-one-out concordance (one more QP per tracked muscle).",
)
inspect_protocol_option = option(
    "--protocol",
    type=click.STRING,
    help="Marker protocol for contacts and cycles (default: the packaged one that fits best).",
)
json_option = option("--json", "json_output", is_flag=True, help="Print JSON instead of a table.")
sex_option = option(
    "--sex",
    type=click.STRING,
    help="Subject's sex, male or female (overrides the file; selects the inertial parameters).",
)
leg_length_option = option(
    "--leg-length",
    type=click.FLOAT,
    help="Plug-in-Gait: leg length of both sides, m (overrides PROCESSING LLegLength/RLegLength).",
)
knee_width_option = option(
    "--knee-width",
    type=click.FLOAT,
    help="Plug-in-Gait: knee width of both sides, m (overrides PROCESSING LKneeWidth/RKneeWidth).",
)
hip_centre_option = option(
    "--hip-centre",
    type=click.STRING,
    default="protocol",
    help="protocol: the protocol's hip rule (Harrington 2007 for ior, Davis 1991 for plug-in-gait); "
    "harrington: Harrington for every protocol (the most accurate against imaging, Sangeux 2014).",
)
ankle_width_option = option(
    "--ankle-width",
    type=click.FLOAT,
    help="Plug-in-Gait: ankle width of both sides, m (overrides PROCESSING LAnkleWidth/RAnkleWidth).",
)

side_option = option(
    "--side",
    type=click.STRING,
    default="right",
    help="Limb to analyse: right or left.",
)
max_gap_option = option(
    "--max-gap",
    type=click.INT,
    default=DEFAULT_MAX_GAP_FRAMES,
    help="Longest gap in a marker, in frames, filled by cubic splines; "
    "a longer one stops the trial, naming the marker and frames.",
)
grf_filter_option = option(
    "--grf-filter",
    type=click.STRING,
    default="consistent",
    help="How the ground reaction is low-passed, as a wrench, each contact on its own: consistent (default: "
    "through the same low-passes as the accelerations, Bisseling & Hof 2006; removes the heel-strike artefact, "
    "docs/impact_artefact.md), kinetics (one low-pass at METHOD.md's 10 Hz), paper (10 Hz on C3D plates, the "
    "authors' toolbox files as they ship: the preset moissenet2017) or none (as read).",
)
both_sides_option = option(
    "--side",
    type=click.STRING,
    default="right",
    help="Limb to analyse: right, left, or both (one analysis per limb, in DIR/right and DIR/left; "
    "in a batch, OUT/<trial>_right and OUT/<trial>_left).",
)
static_option = option(
    "--static",
    type=PATH,
    help="Static trial (.c3d or .trc) for segment parameters and marker coordinates.",
)
ankle_option = option(
    "--ankle",
    type=click.STRING,
    default="parallel",
    help="Ankle model: parallel (the paper's) or universal.",
)
joint_alignment_option = option(
    "--joint-alignment",
    type=click.STRING,
    default="none",
    help="none: METHOD.md's knee constants in the marker-built shank frame, as the method states them; "
    "estimated: in a shank frame aligned with the thigh's at the reference pose "
    "(removes the tibial torsion of the marker-built frame).",
)

ankle_points_option = option(
    "--ankle-points",
    type=click.STRING,
    default="auto",
    help="auto (default): the ankle mechanism on the ankle centre of the geometry in use "
    "(tlem_talocrural for tlem2, authors_offset for delp1990), so that the muscles turn the foot about the joint's "
    "centre; method: METHOD.md's ankle points, from the mid-malleoli (the paper's; --preset moissenet2017); "
    "authors_offset: every ankle point shifted to Delp's talus origin scaled to the shank "
    "(the authors' toolbox ankle centre, ≈ 26.6 mm distal for Delp's shank); "
    "tlem_talocrural: the mechanism translated so that its sphere centre is TLEM 2.0's talocrural centre "
    "registered on the subject.",
)

patellofemoral_option = option(
    "--patellofemoral",
    type=click.STRING,
    default="method",
    help="method: METHOD.md's patellofemoral mechanism (Sancisi & Parenti-Castelli 2011); tlem2: the mechanism "
    "re-derived on TLEM 2.0's patella and patellar ligament registered on the subject, the hinge point fitted to "
    "keep METHOD.md's patellar path (docs/patellofemoral_tlem2.md); tlem2_a6: the same with the hinge at TLEM 2.0's "
    "own patellofemoral centre (the patella then turns faster than the tibia).",
)


knee_contact_points_option = option(
    "--knee-contact-points",
    type=PATH,
    help="JSON file of subject-specific tibiofemoral contact points and condyle centres (mm, METHOD.md §3 SCS; "
    "e.g. a known implant); default METHOD.md's generic points.",
)


preset_option = option(
    "--preset",
    type=click.STRING,
    help="Start from a named set of settings: moissenet2017 (the paper as METHOD.md specifies it: METHOD.md's ankle "
    "points, the sum of squared line forces, its filters, contributions in N and N·m). Options given on the "
    "command line override it.",
)
config_option = option(
    "--config",
    type=PATH,
    help="Settings file (TOML, as every analysis writes to DIR/settings.toml): start from it; options given on "
    "the command line override it. analyse --config DIR/settings.toml replays that run.",
)

model_option = option(
    "--model",
    type=click.STRING,
    default="tlem2",
    help="Muscle geometry: tlem2 (the paper's structure) or delp1990.",
)
solver_option = option(
    "--solver",
    type=click.STRING,
    default="batched",
    help="QP solver: batched (all frames at once; unverified frames to daqp), "
    "daqp, quadprog, proxsuite, clarabel or slsqp.",
)
out_option = option("--out", type=PATH, required=True, help="Output folder (results.nc, summary.json).")
reaction_weight_option = option(
    "--reaction-weight",
    type=click.FLOAT,
    default=1e-2,
    help="Contributions (METHOD.md §7): weight of the ground-reaction columns in the weighted pseudo-inverse "
    "(the inertial columns have 1); the paper's 1e-2.",
)
reaction_columns_option = option(
    "--reaction-columns",
    type=click.STRING,
    default="all",
    help="all: the six reaction columns get --reaction-weight (the paper); all_but_free_moment: the moment about "
    "the vertical through the CoP keeps weight 1; all_but_sixth: the metric's sixth coordinate keeps 1 (the "
    "authors' later code).",
)
contribution_metric_option = option(
    "--contribution-metric",
    type=click.STRING,
    default="subject_length",
    help="Contributions (METHOD.md §7): the norm of the shares. subject_length (default: moments over the "
    "subject's segment lengths, independent of the unit of length), gyration_radius, gauss (Gauss's least "
    "constraint), authors_bstar (the authors' B* coordinates), newton_metre (N and N·m as equals, the paper as "
    "written). docs/contribution_metric.md.",
)
muscle_cost_option = option(
    "--muscle-cost",
    type=click.STRING,
    default="muscle",
    help="Muscle term of the static optimisation's cost: muscle (default: Σ f²/share, a muscle's cost independent "
    "of the number of lines it is drawn with), lines (the paper's: Σ f² over the lines of action; --preset "
    "moissenet2017), activation2 or activation3 "
    "(Σ share·(f/Fmax)² or ³, Fmax from TLEM 2.0's PCSA × --specific-tension or Delp's forces). "
    "docs/muscle_cost.md.",
)
specific_tension_option = option(
    "--specific-tension",
    type=click.FLOAT,
    default=60.0,
    help="Maximal isometric stress, N/cm², that turns TLEM 2.0's PCSA into maximal forces for the muscle, "
    "activation2 and activation3 costs (60: Rajagopal et al. 2016).",
)

#: The joint model's options of kinematics, analyse and batch.
joint_model_options = stacked(
    ankle_option,
    joint_alignment_option,
    knee_contact_points_option,
    ankle_points_option,
    patellofemoral_option,
)
#: The static optimisation's and the contributions' options of analyse and batch.
static_optimisation_options = stacked(
    solver_option,
    reaction_weight_option,
    reaction_columns_option,
    contribution_metric_option,
    muscle_cost_option,
    specific_tension_option,
)
#: The EMG-informed optimisation's options of analyse and batch.
emg_informed_options = stacked(
    emg_informed_option,
    emg_weight_option,
    emg_delay_option,
    emg_loo_option,
)
#: Plug-in-Gait's subject measurements and the hip centre rule, of kinematics, analyse and batch.
plug_in_gait_options = stacked(
    leg_length_option,
    knee_width_option,
    ankle_width_option,
    hip_centre_option,
)
#: An OpenSim .trc trial's companion files, of inspect, kinematics and analyse.
opensim_trial_options = stacked(
    grf_option,
    external_loads_option,
    osim_option,
)
