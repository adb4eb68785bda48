"""``primitives``: the MonoNav motion-primitive planner (Simon & Majumdar 2023, eq. 2).

The library is generated once in the body frame (see :mod:`primitive_library`); each replan
only places it at the state pose (one rigid transform), asks the map for the clearance of every
checked point in ONE batched call, and applies eq. (2) (see :mod:`primitive_selection`). The
cost is therefore independent of the map size as long as the map's clearance query is.
"""

from __future__ import annotations

import time
from typing import Literal, Optional

import numpy as np
from pydantic import Field, field_validator, model_validator

from mononav_core.interfaces import Context, MapBackend, Params, Planner
from mononav_core.types import Plan, Setpoint, Stop, StopCode, VehicleState

from .planning_frame import checked_goal, checked_state, place_in_world
from .primitive_library import PrimitiveLibrary, build_library
from .primitive_selection import select_primitive

# Presets from the MonoNav paper / original code: the hardware experiments flew 7 primitives
# (T 1.0 s, V 0.5 m/s, yaw-rate amplitudes in [-0.7, 0.7] rad/s) with 0.5 m clearance; the
# comparison experiments used 11 primitives and 0.2 m. Values not listed keep the field defaults.
PRESETS: dict[str, dict] = {
    "paper-hardware": {
        "duration_s": 1.0,
        "speed_m_s": 0.5,
        "amplitude_count": 7,
        "max_yaw_rate_rad_s": 0.7,
        "min_clearance_m": 0.5,
    },
    "paper-comparison": {
        "duration_s": 1.0,
        "speed_m_s": 0.5,
        "amplitude_count": 11,
        "max_yaw_rate_rad_s": 0.7,
        "min_clearance_m": 0.2,
    },
}


class PrimitivesParams(Params):
    """``planner: {type: primitives, ...}``. A ``preset`` fills every key it names unless the
    config sets that key explicitly."""

    preset: Literal["paper-hardware", "paper-comparison"] = Field(
        "paper-hardware", description="Named parameter set; explicit keys override its values."
    )
    speed_m_s: float = Field(0.5, gt=0, description="Forward speed V of every primitive.")
    max_yaw_rate_rad_s: float = Field(0.7, ge=0, description="Largest yaw-rate amplitude A_max.")
    duration_s: float = Field(1.0, gt=0, description="Duration T of a primitive (the flown part).")
    amplitude_count: int = Field(7, ge=1, description="Odd number of amplitudes evenly spaced in [-A_max, A_max].")
    samples_per_primitive: int = Field(11, ge=2, description="Checked points along the flown part, t = 0 .. T.")
    extension_m: float = Field(1.0, ge=0, description="Straight extension at the final heading: checked, not flown.")
    extension_samples: int = Field(5, ge=0, description="Checked points along the extension.")
    min_clearance_m: float = Field(0.5, ge=0, description="Clearance c every checked point must keep from occupied cells.")
    setpoint_rate_hz: float = Field(10.0, gt=0, le=100, description="Rate of the piecewise-constant setpoint schedule.")
    height_m: Optional[float] = Field(None, gt=0, description="Flight height; null holds the state's height at plan time.")
    collision_check: Literal["sampled", "exact"] = Field(
        "sampled", description="'sampled': clearance of the checked points; 'exact': also fcl capsules along every segment."
    )

    @model_validator(mode="before")
    @classmethod
    def _fill_from_preset(cls, data):
        if not isinstance(data, dict):
            return data
        name = data.get("preset", "paper-hardware")
        preset = PRESETS.get(name) if isinstance(name, str) else None
        if preset is None:
            return data  # the Literal check reports the unknown name
        return {**preset, **data}

    @field_validator("amplitude_count")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 != 1:
            raise ValueError("must be odd so that the straight primitive exists")
        return v

    @model_validator(mode="after")
    def _consistent(self):
        if self.amplitude_count > 1 and self.max_yaw_rate_rad_s <= 0:
            raise ValueError("max_yaw_rate_rad_s must be > 0 when amplitude_count > 1 (the primitives would coincide)")
        if self.extension_m > 0 and self.extension_samples == 0:
            raise ValueError("extension_samples must be >= 1 when extension_m > 0 (the extension would not be checked)")
        return self


class MotionPrimitivePlanner(Planner[PrimitivesParams]):
    """MonoNav's planner: a fixed fan of sinusoidal-yaw-rate primitives, chosen by eq. (2)."""

    Params = PrimitivesParams

    def __init__(self, params: Optional[PrimitivesParams] = None, context: Optional[Context] = None):
        super().__init__(params, context)
        p = self.params
        self.library: PrimitiveLibrary = build_library(
            speed_m_s=p.speed_m_s,
            max_yaw_rate_rad_s=p.max_yaw_rate_rad_s,
            duration_s=p.duration_s,
            amplitude_count=p.amplitude_count,
            samples_per_primitive=p.samples_per_primitive,
            extension_m=p.extension_m,
            extension_samples=p.extension_samples,
            setpoint_rate_hz=p.setpoint_rate_hz,
        )

    @property
    def required_clearance_m(self) -> float:
        return float(self.params.min_clearance_m)

    # -- placement ----------------------------------------------------------------------------
    def _height_profile(self, state: VehicleState) -> tuple[float, np.ndarray]:
        """Target height and the checked z of each point: a linear change over the flown part."""
        lib = self.library
        start_z = state.height_m
        target = start_z if self.params.height_m is None else float(self.params.height_m)
        fraction = np.ones(lib.points_body_m.shape[1])
        fraction[: lib.flown_points] = lib.sample_times_s / lib.duration_s
        return target, start_z + (target - start_z) * fraction

    def _setpoints(self, index: int, height_m: float) -> tuple[Setpoint, ...]:
        lib = self.library
        return tuple(
            Setpoint(lib.speed_m_s, 0.0, float(rate), height_m, float(dt))
            for rate, dt in zip(lib.setpoint_yaw_rates_rad_s[index], lib.setpoint_durations_s)
        )

    def candidates_world_m(self, state: VehicleState) -> np.ndarray:
        """(K, M, 3) the library placed at the state pose."""
        _, z = self._height_profile(state)
        return place_in_world(self.library.points_body_m, state, z)

    # -- Planner ------------------------------------------------------------------------------
    def straight_plan(self, state: VehicleState) -> Plan:
        checked_state(state)
        height, _ = self._height_profile(state)
        k = self.library.straight_index
        paths = self.candidates_world_m(state)
        return Plan(
            setpoints=self._setpoints(k, height),
            path_world_m=paths[k],
            flown_points=self.library.flown_points,
            chosen_index=k,
            info={"amplitude_rad_s": 0.0, "warm_start": True},
        )

    def plan(self, state: VehicleState, goal_world_m: Optional[np.ndarray], map: MapBackend) -> Plan | Stop:
        t0 = time.perf_counter()
        goal = checked_goal(goal_world_m)
        checked_state(state)
        height, _ = self._height_profile(state)
        paths = self.candidates_world_m(state)
        K, M, _ = paths.shape
        clearance = np.asarray(map.clearance(paths.reshape(-1, 3)), dtype=np.float64).reshape(K, M)
        swept = None
        if self.params.collision_check == "exact":
            from .swept_volume import swept_collisions

            swept = swept_collisions(map, paths, self.params.min_clearance_m)
        sel = select_primitive(paths, clearance, self.params.min_clearance_m, self.library.amplitudes_rad_s, goal, swept)
        info = {
            "planning_time_s": time.perf_counter() - t0,
            "collision_check": self.params.collision_check,
            "feasible_count": int(sel.feasible.sum()),
            "min_clearance_m": sel.min_clearance_m.tolist(),
        }
        if sel.index is None:
            c = self.params.min_clearance_m
            # Every primitive starts at the state (t = 0): a start inside the margin rules all out.
            start_clearance = float(clearance[:, 0].min())
            if start_clearance < c:
                why = f"the start is within {c} m of an occupied cell (clearance {start_clearance:.3f} m)"
                return Stop(reason=why, code=StopCode.START_OCCUPIED, candidates=paths, feasible=sel.feasible, info=info)
            why = f"no feasible primitive: all {K} come closer than {c} m to an occupied cell"
            why += f" (largest clearance {float(sel.min_clearance_m.max()):.3f} m)"
            if swept is not None and np.any(sel.min_clearance_m >= c):
                why += "; the exact swept-volume check ruled out the rest"
            return Stop(reason=why, code=StopCode.NO_VALID_PATH, candidates=paths, feasible=sel.feasible, info=info)
        k = sel.index
        info.update(amplitude_rad_s=float(self.library.amplitudes_rad_s[k]), chosen_clearance_m=float(sel.min_clearance_m[k]))
        if sel.goal_distance_m is not None:
            info["goal_distance_m"] = float(sel.goal_distance_m[k])
        return Plan(
            setpoints=self._setpoints(k, height),
            path_world_m=paths[k],
            flown_points=self.library.flown_points,
            candidates=paths,
            feasible=sel.feasible,
            chosen_index=k,
            info=info,
        )
