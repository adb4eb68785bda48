"""The oracle: exact ground truth, or ZoeDepth-like error calibrated to the paper's Table 1."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from mononav_core.camera import KINECT
from mononav_core.depth_metrics import PAPER_ZOEDEPTH_MAV, DepthMetricsAccumulator, compute_depth_metrics
from mononav_core.errors import InputError
from mononav_core.frames import camera_mount
from mononav_core.geometry import pose_2d
from mononav_core.interfaces import GROUND_TRUTH, Context
from mononav_core.testing.depth import DepthEstimatorContract, hallway_depth_set, make_view
from mononav_core.types import View
from mononav_depth.oracle import OracleDepth

# Stated tolerance of the zoedepth profile against Table 1 (absolute). REL and PCD are the
# ones the error model does not reach on these scenes (see docs/perception.md): their bands
# say how far off they are allowed to be, not that they match.
# Measured over 8 seeds (bench: 320x240, test scenes below), mean [min, max]:
#   analytic hallways (10 views x 3 frames): delta1 0.676 [0.649, 0.711], delta2 0.875 [0.862, 0.895],
#     delta3 0.945 [0.929, 0.968], REL 0.391 [0.288, 0.456], RMSE 0.98 [0.77, 1.16] m,
#     log10 0.105 [0.091, 0.111], PCD 0.246 [0.225, 0.270] m
#   simulator hallways (20 views x 2 frames): delta1 0.692 [0.657, 0.718], delta2 0.897 [0.871, 0.910],
#     delta3 0.954 [0.939, 0.967], REL 0.361 [0.320, 0.420], RMSE 1.08 [0.97, 1.21] m,
#     log10 0.098 [0.092, 0.108], PCD 0.282 [0.263, 0.302] m
# The REL spread comes from the rare outlier blobs (0.43 per view).
TOLERANCE = {"delta1": 0.11, "delta2": 0.07, "delta3": 0.03, "log10": 0.025, "rmse_m": 0.3}
REL_RANGE = (0.26, 0.55)
PCD_RANGE = (0.2, 0.35)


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
    acc = DepthMetricsAccumulator()
    base = make_view(camera)
    for f in range(frames):
        for i, gt in enumerate(views_gt):
            d = est.estimate(with_gt(base, gt, frame_index=100 * f + i)).depth_m
            acc.add(compute_depth_metrics(d, gt, camera))
    return acc.mean().as_dict()


def check_against_table1(m):
    for key, tol in TOLERANCE.items():
        assert abs(m[key] - PAPER_ZOEDEPTH_MAV[key]) <= tol, f"{key} {m[key]:.3f} vs paper {PAPER_ZOEDEPTH_MAV[key]} (tolerance {tol})"
    assert REL_RANGE[0] <= m["rel"] <= REL_RANGE[1], f"REL {m['rel']:.3f} outside {REL_RANGE}"
    assert PCD_RANGE[0] <= m["pcd_m"] <= PCD_RANGE[1], f"PCD {m['pcd_m']:.3f} outside {PCD_RANGE}"


def test_zoedepth_profile_lands_near_table1_on_analytic_hallways():
    cam = KINECT.scaled(320, 240)
    m = metrics_over(hallway_depth_set(cam), cam, oracle(seed=11))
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
    m = metrics_over(views, cam, oracle(seed=12), frames=2)
    check_against_table1(m)
