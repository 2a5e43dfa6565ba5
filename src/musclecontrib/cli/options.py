"""The options that several commands share (their flags, defaults and help texts).

A command's options are listed in its signature, in the order ``--help`` shows them;
the options of one command only stay beside it.
"""

from __future__ import annotations

import typer

from musclecontrib.constants import DEFAULT_MAX_GAP_FRAMES

TrialArg = typer.Argument(
    ..., help="Trial file: .c3d, the authors' toolbox .mat, or OpenSim's .trc.", show_default=False
)
GrfOpt = typer.Option(None, "--grf", help="OpenSim .trc trial: its ground reactions (.mot/.sto).")
LoadsOpt = typer.Option(
    None,
    "--external-loads",
    help="OpenSim .trc trial: ExternalLoads XML saying which columns load which foot (calcn_r: right); names the "
    "data file when --grf is not given.",
)
OsimOpt = typer.Option(
    None, "--osim", help="OpenSim model (.osim): body mass = the sum of its bodies' masses (--mass overrides)."
)
MassOpt = typer.Option(None, "--mass", help="Body mass, kg (overrides the file).")
HeightOpt = typer.Option(None, "--height", help="Standing height, m (overrides the file).")
MapOpt = typer.Option(
    None, "--marker-map", help="CSV or JSON file renaming the file's marker labels to the protocol's."
)
ProtocolOpt = typer.Option(
    "ior", "--protocol", help="Marker protocol: a packaged name (ior, plug-in-gait) or a JSON file."
)
EmgOpt = typer.Option(None, "--emg", help="EMG envelopes (.mat) of a toolbox-format trial.")
EmgMapOpt = typer.Option(
    None,
    "--emg-map",
    help='JSON table of EMG channel labels to model muscles for the EMG concordance ({"channels": {label: muscle}}; '
    "labels matched case-insensitively without an R_/L_ prefix); default: the packaged table.",
)
EmgInformedOpt = typer.Option(
    False,
    "--emg-informed",
    help="Let the measured EMG envelopes enter the static optimisation: the trial's frames solved as one QP with a "
    "tracking term and one gain per measured muscle (docs/emg_informed.md).",
)
EmgWeightOpt = typer.Option(
    1.0, "--emg-weight", help="With --emg-informed: weight of the EMG tracking relative to the muscle cost."
)
EmgDelayOpt = typer.Option(
    0.05, "--emg-delay", help="With --emg-informed: electromechanical delay, s (force at t follows EMG at t − delay)."
)
EmgLooOpt = typer.Option(
    True,
    "--emg-loo/--no-emg-loo",
    help="With --emg-informed: leave-one-out concordance (one more QP per tracked muscle).",
)
InspectProtocolOpt = typer.Option(
    None, "--protocol", help="Marker protocol for contacts and cycles (default: the packaged one that fits best)."
)
JsonOpt = typer.Option(False, "--json", help="Print JSON instead of a table.")
SexOpt = typer.Option(
    None, "--sex", help="Subject's sex, male or female (overrides the file; selects the inertial parameters)."
)
LegLengthOpt = typer.Option(
    None, "--leg-length", help="Plug-in-Gait: leg length of both sides, m (overrides PROCESSING LLegLength/RLegLength)."
)
KneeWidthOpt = typer.Option(
    None, "--knee-width", help="Plug-in-Gait: knee width of both sides, m (overrides PROCESSING LKneeWidth/RKneeWidth)."
)
HipCentreOpt = typer.Option(
    "protocol",
    "--hip-centre",
    help="protocol: the protocol's hip rule (Harrington 2007 for ior, Davis 1991 for plug-in-gait); "
    "harrington: Harrington for every protocol (the most accurate against imaging, Sangeux 2014).",
)
AnkleWidthOpt = typer.Option(
    None,
    "--ankle-width",
    help="Plug-in-Gait: ankle width of both sides, m (overrides PROCESSING LAnkleWidth/RAnkleWidth).",
)

SideOpt = typer.Option("right", "--side", help="Limb to analyse: right or left.")
MaxGapOpt = typer.Option(
    DEFAULT_MAX_GAP_FRAMES,
    "--max-gap",
    help="Longest gap in a marker, in frames, filled by cubic splines; "
    "a longer one stops the trial, naming the marker and frames.",
)
GrfFilterOpt = typer.Option(
    "consistent",
    "--grf-filter",
    help="How the ground reaction is low-passed, as a wrench, each contact on its own: consistent (default: "
    "through the same low-passes as the accelerations, Bisseling & Hof 2006; removes the heel-strike artefact, "
    "docs/impact_artefact.md), kinetics (one low-pass at METHOD.md's 10 Hz), paper (10 Hz on C3D plates, the "
    "authors' toolbox files as they ship: the preset moissenet2017) or none (as read).",
)
BothSidesOpt = typer.Option(
    "right",
    "--side",
    help="Limb to analyse: right, left, or both (one analysis per limb, in DIR/right and DIR/left; "
    "in a batch, OUT/<trial>_right and OUT/<trial>_left).",
)
StaticOpt = typer.Option(
    None, "--static", help="Static trial (.c3d or .trc) for segment parameters and marker coordinates."
)
AnkleOpt = typer.Option("parallel", "--ankle", help="Ankle model: parallel (the paper's) or universal.")
AlignOpt = typer.Option(
    "none",
    "--joint-alignment",
    help="none: METHOD.md's knee constants in the marker-built shank frame, as the method states them; "
    "estimated: in a shank frame aligned with the thigh's at the reference pose "
    "(removes the tibial torsion of the marker-built frame).",
)

AnklePointsOpt = typer.Option(
    "auto",
    "--ankle-points",
    help="auto (default): the ankle mechanism on the ankle centre of the geometry in use "
    "(tlem_talocrural for tlem2, authors_offset for delp1990), so that the muscles turn the foot about the joint's "
    "centre; method: METHOD.md's ankle points, from the mid-malleoli (the paper's; --preset moissenet2017); "
    "authors_offset: every ankle point shifted to Delp's talus origin scaled to the shank "
    "(the authors' toolbox ankle centre, ≈ 26.6 mm distal for Delp's shank); "
    "tlem_talocrural: the mechanism translated so that its sphere centre is TLEM 2.0's talocrural centre "
    "registered on the subject.",
)

PatellofemoralOpt = typer.Option(
    "method",
    "--patellofemoral",
    help="method: METHOD.md's patellofemoral mechanism (Sancisi & Parenti-Castelli 2011); tlem2: the mechanism "
    "re-derived on TLEM 2.0's patella and patellar ligament registered on the subject, the hinge point fitted to "
    "keep METHOD.md's patellar path (docs/patellofemoral_tlem2.md); tlem2_a6: the same with the hinge at TLEM 2.0's "
    "own patellofemoral centre (the patella then turns faster than the tibia).",
)


KneeContactOpt = typer.Option(
    None,
    "--knee-contact-points",
    help="JSON file of subject-specific tibiofemoral contact points and condyle centres (mm, METHOD.md §3 SCS; "
    "e.g. a known implant); default METHOD.md's generic points.",
)


PresetOpt = typer.Option(
    None,
    "--preset",
    help="Start from a named set of settings: moissenet2017 (the paper as METHOD.md specifies it: METHOD.md's ankle "
    "points, the sum of squared line forces, its filters, contributions in N and N·m). Options given on the "
    "command line override it.",
)
ConfigOpt = typer.Option(
    None,
    "--config",
    help="Settings file (TOML, as every analysis writes to DIR/settings.toml): start from it; options given on "
    "the command line override it. analyse --config DIR/settings.toml replays that run.",
)

GeometryOpt = typer.Option("tlem2", "--model", help="Muscle geometry: tlem2 (the paper's structure) or delp1990.")
SolverOpt = typer.Option(
    "batched",
    "--solver",
    help="QP solver: batched (all frames at once; unverified frames to daqp), "
    "daqp, quadprog, proxsuite, clarabel or slsqp.",
)
OutOpt = typer.Option(..., "--out", help="Output folder (results.nc, summary.json).")
ReactionWeightOpt = typer.Option(
    1e-2,
    "--reaction-weight",
    help="Contributions (METHOD.md §7): weight of the ground-reaction columns in the weighted pseudo-inverse "
    "(the inertial columns have 1); the paper's 1e-2.",
)
ReactionColumnsOpt = typer.Option(
    "all",
    "--reaction-columns",
    help="all: the six reaction columns get --reaction-weight (the paper); all_but_free_moment: the moment about "
    "the vertical through the CoP keeps weight 1; all_but_sixth: the metric's sixth coordinate keeps 1 (the "
    "authors' later code).",
)
ContributionMetricOpt = typer.Option(
    "subject_length",
    "--contribution-metric",
    help="Contributions (METHOD.md §7): the norm of the shares. subject_length (default: moments over the "
    "subject's segment lengths, independent of the unit of length), gyration_radius, gauss (Gauss's least "
    "constraint), authors_bstar (the authors' B* coordinates), newton_metre (N and N·m as equals, the paper as "
    "written). docs/contribution_metric.md.",
)
MuscleCostOpt = typer.Option(
    "muscle",
    "--muscle-cost",
    help="Muscle term of the static optimisation's cost: muscle (default: Σ f²/share, a muscle's cost independent "
    "of the number of lines it is drawn with), lines (the paper's: Σ f² over the lines of action; --preset "
    "moissenet2017), activation2 or activation3 "
    "(Σ share·(f/Fmax)² or ³, Fmax from TLEM 2.0's PCSA × --specific-tension or Delp's forces). "
    "docs/muscle_cost.md.",
)
SpecificTensionOpt = typer.Option(
    60.0,
    "--specific-tension",
    help="Maximal isometric stress, N/cm², that turns TLEM 2.0's PCSA into maximal forces for the muscle, "
    "activation2 and activation3 costs (60: Rajagopal et al. 2016).",
)
