"""One scenario run as the report reads it: the `Run` record and what its labels mean.

The runner fills a `Run`; the report, the figures, the evidence metrics, the notices and
the people check read it. It lives apart from all of them so that none imports the
runner (or another reader) for it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from contracts import DecisionLabel
from services.settings import Settings
from shared.sim.scenario import Scenario

__all__ = ["APPROVED_LABELS", "NO_DECISION", "SAFE_BELOW", "WARNING_BELOW", "Run"]

#: Risk thresholds of the internal safety state: SAFE < 0.4 ≤ WARNING < 0.7 ≤ UNSAFE.
SAFE_BELOW = 0.4
WARNING_BELOW = 0.7

#: Labels that move the robot (approved when σ = SAFE).
APPROVED_LABELS = frozenset(label.value for label in DecisionLabel if label.moves)
NO_DECISION = "NO_DECISION"


@dataclass
class Run:
    """Everything a report needs from one scenario run."""

    scenario: Scenario
    settings: Settings
    records: list[dict[str, Any]] = field(default_factory=list)
    scenes: list[dict[str, Any]] = field(default_factory=list)
    interpretations: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    sim_events: list[dict[str, Any]] = field(default_factory=list)
    goal_reached: dict[str, float | None] = field(default_factory=dict)
    frames: list[tuple[float, bytes, dict[str, Any]]] = field(default_factory=list)
    counters: dict[str, dict[str, int]] = field(default_factory=dict)
    trajectories: dict[str, list[tuple[float, float, float, float]]] = field(default_factory=dict)
    #: Full-horizon soundness (shared.sim.soundness.summarise) and its per-command rows.
    horizon: dict[str, Any] = field(default_factory=dict)
    horizon_rows: list[dict[str, Any]] = field(default_factory=list)
    #: Team-mate tube soundness (shared.sim.committed.summarise_committed) and its rows.
    committed: dict[str, Any] = field(default_factory=dict)
    committed_rows: list[dict[str, Any]] = field(default_factory=list)
    #: Stall (deadlock / livelock) detection threshold of the report, s.
    stall_after_s: float = 5.0
    #: Ground truth of the people per recorded cycle: (t, [(name, x, y, present)]), for
    #: the people-prediction check (shared.sim.people_check).
    people: list[tuple[float, list[tuple[str, float, float, bool]]]] = field(default_factory=list)
    #: The people against the band sets the reach gate verified against
    #: (shared.sim.people_bands.people_band_soundness).
    people_bands: dict[str, Any] = field(default_factory=dict)
