"""The paper's depth metrics against values computed by hand on tiny arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mononav_core.camera import PinholeCamera
from mononav_core.depth_metrics import (
    DepthMetricsAccumulator,
    compute_depth_metrics,
    point_cloud_distance,
)


def test_pixel_metrics_by_hand():
    gt = np.array([[1.0, 2.0], [4.0, np.nan]], np.float32)
    est = np.array([[1.2, 3.0], [2.0, 5.0]], np.float32)
    m = compute_depth_metrics(est, gt)
    # ratios max(d/g, g/d): 1.2, 1.5, 2.0 (the NaN ground-truth pixel is not counted)
    assert m.pixels == 3 and m.coverage == 1.0
    assert m.delta1 == pytest.approx(1 / 3)  # 1.2 < 1.25
    assert m.delta2 == pytest.approx(2 / 3)  # 1.5 < 1.5625
    assert m.delta3 == pytest.approx(2 / 3)  # 2.0 > 1.953
    assert m.rel == pytest.approx((0.2 / 1 + 1.0 / 2 + 2.0 / 4) / 3, rel=1e-6)
    assert m.rmse_m == pytest.approx(math.sqrt((0.04 + 1.0 + 4.0) / 3), rel=1e-6)
    expected_log10 = (abs(math.log10(1.2)) + abs(math.log10(1.5)) + abs(math.log10(0.5))) / 3
    assert m.log10 == pytest.approx(expected_log10, rel=1e-6)
    assert math.isnan(m.pcd_m)  # no camera given


def test_missing_estimates_are_left_out_and_reported_as_coverage():
    gt = np.full((2, 2), 2.0, np.float32)
    est = np.array([[2.0, np.nan], [0.0, 2.0]], np.float32)
    m = compute_depth_metrics(est, gt)
    assert m.pixels == 2 and m.coverage == 0.5 and m.rel == 0.0 and m.delta1 == 1.0


def test_depth_range_limits_the_ground_truth():
    gt = np.array([[1.0, 20.0]], np.float32)
    est = np.array([[1.0, 10.0]], np.float32)
    assert compute_depth_metrics(est, gt, max_depth_m=10.0).rel == 0.0
    assert compute_depth_metrics(est, gt).rel == pytest.approx(0.25)


def test_pcd_of_a_shifted_plane_is_the_shift():
    cam = PinholeCamera(40, 30, 40.0, 40.0, 19.5, 14.5)
    gt = np.full(cam.shape, 2.0, np.float32)
    # a fronto-parallel plane 0.1 m farther: each GT point's nearest estimated point is ~0.1 m away
    est = np.full(cam.shape, 2.1, np.float32)
    pcd = point_cloud_distance(est, gt, cam)
    assert 0.1 - 1e-6 <= pcd < 0.11
    assert point_cloud_distance(gt, gt, cam) == 0.0
    assert compute_depth_metrics(est, gt, cam).pcd_m == pytest.approx(pcd)


def test_pcd_by_hand_on_two_points():
    cam = PinholeCamera(2, 1, 1.0, 1.0, 0.5, 0.0)
    # pixel rays: u=0 -> x/z = -0.5, u=1 -> x/z = +0.5
    gt = np.array([[2.0, np.nan]], np.float32)
    est = np.array([[np.nan, 2.0]], np.float32)
    # GT point (-1, 0, 2), estimated point (1, 0, 2): distance 2
    assert point_cloud_distance(est, gt, cam) == pytest.approx(2.0)


def test_accumulator_averages_per_image():
    acc = DepthMetricsAccumulator()
    gt = np.ones((2, 2), np.float32)
    acc.add(compute_depth_metrics(np.ones((2, 2), np.float32), gt))
    acc.add(compute_depth_metrics(np.full((2, 2), 1.5, np.float32), gt))
    acc.add(compute_depth_metrics(np.full((2, 2), np.nan, np.float32), gt))
    m = acc.mean()
    assert len(acc) == 2 and acc.images_without_overlap == 1
    assert m.rel == pytest.approx(0.25) and m.delta1 == pytest.approx(0.5) and m.pixels == 8


def test_shape_mismatch_is_an_error():
    with pytest.raises(ValueError, match="does not match"):
        compute_depth_metrics(np.ones((2, 3)), np.ones((3, 2)))
