"""Injected faults of the simulated vehicle (``vehicle.faults``), deterministic for the seed.

Each entry is typed by ``kind`` and acts on the simulated clock from ``at_s`` for
``duration_s`` (null: to the end of the run):

- ``camera_stall``: no frame is captured (the video freezes).
- ``drop_frames``: each capture is lost with ``probability``.
- ``duplicate_frames``: a delivered frame is delivered once more, with ``probability``.
- ``frame_jitter``: each frame's timestamp is off by a normal error of ``std_s`` (capped at 3 std).
- ``pose_jump``: at ``at_s`` the odometry estimate jumps by ``offset_m`` and ``yaw_deg`` (a
  flow-deck glitch); the truth does not move.
- ``odometry_freeze``: the estimate stops updating (it reports the last pose, zero velocity).
- ``link_loss``: setpoints do not arrive (the vehicle holds its height and stops) and no frame
  arrives; after ``land_after_s`` of loss the vehicle asks to land (``must_land``), as a
  Crazyflie's commander watchdog does.
- ``battery_low``: from ``at_s`` the vehicle asks to land.

Random decisions draw from a generator seeded by (run seed, fault position, capture index), so
a run is the same for a seed whatever the order of calls.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal, Optional, Union

import numpy as np
from pydantic import ConfigDict, Field, field_validator

from mononav_core.interfaces import Params


class _Fault(Params):
    model_config = ConfigDict(allow_inf_nan=False)

    at_s: float = Field(0.0, ge=0, description="Start on the simulated clock (s after the start of the run).")
    duration_s: Optional[float] = Field(None, gt=0, description="How long it lasts (null: to the end).")

    def active(self, t_s: float) -> bool:
        return t_s + 1e-9 >= self.at_s and (self.duration_s is None or t_s < self.at_s + self.duration_s - 1e-9)


class CameraStall(_Fault):
    kind: Literal["camera_stall"]


class DropFrames(_Fault):
    kind: Literal["drop_frames"]
    probability: float = Field(0.5, ge=0, le=1)


class DuplicateFrames(_Fault):
    kind: Literal["duplicate_frames"]
    probability: float = Field(0.5, ge=0, le=1)


class FrameJitter(_Fault):
    kind: Literal["frame_jitter"]
    std_s: float = Field(0.05, gt=0, le=1.0)


# A jump farther than any simulated world is wide (params.MAX_WORLD_EXTENT_M) tests nothing more,
# and an estimate 1e9 m away made the horizon planner ask for 149 GiB (issue 24 N14).
MAX_POSE_JUMP_M = 1000.0


class PoseJump(_Fault):
    kind: Literal["pose_jump"]
    offset_m: Annotated[list[float], Field(min_length=3, max_length=3)] = [0.5, 0.0, 0.0]
    yaw_deg: float = Field(0.0, ge=-180, le=180)

    @field_validator("offset_m")
    @classmethod
    def _bounded(cls, v):
        if not all(abs(float(x)) <= MAX_POSE_JUMP_M for x in v):  # NaN fails too
            raise ValueError(f"each component must be within +-{MAX_POSE_JUMP_M:g} m (the bound on a simulated "
                             "pose jump)")
        return [float(x) for x in v]


class OdometryFreeze(_Fault):
    kind: Literal["odometry_freeze"]


class LinkLoss(_Fault):
    kind: Literal["link_loss"]
    duration_s: Optional[float] = Field(1.0, gt=0)
    land_after_s: float = Field(0.5, gt=0, description="Loss longer than this: the vehicle asks to land.")


class BatteryLow(_Fault):
    kind: Literal["battery_low"]


SimFault = Annotated[
    Union[CameraStall, DropFrames, DuplicateFrames, FrameJitter, PoseJump, OdometryFreeze, LinkLoss, BatteryLow],
    Field(discriminator="kind"),
]


class FaultSchedule:
    """The faults of one run, asked by the simulator at its decision points."""

    def __init__(self, faults, seed: int):
        self.faults = list(faults)
        self.seed = int(seed)
        self._jumped: set[int] = set()
        self.log: list[str] = []  # what fired, for the ground-truth summary

    def _of(self, kind: str, t_s: float):
        return [(i, f) for i, f in enumerate(self.faults) if f.kind == kind and f.active(t_s)]

    def _draw(self, i: int, index: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, 0x5EED, i, int(index)])

    def _note(self, message: str) -> None:
        if message not in self.log:
            self.log.append(message)

    # -- camera ---------------------------------------------------------------------------------
    def capture_lost(self, t_s: float, index: int) -> bool:
        """True when the capture at ``t_s`` never reaches the host."""
        for _, f in self._of("camera_stall", t_s) + self._of("link_loss", t_s):
            self._note(f"{f.kind} from t={f.at_s:.2f} s")
            return True
        for i, f in self._of("drop_frames", t_s):
            if self._draw(i, index).random() < f.probability:
                return True
        return False

    def duplicated(self, t_s: float, index: int) -> bool:
        return any(self._draw(i, index).random() < f.probability for i, f in self._of("duplicate_frames", t_s))

    def timestamp_error_s(self, t_s: float, index: int) -> float:
        error = 0.0
        for i, f in self._of("frame_jitter", t_s):
            error += float(np.clip(self._draw(i, index).normal(0.0, f.std_s), -3 * f.std_s, 3 * f.std_s))
        return error

    # -- odometry ---------------------------------------------------------------------------------
    def odometry_frozen(self, t_s: float) -> bool:
        return bool(self._of("odometry_freeze", t_s))

    def pose_jumps(self, t_s: float) -> list[PoseJump]:
        """The jumps due by ``t_s`` that have not happened yet (each happens once)."""
        due = []
        for i, f in enumerate(self.faults):
            if f.kind == "pose_jump" and i not in self._jumped and t_s + 1e-9 >= f.at_s:
                self._jumped.add(i)
                self._note(f"pose jump of {f.offset_m} m, {f.yaw_deg} deg at t={f.at_s:.2f} s")
                due.append(f)
        return due

    # -- link and battery --------------------------------------------------------------------------
    def link_lost_since_s(self, t_s: float) -> Optional[tuple[float, float]]:
        """(loss start, land_after_s) while the link is down, else None."""
        lost = self._of("link_loss", t_s)
        if not lost:
            return None
        f = min((f for _, f in lost), key=lambda f: f.at_s)
        return f.at_s, f.land_after_s

    def battery_low(self, t_s: float) -> bool:
        low = self._of("battery_low", t_s)
        if low:
            self._note(f"battery_low from t={low[0][1].at_s:.2f} s")
        return bool(low)


def jumped(x_m: float, y_m: float, z_m: float, yaw_rad: float, jump: PoseJump) -> tuple[float, float, float, float]:
    """A pose moved by a jump (offset in the world frame)."""
    dx, dy, dz = jump.offset_m
    yaw = yaw_rad + math.radians(jump.yaw_deg)
    return x_m + dx, y_m + dy, z_m + dz, math.atan2(math.sin(yaw), math.cos(yaw))
