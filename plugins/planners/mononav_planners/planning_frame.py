"""The level planning frame shared by the planners: goal checks and body -> world placement.

Planners plan for a level vehicle: only the state's position and heading (yaw) matter, roll and
pitch of the estimate are ignored, so a body-frame plan is placed in the world by a rotation
about world z and a translation.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from mononav_core.types import VehicleState


def checked_goal(goal_world_m) -> Optional[np.ndarray]:
    """The goal as a (3,) float array, None for exploration; ValueError when it is not 3 finite numbers."""
    if goal_world_m is None:
        return None
    goal = np.asarray(goal_world_m, dtype=np.float64)
    if goal.shape != (3,) or not np.all(np.isfinite(goal)):
        raise ValueError(f"goal_world_m must be three finite numbers [x, y, z] in metres, got {np.asarray(goal_world_m).tolist()!r}")
    return goal


def checked_state(state: VehicleState) -> VehicleState:
    """The state, or ValueError when its pose is not finite (a planner cannot place a plan there)."""
    T = np.asarray(state.T_world_body, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("state.T_world_body must be a finite 4x4 transform")
    return state


def level_rotation(yaw_rad: float) -> np.ndarray:
    """2x2 rotation of the body xy plane into the world xy plane."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])


def place_in_world(points_body_m: np.ndarray, state: VehicleState, height_profile_m: np.ndarray) -> np.ndarray:
    """Rigidly place body-frame points (..., M, 3) at the state pose; z from ``height_profile_m`` (M,)."""
    R = level_rotation(state.yaw_rad)
    out = np.empty(points_body_m.shape, dtype=np.float64)
    out[..., :2] = points_body_m[..., :2] @ R.T + state.position_m[:2]
    out[..., 2] = height_profile_m
    return out
