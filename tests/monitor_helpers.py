"""The collision monitor's test double and episode configs (tests/test_collision_monitor*.py).

``IntoWallsPlanner`` is a planner written to crash: it ignores the map and flies straight ahead
at a constant speed (optionally turning), forever. Registered in process as ``into-walls``.
Episodes fly the simulator with a small pinhole camera (80x60, the 62 degree view of the
default config), the oracle depth with its ZoeDepth error profile, and a TSDF map, in worlds cut
short so that a wall stands a few metres ahead of the start.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from mononav_core.geometry import transform_points
from mononav_core.interfaces import Params, Planner
from mononav_core.types import Plan, Setpoint

PINHOLE_80 = {"model": "pinhole", "width": 80, "height": 60, "fx": 66.6, "fy": 66.6, "cx": 39.5, "cy": 29.5}

# Short worlds: the first wall straight ahead of the start is 2-4 m away in each family.
SHORT_WORLDS = {
    "straight-hallway": {"length_m": 4.0},
    "t-intersection": {"length_m": 2.0},
    "left-turn": {"length_m": 2.0},
    "right-turn": {"length_m": 2.0},
    "curved-hallway": {"curve_radius_m": 2.0},
    "open-hall-columns": {"hall_size_m": [5.0, 6.0], "columns": 4},
    "dead-end": {"length_m": 4.0},
}


class IntoWallsParams(Params):
    speed_m_s: float = Field(0.5, gt=0)
    yaw_rate_rad_s: float = Field(0.0, description="Turn while flying (0: straight).")
    setpoint_s: float = Field(0.1, gt=0)
    setpoints: int = Field(10, ge=1)


class IntoWallsPlanner(Planner):
    """Straight ahead (or along a constant arc) whatever the map says: a planner that checks nothing."""

    Params = IntoWallsParams

    def _plan(self, state) -> Plan:
        p = self.params
        sp = Setpoint(p.speed_m_s, 0.0, p.yaw_rate_rad_s, state.height_m, p.setpoint_s)
        t = np.arange(p.setpoints + 1) * p.setpoint_s
        w = p.yaw_rate_rad_s
        if abs(w) < 1e-9:
            xy = np.stack([p.speed_m_s * t, 0 * t], 1)
        else:
            xy = np.stack([p.speed_m_s * np.sin(w * t) / w, p.speed_m_s * (1 - np.cos(w * t)) / w], 1)
        path = transform_points(state.T_world_body, np.column_stack([xy, np.zeros(len(t))]))
        return Plan((sp,) * p.setpoints, path)

    def straight_plan(self, state):
        return self._plan(state)

    # What the loop's ``admissible`` said, per plan it was passed to (the fresh plans after a
    # monitor stop): (its verdict on this planner's setpoint, on a yaw in place). Class-level so
    # that a test reads it after the run; tests clear it first.
    told: list[tuple[bool, bool]] = []

    def plan(self, state, goal, map, deadline=None, admissible=None):
        plan = self._plan(state)
        if admissible is not None:
            yaw = Setpoint(0.0, 0.0, 0.5, state.height_m, plan.setpoints[0].duration_s)
            IntoWallsPlanner.told.append((bool(admissible(plan.setpoints[0])), bool(admissible(yaw))))
        return plan


def register(registry) -> None:
    registry.register("planners", "into-walls", IntoWallsPlanner)


def wall_episode(family: str, monitor=True, seed: int = 0, drift: bool = True, artifacts: bool = True,
                 max_time_s: float = 30.0, planner=None, recoveries=(), world=None, **run) -> dict:
    """A config: the into-walls planner in a short world of ``family``; ``drift`` multiplies the
    simulator's odometry drift (scale error, gyro bias) by 5, ``artifacts`` turns on the analog
    video-link artifacts (blobs, overexposure, line glitches)."""
    vehicle = {
        "type": "sim",
        "world": {"family": family, **SHORT_WORLDS.get(family, {}), **(world or {})},
        "camera": {"intrinsics": PINHOLE_80, "render_scale": 1.0},
    }
    if drift:
        vehicle["odometry"] = {"velocity_scale_error_std": 0.15, "yaw_rate_bias_std_deg_s": 0.5}
    if artifacts:
        vehicle["camera"]["artifacts"] = {"blobs_per_frame": 1.0, "overexposure_probability": 0.1,
                                          "line_glitch_probability": 0.1}
    return {
        "seed": seed,
        "vehicle": vehicle,
        "depth": {"type": "oracle", "noise": "zoedepth", "input_camera": PINHOLE_80},
        "map": {"type": "tsdf"},
        "planner": planner or {"type": "into-walls"},
        "recoveries": list(recoveries),
        "retarget": {"camera": "auto"},
        "run": {"goal_m": None, "warm_start_plans": 0, "max_time_s": max_time_s,
                "collision_monitor": monitor, **run},
        "output": {"dir": "runs"},
    }
