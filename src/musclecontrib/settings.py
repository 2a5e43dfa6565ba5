"""Settings of a whole analysis: every stage's settings in one frozen, JSON-ready value.

Recorded in every result (``results.nc`` attributes, ``summary.json``), rebuilt by the
batch from its ``to_dict()``. It composes the stages' own settings, so it sits above
them (:mod:`musclecontrib.contributions` included) and below the pipeline.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from musclecontrib.contributions import ContributionSettings
from musclecontrib.model.joints import resolve_ankle_points
from musclecontrib.optimisation import OptimisationSettings
from musclecontrib.stage_data import KinematicsSettings

__all__ = ["AnalysisSettings"]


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
    """

    kinematics: KinematicsSettings = field(default_factory=KinematicsSettings)
    optimisation: OptimisationSettings = field(default_factory=OptimisationSettings)
    geometry: str = "tlem2"
    contributions: ContributionSettings = field(default_factory=ContributionSettings)
    emg_mapping: str | None = None

    def __post_init__(self) -> None:
        # ``ankle_points="auto"``: the mechanism on the ankle centre of this geometry,
        # recorded as the placement it resolves to.
        chosen = resolve_ankle_points(self.kinematics.ankle_points, self.geometry)
        if chosen != self.kinematics.ankle_points:
            object.__setattr__(self, "kinematics", replace(self.kinematics, ankle_points=chosen))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return {
            "kinematics": self.kinematics.to_dict(),
            "optimisation": self.optimisation.to_dict(),
            "geometry": self.geometry,
            "contributions": self.contributions.to_dict(),
            "emg_mapping": self.emg_mapping,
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
        )
