"""Playing a recording through the run machinery: :class:`PlaybackRun`.

A live episode and a replay share everything but their step cycle: the same assembly, frame
pipeline, plugin calls (failures name plugin and frame), hooks, ending and typed summary. A
playback run is a :class:`~mononav_core.loop.Run` composed with :class:`PlaybackNavigation`: it
plans at every recorded frame (with ``plan_every_frame``) over the map it fuses (or a map it is
given), records a Stop as an answer rather than an ending, and ends with the recording.
``replay`` and ``reconstruct``-style map rebuilding are hook plugins on top of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from .episode.records import EpisodeEnd
from .interfaces import MapBackend
from .loop import Run
from .outcomes import Outcome
from .types import Setpoint, StopCode

if TYPE_CHECKING:
    import pluggy

    from .assembly import Components
    from .config import RunConfig
    from .signals import SignalGuard


__all__ = ["PlaybackRun", "PlaybackNavigation", "IGNORED_SETPOINT"]

# What a playback vehicle is "flown" between frames: it ignores commands and steps to the next
# recorded frame. A positive duration keeps it a valid setpoint for the loop's guard.
IGNORED_SETPOINT = Setpoint(0.0, 0.0, 0.0, 0.0, 1e-3)


class PlaybackNavigation:
    """The step cycle of a playback: sense (fusing with ``fuse``), plan at every recorded frame
    (with ``plan_every_frame``; ``plans`` / ``stops`` count the answers), step to the next frame."""

    def __init__(self, plan_every_frame: bool = True, fuse: bool = True) -> None:
        self.plan_every_frame, self.fuse = plan_every_frame, fuse
        self.plans = self.stops = 0

    def navigate(self, run: Run) -> None:
        vehicle = run.components.vehicle
        while True:
            state, now, frame = run.sense(fuse=self.fuse)
            run.check_stop_request()
            if vehicle.finished():
                raise EpisodeEnd(Outcome.STOPPED, "end of recording", StopCode.END_OF_RECORDING)
            run.check_estimate(state, now)  # a recorded pose jump stops the playback (frozen odometry: not watched)
            if frame is not None and self.plan_every_frame:
                result = run.plan(state, 0)
                if hasattr(result, "setpoints"):
                    self.plans += 1
                else:
                    self.stops += 1
            run.fly(IGNORED_SETPOINT, state, "playback")


class PlaybackRun(Run):
    """A run over a playback vehicle (``vehicle.commands_ignored``), composed with :class:`PlaybackNavigation`.

    ``plan_every_frame``: ask the planner at every recorded frame (replay) or never (rebuilding
    a map). ``fuse``: fuse frames into the map (False: plan over ``plan_map`` as it is).
    ``plan_map``: plan over this map instead of the components' (a saved, finished map).
    ``goal_world_m``: the goal to plan toward, instead of the config's.
    """

    navigation: PlaybackNavigation  # what __init__ composes the run with

    def __init__(self, config: RunConfig, components: Components, plugin_manager: pluggy.PluginManager,
                 output_dir: Optional[Path] = None, *,
                 plan_every_frame: bool = True, fuse: bool = True, plan_map: Optional[MapBackend[Any]] = None,
                 goal_world_m: Optional[np.ndarray] = None, signals: Optional[SignalGuard] = None) -> None:
        if not components.vehicle.commands_ignored:
            raise ValueError(f"vehicle {components.names.get('vehicle')!r} is not a playback vehicle")
        if plan_map is not None:
            components.map = plan_map
        super().__init__(config, components, plugin_manager, output_dir, signals=signals,
                         navigation=PlaybackNavigation(plan_every_frame, fuse), goal_world_m=goal_world_m)

    @property
    def plans(self) -> int:
        return self.navigation.plans

    @property
    def stops(self) -> int:
        return self.navigation.stops
