"""What the step cycle records (:class:`StepRecord`) and how it ends an episode (:class:`EpisodeEnd`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..collision_monitor import MonitorDecision
from ..outcomes import Outcome
from ..types import Setpoint, StepEvents, StopCode, VehicleState

__all__ = ["StepRecord", "EpisodeEnd", "MonitorStop"]


@dataclass(frozen=True)
class StepRecord:
    """One flown setpoint (``phase`` "flight", "recovery" or "hold"), or the safe ending's
    "hover" / "land" (then ``setpoint`` is the hold that was commanded and ``step`` the last
    flown step's number)."""

    step: int
    time_s: float
    state: VehicleState
    true_state: Optional[VehicleState]
    setpoint: Setpoint
    replan: int
    events: StepEvents
    phase: str = "flight"
    monitor: Optional[MonitorDecision] = None  # the collision monitor's intervention (None: none)


class EpisodeEnd(Exception):
    """Raised inside the step cycle to end the episode with an outcome (not an error)."""

    def __init__(self, outcome: Outcome, reason: str, code: Optional[StopCode] = None,
                 collision_point: Optional[np.ndarray] = None) -> None:
        super().__init__(reason)
        self.outcome, self.reason, self.code, self.collision_point = outcome, reason, code, collision_point


class MonitorStop(Exception):
    """The collision monitor stopped a setpoint: the loop hovers, then replans or asks the recoveries."""

    def __init__(self, decision: MonitorDecision) -> None:
        super().__init__(decision.reason)
        self.decision = decision
