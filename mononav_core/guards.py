"""Safety guards of the loop, so that no plugin can forget them.

- :func:`validate_setpoint`: every setpoint is finite, lasts > 0 s and lies within the vehicle's
  declared :class:`~mononav_core.interfaces.SetpointLimits` before it reaches the vehicle.
- :class:`BlindFlightWatch`: stop when the views have shown (almost) no valid depth for K frames
  in a row, or no camera frame arrived for a while.
- :class:`FrozenClockWatch`: stop when the vehicle clock does not advance over N applied setpoints.
- :class:`EstimateWatch`: stop when the pose estimate freezes while motion is commanded, or jumps
  farther than the vehicle can move (``run.estimate_watch``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Optional

import numpy as np
from numpy.typing import ArrayLike

from .types import DepthImage, Setpoint

if TYPE_CHECKING:
    from .interfaces import SetpointLimits

__all__ = ["SetpointRejected", "validate_setpoint", "depth_quality", "BlindFlightWatch", "FrozenClockWatch",
           "EstimateWatch"]


class SetpointRejected(Exception):
    """A setpoint that must not be flown; the message says which field and why."""


def validate_setpoint(setpoint: Setpoint, limits: Optional[SetpointLimits], clamp: bool = False, check_limits: bool = True) -> tuple[Setpoint, bool]:
    """(the setpoint to fly, whether it was clamped). Non-finite values and durations <= 0 are
    always rejected; values outside ``limits`` are clamped when ``clamp`` else rejected.
    ``check_limits`` False (playback vehicles, whose motion ignores commands) checks only finiteness."""
    fields = {"vx_m_s": setpoint.vx_m_s, "vy_m_s": setpoint.vy_m_s, "yaw_rate_rad_s": setpoint.yaw_rate_rad_s,
              "height_m": setpoint.height_m, "duration_s": setpoint.duration_s}
    for key, value in fields.items():
        try:
            finite = math.isfinite(float(value))
        except (TypeError, ValueError):
            raise SetpointRejected(f"{key} is not a number ({value!r})") from None
        if not finite:
            raise SetpointRejected(f"{key} is not finite ({value})")
    if setpoint.duration_s <= 0:
        raise SetpointRejected(f"duration_s must be > 0, got {setpoint.duration_s}")
    if not check_limits or limits is None:
        return setpoint, False
    problems: list[str] = []
    fixed: dict[str, float] = {}
    speed = math.hypot(setpoint.vx_m_s, setpoint.vy_m_s)
    if speed > limits.max_speed_m_s:
        problems.append(f"speed {speed:.3f} m/s > {limits.max_speed_m_s} m/s")
        scale = limits.max_speed_m_s / speed
        fixed.update(vx_m_s=setpoint.vx_m_s * scale, vy_m_s=setpoint.vy_m_s * scale)
    if abs(setpoint.yaw_rate_rad_s) > limits.max_yaw_rate_rad_s:
        problems.append(f"|yaw rate| {abs(setpoint.yaw_rate_rad_s):.3f} rad/s > {limits.max_yaw_rate_rad_s} rad/s")
        fixed["yaw_rate_rad_s"] = math.copysign(limits.max_yaw_rate_rad_s, setpoint.yaw_rate_rad_s)
    if not limits.min_height_m <= setpoint.height_m <= limits.max_height_m:
        problems.append(f"height {setpoint.height_m:.3f} m outside [{limits.min_height_m}, {limits.max_height_m}] m")
        fixed["height_m"] = float(np.clip(setpoint.height_m, limits.min_height_m, limits.max_height_m))
    if setpoint.duration_s > limits.max_duration_s:
        problems.append(f"duration {setpoint.duration_s:.3f} s > {limits.max_duration_s} s")
        fixed["duration_s"] = limits.max_duration_s
    if not problems:
        return setpoint, False
    if not clamp:
        raise SetpointRejected("outside the vehicle's limits: " + "; ".join(problems))
    return replace(setpoint, **fixed), True


def depth_quality(depths: tuple[DepthImage, ...]) -> dict[str, Any]:
    """Per-frame figures: best valid-pixel share over the views, and pixels that were neither a
    depth nor NaN ("no estimate"): +-inf and negative values, which the map ignores."""
    if not depths:
        return {"valid_fraction": 0.0, "inf_pixels": 0, "negative_pixels": 0}
    valid = max(float(np.mean(d.valid)) for d in depths)
    inf = sum(int(np.count_nonzero(np.isinf(d.depth_m))) for d in depths)
    with np.errstate(invalid="ignore"):
        negative = sum(int(np.count_nonzero(d.depth_m < 0)) for d in depths)
    return {"valid_fraction": valid, "inf_pixels": inf, "negative_pixels": negative}


@dataclass
class BlindFlightWatch:
    """Counts consecutive frames whose best view has less than ``min_valid_fraction`` valid depth,
    and the vehicle time since the last frame. ``check`` returns a reason to stop, or None."""

    max_blind_frames: Optional[int]
    min_valid_fraction: float
    frame_timeout_s: Optional[float]
    # What the timeout measures, for the reason: a camera frame, or (pipelined depth) a fused one.
    frame_source: str = "camera frame"
    blind_run: int = 0
    blind_frames: int = 0
    frames: int = 0
    inf_pixels: int = 0
    negative_pixels: int = 0
    flagged_frames: int = 0
    last_frame_s: Optional[float] = None

    def start(self, now_s: float) -> None:
        self.last_frame_s = now_s

    def frame(self, quality: dict[str, Any], now_s: float) -> None:
        self.frames += 1
        self.last_frame_s = now_s
        blind = quality["valid_fraction"] < self.min_valid_fraction
        self.blind_frames += int(blind)
        self.blind_run = self.blind_run + 1 if blind else 0
        self.inf_pixels += quality["inf_pixels"]
        self.negative_pixels += quality["negative_pixels"]
        self.flagged_frames += int(quality["inf_pixels"] + quality["negative_pixels"] > 0)

    def check(self, now_s: float) -> Optional[str]:
        if self.max_blind_frames is not None and self.blind_run >= self.max_blind_frames:
            return (f"blind flight: {self.blind_run} frames in a row with less than "
                    f"{self.min_valid_fraction:.0%} valid depth in every view")
        if self.frame_timeout_s is not None and self.last_frame_s is not None and now_s - self.last_frame_s > self.frame_timeout_s:
            return f"blind flight: no {self.frame_source} for {now_s - self.last_frame_s:.2f} s (limit {self.frame_timeout_s} s)"
        return None

    def report(self) -> dict[str, Any]:
        return {"frames": self.frames, "blind_frames": self.blind_frames, "frames_with_inf_or_negative": self.flagged_frames,
                "inf_pixels": self.inf_pixels, "negative_pixels": self.negative_pixels}


@dataclass
class FrozenClockWatch:
    """Counts consecutive applied setpoints after which the vehicle clock has not advanced."""

    max_steps: int
    stalled: int = 0

    def step(self, before_s: float, after_s: float) -> Optional[str]:
        self.stalled = self.stalled + 1 if not after_s > before_s else 0
        if self.stalled >= self.max_steps:
            return f"frozen clock: the vehicle clock stayed at {after_s:.3f} s over {self.stalled} setpoints"
        return None


@dataclass
class EstimateWatch:
    """Watches the vehicle's pose estimate between observations (``run.estimate_watch``).

    Frozen odometry: the estimated position and yaw have not changed for ``frozen_s`` of vehicle
    time while every setpoint flown since commanded motion (speed >= ``moving_speed_m_s`` or a
    yaw rate). Pose jump: the estimate moved farther between two observations than ``jump_m`` +
    2 x ``max_speed_m_s`` x the time between them. ``observe`` returns a reason to stop, or None."""

    frozen_s: Optional[float]
    moving_speed_m_s: float
    jump_m: Optional[float]
    max_speed_m_s: float
    frozen_stops: int = 0
    pose_jumps: int = 0
    longest_frozen_s: float = 0.0
    largest_jump_m: float = 0.0
    _last_pose: Optional[np.ndarray] = None
    _last_s: Optional[float] = None
    _still_since_s: Optional[float] = None  # when the estimate last changed while motion was commanded
    _moving: bool = False  # every setpoint since the estimate last changed commanded motion

    def commanded(self, setpoint: Setpoint) -> None:
        """A setpoint was flown: a hold restarts the window; motion after a hold starts a new one."""
        moving = math.hypot(setpoint.vx_m_s, setpoint.vy_m_s) >= self.moving_speed_m_s or abs(setpoint.yaw_rate_rad_s) > 1e-3
        if moving != self._moving:
            self._moving, self._still_since_s = moving, None

    def observe(self, position_m: ArrayLike, yaw_rad: float, now_s: float) -> Optional[str]:
        pose = np.array([*np.asarray(position_m, dtype=float).reshape(3), float(yaw_rad)])
        last, last_s = self._last_pose, self._last_s
        self._last_pose, self._last_s = pose, now_s
        if last is None or not np.all(np.isfinite(pose)):
            return None
        assert last_s is not None  # set with the pose
        moved = float(np.linalg.norm(pose[:3] - last[:3]))
        dt = max(0.0, now_s - last_s)
        if self.jump_m is not None and moved > self.jump_m + 2.0 * self.max_speed_m_s * dt:
            self.pose_jumps += 1
            self.largest_jump_m = max(self.largest_jump_m, moved)
            return (f"pose jump: the estimate moved {moved:.3g} m in {dt:.3f} s (limit {self.jump_m:g} m + "
                    f"2 x {self.max_speed_m_s:g} m/s x {dt:.3f} s)")
        if moved > 1e-9 or abs(pose[3] - last[3]) > 1e-9 or self._still_since_s is None:
            self._still_since_s = now_s  # changed (or a new window): frozen from here at the earliest
            return None
        if not self._moving:
            return None
        still = now_s - self._still_since_s
        self.longest_frozen_s = max(self.longest_frozen_s, still)
        if self.frozen_s is not None and still >= self.frozen_s:
            self.frozen_stops += 1
            return (f"frozen odometry: the pose estimate has not changed for {still:.2f} s while motion "
                    f"was commanded (limit {self.frozen_s:g} s)")
        return None

    def report(self) -> dict[str, Any]:
        return {"frozen_odometry_stops": self.frozen_stops, "pose_jumps": self.pose_jumps,
                "longest_frozen_s": round(self.longest_frozen_s, 3), "largest_jump_m": round(self.largest_jump_m, 4)}
