"""Config parameters of the Crazyflie vehicle (``vehicle: {type: crazyflie, ...}``).

Defaults are the paper's hardware (Crazyflie 2.1 + Flow deck v2 + Wolfwhoop WT05 analog FPV
camera on a USB receiver) and the original MonoNav settings (config.yml and
utils/generate_primitives.py of the MonoNav release): flight height 1.0 m, yaw-rate
compensation gains 0.015 and 1.25, manual primitives V = 0.5 m/s, A = 0.7 rad/s, T = 1.0 s.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal, Optional, Union

from pydantic import Field, ValidationInfo, field_validator, model_validator

from mononav_core.config import ConfigPath
from mononav_core.interfaces import Params

from ..live_params import check_geofence, resolve_camera_source, vector3


class CrazyflieParams(Params):
    """Everything the Crazyflie vehicle reads from the config."""

    # -- link ------------------------------------------------------------------------------
    uri: str = Field(
        "radio://0/80/2M/E7E7E7E7E7",
        description="cflib link URI: radio://<dongle>/<channel>/<rate>/<address>, or udp://host:port (CrazySim).",
    )
    fly: bool = Field(True, description="False: connect, stream state and camera, but never send motor setpoints.")
    connect_timeout_s: float = Field(10.0, gt=0, description="Give up connecting after this long.")
    toc_cache_dir: Optional[ConfigPath] = Field(None, description="Folder for cflib's TOC cache (faster reconnects).")
    state_period_ms: int = Field(20, ge=10, le=2540, description="Period of the state-estimate log block.")
    health_period_ms: int = Field(100, ge=10, le=2540, description="Period of the battery / Kalman-variance log block.")
    state_timeout_s: float = Field(1.0, gt=0, description="No state estimate for this long counts as a lost link.")

    # -- estimator -------------------------------------------------------------------------
    estimator_settle_timeout_s: float = Field(10.0, gt=0, description="Wait this long for the Kalman filter to settle.")
    variance_threshold: float = Field(
        0.001, gt=0, description="Settled when max - min of each position variance over the window is below this."
    )
    variance_window: int = Field(10, ge=2, description="Number of variance samples in the settling window.")

    # -- flight ------------------------------------------------------------------------------
    height_m: float = Field(1.0, gt=0, le=3.0, description="Flight height above the floor.")
    setpoint_rate_hz: float = Field(20.0, ge=10.0, le=100.0, description="Hover setpoints per second (>= 10).")
    # Tracking calibration (hover_command.TrackingCalibration): how this airframe responds to
    # hover commands; the commands invert it so the calibrated airframe flies the checked path.
    yvel_gain: float = Field(
        0.015, allow_inf_nan=False,
        description="Tracking calibration: lateral velocity lost toward the turn, m/s per deg/s of yaw rate (0: none).",
    )
    yawrate_gain: float = Field(
        1.25, gt=0, allow_inf_nan=False,
        description="Tracking calibration: commanded / flown yaw rate (1: the airframe tracks yaw rate exactly).",
    )
    max_speed_m_s: float = Field(1.0, gt=0, le=3.0, description="Command limit on |vx| and |vy| (clamped).")
    max_yawrate_deg_s: float = Field(200.0, gt=0, le=720.0, description="Command limit on |yaw rate| (clamped).")
    takeoff_duration_s: float = Field(2.0, gt=0, description="Height ramp from the floor to height_m.")
    takeoff_hold_s: float = Field(2.0, ge=0, description="Hover after the ramp before returning from start().")
    land_duration_s: float = Field(2.0, gt=0, description="Height ramp from the current height to the floor.")
    hold_last_setpoint_s: float = Field(
        0.5,
        ge=0,
        description="After a setpoint's duration the commander keeps it this long, then hovers, while the pipeline is busy.",
    )

    # -- camera ------------------------------------------------------------------------------
    camera_source: Union[int, str] = Field(
        0, description="OpenCV capture: a device index, a video file (relative to the config) or a stream URL."
    )
    intrinsics_path: Optional[ConfigPath] = Field(None, description="MonoNav intrinsics.json of the camera.")
    camera_name: str = Field("wolfwhoop-wt05", description="Named camera used when intrinsics_path is null.")
    capture_width: Optional[int] = Field(None, gt=0, description="Ask the capture device for this width.")
    capture_height: Optional[int] = Field(None, gt=0, description="Ask the capture device for this height.")
    camera_start_timeout_s: float = Field(5.0, gt=0, description="start() fails if no frame arrives within this.")
    camera_timeout_s: float = Field(1.0, gt=0, description="No new frame for this long -> hover and land.")
    camera_pitch_down_deg: float = Field(0.0, ge=-90, le=90, description="Camera tilt below the body's forward axis.")
    camera_offset_body_m: list[float] = Field([0.0, 0.0, 0.0], description="Camera position in the body frame (FLU).")

    # -- manual override ---------------------------------------------------------------------
    keyboard: Literal["auto", "off"] = Field("auto", description="auto: read keys from the terminal when there is one.")
    keyboard_device: Optional[str] = Field(None, description="Read keys from this tty (e.g. /dev/pts/3) instead of stdin.")
    autonomy_at_start: bool = Field(False, description="Start autonomy after takeoff without waiting for 'g'.")
    manual_speed_m_s: float = Field(0.5, ge=0, le=2.0, description="V of the manual primitives (w/a/d).")
    manual_yaw_rate_rad_s: float = Field(0.7, ge=0, le=3.0, description="A: peak yaw rate of the a/d primitives.")
    manual_duration_s: float = Field(1.0, gt=0, description="T: duration of a manual primitive.")

    # -- safety --------------------------------------------------------------------------------
    battery_min_v: float = Field(3.1, ge=0, description="Land when the battery stays below this (0 disables).")
    battery_low_duration_s: float = Field(1.0, ge=0, description="... for this long (filters sag under load).")
    geofence_min_m: Optional[list[float]] = Field(
        [-2.0, -10.0, 0.0], description="World box [x, y, z] min corner; null disables the geofence."
    )
    geofence_max_m: Optional[list[float]] = Field([15.0, 10.0, 2.0], description="World box [x, y, z] max corner.")

    @field_validator("keyboard", mode="before")
    @classmethod
    def _keyboard_off(cls, v):
        return "off" if v is False else v  # YAML 1.1 reads the documented `keyboard: off` as false

    @field_validator("camera_offset_body_m", "geofence_min_m", "geofence_max_m")
    @classmethod
    def _vectors(cls, v):
        return vector3(v)

    @field_validator("camera_source")
    @classmethod
    def _video_file_exists(cls, v: Union[int, str], info: ValidationInfo) -> Union[int, str]:
        # From a config (the loader passes its folder): a missing video file is the config's
        # mistake, so `config check` and `run` refuse it before a run folder exists. A device
        # index is not looked up here: it belongs to the machine that flies, not the one checking
        # (the vehicle looks it up when it is built, camera_source.video_device_problem).
        config_dir = (info.context or {}).get("config_dir")
        if config_dir is None:
            return v
        source = resolve_camera_source(v, Path(config_dir))
        if isinstance(source, str) and "://" not in source and not os.path.isfile(source):
            raise ValueError(f"no such video file {source} (expected a device index, a video file relative to "
                             "the config, or a stream URL)")
        return v

    @field_validator("uri")
    @classmethod
    def _uri(cls, v: str) -> str:
        if "://" not in v:
            raise ValueError(
                f"{v!r} is not a Crazyflie URI; expected e.g. radio://0/80/2M/E7E7E7E7E7 or udp://127.0.0.1:19850"
            )
        return v

    @model_validator(mode="after")
    def _geofence(self):
        check_geofence(self.geofence_min_m, self.geofence_max_m, self.height_m)
        return self

    def command_limits(self):
        """The declared command envelope (heights up to the geofence top, else 3 m)."""
        from .hover_command import CommandLimits

        top = self.geofence_max_m[2] if self.geofence_max_m is not None else 3.0
        return CommandLimits(self.max_speed_m_s, self.max_yawrate_deg_s, float(top))

    def resolved_camera_source(self, config_dir: Path) -> Union[int, str]:
        """A device index, a URL, or a file path resolved against the config folder."""
        return resolve_camera_source(self.camera_source, config_dir)
