"""Settings of the episode's ending and of the estimate watchdogs (``run.ending``, ``run.estimate_watch``).

Kept here, with the parts that read them; :mod:`mononav_core.config` places them in ``run:``.
"""

from __future__ import annotations

from typing import Optional

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["EndingSettings", "EstimateWatchSettings"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class EndingSettings(_Strict):
    """``run.ending``: the landing that cannot be skipped (mononav_core/episode/ending.py)."""

    call_timeout_s: float = Field(
        10.0, gt=0, le=600, description="Longest wait for the ending's vehicle calls: clock_s, true_state, "
        "motors_off, and hover beyond its own duration; a call past it is recorded as failed and the ending goes on.")
    land_timeout_s: float = Field(
        60.0, gt=0, le=600, description="Longest wait for the vehicle's land(); past it (or when land() raises) "
        "the vehicle's motors_off() is called where it has one, and the run ends as a failed landing (exit 3).")
    signal_grace_s: float = Field(
        10.0, gt=0, le=600, description="A signal while landing or saving is deferred this long; then the call "
        "in progress is abandoned (hover -> land -> motors off; a hook or map save is skipped) and the summary is written.")


class EstimateWatchSettings(_Strict):
    """``run.estimate_watch``: watchdogs for the vehicle's pose estimate (mononav_core/guards.py)."""

    frozen_odometry_s: Optional[float] = Field(
        2.0, gt=0, description="Stop when the pose estimate has not changed for this long (vehicle clock) while "
        "motion was commanded (null: off; not for playback vehicles).")
    moving_speed_m_s: float = Field(
        0.05, gt=0, description="A setpoint commands motion when its speed is at least this (or it turns).")
    pose_jump_m: Optional[float] = Field(
        1.0, gt=0, description="Stop when the estimate moves between two observations by more than this plus "
        "twice the vehicle's max speed times the time between them (null: off).")
