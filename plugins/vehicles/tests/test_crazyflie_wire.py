"""The Crazyflie vehicle through cflib's own link layer, checked on the bytes the fake firmware decodes."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("cflib")
pytest.importorskip("cv2")




import crazyflie_test_support as support  # noqa: E402
fake = support.fake

from mononav_vehicles.crazyflie.frames import crazyflie_state_to_T_world_body  # noqa: E402
from mononav_core.types import Setpoint  # noqa: E402
from mononav_vehicles.crazyflie.errors import CrazyflieError  # noqa: E402
from mononav_vehicles.crazyflie.params import CrazyflieParams  # noqa: E402




def test_takeoff_and_landing_ramps_on_the_wire(tmp_path, firmware):
    vehicle = support.build_vehicle(tmp_path, firmware.uri, height_m=0.6, land_duration_s=0.5)
    try:
        state = vehicle.start()
        # The estimator was reset through the param port, 1 then 0, before any setpoint.
        writes = [r.values for r in firmware.packets("param_write") if r.values[0] == "kalman.resetEstimation"]
        assert writes[:2] == [("kalman.resetEstimation", 1), ("kalman.resetEstimation", 0)]
        first_hover = firmware.packets("hover")[0].time_s
        assert all(r.time_s < first_hover for r in firmware.packets("param_write"))
        # Both log blocks were created with the variables the vehicle needs.
        created = {names for _, names in (r.values for r in firmware.packets("log_create"))}
        assert ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z", "stateEstimate.roll",
                "stateEstimate.pitch", "stateEstimate.yaw") in created
        assert ("pm.vbat", "kalman.varPX", "kalman.varPY", "kalman.varPZ") in created
        takeoff = firmware.packets("hover")
        heights = np.array([r.values[3] for r in takeoff])
        assert heights[0] < 0.15, "the ramp starts near the floor"
        assert np.all(np.diff(heights) >= -1e-6), "the takeoff ramp never goes down"
        assert heights[-1] == pytest.approx(0.6)
        assert np.all(np.array([r.values[:3] for r in takeoff])[:, :3] == 0.0)
        assert state.height_m == pytest.approx(0.6, abs=0.05)  # the fake climbed on those setpoints
        t_land = time.monotonic()
        vehicle.land()
        landing = support.hover_packets(firmware, t_land)
        z = np.array([r.values[3] for r in landing])
        assert z[0] > 0.45 and z[-1] < 0.1 and len(z) >= 6
        assert np.all(np.diff(z) <= 1e-6), "the landing ramp never goes up"
        stops = firmware.packets("stop")
        assert len(stops) == 1 and stops[0].time_s >= landing[-1].time_s
    finally:
        vehicle.close()
    n_hover = len(firmware.packets("hover"))
    time.sleep(0.1)
    assert len(firmware.packets("hover")) == n_hover, "nothing is sent after the stop setpoint"


@pytest.mark.parametrize("firmware", [7, 10], indirect=True)
def test_yaw_rate_sign_and_gains_reach_the_firmware(tmp_path, firmware):
    """Positive (left) yaw rate arrives as a counter-clockwise attitudeRate.yaw on both packet types."""
    vehicle = support.build_vehicle(tmp_path, firmware.uri, yvel_gain=0.015, yawrate_gain=1.25)
    try:
        vehicle.start()
        t0 = time.monotonic()
        events = vehicle.apply(Setpoint(0.3, 0.0, 0.5, 0.5, 0.4))
        assert not events.must_land, events.message
        flown = support.hover_packets(firmware, t0 + 0.05)
        vx, vy, yaw_ccw_deg_s, z, kind = flown[len(flown) // 2].values
        assert kind == (5 if firmware.protocol_version <= 8 else 10)
        assert vx == pytest.approx(0.3)
        assert yaw_ccw_deg_s == pytest.approx(math.degrees(0.5) * 1.25, rel=1e-5)
        assert vy == pytest.approx(0.015 * math.degrees(0.5), rel=1e-5)  # toward the turn (left)
        assert z == pytest.approx(0.5)
        obs = vehicle.observe()
        assert obs.state.yaw_rad > 0.1, "the fake turned left, and the logged yaw says so"
    finally:
        vehicle.close()


def test_setpoint_stream_survives_a_slow_depth_plugin(tmp_path, firmware):
    """Setpoints keep flowing, never faster than the configured rate, while the loop is busy
    between apply() calls. What the code guarantees is checked, not what a scheduler happens to
    do: the stream's own thread sends while the loop's sleeps, and its schedule never runs ahead
    of one setpoint a period (a loaded machine only slows it)."""
    rate_hz = 20.0
    vehicle = support.build_vehicle(tmp_path, firmware.uri, setpoint_rate_hz=rate_hz, hold_last_setpoint_s=0.2)
    try:
        vehicle.start()
        t0, sent0 = time.monotonic(), vehicle.streamer.sent
        slow_s = 0.6  # longer than the firmware's 0.5 s commander watchdog
        windows = []
        for _ in range(2):
            vehicle.observe()
            vehicle.apply(Setpoint(0.4, 0.0, 0.0, 0.5, 0.1))
            returned_s = time.monotonic()
            time.sleep(slow_s)  # a slow depth estimate: only the stream's thread can send now
            windows.append((returned_s, time.monotonic()))
        t1, sent1 = time.monotonic(), vehicle.streamer.sent
        assert sent1 - sent0 <= rate_hz * (t1 - t0) + 2, "never faster than setpoint_rate_hz"
        for start_s, end_s in windows:
            vx = [r.values[0] for r in support.hover_packets(firmware, start_s) if r.time_s <= end_s]
            # Sent while the loop slept: the setpoint held for hold_last_setpoint_s, then hover (a
            # 0.6 s sleep outlasts the 0.2 s hold however late the thread runs), never back.
            assert len(vx) >= 2 and vx[-1] == 0.0, f"the stream stalled while the loop was busy: {vx}"
            held = vx.index(0.0)
            assert vx[:held] == pytest.approx([0.4] * held) and vx[held:] == [0.0] * (len(vx) - held), vx
        assert any(r.values[0] == pytest.approx(0.4) for r in support.hover_packets(firmware, t0))
    finally:
        vehicle.close()


def test_fly_false_sends_no_motor_setpoints(tmp_path, firmware):
    vehicle = support.build_vehicle(tmp_path, firmware.uri, fly=False)
    try:
        vehicle.start()
        for _ in range(3):
            obs = vehicle.observe()
            events = vehicle.apply(Setpoint(0.5, 0.0, 0.3, 0.5, 0.05))
            assert not events.must_land, events.message
        assert obs.state.T_world_body.shape == (4, 4)
        vehicle.hover(0.05)
        vehicle.land()
    finally:
        vehicle.close()
    assert firmware.packets("hover") == []
    assert firmware.packets("stop") == []
    assert all(r.values[3] == 0 for r in firmware.packets("rpyt")), "only cflib's thrust-0 disconnect packet"
    assert firmware.packets("param_write"), "the estimator was still reset"


def test_frames_carry_the_body_pose_at_capture_time(tmp_path, firmware):
    vehicle = support.build_vehicle(tmp_path, firmware.uri)
    try:
        vehicle.start()
        vehicle.apply(Setpoint(0.5, 0.0, 0.4, 0.5, 0.2))
        frames = []
        for _ in range(40):
            obs = vehicle.observe()
            if obs.frame is not None:
                frames.append(obs.frame)
                if len(frames) == 3:
                    break
            time.sleep(0.02)
        assert [f.index for f in frames] == [0, 1, 2]
        frame = frames[-1]
        assert frame.image.shape == (support.HEIGHT, support.WIDTH, 3) and frame.image.dtype == np.uint8
        assert frame.image[0, 0, 0] == pytest.approx(255, abs=8), "BGR red -> RGB channel 0"
        history = vehicle._link.history
        expected = history.T_world_body_at(frame.timestamp_s) @ vehicle.T_body_camera
        np.testing.assert_allclose(frame.T_world_camera, expected, atol=1e-9)
        # And the state pose is exactly the one frame-conversion module's answer for the logged
        # values of the sample it came from (found by its time: the log thread keeps appending).
        (sample,) = [s for s in list(history._samples) if s.time_s == obs.state.time_s]
        np.testing.assert_allclose(
            obs.state.T_world_body,
            crazyflie_state_to_T_world_body(sample.x_m, sample.y_m, sample.z_m, sample.roll_deg,
                                            sample.pitch_deg, sample.yaw_deg),
        )
        # The camera looks along the body's forward axis: optical z = body x.
        np.testing.assert_allclose(frame.T_world_camera[:3, 2], expected[:3, 2])
    finally:
        vehicle.close()


def test_estimator_that_never_settles_gives_a_clear_error(tmp_path, firmware):
    firmware.variance_settles = False
    vehicle = support.build_vehicle(tmp_path, firmware.uri, estimator_settle_timeout_s=0.4)
    with pytest.raises(CrazyflieError, match="Kalman estimator did not settle within 0.4 s"):
        vehicle.start()
    refused_s = time.monotonic()
    reset_s = next(r.time_s for r in firmware.packets("param_write") if r.values == ("kalman.resetEstimation", 1))
    # It gave up on the configured 0.4 s, not on the default 10 s: the bound only tells the two
    # apart (a loaded machine stretches 0.4 s of polling, not to 5 s), it is not a latency figure.
    default_s = CrazyflieParams().estimator_settle_timeout_s
    assert default_s == 10.0 and refused_s - reset_s < default_s / 2
    assert firmware.packets("hover") == [], "no takeoff without a settled estimate"


def test_unreachable_crazyflie_gives_a_clear_error(tmp_path):
    fake.register(fake.FakeFirmware(name="placeholder"))  # the fake driver is installed, nobody at this URI
    vehicle = support.build_vehicle(tmp_path, "fake://nobody-here", connect_timeout_s=0.5)
    with pytest.raises(CrazyflieError, match="fake://nobody-here"):
        vehicle.start()
