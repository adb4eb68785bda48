"""Depth-estimator contract suite and analytic ground truth for depth tests.

Use in a plugin's tests::

    import pytest
    from mononav_core.testing.depth import DepthEstimatorContract

    class TestMyDepthContract(DepthEstimatorContract):
        @pytest.fixture
        def estimator(self):
            return MyDepth(MyDepth.Params(), Context(seed=1))

Optionally override ``view_camera`` (a smaller pinhole camera keeps slow models fast) or
``make_estimator`` (a second, identically built instance for the determinism check).

The suite checks what the pipeline relies on: ``estimate`` returns a :class:`DepthImage` in
the view's camera, HxW float32, every value NaN or a positive finite distance in metres; a
view whose image has the wrong shape or dtype is refused with an error that says so; the
same view gives the same depth (and a second identically built estimator agrees).
Estimators that require ``ground_truth`` get views carrying analytic corridor depth.
"""

from __future__ import annotations

from typing import Any, Callable, Optional, Sequence

import numpy as np
import pytest

from ..camera import KINECT, PinholeCamera
from ..errors import MonoNavError
from ..frames import T_BODY_CAMERA_FORWARD
from ..geometry import pose_2d
from ..interfaces import GROUND_TRUTH, DepthEstimator
from ..types import DepthImage, View

__all__ = ["Box", "render_box_world_depth", "hallway_depth", "hallway_depth_set", "textured_image",
           "make_view", "DepthEstimatorContract"]

# A hallway as an axis-aligned box in the world frame (z up): ``(min_xyz, max_xyz)``.
Box = tuple[Sequence[float], Sequence[float]]


def _ray_box_exit(origin: np.ndarray, dirs: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance along each ray from an origin inside the box to where it leaves the box."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hi = (hi - origin) / dirs
        t_lo = (lo - origin) / dirs
    t = np.where(dirs > 0, t_hi, np.where(dirs < 0, t_lo, np.inf))
    return t.min(axis=1)


def _ray_box_entry(origin: np.ndarray, dirs: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Slab test: distance to where each ray enters a solid box (inf when it misses)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - origin) / dirs
        t2 = (hi - origin) / dirs
    t1 = np.where(np.isnan(t1), -np.inf, t1)
    t2 = np.where(np.isnan(t2), np.inf, t2)
    t_near = np.minimum(t1, t2).max(axis=1)
    t_far = np.maximum(t1, t2).min(axis=1)
    hit = (t_near <= t_far) & (t_far > 0) & (t_near > 0)
    return np.where(hit, t_near, np.inf)


def render_box_world_depth(
    camera: PinholeCamera,
    T_world_camera: np.ndarray,
    room: Box,
    obstacles: Sequence[Box] = (),
) -> np.ndarray:
    """Exact z-depth (HxW float32 m) of the inside of an axis-aligned ``room`` with solid
    axis-aligned ``obstacles``, seen by ``camera`` at ``T_world_camera`` (inside the room)."""
    rays_camera = camera.ray_directions().reshape(-1, 3)
    R, origin = T_world_camera[:3, :3], T_world_camera[:3, 3]
    dirs = rays_camera @ R.T
    t = _ray_box_exit(origin, dirs, np.asarray(room[0], float), np.asarray(room[1], float))
    for lo, hi in obstacles:
        t = np.minimum(t, _ray_box_entry(origin, dirs, np.asarray(lo, float), np.asarray(hi, float)))
    z = t * rays_camera[:, 2]
    z[~np.isfinite(z) | (z <= 0)] = np.nan
    return z.reshape(camera.shape).astype(np.float32)


def hallway_depth(
    camera: PinholeCamera = KINECT,
    x_m: float = 0.0,
    y_m: float = 0.0,
    height_m: float = 0.4,
    yaw_rad: float = 0.0,
    width_m: float = 2.5,
    ceiling_m: float = 2.6,
    length_m: float = 12.0,
    obstacles: Sequence[Box] = (),
) -> np.ndarray:
    """z-depth of a box corridor (floor at z=0, walls at y = +-width/2, far end at x=length)
    seen by a forward camera on a level vehicle at (x, y, height) heading ``yaw_rad``.
    Defaults follow the simulator's hallways (2.5 m wide, 2.6 m high, flight at 0.4 m)."""
    T_world_camera = pose_2d(x_m, y_m, height_m, yaw_rad) @ T_BODY_CAMERA_FORWARD
    room = ((-1.0, -width_m / 2, 0.0), (length_m, width_m / 2, ceiling_m))
    return render_box_world_depth(camera, T_world_camera, room, obstacles)


def hallway_depth_set(camera: PinholeCamera = KINECT) -> list[np.ndarray]:
    """A fixed set of corridor views (positions, headings, heights, a few obstacles) used to
    calibrate and test depth error models without the simulator."""
    pillar = ((4.0, 0.4, 0.0), (4.4, 1.25, 2.6))
    box = ((6.0, -1.25, 0.0), (6.6, -0.4, 0.8))
    column = ((3.0, -0.2, 0.0), (3.3, 0.1, 2.6))
    settings: list[dict[str, Any]] = [
        dict(x_m=0.0),
        dict(x_m=2.0, yaw_rad=0.25),
        dict(x_m=1.0, yaw_rad=-0.3, obstacles=(pillar,)),
        dict(x_m=3.0, obstacles=(box,)),
        dict(x_m=0.5, y_m=0.5, yaw_rad=0.45, obstacles=(pillar, box)),
        dict(x_m=5.0, yaw_rad=0.1, height_m=0.6),
        dict(x_m=7.0, yaw_rad=-0.2, length_m=10.0),
        dict(x_m=1.5, height_m=0.3, obstacles=(box, column)),
        dict(x_m=0.0, y_m=-0.4, yaw_rad=0.15, obstacles=(column,)),
        dict(x_m=8.0, width_m=2.2, length_m=11.0),
    ]
    return [hallway_depth(camera, **s) for s in settings]


def textured_image(camera: PinholeCamera, seed: int = 0) -> np.ndarray:
    """An HxWx3 uint8 image with smooth structure and some texture (not plain noise)."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    base = 127 + 60 * np.sin(u / 17.0)[..., None] * np.cos(v / 23.0)[..., None] * np.array([1.0, 0.6, 0.3])
    noise = rng.normal(0, 20, size=(camera.height, camera.width, 3))
    return np.clip(base + noise, 0, 255).astype(np.uint8)


def make_view(camera: PinholeCamera, with_ground_truth: bool = False, seed: int = 0, frame_index: int = 0) -> View:
    gt = hallway_depth(camera) if with_ground_truth else None
    return View(
        image=textured_image(camera, seed),
        camera=camera,
        T_world_camera=pose_2d(0.0, 0.0, 1.0, 0.0) @ T_BODY_CAMERA_FORWARD,
        timestamp_s=0.1 * frame_index,
        frame_index=frame_index,
        ground_truth_depth_m=gt,
    )


def _same_depth(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(np.isnan(a), np.isnan(b)) and np.allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=1e-5, atol=1e-6))


class DepthEstimatorContract:
    """Subclass and provide an ``estimator`` fixture (see the module docstring)."""

    @pytest.fixture
    def estimator(self) -> DepthEstimator[Any]:  # pragma: no cover - subclasses provide it
        raise NotImplementedError("provide an `estimator` fixture building your DepthEstimator")

    @pytest.fixture
    def view_camera(self, estimator: DepthEstimator[Any]) -> PinholeCamera:
        cam = estimator.input_camera
        return cam if cam is not None else KINECT

    @pytest.fixture
    def make_estimator(self) -> Optional[Callable[[], DepthEstimator[Any]]]:
        """A callable building a second estimator identical to ``estimator`` (None: skip that check)."""
        return None

    @pytest.fixture
    def view(self, estimator: DepthEstimator[Any], view_camera: PinholeCamera) -> View:
        return make_view(view_camera, with_ground_truth=GROUND_TRUTH in estimator.requires, seed=3, frame_index=2)

    # -- the contract ---------------------------------------------------------------------------
    def test_declares_input_camera_and_history(self, estimator: DepthEstimator[Any]) -> None:
        cam = estimator.input_camera
        assert cam is None or type(cam) is PinholeCamera, f"input_camera must be a PinholeCamera or None, got {cam!r}"
        assert isinstance(estimator.history_frames, int) and estimator.history_frames >= 0

    def test_estimate_is_float32_depth_in_the_view_camera(self, estimator: DepthEstimator[Any], view: View) -> None:
        depth = estimator.estimate(view, ())
        assert isinstance(depth, DepthImage)
        assert depth.camera == view.camera
        assert depth.depth_m.shape == view.camera.shape
        assert depth.depth_m.dtype == np.float32

    def test_values_are_nan_or_positive_finite_metres(self, estimator: DepthEstimator[Any], view: View) -> None:
        d = estimator.estimate(view, ()).depth_m
        known = ~np.isnan(d)
        assert np.all(np.isfinite(d[known])), "depth must be NaN or finite (no inf)"
        assert np.all(d[known] > 0), "depth must be positive where it is not NaN"
        assert known.any(), "the estimator returned no depth at all on a textured view"
        assert np.nanmedian(d) < 1000.0, "depth is in metres; a median above 1 km looks like millimetres"

    def test_rejects_image_of_wrong_shape(self, estimator: DepthEstimator[Any], view: View) -> None:
        h, w = view.camera.shape
        bad = View(np.zeros((h // 2, w, 3), np.uint8), view.camera, view.T_world_camera, view.timestamp_s,
                   ground_truth_depth_m=view.ground_truth_depth_m)
        with pytest.raises((ValueError, MonoNavError), match="shape"):
            estimator.estimate(bad, ())

    def test_rejects_image_without_three_channels(self, estimator: DepthEstimator[Any], view: View) -> None:
        h, w = view.camera.shape
        bad = View(np.zeros((h, w), np.uint8), view.camera, view.T_world_camera, view.timestamp_s,
                   ground_truth_depth_m=view.ground_truth_depth_m)
        with pytest.raises((ValueError, MonoNavError), match="shape"):
            estimator.estimate(bad, ())

    def test_rejects_image_of_wrong_dtype(self, estimator: DepthEstimator[Any], view: View) -> None:
        bad = View(view.image.astype(np.float32) / 255.0, view.camera, view.T_world_camera, view.timestamp_s,
                   ground_truth_depth_m=view.ground_truth_depth_m)
        with pytest.raises((ValueError, MonoNavError), match="dtype|uint8"):
            estimator.estimate(bad, ())

    def test_is_deterministic(self, estimator: DepthEstimator[Any], view: View, make_estimator: Optional[Callable[[], DepthEstimator[Any]]]) -> None:
        a = estimator.estimate(view, ()).depth_m
        b = estimator.estimate(view, ()).depth_m
        assert _same_depth(a, b), "the same view gave different depth"
        if make_estimator is not None:
            other: DepthEstimator[Any] = make_estimator()
            try:
                c = other.estimate(view, ()).depth_m
            finally:
                other.close()
            assert _same_depth(a, c), "two identically built estimators disagree"
