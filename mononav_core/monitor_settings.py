"""The collision monitor's settings (``run.collision_monitor:``), its decision for one
setpoint, and the run line's sentence for its summary section (:mod:`mononav_core.collision_monitor`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .types import Setpoint

__all__ = ["CollisionMonitorSettings", "MonitorDecision", "describe_report", "SLOWDOWN", "STOP"]

SLOWDOWN, STOP = "slowdown", "stop"


class CollisionMonitorSettings(BaseModel):
    """``run.collision_monitor:`` (``off`` / ``on`` or a mapping). On by default; off for replay
    and analysis (a vehicle that ignores commands turns it off by itself)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    enabled: bool = Field(True, description="Check every setpoint before it is flown (off: fly what is commanded).")
    body_radius_m: float = Field(
        0.1, gt=0, le=2.0, description="Horizontal radius of the body's footprint (the Crazyflie 2.1 with propellers: "
        "0.07 m, the simulator's body_radius_m; 3 cm more for its tilt and tracking).")
    body_half_height_m: float = Field(
        0.08, gt=0, le=2.0, description="Half the height of the band the body sweeps (the simulator's 0.07 m sphere "
        "and 1 cm); the zones are footprints in that band, as Nav2's polygons are in the plane.")
    stop_margin_m: float = Field(0.05, ge=0, le=2.0, description="Stop zone: the body swept over the horizon, this much wider.")
    slowdown_margin_m: float = Field(0.15, ge=0, le=2.0, description="Slowdown zone: the body swept over the horizon "
                                     "plus slowdown_distance_m, this much wider (>= stop_margin_m).")
    slowdown_distance_m: float = Field(0.25, ge=0, le=5.0, description="How much farther than the stop horizon the slowdown zone reaches.")
    slowdown_scale: float = Field(
        0.75, gt=0, le=1.0, description="Setpoint scale in the slowdown zone (the stop zone is checked at the "
        "scaled speed either way; 0.5 cost the default 3 of 18 goals on standard-3 in timeouts, 0.75 none: "
        "docs/results.md).")
    slowdown_profile: Literal["constant", "approach"] = Field(
        "approach", description="constant: every setpoint in the slowdown zone flies at slowdown_scale; approach: the "
        "scale also falls with the free length left, (free - own arc) / (speed x reaction + slowdown_distance_m), "
        "between slowdown_scale and min_scale (as Nav2's approach zone keeps a time to collision), so that the body "
        "is already slow when the stop zone could take it and the stop zone then affords a creep instead of a stop.")
    slowdown_closing_rate: float = Field(
        0.35, ge=0, le=1.0, description="The slowdown zone's wider margin counts only the part of the sweep that "
        "closes on what it meets: a path sample whose distance is at least this x 0.1 m lower than over the 0.1 m of path "
        "before it (0.35: a wall approached at more than 20 degrees, or ahead; flight parallel to a wall is not slowed); "
        "0: the whole footprint. The stop zone's footprint over the slowdown zone's reach, and the stop zone itself, "
        "always count whole.")
    min_scale: float = Field(0.2, gt=0, le=1.0, description="A setpoint that would need a smaller scale is a stop.")
    stopping_time_s: float = Field(
        0.5, ge=0, le=10.0, description="Time to stop, as a distance: speed x this (the simulator's first-order "
        "velocity lag, 0.25 s, coasts speed x 0.25 s; twice that for a real airframe).")
    latency_s: Optional[float] = Field(
        None, ge=0, le=5.0, description="Capture-to-check delay of a depth frame; null: the newest frames' measured age "
        "when they were fused.")
    horizon_s: Optional[float] = Field(
        None, gt=0, le=10.0, description="Reaction time checked beyond a setpoint's own duration; null: latency + stopping_time_s.")
    depth_sigmas: float = Field(
        4.0, gt=0, le=20.0, description="How many standard deviations of the estimator's declared log-depth error "
        "(its error_envelope) a reading's admissible depths cover: k = exp(depth_sigmas x log_sigma) (the oracle's "
        "zoedepth profile: 4 x 0.172 gives k 1.99).")
    depth_near_factor: Optional[float] = Field(
        None, ge=1.0, le=20.0, description="k set by hand (null: from the estimator's envelope and depth_sigmas): a "
        "reading d stands for a surface no farther than d * k and no nearer than d / k, nor nearer than the inverse "
        "of the estimator's near-field law (below) allows.")
    depth_near_knee_m: Optional[float] = Field(
        None, ge=0.0, le=100.0, description="Near-field law set by hand (null: the estimator's declared one): a "
        "surface nearer than this knee reads too far, at knee (g / knee)^exponent, at most max_factor * g (the "
        "oracle's zoedepth profile, fitted to ZoeD_N: 2.01 m, 0.353, 3.41); 0: none.")
    depth_near_exponent: Optional[float] = Field(None, gt=0.0, le=1.0, description="Near-field law exponent (1: none; null: declared).")
    depth_near_max_factor: Optional[float] = Field(None, ge=1.0, le=100.0, description="Near-field law: at most this many times too far (null: declared).")
    depth_law_margin: float = Field(
        1.0, ge=1.0, le=20.0, description="The near-field law is inverted for readings up to this factor too far "
        "(1: the law's mean; each 0.1 costs a 0.28 factor of nearness below the knee).")
    max_range_m: float = Field(4.0, gt=0, le=100.0, description="Readings beyond this are not used (the map covers that space).")
    frames: int = Field(6, ge=1, le=32, description="How many of the newest depth frames are checked (their union: a frame that misses a near wall, as a network does when the wall fills the view, is covered by the others).")
    max_frame_age_s: float = Field(1.5, gt=0, le=10.0, description="Older frames are dropped (the motion since them is not trusted).")
    block_angle_rad: float = Field(
        0.008, ge=0, le=0.1, description="Pixels are reduced to blocks of about this angular size (min / max depth per "
        "block, the block's spread added to the distance bound); 0: every pixel.")
    sample_spacing_m: float = Field(0.02, gt=0, le=0.5, description="Path samples this far apart (half of it is added to the margins).")
    use_map: bool = Field(True, description="Also check map.clearance along the path (the second source).")
    slow_unseen_turns: bool = Field(True, description="Slow a turning setpoint whose path leaves what the recent frames saw.")
    odometry_check: bool = Field(
        True, description="Also place the body by the odometry's relative motion since each frame, beside the commanded "
        "arcs (these ignore the velocity lag); a second placement can only add conflicts, never remove one.")
    hover_s: float = Field(1.5, gt=0, le=10.0, description="Hover this long after a stop, before the fresh plan or the "
                           "recoveries (1.5: max_frame_age_s, so the next check sees only frames taken in the hover).")
    fresh_plans: int = Field(
        3, ge=0, le=20, description="Monitor stops of a blocked spell answered by a fresh plan on the newest map before "
        "the recoveries take over (0: the recoveries at once); a spell ends as a planner stop's does "
        "(run.recovery_reset_distance_m of progress).")
    check_fresh_plans: bool = Field(
        True, description="From a monitor stop until its blocked spell ends, tell the planner which first setpoints "
        "this monitor would stop (Planner.plan's `admissible`, for planners that take it), so that it chooses another.")
    crawl_s: Optional[float] = Field(
        10.0, gt=0, le=600.0, description="A planner's flight the monitor keeps slowing that gets no crawl_progress_m "
        "nearer the goal (without a goal: that far from where the crawl began) in this long is stopped (source "
        "'crawl': hover, a fresh plan, then the recoveries) instead of crawling to the time limit; null: never.")
    crawl_progress_m: float = Field(0.5, gt=0, le=10.0, description="The progress that keeps a crawl going (see crawl_s).")

    @model_validator(mode="before")
    @classmethod
    def _words(cls, value: Any) -> Any:
        # `collision_monitor: off` (YAML reads it as False) / `on` / true / false / a mapping.
        if isinstance(value, bool):
            return {"enabled": value}
        if isinstance(value, str) and value.strip().lower() in ("on", "off"):
            return {"enabled": value.strip().lower() == "on"}
        if value is None or isinstance(value, (str, int, float, list)):
            raise ValueError("expected on, off or a mapping of settings")
        return value

    @model_validator(mode="after")
    def _zones_nest(self) -> CollisionMonitorSettings:
        if self.slowdown_margin_m < self.stop_margin_m:
            raise ValueError(f"slowdown_margin_m ({self.slowdown_margin_m}) must be >= stop_margin_m ({self.stop_margin_m}): "
                             "the slowdown zone contains the stop zone")
        return self


@dataclass(frozen=True)
class MonitorDecision:
    """What the monitor made of one setpoint: ``setpoint`` is what to fly (the input when
    ``zone`` is None), ``zone`` None / "slowdown" / "stop", ``scale`` the applied factor,
    ``source`` what limited it ("depth", "map", "unseen", "duration"), ``free_m`` the path
    length (m) clear before the first conflict (None: the whole horizon was clear)."""

    setpoint: Setpoint
    zone: Optional[str] = None
    scale: float = 1.0
    source: str = ""
    free_m: Optional[float] = None
    reason: str = ""



def describe_report(report: Optional[dict[str, Any]]) -> str:
    """The run line's sentence for a summary's ``collision_monitor`` section."""
    if not report:
        return "collision monitor: not recorded"
    if not report.get("enabled"):
        return f"collision monitor: off ({report.get('why_off', '')})"
    law = report.get("depth_law") or {}
    envelope = ""
    if law:
        near = f", near-field knee {law['near_knee_m']:g} m" if law.get("near_knee_m") else ""
        envelope = f"; depth envelope k {law['k']:.2f}{near} from the {law.get('from', 'settings')}"
    return (f"collision monitor: on ({report['stops']} stops, {report['slowdowns']} slowed setpoints "
            f"of {report['checked']} checked{envelope})")

