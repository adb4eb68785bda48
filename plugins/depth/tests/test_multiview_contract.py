"""The depth-estimator contract suite, run on the multiview estimator."""

import numpy as np
import pytest

from mononav_core.camera import PinholeCamera
from mononav_core.frames import T_BODY_CAMERA_FORWARD
from mononav_core.geometry import pose_2d
from mononav_core.interfaces import Context
from mononav_core.testing.depth import DepthEstimatorContract
from mononav_core.types import View
from mononav_depth.multiview import MultiViewParams, MultiViewStereoDepth
from mononav_depth.mvs_synthetic import hallway_planes, render

SMALL = PinholeCamera(160, 120, 80.0, 80.0, 79.5, 59.5)


def _build():
    return MultiViewStereoDepth(MultiViewParams(resolution=(160, 120)), Context(seed=1))


class TestMultiViewContract(DepthEstimatorContract):
    @pytest.fixture
    def estimator(self):
        return _build()

    @pytest.fixture
    def view_camera(self):
        return SMALL

    @pytest.fixture
    def make_estimator(self):
        return _build

    def test_values_are_nan_or_positive_finite_metres(self, estimator, view):
        # The contract's version asks for depth from a single view with no history, which a
        # multi-view estimator cannot give: without history the answer is all NaN (checked
        # here), and the value checks run on a view that has a history.
        assert np.isnan(estimator.estimate(view, ()).depth_m).all()
        planes = hallway_planes()
        views = []
        for i in range(5):
            T = pose_2d(0.1 * i, 0.0, 1.2, 0.0) @ T_BODY_CAMERA_FORWARD
            views.append(View(render(SMALL, T, planes)[0], SMALL, T, 0.1 * i, frame_index=i))
        d = estimator.estimate(views[-1], views[:-1]).depth_m
        known = ~np.isnan(d)
        assert np.all(np.isfinite(d[known])) and np.all(d[known] > 0)
        assert known.any(), "no depth at all on a textured hallway with a history"
        assert np.nanmedian(d) < 1000.0
