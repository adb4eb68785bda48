"""``mononav eval-depth CONFIG``: the paper's depth metrics of the configured depth plugin.

The configured vehicle flies the configured episode through the normal navigation loop (so
the views are exactly those a run sees); an in-process hook compares every view's estimate
with the ground-truth depth the pipeline attaches to it (simulator, or a dataset with depth)
and prints delta1..3, REL, RMSE, log10 and PCD (see mononav_core.depth_metrics), beside the
MonoNav paper's Table 1 figures for ZoeDepth on the MAV camera. Pixels a view did not see
(outside the physical camera: black in the view) are not evaluated.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from ..depth_metrics import PAPER_ZOEDEPTH_MAV, DepthMetricsAccumulator, compute_depth_metrics
from ..errors import ConfigError, InputError
from ..hooks import hookimpl
from ..interfaces import GROUND_TRUTH

if TYPE_CHECKING:
    from ..cli import CommandSet
    from ..loop import Run
    from ..pipeline import FrameRecord


# ZoeDepth's NYU evaluation ignores ground truth beyond 10 m (max_depth_eval in its config), the
# range of the Kinect it was trained on; the paper's Table 1 uses ZoeDepth's metrics.
DEFAULT_MAX_DEPTH_M = 10.0
# Near vs far: the near field is where the planner's margin is decided (c = 0.5 m at 0.5 m/s).
NEAR_M = 2.0


class DepthEvaluation:
    """Hook plugin: metrics of each view's estimate against its ground truth."""

    def __init__(self, max_frames: int | None = None, min_depth_m: float = 1e-3, max_depth_m: float = math.inf) -> None:
        self.max_frames = max_frames
        self.min_depth_m = min_depth_m
        self.max_depth_m = max_depth_m
        self.overall = DepthMetricsAccumulator()
        self.near = DepthMetricsAccumulator()
        self.far = DepthMetricsAccumulator()
        self.per_view: dict[int, DepthMetricsAccumulator] = {}
        self.frames = 0
        self.views_without_ground_truth = 0

    @hookimpl
    def mononav_frame_processed(self, run: Run, record: FrameRecord) -> None:
        retargeter = run.pipeline.retargeter
        for view, depth in zip(record.views, record.depths):
            gt = view.ground_truth_depth_m
            if gt is None:
                self.views_without_ground_truth += 1
                continue
            gt = np.array(gt, dtype=np.float32)
            gt[~retargeter.valid_mask(view.view_index)] = np.nan
            m = compute_depth_metrics(depth.depth_m, gt, view.camera, self.min_depth_m, self.max_depth_m)
            self.overall.add(m)
            with np.errstate(invalid="ignore"):
                near = gt < NEAR_M
            self.near.add(compute_depth_metrics(depth.depth_m, np.where(near, gt, np.nan), None,
                                                self.min_depth_m, self.max_depth_m))
            self.far.add(compute_depth_metrics(depth.depth_m, np.where(near, np.nan, gt), None,
                                               self.min_depth_m, self.max_depth_m))
            self.per_view.setdefault(view.view_index, DepthMetricsAccumulator()).add(m)
        self.frames += 1
        if self.max_frames is not None and self.frames >= self.max_frames:
            run.request_stop(f"evaluated {self.frames} frames")

    def report(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "views_evaluated": len(self.overall),
            "views_without_ground_truth": self.views_without_ground_truth,
            "views_without_overlap": self.overall.images_without_overlap,
            "metrics": self.overall.mean().as_dict(),
            "near_m": NEAR_M,
            "metrics_near": self.near.mean().as_dict(),
            "metrics_far": self.far.mean().as_dict(),
            "per_view": {int(i): acc.mean().as_dict() for i, acc in sorted(self.per_view.items())},
        }


def _json_safe(value: Any) -> Any:
    """NaN is not JSON: write null."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _fmt(value: Optional[float]) -> str:
    return "nan" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.3f}"


def _cmd(args: argparse.Namespace) -> int:
    from ..cli import plugin_registry
    from ..config import load_config
    from ..runner import execute_run

    if args.max_depth_m is not None and not args.max_depth_m > 0:
        raise InputError(f"--max-depth-m: expected a positive distance in metres (or inf), got {args.max_depth_m}")
    if args.frames is not None and args.frames < 1:
        raise InputError(f"--frames: expected a positive number of frames, got {args.frames}")
    registry = plugin_registry(args)
    config = load_config(args.config, registry, args.overrides)
    vehicle_cls = config.components["vehicle"].cls
    if GROUND_TRUTH not in getattr(vehicle_cls, "provides", frozenset()):
        raise ConfigError(
            f"{config.source}: vehicle.type: {config.components['vehicle'].name!r} does not provide ground-truth depth; "
            f"eval-depth needs the simulator (sim) or a dataset with depth"
        )
    collector = DepthEvaluation(args.frames, max_depth_m=args.max_depth_m if args.max_depth_m else math.inf)
    # Installed hook plugins (recorders, viewers) are not loaded: the evaluation writes nothing.
    summary, run = execute_run(config, registry, None, extra_plugins=[collector], ground_truth_views=True,
                               load_installed_hooks=False)
    error = summary.get("error")
    if summary.get("outcome") == "error":
        print(f"mononav: error: {error}", file=sys.stderr)
        return 1
    report = collector.report()
    if report["views_evaluated"] == 0:
        raise InputError(f"{config.source}: no view came with ground-truth depth; nothing to evaluate")
    report.update(
        depth=config.components["depth"].name,
        vehicle=config.components["vehicle"].name,
        views_yaw_deg=list(config.retarget.views_yaw_deg),
        paper_zoedepth_mav=PAPER_ZOEDEPTH_MAV,
        max_depth_m=collector.max_depth_m,
        run_outcome="frames limit" if "evaluated " in str(summary.get("reason", "")) else summary.get("outcome"),
    )
    if args.json:
        print(json.dumps(_json_safe(report), indent=2))
        return 0
    m = report["metrics"]
    print(f"depth {report['depth']} on {report['vehicle']}: {report['frames']} frames, {report['views_evaluated']} views "
          f"(yaw {report['views_yaw_deg']}), ground truth <= {report['max_depth_m']:g} m, run ended by: {report['run_outcome']}")
    near, far = report["metrics_near"], report["metrics_far"]
    print(f"{'metric':<8} {'value':>8} {'paper ZoeDepth (MAV)':>22} {f'< {NEAR_M:g} m':>9} {f'>= {NEAR_M:g} m':>9}")
    for key in ("delta1", "delta2", "delta3", "rel", "rmse_m", "log10", "pcd_m"):
        split = f" {_fmt(near[key]):>9} {_fmt(far[key]):>9}" if key != "pcd_m" else ""
        print(f"{key:<8} {_fmt(m[key]):>8} {_fmt(PAPER_ZOEDEPTH_MAV[key]):>22}{split}")
    print(f"{'coverage':<8} {_fmt(m['coverage']):>8}   (share of valid ground-truth pixels with an estimate)")
    return 0


def add_command(subparsers: CommandSet) -> None:
    from ..cli import add_config_arguments

    p = subparsers.add_parser(
        "eval-depth",
        help="fly the configured episode and print the paper's depth metrics of the depth plugin",
        description=__doc__.split("\n\n")[1] if __doc__ else None,
    )
    add_config_arguments(p)
    p.add_argument("--frames", type=int, default=None, metavar="N", help="stop after N evaluated frames (default: the whole episode)")
    p.add_argument(
        "--max-depth-m", type=float, default=DEFAULT_MAX_DEPTH_M,
        help=f"ignore ground truth farther than this (default {DEFAULT_MAX_DEPTH_M:g}, ZoeDepth's NYU evaluation range; inf: all)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=_cmd)
