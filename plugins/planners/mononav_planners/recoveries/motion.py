"""What the recoveries share: the exact path of hover setpoints, and a clearance check along it.

A hover setpoint holds body velocity (vx, vy) and yaw rate w for its duration; from heading
psi0 its displacement in the world is R(psi0) @ [vx sin(wT) + vy (cos(wT) - 1),
vx (1 - cos(wT)) + vy sin(wT)] / w (the straight-line limit when w = 0). Recoveries fly either
pure yaw (no displacement) or pure translation (w = 0), so their paths are exact polylines.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from mononav_core.interfaces import MapBackend, SetpointLimits
from mononav_core.types import Plan, Setpoint, VehicleState


def setpoint_path(state: VehicleState, setpoints: Sequence[Setpoint]) -> np.ndarray:
    """(len(setpoints) + 1, 3) world positions at the start and after each setpoint (z: each
    setpoint's height, reached at its end as the hover commander does)."""
    p = np.array(state.position_m, dtype=np.float64)
    psi = state.yaw_rad
    out = [p.copy()]
    for sp in setpoints:
        T, w = sp.duration_s, sp.yaw_rate_rad_s
        if abs(w * T) < 1e-12:
            dx, dy = sp.vx_m_s * T, sp.vy_m_s * T
        else:
            s, c = math.sin(w * T), math.cos(w * T)
            dx = (sp.vx_m_s * s + sp.vy_m_s * (c - 1.0)) / w
            dy = (sp.vx_m_s * (1.0 - c) + sp.vy_m_s * s) / w
        cp, sp_ = math.cos(psi), math.sin(psi)
        p = p + np.array([cp * dx - sp_ * dy, sp_ * dx + cp * dy, 0.0])
        p[2] = sp.height_m
        psi += w * T
        out.append(p.copy())
    return np.array(out)


def within_limits(limits: SetpointLimits, speed_m_s: float, step_s: float) -> tuple[float, float]:
    """(speed, longest setpoint duration) no larger than the vehicle's ``limits`` allow."""
    return min(speed_m_s, limits.max_speed_m_s), min(step_s, limits.max_duration_s)


def held_height(state: VehicleState, limits: SetpointLimits) -> float:
    """The height a recovery holds: the state's, inside the vehicle's height limits."""
    return float(min(max(state.height_m, limits.min_height_m), limits.max_height_m))


def check_spacing_m(map: MapBackend) -> float:
    """Spacing of the clearance samples along a checked segment: half a cell, at most 2 cm."""
    return min(0.02, 0.5 * float(map.voxel_size_m))


def translation_setpoints(state: VehicleState, waypoints_world_m: np.ndarray, speed_m_s: float,
                          step_s: float) -> tuple[Setpoint, ...]:
    """Setpoints that fly the polyline ``waypoints_world_m`` (first point: the start) by body
    translation at constant heading (w = 0), at most ``speed_m_s``, in steps of ``step_s``."""
    psi = state.yaw_rad
    c, s = math.cos(psi), math.sin(psi)
    out = []
    for a, b in zip(waypoints_world_m[:-1], waypoints_world_m[1:]):
        d = b[:2] - a[:2]
        length = float(np.hypot(*d))
        if length < 1e-9:
            continue
        n = max(1, int(math.ceil(length / (speed_m_s * step_s) - 1e-9)))
        dt = length / (n * speed_m_s)  # <= step_s; speed exactly speed_m_s
        v_world = d / (n * dt)
        vx, vy = c * v_world[0] + s * v_world[1], -s * v_world[0] + c * v_world[1]
        out += [Setpoint(float(vx), float(vy), 0.0, float(b[2]), float(dt))] * n
    return tuple(out)


def first_violation(map: MapBackend, path_world_m: np.ndarray, need_m: float) -> int | None:
    """Index of the first vertex of ``path_world_m`` whose segment from the previous vertex comes
    closer than ``need_m`` to an occupied cell (0: the start itself); None when all is clear."""
    spacing = check_spacing_m(map)
    if len(path_world_m) == 1 or np.allclose(path_world_m, path_world_m[0]):
        return 0 if float(map.clearance(path_world_m[:1])[0]) < need_m else None
    dense, owner = [path_world_m[:1]], [np.zeros(1, dtype=np.int64)]
    for i, (a, b) in enumerate(zip(path_world_m[:-1], path_world_m[1:]), start=1):
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / spacing)))
        t = np.arange(1, n + 1)[:, None] / n
        dense.append(a + t * (b - a))
        owner.append(np.full(n, i, dtype=np.int64))
    dense, owner = np.concatenate(dense), np.concatenate(owner)
    bad = np.flatnonzero(np.asarray(map.clearance(dense), dtype=np.float64) < need_m)
    return int(owner[bad[0]]) if len(bad) else None


def recovery_plan(state: VehicleState, setpoints: Sequence[Setpoint], name: str, **info) -> Plan:
    """A Plan whose path is exactly what ``setpoints`` fly from ``state``."""
    setpoints = tuple(setpoints)
    return Plan(setpoints=setpoints, path_world_m=setpoint_path(state, setpoints), info={"recovery": name, **info})
