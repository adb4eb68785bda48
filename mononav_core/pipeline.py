"""Per-frame perception pipeline: retarget -> estimate depth per view -> integrate into the map.

Shared by the navigation loop, ``reconstruct``, ``replay`` and ``eval-depth``, so every entry
point processes frames the same way.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any, Optional

import numpy as np

from .camera import CameraModel, PinholeCamera, camera_from_spec
from .config import RetargetSettings
from .depth_envelope import UNDECLARED_ENVELOPE, DepthErrorEnvelope
from .errors import ConfigError, PluginFailure, plugin_call
from .geometry import check_rigid
from .interfaces import GROUND_TRUTH, DepthEstimator, MapBackend
from .retarget import Retargeter
from .types import DepthImage, Observation, View

__all__ = ["DepthEstimate", "FramePipeline", "FrameRecord", "PluginFailure", "resolve_view_camera"]


@dataclass(frozen=True)
class FrameRecord:
    """One processed frame: the observation, its views and their depth (index-aligned)."""

    observation: Observation
    views: tuple[View, ...]
    depths: tuple[DepthImage, ...]
    timings_ms: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class DepthEstimate:
    """A frame's views and their depth, estimated but not yet fused (index-aligned); the
    observation it came from travels with it, so fusion uses that frame's own pose."""

    observation: Observation
    views: tuple[View, ...]
    depths: tuple[DepthImage, ...]
    timings_ms: dict[str, Any] = field(default_factory=dict)


def resolve_view_camera(settings: RetargetSettings, depth: DepthEstimator[Any], vehicle_camera: CameraModel) -> PinholeCamera:
    """The pinhole camera views are rendered in: the config's, else the estimator's, else the
    vehicle camera without distortion."""
    cam = settings.camera
    if cam != "auto":
        try:
            return camera_from_spec(cam, "retarget.camera").pinhole()
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
    wanted = depth.input_camera
    return wanted if wanted is not None else vehicle_camera.pinhole()


class FramePipeline:
    """Turns observations into fused depth, keeping each view slot's history for the estimator."""

    def __init__(
        self,
        vehicle_camera: CameraModel,
        depth: DepthEstimator[Any],
        map: Optional[MapBackend[Any]],
        settings: RetargetSettings,
        ground_truth_views: bool = False,
        names: Optional[dict[str, Any]] = None,
    ) -> None:
        self.depth = depth
        self.map = map
        self.names = names or {}
        self.view_camera = resolve_view_camera(settings, depth, vehicle_camera)
        self.retargeter = Retargeter(
            vehicle_camera, self.view_camera, settings.views_yaw_deg, settings.views_pitch_deg, settings.interpolation
        )
        self.attach_ground_truth = ground_truth_views or GROUND_TRUTH in depth.requires
        envelope = getattr(depth, "error_envelope", None)
        # Readings outside the estimator's declared range are not measurements (24 N12: depth of
        # 3e38 m everywhere would otherwise read as open space); they are dropped and counted.
        self.envelope = envelope if isinstance(envelope, DepthErrorEnvelope) else UNDECLARED_ENVELOPE
        self.out_of_range_pixels = 0
        slots = len(self.retargeter.tables)
        self._history: list[deque[View]] = [deque(maxlen=max(0, depth.history_frames)) for _ in range(slots)]
        self.frames = 0
        self._refuse_blind_views(settings)

    def _refuse_blind_views(self, settings: RetargetSettings) -> None:
        """A view that sees no pixel of the physical camera can never map anything (e.g. yaw 180 deg)."""
        for i, table in enumerate(self.retargeter.tables):
            if table.coverage <= 0.0:
                yaw = settings.views_yaw_deg[i] if i < len(settings.views_yaw_deg) else "?"
                raise ConfigError(
                    f"retarget.views_yaw_deg[{i}]: the view at yaw {yaw} deg, pitch {settings.views_pitch_deg} deg "
                    f"sees nothing of the vehicle camera; choose views within its field of view"
                )

    def _with_ground_truth(self, view: View, observation: Observation) -> View:
        gt = observation.ground_truth
        if gt is None:
            return view
        if gt.render_depth is not None:
            depth = gt.render_depth(view.camera, gt.T_world_camera @ view.T_camera_view)
        elif gt.depth_m is not None:
            depth = self.retargeter.remap_depth(gt.depth_m, view.view_index)
        else:
            return view
        return replace(view, ground_truth_depth_m=np.asarray(depth, dtype=np.float32))

    def process(self, observation: Observation) -> Optional[FrameRecord]:
        """Estimate and fuse one observation's frame (None when it has no frame)."""
        estimate = self.estimate(observation)
        return None if estimate is None else self.fuse(estimate)

    def estimate(self, observation: Observation) -> Optional[DepthEstimate]:
        """Retarget the frame and estimate each view's depth; touches the estimator and its
        history, never the map (so it can run on a worker thread while the map is read)."""
        frame = observation.frame
        if frame is None:
            return None
        timings = {}
        t0 = time.perf_counter()
        check_rigid(frame.T_world_camera, f"frame {frame.index} pose")
        views = self.retargeter.views(frame)
        timings["retarget_ms"] = (time.perf_counter() - t0) * 1e3
        if self.attach_ground_truth:
            t_gt = time.perf_counter()
            views = [self._with_ground_truth(v, observation) for v in views]
            timings["ground_truth_ms"] = (time.perf_counter() - t_gt) * 1e3
        depths = []
        t_depth = 0.0
        depth_name = self.names.get("depth", type(self.depth).__name__)
        for view, history in zip(views, self._history):
            t1 = time.perf_counter()
            with plugin_call("depth", depth_name, frame.index):
                depth = self.depth.estimate(view, tuple(history))
            if not isinstance(depth, DepthImage) or depth.depth_m.shape != view.camera.shape:
                raise PluginFailure(
                    f"depth plugin {depth_name!r} returned {type(depth).__name__} "
                    f"{getattr(getattr(depth, 'depth_m', None), 'shape', '')} on frame {frame.index}; "
                    f"expected a DepthImage of shape {view.camera.shape}",
                    kind="depth", name=depth_name, frame=frame.index,
                )
            # Pixels of a rotated view that fall outside the physical camera were filled black:
            # whatever the estimator said there is not a measurement.
            depth = self.retargeter.mask_uncovered(depth, view.view_index)
            depth = self._drop_out_of_range(depth)
            t_depth += time.perf_counter() - t1
            history.append(view)
            depths.append(depth)
        timings["depth_ms"] = t_depth * 1e3
        return DepthEstimate(observation, tuple(views), tuple(depths), timings)

    def _drop_out_of_range(self, depth: DepthImage) -> DepthImage:
        d = depth.depth_m
        with np.errstate(invalid="ignore"):
            # NaN and +-inf stay as they are (the blind-flight watch counts infinities on their own).
            bad = np.isfinite(d) & (d > 0) & ~self.envelope.in_range(d)
        count = int(np.count_nonzero(bad))
        if not count:
            return depth
        self.out_of_range_pixels += count
        return DepthImage(np.where(bad, np.float32(np.nan), d).astype(np.float32, copy=False), depth.camera)

    def fuse(self, estimate: DepthEstimate) -> FrameRecord:
        """Integrate each view's depth at that view's own pose (derived from the estimated
        frame's ``T_world_camera``, never from a newer state)."""
        frame = estimate.observation.frame
        t0 = time.perf_counter()
        if self.map is not None:
            map_name = self.names.get("map", type(self.map).__name__)
            for view, depth in zip(estimate.views, estimate.depths):
                if np.any(depth.valid):
                    assert frame is not None  # an estimated observation has its frame
                    with plugin_call("map", map_name, frame.index):
                        self.map.integrate(depth, view.T_world_camera, view.image)
        timings = dict(estimate.timings_ms, integrate_ms=(time.perf_counter() - t0) * 1e3)
        self.frames += 1
        return FrameRecord(estimate.observation, estimate.views, estimate.depths, timings)
