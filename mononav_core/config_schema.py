"""The config's shape: the core sections' models (run, retarget, output) and the validated RunConfig."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from .collision_monitor import CollisionMonitorSettings
from .episode.settings import EndingSettings, EstimateWatchSettings

__all__ = ["PLUGIN_SECTIONS", "ConfigPath", "MAX_GOAL_M", "Strict", "RunSettings", "RetargetSettings", "OutputSettings",
           "ComponentSpec", "RunConfig", "TOP_LEVEL"]


PLUGIN_SECTIONS = ("vehicle", "depth", "map", "planner")


def _resolve_config_path(value: Path, info: ValidationInfo) -> Path:
    base = (info.context or {}).get("config_dir")
    value = Path(value).expanduser()
    if base is not None and not value.is_absolute():
        value = (Path(base) / value).resolve()
    return value


# A path parameter: relative paths resolve against the config file's folder.
ConfigPath = Annotated[Path, AfterValidator(_resolve_config_path)]


MAX_GOAL_M = 1.0e6  # |x|, |y|, |z| of a goal: 1000 km; beyond it the arithmetic overflows (issue 24 N27)


def _finite_vector3(v: Any) -> Optional[list[float]]:
    if v is None:
        return v
    if len(v) != 3 or not all(math.isfinite(float(x)) for x in v):
        raise ValueError("expected three finite numbers [x, y, z] in metres")
    if not all(abs(float(x)) <= MAX_GOAL_M for x in v):
        raise ValueError(f"expected three numbers [x, y, z] in metres, each within +-{MAX_GOAL_M:g} m")
    return [float(x) for x in v]


class Strict(BaseModel):
    # allow_inf_nan=False: a NaN or inf in any core float is a config error (a NaN view yaw, an
    # infinite goal tolerance that "reaches" the goal at t = 0).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


def _on_off(value: Any) -> Any:
    """YAML 1.1 reads the documented ``off`` / ``on`` as booleans: take them back as words."""
    if value is True:
        return "on"
    if value is False:
        return "off"
    return value


class RunSettings(Strict):
    """``run:`` section: what the navigation loop does and when it stops."""

    goal_m: Union[Annotated[list[float], AfterValidator(_finite_vector3)], Literal["vehicle"], None] = Field(
        "vehicle",
        description="Goal in the world frame [x, y, z] m; 'vehicle' takes the vehicle's default goal; null explores.",
    )
    goal_tolerance_m: float = Field(1.0, gt=0, description="Goal reached within this distance (the original used 1.0 m).")
    warm_start_plans: int = Field(
        3, ge=0, description="Straight plans flown before planning (the paper flew 3: the narrow view needs earlier frames)."
    )
    max_time_s: float = Field(120.0, gt=0, description="Time limit on the vehicle clock.")
    max_replans: Optional[int] = Field(None, ge=1, description="Stop after this many replans (timeout).")
    replan_period_s: Optional[float] = Field(
        None, gt=0, description="Replan after this long even if the plan is not finished (null: when it has been flown)."
    )
    hover_before_land_s: float = Field(0.5, ge=0, le=60)
    plan_deadline_s: Optional[float] = Field(
        None, gt=0, le=60, description="Wall-clock deadline passed to planners that take one (null: none)."
    )
    setpoint_limits: Literal["stop", "clamp"] = Field(
        "stop", description="A setpoint outside the vehicle's declared limits: 'stop' the run (error) or 'clamp' it (counted)."
    )
    blind_frames_max: Optional[int] = Field(
        8, ge=1, description="Watchdog: stop after this many frames in a row without valid depth (null: off)."
    )
    blind_valid_fraction: float = Field(
        0.02, ge=0, le=1, description="A frame is blind when its best view has less than this share of valid depth pixels."
    )
    frame_timeout_s: Optional[float] = Field(
        2.0, gt=0, description="Watchdog: stop when no camera frame arrived for this long on the vehicle clock (null: off)."
    )
    frozen_clock_steps: int = Field(20, ge=1, description="Watchdog: stop when the vehicle clock has not advanced over this many setpoints.")
    max_recoveries: int = Field(20, ge=0, description="Recoveries flown per run at most; then the next planner stop lands.")
    recovery_reset_distance_m: float = Field(
        1.0, gt=0, description="A blocked spell (recovery attempt counters) ends once planner plans have brought the vehicle "
        "this much closer to the goal (without a goal: this far from where the spell began)."
    )
    collision_monitor: CollisionMonitorSettings = Field(
        default_factory=CollisionMonitorSettings,
        description="Check every setpoint against the newest depth and the map before it is flown "
        "(mononav_core/collision_monitor.py; `off` for replay and analysis).")
    ending: EndingSettings = Field(
        default_factory=EndingSettings, description="Time limits of the landing and of signals deferred while landing "
        "and saving (mononav_core/episode/ending.py).")
    estimate_watch: EstimateWatchSettings = Field(
        default_factory=EstimateWatchSettings, description="Watchdogs for frozen odometry and pose jumps (guards.py).")
    pipelined_depth: Literal["auto", "on", "off"] = Field(
        "auto", description="Estimate depth on a worker thread, overlapping fusion, planning and flying (newest frame "
        "wins, fused with its own pose): 'auto' = on for real-time vehicles, off for simulated and playback ones."
    )

    @field_validator("pipelined_depth", mode="before")
    @classmethod
    def _pipelined_words(cls, value: Any) -> Any:
        return _on_off(value)


class RetargetSettings(Strict):
    """``retarget:`` section: how vehicle frames become the depth estimator's views."""

    camera: Union[Literal["auto"], str, dict[str, Any]] = Field(
        "auto", description="'auto' (the estimator's input camera), a named camera (kinect), or a camera dict."
    )
    views_yaw_deg: list[float] = Field(
        [0.0], min_length=1, description="One virtual view per yaw (deg, positive = left of the camera axis)."
    )
    views_pitch_deg: float = Field(0.0, description="Pitch of every view (deg, positive = up).")
    interpolation: Literal["linear", "nearest", "area"] = "linear"

    @field_validator("camera")
    @classmethod
    def _known_camera(cls, value: Any) -> Any:
        from .camera import camera_from_spec

        if value != "auto":
            try:
                camera_from_spec(value, "")  # the one camera-spec parser (names from plugins too)
            except ValueError as exc:
                raise ValueError(f"{exc}; or 'auto'") from None
        return value


class OutputSettings(Strict):
    """``output:`` section: the run folder."""

    dir: ConfigPath = Field(Path("runs"), description="Parent folder of run folders (relative to the config file).")
    record_frames: bool = Field(True, description="Write frames and poses in the MonoNav dataset layout.")
    record_views: bool = Field(False, description="Also write retargeted views and depth (kinect-* folders).")
    save_map: bool = True
    plot: bool = True
    progress: Literal["auto", "on", "off"] = "auto"
    keep: Literal["everything", "summary+map", "summary"] = Field(
        "everything", description="What the run folder keeps at the end: everything; summary+map (summary.json, "
        "config.yaml, the map files); summary (summary.json and config.yaml). See docs/outputs.md.")

    @field_validator("progress", mode="before")
    @classmethod
    def _progress_words(cls, value: Any) -> Any:
        return _on_off(value)


@dataclass(frozen=True)
class ComponentSpec:
    section: str
    kind: str
    name: str
    cls: type
    params: BaseModel

    def dump(self) -> dict[str, Any]:
        return {"type": self.name, **self.params.model_dump(mode="json")}


@dataclass(frozen=True)
class RunConfig:
    """A validated config: plugin specs plus the core sections."""

    source: str
    config_dir: Path
    seed: int
    components: dict[str, ComponentSpec]
    run: RunSettings
    retarget: RetargetSettings
    output: OutputSettings
    raw: dict[str, Any] = field(default_factory=dict)
    recoveries: tuple[ComponentSpec, ...] = ()
    faults: tuple[Any, ...] = ()  # mononav_core.faults.FaultSpec entries (fault injection; empty normally)
    viewer: Optional[ComponentSpec] = None

    def dump(self) -> dict[str, Any]:
        """The fully resolved config (defaults filled in), ready for YAML."""
        out: dict[str, Any] = {"seed": self.seed}
        for section in PLUGIN_SECTIONS:
            out[section] = self.components[section].dump()
        out["recoveries"] = [spec.dump() for spec in self.recoveries]
        if self.faults:
            out["faults"] = [f.model_dump(mode="json") for f in self.faults]
        out["viewer"] = self.viewer.dump() if self.viewer is not None else None
        out["retarget"] = self.retarget.model_dump(mode="json")
        out["run"] = self.run.model_dump(mode="json")
        out["output"] = self.output.model_dump(mode="json")
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.dump(), sort_keys=False)


TOP_LEVEL = {"seed", "run", "retarget", "output", "recoveries", "viewer", "faults", *PLUGIN_SECTIONS}
