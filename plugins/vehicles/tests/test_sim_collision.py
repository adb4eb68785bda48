"""Exact collisions of the body sphere with the world, and ground-truth clearance."""

from __future__ import annotations

import numpy as np
import pytest

from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.interfaces import Context
from mononav_core.types import Setpoint
from mononav_vehicles.sim import SimVehicle

SMALL = WOLFWHOOP_WT05.scaled(80, 60).to_dict()
R = 0.07
END_WALL_FACE_X = 8.0 - 0.05  # straight hallway of length 8: end wall centred on x = 8, 0.1 m thick


def make(**world):
    cfg = {
        "world": {"family": "straight-hallway", "length_m": 8.0, **world},
        "camera": {"intrinsics": SMALL, "frame_rate_hz": 2.0},
        "odometry": {"enabled": False},
        "body_radius_m": R,
    }
    return SimVehicle(SimVehicle.Params.model_validate(cfg), Context(seed=0))


def fly(v, setpoint, seconds):
    for _ in range(int(round(seconds / setpoint.duration_s))):
        ev = v.apply(setpoint)
        if ev.collision:
            return ev
    return ev


def test_flying_into_the_end_wall_collides_where_the_sphere_touches_it():
    v = make()
    v.start()
    ev = fly(v, Setpoint(1.0, 0.0, 0.0, 0.4, 0.25), 12.0)
    assert ev.collision
    point = np.asarray(ev.collision_point_world_m)
    assert point[0] == pytest.approx(END_WALL_FACE_X, abs=1e-3)
    assert abs(point[1]) < 0.02 and point[2] == pytest.approx(0.4, abs=0.02)
    s = v.true_state()
    assert s.position_m[0] == pytest.approx(END_WALL_FACE_X - R, abs=1e-3)  # stopped at contact
    summary = v.ground_truth_summary()
    assert summary["collision_point_world_m"] == pytest.approx(point.tolist())
    assert summary["min_true_clearance_m"] == pytest.approx(R, abs=1e-3)
    # crashed from then on: it does not move, and keeps reporting the collision
    t = v.clock_s()
    again = v.apply(Setpoint(1.0, 0.0, 0.0, 0.4, 0.25))
    assert again.collision and np.allclose(v.true_state().position_m, s.position_m)
    assert v.clock_s() == pytest.approx(t + 0.25)


def test_a_clear_corridor_is_no_collision_and_clearance_is_exact():
    v = make()
    v.start()
    ev = fly(v, Setpoint(0.8, 0.0, 0.0, 0.4, 0.25), 6.0)
    assert not ev.collision and not v.crashed
    summary = v.ground_truth_summary()
    assert summary["collision_point_world_m"] is None
    # nearest surface along the centre line at 0.4 m: the floor (0.4 m), walls are 1.2 m away
    assert summary["min_true_clearance_m"] == pytest.approx(0.4, abs=0.01)
    assert summary["true_distance_m"] == pytest.approx(v.true_state().position_m[0], abs=0.02)


@pytest.mark.parametrize("gap_m, hits", [(0.004, False), (-0.004, True)])
def test_grazing_a_side_wall_is_decided_exactly(gap_m, hits):
    """Flying parallel to the left wall with the sphere 4 mm clear of it, or 4 mm into it."""
    face_y = 1.25 - 0.05
    y = face_y - R - gap_m
    v = make(start_xy_m=[0.0, float(face_y - R - 0.01)])
    v.start()
    # step sideways to the test line, slowly (ideal lateral move with a long settle)
    v.apply(Setpoint(0.0, (y - v.true_state().position_m[1]) / 2.0, 0.0, 0.4, 2.0))
    v.apply(Setpoint(0.0, 0.0, 0.0, 0.4, 2.0))
    if not v.crashed:
        fly(v, Setpoint(1.0, 0.0, 0.0, 0.4, 0.25), 4.0)
    assert v.crashed == hits


def test_distances_agree_with_python_fcl():
    """The distance query that decides collisions equals python-fcl's sphere-to-mesh distance."""
    fcl = pytest.importorskip("fcl")
    v = make(obstacles=[{"kind": "column", "center_xy_m": [3.0, 0.3], "radius_m": 0.25},
                        {"kind": "box", "center_xy_m": [5.0, -0.5], "size_m": [0.4, 0.6, 0.8], "yaw_deg": 30}])
    w = v.world
    model = fcl.BVHModel()
    model.beginModel(len(w.vertices_m), len(w.triangles))
    model.addSubModel(w.vertices_m.astype(np.float64), w.triangles.astype(np.int64))
    model.endModel()
    mesh = fcl.CollisionObject(model, fcl.Transform())
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(0.5, 7.5, 40), rng.uniform(-1.0, 1.0, 40), rng.uniform(0.2, 2.2, 40)])
    ours = v.scene.distance(points)
    for p, d in zip(points, ours):
        sphere = fcl.CollisionObject(fcl.Sphere(R), fcl.Transform(np.asarray(p, float)))
        theirs = fcl.distance(sphere, mesh, fcl.DistanceRequest(), fcl.DistanceResult())
        if d > R:
            assert theirs == pytest.approx(d - R, abs=1e-4)
        else:
            assert theirs <= 1e-6


def test_landing_on_the_floor_is_not_a_collision():
    v = make()
    v.start()
    v.apply(Setpoint(0.3, 0.0, 0.0, 0.4, 0.5))
    v.land()
    assert not v.crashed
    assert v.true_state().height_m == pytest.approx(R + 0.02, abs=0.011)
