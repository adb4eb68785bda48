"""Config parameters of the MAVLink vehicle (``vehicle: {type: mavlink, ...}``); docs/mavlink.md."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Optional, Union

from pydantic import Field, field_validator, model_validator

from mononav_core.config import ConfigPath
from mononav_core.interfaces import Params

from ..live_params import check_geofence, resolve_camera_source, vector3
from ..sim.params import CameraParams, WorldParams


class StandinParams(Params):
    """``vehicle.standin``: fly against the built-in autopilot stand-in (standin.py), started on
    127.0.0.1 by the vehicle itself; for trying MonoNav and for tests, never a real aircraft."""

    flavour: Literal["ardupilot", "px4"] = Field("ardupilot", description="Which autopilot the stand-in speaks as.")
    start_heading_deg: float = Field(30.0, ge=-360, le=360, description="Heading on the ground in its NED frame.")
    start_ned_m: list[float] = Field([2.0, -1.0, 0.0], description="Position on the ground in its local NED frame.")
    velocity_time_constant_s: float = Field(0.0, ge=0, le=2, description="First-order lag of its velocity tracking.")

    @field_validator("start_ned_m")
    @classmethod
    def _start(cls, v):
        return vector3(v)


class SimCameraParams(Params):
    """``vehicle.sim_camera``: instead of a capture device, render a simulator world (sim/) at the
    pose the autopilot reports; for the stand-in (whose estimate is its truth)."""

    world: WorldParams = WorldParams(family="straight-hallway")
    camera: CameraParams = CameraParams()


class MavlinkParams(Params):
    """Everything the MAVLink vehicle reads from the config."""

    # -- link ------------------------------------------------------------------------------
    connection: str = Field(
        "udpin:0.0.0.0:14550",
        description="pymavlink connection: udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, or a serial device "
                    "/dev/ttyACM0 (baud in `baud`, or /dev/ttyACM0,115200).",
    )
    baud: int = Field(115200, gt=0, description="Serial baud rate (serial connections only).")
    autopilot: Literal["auto", "ardupilot", "px4"] = Field(
        "auto", description="Expected autopilot (auto: whatever HEARTBEAT says, ArduPilot or PX4).")
    target_system: Optional[int] = Field(None, ge=1, le=255, description="Autopilot system id (default: the first heard).")
    source_system: int = Field(255, ge=1, le=255, description="Our MAVLink system id (255: a GCS).")
    source_component: int = Field(191, ge=1, le=255, description="Our component id (191: MAV_COMP_ID_ONBOARD_COMPUTER).")
    fly: bool = Field(True, description="False: connect, stream state and camera, never arm, change mode or send setpoints.")
    connect_timeout_s: float = Field(10.0, gt=0, description="Give up when no autopilot HEARTBEAT arrives within this.")
    command_timeout_s: float = Field(1.5, gt=0, description="Wait this long for each COMMAND_ACK (then retry).")
    command_retries: int = Field(3, ge=1, le=10, description="Tries per command.")
    heartbeat_timeout_s: float = Field(2.5, gt=0, description="No autopilot HEARTBEAT (or no EKF_STATUS_REPORT / ESTIMATOR_STATUS) for this long -> link lost, land.")
    state_timeout_s: float = Field(0.5, gt=0, description="No position/attitude telemetry for this long -> land.")
    state_rate_hz: float = Field(50.0, ge=5, le=200, description="Requested rate of the pose messages.")
    health_rate_hz: float = Field(5.0, ge=0.5, le=50, description="Requested rate of estimator and battery messages.")

    # -- estimator -------------------------------------------------------------------------
    estimator_timeout_s: float = Field(
        15.0, gt=0, description="Refuse to start when the estimate has no position within this.")

    # -- flight ------------------------------------------------------------------------------
    height_m: float = Field(1.0, gt=0, le=20.0, description="Flight height above the takeoff spot.")
    setpoint_rate_hz: float = Field(20.0, ge=5.0, le=100.0, description="Velocity setpoints per second (PX4 needs > 2).")
    height_gain_per_s: float = Field(1.0, gt=0, le=5, description="Height hold: vz = gain * (height error).")
    max_speed_m_s: float = Field(1.0, gt=0, le=5.0, description="Command limit on the horizontal speed.")
    max_yaw_rate_deg_s: float = Field(90.0, gt=0, le=360.0, description="Command limit on |yaw rate|.")
    max_vertical_speed_m_s: float = Field(0.5, gt=0, le=3.0, description="Command limit on |vz|.")
    takeoff_timeout_s: float = Field(20.0, gt=0, description="Fail (and land) when the height is not reached by then.")
    takeoff_hold_s: float = Field(1.0, ge=0, description="Hover after reaching the height before returning from start().")
    land_timeout_s: float = Field(30.0, gt=0, description="Wait this long for touchdown and disarm after the land command.")
    hold_last_setpoint_s: float = Field(
        0.5, ge=0, description="After a setpoint's duration keep flying it this long, then hover, while the pipeline is busy.")

    # -- camera ------------------------------------------------------------------------------
    camera_source: Union[int, str] = Field(
        0, description="OpenCV capture: a device index, a video file (relative to the config), an RTSP/HTTP URL or "
                       "a GStreamer pipeline.")
    sim_camera: Optional[SimCameraParams] = Field(
        None, description="Render a simulator world at the reported pose instead of capturing (for the stand-in).")
    intrinsics_path: Optional[ConfigPath] = Field(None, description="MonoNav intrinsics.json of the camera.")
    camera_name: Optional[str] = Field(None, description="Named camera used when intrinsics_path is null.")
    capture_width: Optional[int] = Field(None, gt=0, description="Ask the capture device for this width.")
    capture_height: Optional[int] = Field(None, gt=0, description="Ask the capture device for this height.")
    camera_latency_s: float = Field(
        0.0, ge=0, le=2.0, description="Capture-to-arrival delay you measured; frames are posed at arrival minus this.")
    camera_start_timeout_s: float = Field(5.0, gt=0, description="start() fails if no frame arrives within this.")
    camera_timeout_s: float = Field(1.0, gt=0, description="No new frame for this long -> hover and land.")
    camera_pitch_down_deg: float = Field(0.0, ge=-90, le=90, description="Camera tilt below the body's forward axis.")
    camera_offset_body_m: list[float] = Field([0.0, 0.0, 0.0], description="Camera position in the body frame (FLU).")

    # -- safety --------------------------------------------------------------------------------
    battery_min_v: float = Field(0.0, ge=0, description="Land when the pack voltage stays below this (0 disables).")
    battery_low_duration_s: float = Field(2.0, ge=0, description="... for this long (filters sag under load).")
    battery_min_percent: int = Field(20, ge=0, le=100, description="Land when the reported remaining charge is below this (0 disables).")
    geofence_min_m: Optional[list[float]] = Field(
        [-2.0, -10.0, 0.0], description="World box [x, y, z] min corner; null disables the geofence.")
    geofence_max_m: Optional[list[float]] = Field([15.0, 10.0, 2.5], description="World box [x, y, z] max corner.")

    # -- trying it without an aircraft ---------------------------------------------------------
    standin: Optional[StandinParams] = Field(
        None, description="Start the built-in autopilot stand-in on 127.0.0.1 and fly it (connection is then unused).")

    @field_validator("camera_offset_body_m", "geofence_min_m", "geofence_max_m")
    @classmethod
    def _vectors(cls, v):
        return vector3(v)

    @field_validator("connection")
    @classmethod
    def _connection(cls, v: str) -> str:
        v = v.strip()
        if not v:
            raise ValueError("expected a pymavlink connection string, e.g. udpin:0.0.0.0:14550, tcp:127.0.0.1:5760 "
                             "or /dev/ttyACM0")
        kind = v.split(":", 1)[0]
        if kind in ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin") and v.count(":") < 2:
            raise ValueError(f"{v!r}: expected {kind}:HOST:PORT")
        return v

    @model_validator(mode="after")
    def _consistent(self):
        check_geofence(self.geofence_min_m, self.geofence_max_m, self.height_m)
        if self.standin is not None and "connection" in self.model_fields_set:
            raise ValueError("set either connection (a real autopilot or SITL) or standin (the built-in stand-in), not both")
        if self.sim_camera is not None and {"camera_source", "intrinsics_path", "camera_name"} & self.model_fields_set:
            raise ValueError("sim_camera renders the images itself: drop camera_source / intrinsics_path / camera_name")
        if self.sim_camera is None and self.intrinsics_path is None and self.camera_name is None:
            raise ValueError("the camera needs a calibration: set intrinsics_path (mononav calibrate writes one) "
                             "or camera_name")
        return self

    def max_height_m(self) -> float:
        return float(self.geofence_max_m[2]) if self.geofence_max_m is not None else max(3.0, 2 * self.height_m)

    def resolved_camera_source(self, config_dir: Path) -> Union[int, str]:
        """A device index, a URL or GStreamer pipeline, or a file path resolved against the config folder."""
        return resolve_camera_source(self.camera_source, config_dir, pipelines=True)
