"""Recoveries at assembly and in the loop (issue 25 item 3): their ``requires`` checked against
what the vehicle, map, planner and depth estimator provide (one ConfigError line naming the
recovery and what is missing, before anything flies), and the vehicle's setpoint limits in
every request."""

from __future__ import annotations

import numpy as np
import pytest

from core_helpers import write_toy_config
from mononav_core.config import load_config
from mononav_core.errors import ConfigError
from mononav_core.interfaces import Recovery, SetpointLimits
from mononav_core.runner import execute_run
from mononav_core.types import Plan, Setpoint

PLANNER_STOPS_AHEAD = {"lookahead_m": 3.0, "min_clearance_m": 0.5}
RUN = {"goal_m": [20, 0, 0.5], "max_time_s": 60}


class NeedsLabels(Recovery):
    requires = frozenset({"semantic_labels"})

    def attempt(self, request):
        return None


class Recording(Recovery):
    """Records each request's limits; yaws in place once per spell, within them."""

    seen: list = []

    def attempt(self, request):
        Recording.seen.append(request.setpoint_limits)
        if request.attempt > 0:
            return None
        lim, s = request.setpoint_limits, request.state
        sp = Setpoint(0.0, 0.0, lim.max_yaw_rate_rad_s, s.height_m, lim.max_duration_s)
        return Plan((sp, sp), np.stack([s.position_m, s.position_m]))


def fly(tmp_path, registry, **sections):
    cfg = load_config(write_toy_config(tmp_path, **sections), registry)
    return execute_run(cfg, registry, tmp_path / "run")


def test_a_recovery_requiring_what_nothing_provides_is_one_config_error_line(tmp_path, registry):
    registry.register("recoveries", "needs-labels", NeedsLabels)
    with pytest.raises(ConfigError) as err:
        fly(tmp_path, registry, recoveries=[{"type": "yaw-scan"}, {"type": "needs-labels"}])
    line = str(err.value)
    assert "\n" not in line
    assert "recoveries[1] (needs-labels): recovery requires 'semantic_labels'" in line, line
    assert "the vehicle (toy-corridor), the map (toy-points), the planner (toy-straight)" in line, line
    assert not (tmp_path / "run").exists(), "refused before the run folder is made"


def test_a_recovery_requirement_the_map_provides_is_accepted(tmp_path, registry):
    registry.register("recoveries", "needs-labels", NeedsLabels)
    base = registry.load("maps", "toy-points")
    registry.register("maps", "labelled-points", type("Labelled", (base,), {"provides": frozenset({"semantic_labels"})}))
    summary, _ = fly(tmp_path, registry, map={"type": "labelled-points"}, planner=PLANNER_STOPS_AHEAD, run=RUN,
                     recoveries=[{"type": "needs-labels"}])
    assert summary["outcome"] == "stopped" and summary["stop_code"] == "recoveries_exhausted"


def test_every_request_carries_the_vehicles_setpoint_limits(tmp_path, registry):
    tight = SetpointLimits(max_speed_m_s=0.7, max_yaw_rate_rad_s=0.4, min_height_m=0.2, max_height_m=2.0,
                           max_duration_s=0.3)
    base = registry.load("vehicles", "toy-corridor")
    registry.register("vehicles", "tight-corridor", type("Tight", (base,), {"setpoint_limits": property(lambda self: tight)}))
    registry.register("recoveries", "recording", Recording)
    Recording.seen = []
    summary, _ = fly(tmp_path, registry, vehicle={"type": "tight-corridor"}, planner=PLANNER_STOPS_AHEAD, run=RUN,
                     recoveries=[{"type": "recording"}])
    assert Recording.seen and all(lim == tight for lim in Recording.seen)
    # Planned at the limits, flown: the episode ends on the recoveries, not as an error.
    assert summary["outcome"] == "stopped" and summary["recoveries"] == {"recording": 1}, summary["reason"]
