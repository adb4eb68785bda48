"""Same config and seed give the same run; different seeds give different runs."""

from __future__ import annotations

import math

import numpy as np

from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.interfaces import Context
from mononav_core.types import Setpoint
from mononav_vehicles.sim import SimVehicle

CFG = {
    "world": {"family": "open-hall-columns"},
    "camera": {"intrinsics": WOLFWHOOP_WT05.scaled(96, 72).to_dict(), "artifacts": {"noise_std": 3.0, "blobs_per_frame": 1.0}},
}


def run(seed: int, observe_every: int = 1):
    v = SimVehicle(SimVehicle.Params.model_validate(CFG), Context(seed=seed))
    v.start()
    frames, states = {}, []
    for k in range(24):
        v.apply(Setpoint(0.6, 0.05, 0.4 * math.sin(0.5 * k), 0.4, 0.2))
        if k % observe_every == 0:
            obs = v.observe()
            states.append(obs.state.T_world_body)
            if obs.frame is not None:
                frames[obs.frame.index] = (obs.frame.image, obs.frame.T_world_camera, obs.ground_truth.depth_m)
    return frames, states, v.ground_truth_summary(), v.true_state().T_world_body


def test_same_seed_same_run():
    a, b = run(4), run(4)
    assert a[0].keys() == b[0].keys() and len(a[0]) >= 4
    for i in a[0]:
        for x, y in zip(a[0][i], b[0][i]):
            assert np.array_equal(x, y)
    assert all(np.array_equal(x, y) for x, y in zip(a[1], b[1]))
    assert a[2] == b[2] and np.array_equal(a[3], b[3])


def test_different_seeds_differ():
    a, b = run(4), run(5)
    common = sorted(a[0].keys() & b[0].keys())
    assert common
    assert not np.array_equal(a[0][common[0]][0], b[0][common[0]][0])  # world/texture/artifacts
    assert not np.allclose(a[1][-1], b[1][-1])  # odometry noise


def test_observing_less_often_does_not_change_the_frames():
    """Frames are rendered lazily; a frame's pixels depend only on its capture, not on when
    (or whether) the earlier frames were looked at."""
    every, sparse = run(4, 1), run(4, 3)
    common = sorted(every[0].keys() & sparse[0].keys())
    assert common
    for i in common:
        assert np.array_equal(every[0][i][0], sparse[0][i][0])
    assert np.array_equal(every[3], sparse[3])
