"""The collision monitor's geometry and decisions (mononav_core/collision_monitor.py), on
synthetic depth frames: the arc checked is the arc flown (a slowed setpoint too), the swept
check against brute force (seeded random cases), what it cannot see, the relative motion since a
frame, and the settings' one-line errors. Episodes in the simulator: test_collision_monitor_runs.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mononav_core.camera import PinholeCamera
from mononav_core.collision_monitor import (SLOWDOWN, STOP, CollisionMonitor, CollisionMonitorSettings, arc_poses,
                                            nearest_surface_m, segment_distances)
from mononav_core.errors import ConfigError
from mononav_core.frames import camera_mount
from mononav_core.geometry import pose_2d
from mononav_core.pipeline import FrameRecord
from mononav_core.testing.planners import fly_setpoints
from mononav_core.types import DepthImage, Frame, Observation, Setpoint, VehicleState, View

CAM = PinholeCamera(80, 60, 66.6, 66.6, 39.5, 29.5)
T_BODY_CAMERA = camera_mount(0.0)
HEIGHT = 0.4


# -- helpers -------------------------------------------------------------------------------------
def render_walls(walls, camera=CAM, T_body_camera=T_BODY_CAMERA, body_xyyaw=(0.0, 0.0, 0.0)):
    """Exact z-depth (HxW float32, NaN: nothing) of vertical wall segments ((x0, y0), (x1, y1)),
    floor to 2 m high, seen from a body at height HEIGHT placed at ``body_xyyaw``."""
    x, y, yaw = body_xyyaw
    T_world_camera = pose_2d(x, y, HEIGHT, yaw) @ T_body_camera
    v, u = np.mgrid[0:camera.height, 0:camera.width].astype(np.float64)
    rays_c = np.stack([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, np.ones_like(u)], -1)
    R, o = T_world_camera[:3, :3], T_world_camera[:3, 3]
    rays = rays_c @ R.T  # world direction per unit z-depth
    depth = np.full(u.shape, np.inf)
    for (a, b) in walls:
        a, b = np.asarray(a, float), np.asarray(b, float)
        e = b - a
        # o + z r = a + t e (in xy): solve for z, t.
        det = rays[..., 0] * (-e[1]) - rays[..., 1] * (-e[0])
        with np.errstate(divide="ignore", invalid="ignore"):
            dx, dy = a[0] - o[0], a[1] - o[1]
            z = (dx * (-e[1]) - dy * (-e[0])) / det
            t = (rays[..., 0] * dy - rays[..., 1] * dx) / det
        height = o[2] + z * rays[..., 2]
        hit = np.isfinite(z) & (z > 1e-6) & (t >= 0) & (t <= 1) & (height >= 0) & (height <= 2.0)
        depth = np.where(hit & (z < depth), z, depth)
    return np.where(np.isfinite(depth), depth, np.nan).astype(np.float32), T_world_camera


def frame_record(depth_m, T_world_camera, time_s=0.0, index=0):
    frame = Frame(np.zeros((CAM.height, CAM.width, 3), np.uint8), CAM, time_s, T_world_camera, index)
    state = VehicleState(time_s, T_world_camera @ np.linalg.inv(T_BODY_CAMERA))
    view = View(frame.image, CAM, T_world_camera, time_s, frame_index=index)
    return FrameRecord(Observation(state, frame), (view,), (DepthImage(depth_m, CAM),))


def exact_monitor(**settings):
    """A monitor that takes depth as exact (k = 1, every pixel), without the map."""
    base = dict(depth_near_factor=1.0, depth_near_knee_m=0.0, block_angle_rad=0.0, use_map=False, latency_s=0.0)
    return CollisionMonitor(CollisionMonitorSettings(**{**base, **settings}), T_BODY_CAMERA)


def state_at(x=0.0, y=0.0, yaw=0.0, t=0.0, velocity=(0.0, 0.0, 0.0)):
    return VehicleState(t, pose_2d(x, y, HEIGHT, yaw), velocity_body_m_s=np.array(velocity, float))


def surface_points(depth_m, T_world_camera):
    """World points of every valid pixel of a depth image."""
    v, u = np.nonzero(np.isfinite(depth_m))
    z = depth_m[v, u].astype(np.float64)
    p = np.stack([(u - CAM.cx) / CAM.fx * z, (v - CAM.cy) / CAM.fy * z, z, np.ones_like(z)], 0)
    return (T_world_camera @ p)[:3].T


def swept_distance(setpoint, length_m, points, half_height_m, step_m=0.002):
    """Brute force: smallest horizontal distance from the arc of ``setpoint`` (from the origin,
    heading +x, at HEIGHT), sampled every 2 mm up to ``length_m``, to ``points`` within the
    body's height band."""
    v = math.hypot(setpoint.vx_m_s, setpoint.vy_m_s)
    s = np.arange(0.0, length_m + step_m, step_m)
    arc = arc_poses(setpoint.vx_m_s / v, setpoint.vy_m_s / v, setpoint.yaw_rate_rad_s / v, s)[:, :2]
    band = points[np.abs(points[:, 2] - HEIGHT) <= half_height_m]
    if not len(band):
        return np.inf
    d = np.linalg.norm(arc[:, None, :] - band[None, :, :2], axis=-1)
    return float(d.min())


# -- the arc ---------------------------------------------------------------------------------------
def test_arc_poses_are_the_arc_the_setpoints_fly():
    rng = np.random.default_rng(0)
    for _ in range(20):
        vx, vy, w, T = rng.uniform(-1, 1), rng.uniform(-0.5, 0.5), rng.uniform(-2, 2), rng.uniform(0.05, 2)
        end, yaw = fly_setpoints([Setpoint(vx, vy, w, HEIGHT, T)], substeps=2000)
        pose = arc_poses(vx, vy, w, np.array([T]))[0]
        np.testing.assert_allclose(pose[:2], end[-1], atol=1e-5)
        assert pose[2] == pytest.approx(yaw, abs=1e-9)


def test_a_slowed_setpoint_flies_the_same_arc():
    """(s vx, s vy, s w, T / s): the same curvature and length, so the same path, only slower."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        sp = Setpoint(rng.uniform(0.1, 1), rng.uniform(-0.3, 0.3), rng.uniform(-2, 2), HEIGHT, rng.uniform(0.05, 1))
        s = rng.uniform(0.2, 1.0)
        slow = Setpoint(s * sp.vx_m_s, s * sp.vy_m_s, s * sp.yaw_rate_rad_s, HEIGHT, sp.duration_s / s)
        fractions = np.linspace(0, 1, 11)
        fast_path = arc_poses(sp.vx_m_s, sp.vy_m_s, sp.yaw_rate_rad_s, fractions * sp.duration_s)
        slow_path = arc_poses(slow.vx_m_s, slow.vy_m_s, slow.yaw_rate_rad_s, fractions * slow.duration_s)
        np.testing.assert_allclose(slow_path, fast_path, atol=1e-9)
        np.testing.assert_allclose(fly_setpoints([slow])[0], fly_setpoints([sp])[0], atol=1e-6)


def test_the_monitor_slows_by_that_scaling():
    # 0.5 m/s for 0.1 s, 0.5 s to stop: the stop zone reaches 0.3 + 0.16 m, the slowdown zone 0.55 + 0.26 m.
    wall, T = render_walls([((0.7, -3.0), (0.7, 3.0))])
    monitor = exact_monitor()
    monitor.add_frame(frame_record(wall, T), 0.0)
    sp = Setpoint(0.5, 0.05, 0.3, HEIGHT, 0.1)
    d = monitor.check(sp, state_at(), 0.0)
    assert d.zone == SLOWDOWN and 0 < d.scale < 1
    s = d.scale
    assert (d.setpoint.vx_m_s, d.setpoint.vy_m_s, d.setpoint.yaw_rate_rad_s) == pytest.approx((s * 0.5, s * 0.05, s * 0.3))
    assert d.setpoint.duration_s == pytest.approx(0.1 / s) and d.setpoint.height_m == HEIGHT


def test_the_approach_profile_slows_more_the_nearer_the_conflict():
    """slowdown_profile approach: in the slowdown zone the scale falls with the free length left
    (between slowdown_scale and min_scale), so the body is slow before the stop zone; the constant
    profile flies every such setpoint at slowdown_scale. Neither stops outside the stop zone."""
    sp = Setpoint(0.5, 0.0, 0.0, HEIGHT, 0.1)
    scales = {"constant": [], "approach": []}
    for wall_x in np.linspace(0.52, 0.78, 8):  # inside the slowdown zone (0.81 m), outside the stop zone (0.46 m)
        wall, T = render_walls([((wall_x, -3.0), (wall_x, 3.0))])
        for profile in scales:
            monitor = exact_monitor(slowdown_profile=profile)
            monitor.add_frame(frame_record(wall, T), 0.0)
            d = monitor.check(sp, state_at(), 0.0)
            assert d.zone == SLOWDOWN, (profile, wall_x, d.reason)
            scales[profile].append(d.scale)
    s = CollisionMonitorSettings()
    assert scales["constant"] == pytest.approx([s.slowdown_scale] * 8)
    approach = np.array(scales["approach"])
    assert np.all(np.diff(approach) >= -1e-12), approach  # farther walls: never slower
    assert approach[0] < 0.6 * s.slowdown_scale and approach[-1] == pytest.approx(s.slowdown_scale)
    assert np.all((approach >= s.min_scale) & (approach <= s.slowdown_scale))


# -- the swept check against brute force -------------------------------------------------------------
def test_segment_distances_match_brute_force():
    rng = np.random.default_rng(2)
    for case in range(60):
        m, n = rng.integers(1, 6), rng.integers(1, 8)
        points = np.column_stack([rng.uniform(-1, 1, (m, 2)), rng.uniform(-0.1, 0.1, m)])
        near = rng.uniform(-1.5, 1.5, (n, 3))
        far = near + rng.uniform(-1, 1, (n, 3)) * rng.choice([0.0, 1.0], (n, 3), p=[0.2, 0.8])
        inflation = rng.uniform(0, 0.05, n) * rng.integers(0, 2)
        hh = rng.uniform(0.02, 0.2)
        got = segment_distances(points, near, far, inflation, hh)
        t = np.linspace(0, 1, 4001)
        want = np.full(m, np.inf)
        lo, hi = points[:, 2].min() - hh, points[:, 2].max() + hh
        for k in range(n):
            seg = near[k] + t[:, None] * (far[k] - near[k])
            inb = seg[(seg[:, 2] >= lo - inflation[k] - 1e-12) & (seg[:, 2] <= hi + inflation[k] + 1e-12)]
            if len(inb):
                d = np.linalg.norm(points[:, None, :2] - inb[None, :, :2], axis=-1).min(axis=1) - inflation[k]
                want = np.minimum(want, d)
        seg_len = np.linalg.norm(far - near, axis=1).max()
        finite = np.isfinite(want)
        assert np.array_equal(np.isfinite(got), finite) or np.all(got[~finite] < np.inf), f"case {case}"
        # Never more than the true distance; at most one brute-force step less.
        assert np.all(got[finite] <= want[finite] + 1e-9), f"case {case}: {got} > {want}"
        assert np.all(got[finite] >= want[finite] - seg_len / 4000 - 1e-9), f"case {case}: {got} << {want}"


def test_segment_distance_is_a_lower_bound_for_every_surface_the_reading_allows():
    """Surfaces anywhere within ``inflation`` of a segment and in the band of heights are never
    nearer (horizontally) than the bound."""
    rng = np.random.default_rng(3)
    for case in range(60):
        points = np.column_stack([rng.uniform(-0.5, 0.5, (4, 2)), rng.uniform(-0.05, 0.05, 4)])
        near = rng.uniform(-1, 1, (3, 3))
        far = near + rng.uniform(-0.5, 0.5, (3, 3))
        inflation = rng.uniform(0, 0.05, 3)
        hh = 0.08
        got = segment_distances(points, near, far, inflation, hh)
        for k in range(3):
            t = rng.uniform(0, 1, 500)
            dirs = rng.normal(size=(500, 3))
            dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
            q = near[k] + t[:, None] * (far[k] - near[k]) + dirs * inflation[k] * rng.uniform(0, 1, (500, 1))
            q = q[(q[:, 2] >= points[:, 2].min() - hh) & (q[:, 2] <= points[:, 2].max() + hh)]
            if len(q):
                d = np.linalg.norm(points[:, None, :2] - q[None, :, :2], axis=-1).min(axis=1)
                assert np.all(d >= got - 1e-9), f"case {case}"


@pytest.mark.parametrize("seed", range(4))
def test_the_swept_check_against_brute_force(seed):
    """Random walls and setpoints, exact depth: whatever the monitor lets fly keeps the stop zone
    clear over the arc it allows before a stop could happen (own arc + scaled reaction distance),
    and it never stops a setpoint whose path at the smallest scale is clear by a sample spacing."""
    rng = np.random.default_rng(100 + seed)
    settings = CollisionMonitorSettings(depth_near_factor=1.0, depth_near_knee_m=0.0, block_angle_rad=0.0,
                                        use_map=False, latency_s=0.0, slow_unseen_turns=False)
    r_stop = settings.body_radius_m + settings.stop_margin_m
    h = settings.sample_spacing_m
    tried = {None: 0, SLOWDOWN: 0, STOP: 0}
    for case in range(25):
        walls = []
        for _ in range(rng.integers(1, 4)):
            c = rng.uniform([0.3, -1.5], [2.5, 1.5])
            a = rng.uniform(0, np.pi)
            half = rng.uniform(0.1, 1.0)
            walls.append((c - half * np.array([np.cos(a), np.sin(a)]), c + half * np.array([np.cos(a), np.sin(a)])))
        depth, T = render_walls(walls)
        seen = surface_points(depth, T)
        monitor = CollisionMonitor(settings, T_BODY_CAMERA)
        monitor.add_frame(frame_record(depth, T), 0.0)
        sp = Setpoint(rng.uniform(0.2, 1.0), rng.uniform(-0.1, 0.1), rng.uniform(-1.0, 1.0), HEIGHT, rng.uniform(0.1, 0.6))
        d = monitor.check(sp, state_at(), 0.0)
        tried[d.zone] += 1
        v = math.hypot(sp.vx_m_s, sp.vy_m_s)
        own, react = v * sp.duration_s, v * monitor.reaction_s()
        if d.zone != STOP:
            allowed = own + d.scale * react
            clear = swept_distance(sp, allowed, seen, settings.body_half_height_m)
            start = swept_distance(sp, 0.0, seen, settings.body_half_height_m)
            assert clear >= min(r_stop, start) - 1e-9, f"case {case}: flies within {clear:.3f} m ({d})"
        else:
            smallest = max(settings.min_scale, sp.duration_s / monitor.max_duration_s)
            conflict = swept_distance(sp, own + smallest * react, seen, settings.body_half_height_m)
            assert conflict < r_stop + h, f"case {case}: stopped with {conflict:.3f} m clear"
    assert tried[None] and tried[STOP], tried  # the cases reach both ends


def test_the_near_field_law_is_inverted_on_the_conservative_side():
    """Readings made by the law the settings describe (knee 2.01 m, exponent 0.353, at most 3.41
    times too far) with a scale error up to the margin never stand for a surface nearer than
    nearest_surface_m says; without the scale error, the bound is the truth."""
    rng = np.random.default_rng(4)
    g = rng.uniform(0.05, 6.0, 5000)
    law = np.where(g < 2.01, np.minimum(2.01 * (g / 2.01) ** 0.353, 3.41 * g), g)
    for margin in (1.0, 1.3):
        d = law * rng.uniform(1.0 / margin, margin, g.shape)
        assert np.all(nearest_surface_m(d, margin, 2.01, 0.353, 3.41) <= g + 1e-9)
    np.testing.assert_allclose(nearest_surface_m(law, 1.0, 2.01, 0.353, 3.41), g, rtol=1e-9)
    assert nearest_surface_m(np.array([3.0]), 2.0)[0] == 1.5  # no law: d / k


def test_a_conservative_depth_factor_only_adds_conflicts():
    wall, T = render_walls([((1.6, -3.0), (1.6, 3.0))])
    sp = Setpoint(0.5, 0.0, 0.0, HEIGHT, 0.5)
    decisions = []
    for k in (1.0, 2.0):
        monitor = exact_monitor(depth_near_factor=k)
        monitor.add_frame(frame_record(wall, T), 0.0)
        decisions.append(monitor.check(sp, state_at(), 0.0))
    assert decisions[0].zone is None and decisions[1].zone is not None  # 1.6 m read as possibly 0.8 m


# -- what it cannot see, and the motion since a frame -------------------------------------------------
def test_a_turn_out_of_view_is_slowed_to_what_was_seen():
    wall, T = render_walls([((4.0, -5.0), (4.0, 5.0))])  # far: only the view matters
    monitor = exact_monitor()
    monitor.add_frame(frame_record(wall, T), 0.0)
    straight = monitor.check(Setpoint(0.5, 0.0, 0.0, HEIGHT, 0.1), state_at(), 0.0)
    assert straight.zone is None
    sharp = monitor.check(Setpoint(0.5, 0.0, 2.0, HEIGHT, 0.1), state_at(), 0.0)  # radius 0.25 m: leaves the 62 deg view
    assert sharp.zone == SLOWDOWN and sharp.source == "unseen" and sharp.scale < 1
    blind = exact_monitor()  # no frame at all: only the body's own space (0.1 m) is known
    # 5 cm of own arc and, at min_scale, 0.2 x 0.5 m/s x 0.5 s of reaction: it stops within the body's space.
    d = blind.check(Setpoint(0.5, 0.0, 0.5, HEIGHT, 0.1), state_at(), 0.0)
    assert d.source == "unseen" and d.scale == pytest.approx(blind.settings.min_scale)
    # A sideways turn (rrtstar's follower at a sharp corner), 0.73 s of reaction: at min_scale it
    # would still end 2 cm beyond what anything saw, so it is stopped (slowed, it crept into an
    # unseen wall 5 cm a setpoint).
    late = exact_monitor(latency_s=0.23)
    d = late.check(Setpoint(0.0, -0.5, -1.0, HEIGHT, 0.1), state_at(), 0.0)
    assert d.zone == STOP and d.source == "unseen", d.reason
    d = blind.check(Setpoint(0.5, 0.0, 0.5, HEIGHT, 1.0), state_at(), 0.0)  # its own arc leaves the body's space
    assert d.zone == STOP and d.source == "unseen"


def test_the_motion_since_the_frame_comes_from_the_setpoints_flown():
    wall, T = render_walls([((2.0, -3.0), (2.0, 3.0))])
    sp = Setpoint(0.5, 0.0, 0.0, HEIGHT, 0.1)
    monitor = exact_monitor(odometry_check=False, max_frame_age_s=5.0)
    monitor.add_frame(frame_record(wall, T), 0.0)
    assert monitor.check(sp, state_at(), 0.0).zone is None  # 2 m ahead: clear
    monitor.flown(Setpoint(0.5, 0.0, 0.0, HEIGHT, 2.8), 0.0)  # 1.4 m flown since the frame
    assert monitor.check(sp, state_at(), 2.8).zone is not None  # now 0.6 m ahead
    # The odometry's relative motion (here 2.0 m, the commanded 1.4 m) can only add conflicts.
    quiet = exact_monitor(odometry_check=False, max_frame_age_s=5.0, slowdown_distance_m=0.0)
    odo = exact_monitor(odometry_check=True, max_frame_age_s=5.0, slowdown_distance_m=0.0)
    wall, T = render_walls([((2.4, -3.0), (2.4, 3.0))])
    for m in (quiet, odo):
        m.add_frame(frame_record(wall, T), 0.0)
        m.flown(Setpoint(0.5, 0.0, 0.0, HEIGHT, 2.8), 0.0)
    a = quiet.check(sp, state_at(x=2.0), 2.8)
    b = odo.check(sp, state_at(x=2.0), 2.8)
    assert a.zone is None and b.zone is not None


def test_the_present_speed_counts_in_the_reaction_distance():
    wall, T = render_walls([((0.8, -3.0), (0.8, 3.0))])
    sp = Setpoint(0.1, 0.0, 0.0, HEIGHT, 0.1)
    monitor = exact_monitor(slowdown_distance_m=0.0)
    monitor.add_frame(frame_record(wall, T), 0.0)
    assert monitor.check(sp, state_at(), 0.0).zone is None  # at rest, 0.1 m/s stops well before 0.8 m
    fast = monitor.check(sp, state_at(velocity=(1.5, 0.0, 0.0)), 0.0)  # still at 1.5 m/s: 0.75 m to stop
    assert fast.zone == STOP


def test_old_frames_are_dropped_and_off_checks_nothing():
    wall, T = render_walls([((0.25, -3.0), (0.25, 3.0))])
    sp = Setpoint(0.5, 0.0, 0.0, HEIGHT, 0.1)
    monitor = exact_monitor(max_frame_age_s=0.5)
    monitor.add_frame(frame_record(wall, T), 0.0)
    assert monitor.check(sp, state_at(), 0.2).zone == STOP
    assert monitor.check(sp, state_at(), 0.8).zone is None  # the frame is too old (the map would speak)
    off = exact_monitor(enabled=False)
    off.active = False
    off.add_frame(frame_record(wall, T), 0.0)
    assert off.check(sp, state_at(), 0.0).zone is None and off.report()["enabled"] is False


def test_a_nan_map_answer_counts_as_no_clearance():
    monitor = exact_monitor(use_map=True)
    d = monitor.check(Setpoint(0.5, 0.0, 0.0, HEIGHT, 0.1), state_at(), 0.0, lambda p: np.full(len(p), np.nan))
    assert d.zone == STOP and d.source == "map"


# -- settings --------------------------------------------------------------------------------------
@pytest.mark.parametrize("value, enabled", [(False, False), (True, True), ("off", False), ("on", True), ({"enabled": False}, False)])
def test_settings_words(value, enabled):
    assert CollisionMonitorSettings.model_validate(value).enabled is enabled


@pytest.mark.parametrize("value, words", [
    ("maybe", "expected on, off or a mapping"),
    ({"slowdown_margin_m": 0.01, "stop_margin_m": 0.05}, "slowdown_margin_m (0.01) must be >= stop_margin_m"),
    ({"stop_margn_m": 0.1}, "stop_margn_m"),
    ({"body_radius_m": -1}, "body_radius_m"),
    ({"horizon_s": float("nan")}, "horizon_s"),
])
def test_settings_errors_are_one_line(tmp_path, registry, value, words):
    from core_helpers import write_toy_config
    from mononav_core.config import load_config

    path = write_toy_config(tmp_path, run={"collision_monitor": value})
    with pytest.raises(ConfigError) as err:
        load_config(path, registry)
    message = str(err.value)
    assert "\n" not in message and "run.collision_monitor" in message and words in message, message
