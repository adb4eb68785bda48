"""The oracle: exact ground truth, or ZoeDepth-like error calibrated to the paper's Table 1."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from mononav_core.camera import KINECT
from mononav_core.commands.eval_depth import DEFAULT_MAX_DEPTH_M
from mononav_core.depth_metrics import PAPER_ZOEDEPTH_MAV, DepthMetricsAccumulator, compute_depth_metrics
from mononav_core.errors import InputError
from mononav_core.frames import camera_mount
from mononav_core.geometry import pose_2d
from mononav_core.interfaces import GROUND_TRUTH, Context
from mononav_core.testing.depth import DepthEstimatorContract, hallway_depth_set, make_view
from mononav_core.types import View
from mononav_depth.oracle import OracleDepth

# Stated tolerance of the zoedepth profile against Table 1: absolute for the deltas and log10,
# relative for REL, RMSE and PCD. PCD is the one the error model reaches least on these
# corridors (grazing walls move little perpendicular to themselves; docs/perception.md).
# Measured over 8 seeds (320x240, test scenes below, independent frames), mean [min, max]:
#   analytic hallways (10 views x 3 frames): delta1 0.624 [0.556, 0.672], delta2 0.846 [0.828, 0.876],
#     delta3 0.918 [0.898, 0.941], REL 0.508 [0.413, 0.560], RMSE 1.26 [1.13, 1.39] m,
#     log10 0.125 [0.109, 0.133], PCD 0.294 [0.249, 0.339] m
#   simulator hallways (20 views x 2 frames): delta1 0.637 [0.548, 0.683], delta2 0.875 [0.850, 0.896],
#     delta3 0.942 [0.928, 0.959], REL 0.425 [0.359, 0.492], RMSE 1.18 [1.03, 1.28] m,
#     log10 0.112 [0.101, 0.124], PCD 0.296 [0.256, 0.348] m
# The spread comes mostly from the rare outlier blobs (0.41 per view).
TOLERANCE = {"delta1": 0.08, "delta2": 0.05, "delta3": 0.06, "log10": 0.025}
RELATIVE_TOLERANCE = {"rel": 0.25, "rmse_m": 0.35, "pcd_m": 0.4}


def oracle(noise="zoedepth", seed=0, **kw):
    return OracleDepth(OracleDepth.Params(noise=noise, **kw), Context(seed=seed))


class TestOracleExactContract(DepthEstimatorContract):
    @pytest.fixture
    def estimator(self):
        return oracle("none")


class TestOracleZoeDepthContract(DepthEstimatorContract):
    @pytest.fixture
    def estimator(self):
        return oracle("zoedepth", seed=5)

    @pytest.fixture
    def make_estimator(self):
        return lambda: oracle("zoedepth", seed=5)


def with_gt(view: View, gt: np.ndarray, frame_index: int = 0, view_index: int = 0) -> View:
    return View(view.image, view.camera, view.T_world_camera, 0.0, view_index=view_index,
                frame_index=frame_index, ground_truth_depth_m=gt)


def test_requires_ground_truth_and_says_so():
    est = oracle()
    assert GROUND_TRUTH in est.requires and est.input_camera == KINECT
    with pytest.raises(InputError, match="ground-truth depth.*simulator"):
        est.estimate(make_view(KINECT, with_ground_truth=False))
    bad = with_gt(make_view(KINECT), np.ones((10, 10), np.float32))
    with pytest.raises(InputError, match="does not match the view camera"):
        est.estimate(bad)


def test_exact_profile_returns_the_ground_truth():
    view = make_view(KINECT, with_ground_truth=True)
    gt = view.ground_truth_depth_m.copy()
    gt[:5, :5] = np.nan
    gt[5, 5] = 0.0
    d = oracle("none").estimate(with_gt(view, gt)).depth_m
    ok = np.isfinite(gt) & (gt > 0)
    np.testing.assert_array_equal(d[ok], gt[ok])
    assert np.isnan(d[~ok]).all()


def test_noise_is_seeded_per_run_frame_and_view():
    view = make_view(KINECT.scaled(160, 120), with_ground_truth=True)
    a = oracle(seed=1).estimate(view).depth_m
    np.testing.assert_array_equal(a, oracle(seed=1).estimate(view).depth_m)
    assert not np.allclose(a, oracle(seed=2).estimate(view).depth_m)
    gt = view.ground_truth_depth_m
    assert not np.allclose(a, oracle(seed=1).estimate(with_gt(view, gt, frame_index=view.frame_index + 1)).depth_m)
    assert not np.allclose(a, oracle(seed=1).estimate(with_gt(view, gt, frame_index=view.frame_index, view_index=1)).depth_m)


def test_noisy_depth_keeps_nan_and_the_model_range():
    view = make_view(KINECT.scaled(160, 120), with_ground_truth=True)
    gt = view.ground_truth_depth_m.copy()
    gt[:, :10] = np.nan
    d = oracle().estimate(with_gt(view, gt)).depth_m
    assert np.isnan(d[:, :10]).all() and np.isfinite(d[:, 10:]).all()
    assert d[:, 10:].max() <= 10.0  # ZoeD_N's output range


def test_params_are_validated():
    with pytest.raises(ValidationError, match="noise"):
        OracleDepth.Params(noise="gaussian")
    with pytest.raises(ValidationError, match="unknown camera"):
        OracleDepth.Params(input_camera="gopro")
    cam = KINECT.scaled(320, 240)
    assert oracle(input_camera=cam.to_dict()).input_camera == cam


def metrics_over(views_gt, camera, est, frames=3):
    """Table 1's metrics (means over images) of one estimator, or pooled over a list of them
    (several seeds: Table 1 is a data-set figure, one seed's draw of errors is not)."""
    acc = DepthMetricsAccumulator()
    base = make_view(camera)
    for one in (est if isinstance(est, (list, tuple)) else [est]):
        for f in range(frames):
            for i, gt in enumerate(views_gt):
                d = one.estimate(with_gt(base, gt, frame_index=100 * f + i)).depth_m
                # eval-depth's protocol: ground truth beyond ZoeD_N's 10 m range is not scored.
                acc.add(compute_depth_metrics(d, gt, camera, max_depth_m=DEFAULT_MAX_DEPTH_M))
    return acc.mean().as_dict()


def check_against_table1(m):
    for key, tol in TOLERANCE.items():
        assert abs(m[key] - PAPER_ZOEDEPTH_MAV[key]) <= tol, f"{key} {m[key]:.3f} vs paper {PAPER_ZOEDEPTH_MAV[key]} (tolerance {tol})"
    for key, tol in RELATIVE_TOLERANCE.items():
        paper = PAPER_ZOEDEPTH_MAV[key]
        assert abs(m[key] - paper) <= tol * paper, f"{key} {m[key]:.3f} vs paper {paper} (tolerance {tol:.0%})"


def test_zoedepth_profile_lands_near_table1_on_analytic_hallways():
    cam = KINECT.scaled(320, 240)
    # Independent frames: Table 1 is per image, and persistence (tested below) only couples them.
    m = metrics_over(hallway_depth_set(cam), cam, oracle(seed=11, correlation_frames=0))
    check_against_table1(m)


def test_zoedepth_profile_lands_near_table1_on_simulator_hallways():
    sim = pytest.importorskip("mononav_vehicles.sim.vehicle", reason="the sim vehicle plugin is not installed")
    cam = KINECT.scaled(320, 240)
    views = []
    for family in ("straight-hallway", "t-intersection"):
        v = sim.SimVehicle(sim.SimVehicle.Params(world={"family": family}), Context(seed=1))
        sx, sy = v.world.start_xy_m
        yaw0 = v.world.start_yaw_rad
        for k in range(5):
            x, y = sx + 1.5 * k * np.cos(yaw0), sy + 1.5 * k * np.sin(yaw0)
            for dyaw in (-0.2, 0.2):
                T = pose_2d(x, y, v.params.takeoff_height_m, yaw0 + dyaw) @ camera_mount(0.0)
                views.append(v.render_depth(cam, T))
        v.close()
    m = metrics_over(views, cam, [oracle(seed=s, correlation_frames=0) for s in range(10, 14)], frames=1)
    check_against_table1(m)


def scale_errors(est, view, frames):
    """Per-frame log scale error of the oracle on one view (median log ratio; blobs and noise
    move the median little)."""
    gt = view.ground_truth_depth_m
    out = []
    for f in frames:
        d = est.estimate(with_gt(view, gt, frame_index=f)).depth_m
        out.append(float(np.nanmedian(np.log(d / gt))))
    return np.array(out)


def test_persistent_error_correlates_consecutive_frames_only():
    view = make_view(KINECT.scaled(80, 60), with_ground_truth=True)
    frames = range(0, 120)
    persistent = scale_errors(oracle(seed=3, correlation_frames=8), view, frames)
    independent = scale_errors(oracle(seed=3, correlation_frames=0), view, frames)
    lag1 = lambda x: float(np.corrcoef(x[1:], x[:-1])[0, 1])
    # AR(1) with rho = exp(-1/8) = 0.88 (plus the unchanged near-field bias in the median).
    assert lag1(persistent) > 0.7
    assert abs(lag1(independent)) < 0.3
    # The spread of the error over frames is the same: only its persistence changes.
    assert 0.6 < np.std(persistent) / np.std(independent) < 1.6


def test_persistent_error_does_not_depend_on_what_the_estimator_saw_before():
    view = make_view(KINECT.scaled(80, 60), with_ground_truth=True)
    gt = view.ground_truth_depth_m
    a = oracle(seed=4, correlation_frames=8)
    for f in range(10):
        a.estimate(with_gt(view, gt, frame_index=f))
    later = a.estimate(with_gt(view, gt, frame_index=10)).depth_m
    fresh = oracle(seed=4, correlation_frames=8).estimate(with_gt(view, gt, frame_index=10)).depth_m
    np.testing.assert_array_equal(later, fresh)
    with pytest.raises(ValidationError, match="correlation_frames"):
        OracleDepth.Params(correlation_frames=-1)
