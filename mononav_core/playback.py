"""Playing a recording through the run machinery: :class:`PlaybackRun`.

A live episode and a replay share everything but their endings: the same assembly, frame
pipeline, plugin calls (failures name plugin and frame), hooks and typed summary. A playback
run plans at every recorded frame (with ``plan_every_frame``) over the map it fuses (or a map
it is given), records a Stop as an answer rather than an ending, and ends with the recording.
``replay`` and ``reconstruct``-style map rebuilding are hook plugins on top of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from .interfaces import MapBackend
from .loop import Run, _EpisodeEnd
from .outcomes import Outcome
from .types import Setpoint, StopCode

__all__ = ["PlaybackRun", "IGNORED_SETPOINT"]

# What a playback vehicle is "flown" between frames: it ignores commands and steps to the next
# recorded frame. A positive duration keeps it a valid setpoint for the loop's guard.
IGNORED_SETPOINT = Setpoint(0.0, 0.0, 0.0, 0.0, 1e-3)


class PlaybackRun(Run):
    """A run over a playback vehicle (``vehicle.commands_ignored``).

    ``plan_every_frame``: ask the planner at every recorded frame (replay) or never (rebuilding
    a map). ``fuse``: fuse frames into the map (False: plan over ``plan_map`` as it is).
    ``plan_map``: plan over this map instead of the components' (a saved, finished map).
    ``goal_world_m``: the goal to plan toward, instead of the config's.
    """

    def __init__(self, config, components, plugin_manager, output_dir: Optional[Path] = None, *,
                 plan_every_frame: bool = True, fuse: bool = True, plan_map: Optional[MapBackend] = None,
                 goal_world_m=None):
        if not components.vehicle.commands_ignored:
            raise ValueError(f"vehicle {components.names.get('vehicle')!r} is not a playback vehicle")
        if plan_map is not None:
            components.map = plan_map
        super().__init__(config, components, plugin_manager, output_dir)
        self.plan_every_frame = plan_every_frame
        self.fuse = fuse
        self._goal_override = None if goal_world_m is None else np.asarray(goal_world_m, dtype=float)
        self.plans = 0
        self.stops = 0

    def _resolve_goal(self):
        return self._goal_override if self._goal_override is not None else super()._resolve_goal()

    def _navigate(self) -> None:
        vehicle = self.components.vehicle
        while True:
            state, _, frame = self._sense(fuse=self.fuse)
            if self._stop_request is not None:
                raise _EpisodeEnd(Outcome.STOPPED, f"stop requested: {self._stop_request}", StopCode.REQUESTED)
            if vehicle.finished():
                raise _EpisodeEnd(Outcome.STOPPED, "end of recording", StopCode.END_OF_RECORDING)
            if frame is not None and self.plan_every_frame:
                result = self._plan(state, 0)
                if hasattr(result, "setpoints"):
                    self.plans += 1
                else:
                    self.stops += 1
            self._fly(IGNORED_SETPOINT, state, "playback")
