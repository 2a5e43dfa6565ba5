"""Settings of a whole analysis: every stage's settings in one frozen, JSON-ready value.

Recorded in every result (``results.nc`` attributes, ``summary.json``), rebuilt by the
batch from its ``to_dict()``. It composes the stages' own settings, so it sits above
them (:mod:`musclecontrib.contributions` included) and below the pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, cast

from musclecontrib.contributions import ContributionSettings
from musclecontrib.model.joints import resolve_ankle_points
from musclecontrib.optimisation import PAPER_FORCE_WEIGHTS, PAPER_NONNEGATIVE_FORCES, OptimisationSettings
from musclecontrib.stage_data import KinematicsSettings

if TYPE_CHECKING:
    from musclecontrib.model.joints import AnklePoints

__all__ = ["PRESETS", "AnalysisSettings", "preset_settings"]

#: Named presets (``--preset NAME``): every setting of a publication's analysis that
#: differs, or may come to differ, from the package's defaults, as ``{stage: {field:
#: value}}`` over :meth:`AnalysisSettings.to_dict`. ``moissenet2017`` is the paper as
#: METHOD.md specifies it: METHOD.md §3's ankle points and patellofemoral mechanism,
#: §6's cost (Σ f² over the lines of action, the paper's joint weights), §4/§8's filters
#: (markers 6 Hz, kinetics 10 Hz, Q̇ and Q̈ 5 Hz as the authors; the authors' toolbox
#: files as they ship them) and §7's contributions with N and N·m added as equals
#: (weight 1e-2 on the six reaction columns).
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "moissenet2017": {
        "kinematics": {
            "ankle": "parallel",
            "ankle_points": "method",
            "patellofemoral": "method",
            "joint_alignment": "none",
            "knee_contact_points": None,
            "marker_cutoff_hz": 6.0,
            "kinetics_cutoff_hz": 10.0,
            "derivative_cutoff_hz": 5.0,
            "grf_filter": "paper",
        },
        "optimisation": {
            "muscle_cost": "lines",
            "muscle_weight": 1.0,
            "force_weights": dict(PAPER_FORCE_WEIGHTS),
            "nonnegative_forces": PAPER_NONNEGATIVE_FORCES,
        },
        "contributions": {"metric": "newton_metre", "reaction_weight": 1e-2, "reaction_columns": "all"},
        "geometry": {"geometry": "tlem2"},
    },
}


@dataclass(frozen=True)
class AnalysisSettings:
    """Settings of a whole analysis (recorded in every result).

    Attributes
    ----------
    kinematics
        Preprocessing and kinematics settings (``ankle_points="auto"`` is resolved here
        for ``geometry``: ``tlem_talocrural`` for TLEM 2.0, ``authors_offset`` for Delp
        1990).
    optimisation
        Static optimisation settings (the paper's weights and bounds by default).
    geometry
        Muscle geometry: ``"tlem2"`` (default; the paper's muscle structure) or
        ``"delp1990"``.
    contributions
        Weights of the contributions' pseudo-inverse (METHOD.md §7; the paper's by
        default).
    emg_mapping
        JSON file mapping EMG channel labels to model muscles for the EMG concordance
        (:func:`musclecontrib.analysis.load_emg_mapping`); None: the packaged table.
    preset
        The :data:`PRESETS` entry these settings started from (recorded; the settings
        themselves are complete), None for the defaults.
    """

    kinematics: KinematicsSettings = field(default_factory=KinematicsSettings)
    optimisation: OptimisationSettings = field(default_factory=OptimisationSettings)
    geometry: str = "tlem2"
    contributions: ContributionSettings = field(default_factory=ContributionSettings)
    emg_mapping: str | None = None
    preset: str | None = None

    def __post_init__(self) -> None:
        if self.preset is not None and self.preset not in PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}; known: {', '.join(PRESETS)}")
        # ``ankle_points="auto"``: the mechanism on the ankle centre of this geometry,
        # recorded as the placement it resolves to.
        # resolve_ankle_points gives one of ANKLE_POINTS (typed as a str): cast to the setting's literal type.
        chosen: str = resolve_ankle_points(self.kinematics.ankle_points, self.geometry)
        if chosen != self.kinematics.ankle_points:
            object.__setattr__(self, "kinematics", replace(self.kinematics, ankle_points=cast("AnklePoints", chosen)))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return {
            "kinematics": self.kinematics.to_dict(),
            "optimisation": self.optimisation.to_dict(),
            "geometry": self.geometry,
            "contributions": self.contributions.to_dict(),
            "emg_mapping": self.emg_mapping,
            "preset": self.preset,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> AnalysisSettings:
        """The settings from their :meth:`to_dict` (e.g. read back from JSON)."""
        optimisation = dict(data.get("optimisation", {}))
        if "nonnegative_forces" in optimisation:
            optimisation["nonnegative_forces"] = tuple(optimisation["nonnegative_forces"])
        return cls(
            kinematics=KinematicsSettings(**data.get("kinematics", {})),
            optimisation=OptimisationSettings(**optimisation),
            geometry=data.get("geometry", "tlem2"),
            contributions=ContributionSettings(**data.get("contributions", {})),
            emg_mapping=data.get("emg_mapping"),
            preset=data.get("preset"),
        )


def preset_settings(name: str, **overrides: dict[str, Any]) -> AnalysisSettings:
    """The settings of preset ``name`` (:data:`PRESETS`), the package's defaults for
    what it does not set, with ``overrides`` (``{stage: {field: value}}``, e.g.
    ``kinematics={"side": "left"}``) on top.

    Raises
    ------
    ValueError
        Unknown preset or stage.
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}")
    data = AnalysisSettings().to_dict()
    for source in (PRESETS[name], overrides):
        for stage, values in source.items():
            if stage == "geometry":
                data["geometry"] = values["geometry"] if isinstance(values, dict) else values
                continue
            if stage not in ("kinematics", "optimisation", "contributions"):
                raise ValueError(f"preset {name}: unknown stage {stage!r}")
            data[stage] = dict(data[stage]) | dict(values)
    data["preset"] = name
    return AnalysisSettings.from_dict(data)
