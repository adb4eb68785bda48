"""Forced landings: low battery, geofence, camera timeout, lost link, silent state stream."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("cflib")
pytest.importorskip("cv2")




import crazyflie_test_support as support  # noqa: E402
fake = support.fake

from mononav_core.types import Setpoint  # noqa: E402
from mononav_vehicles.crazyflie.safety import BatteryMonitor, Geofence, staleness  # noqa: E402




def _fly_until_must_land(vehicle, setpoint, limit_s=30.0):
    # limit_s only ends a test whose event never comes; how soon it comes is the scheduler's business.
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit_s:
        vehicle.observe()
        events = vehicle.apply(setpoint)
        if events.must_land:
            return events
    raise AssertionError(f"no forced landing within {limit_s} s")


def _assert_hovered_then_landed(firmware, vehicle):
    """After the event (the caller has seen must_land): zero-velocity setpoints, then a
    descending ramp and the stop setpoint. Told by the order of the setpoints, not their times:
    the fake records every one the stream sends, in order, so those after the stream's count
    now were computed after the event (but one, computed before and still on its way)."""
    since = vehicle.streamer.sent + 1
    vehicle.hover(0.1)
    vehicle.land()
    assert len(firmware.packets("hover")) == vehicle.streamer.sent, "the fake saw every setpoint sent, in order"
    after = firmware.packets("hover")[since:]
    assert after and all(r.values[0] == 0.0 and r.values[2] == 0.0 for r in after)
    assert after[-1].values[3] < 0.2, "the landing ramp reached the floor"
    assert len(firmware.packets("stop")) == 1


def test_low_battery_lands(tmp_path, firmware):
    vehicle = support.build_vehicle(tmp_path, firmware.uri, battery_min_v=3.1, battery_low_duration_s=0.2)
    try:
        vehicle.start()
        events = vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.5, 0.1))
        assert not events.must_land
        firmware.vbat_v = 3.0  # arrives through pm.vbat in the health log block
        t_low = time.monotonic()
        events = _fly_until_must_land(vehicle, Setpoint(0.3, 0.0, 0.0, 0.5, 0.05))
        assert "battery low: 3.00 V" in events.message
        assert time.monotonic() - t_low >= 0.2, "the low voltage has to last battery_low_duration_s"
        # Latched: every later step says the same.
        assert vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.5, 0.05)).message == events.message
        _assert_hovered_then_landed(firmware, vehicle)
    finally:
        vehicle.close()


def test_brief_voltage_sag_is_ignored():
    monitor = BatteryMonitor(3.1, 0.5)
    assert monitor.update(3.0, 0.0) is None
    assert monitor.update(3.0, 0.4) is None
    assert monitor.update(3.3, 0.45) is None  # recovered
    assert monitor.update(3.0, 0.8) is None
    assert "battery low" in monitor.update(3.0, 1.31)
    assert BatteryMonitor(0.0, 0.0).update(1.0, 5.0) is None  # disabled


def test_geofence_exit_lands(tmp_path, firmware):
    vehicle = support.build_vehicle(tmp_path, firmware.uri, geofence_min_m=[-1.0, -1.0, 0.0],
                                    geofence_max_m=[0.3, 1.0, 1.5])
    try:
        vehicle.start()
        events = _fly_until_must_land(vehicle, Setpoint(1.0, 0.0, 0.0, 0.5, 0.05))
        assert events.message.startswith("geofence exit: estimate (")
        x = vehicle.observe().state.position_m[0]
        assert 0.3 < x < 0.5, "caught right after crossing x = 0.3 m"
        _assert_hovered_then_landed(firmware, vehicle)
    finally:
        vehicle.close()


def test_geofence_box_checks():
    fence = Geofence([-1, -2, 0], [5, 2, 2])
    assert fence.check(np.array([0.0, 0.0, 1.0])) is None
    assert "outside" in fence.check(np.array([0.0, 2.5, 1.0]))
    assert "outside" in fence.check(np.array([0.0, 0.0, -0.1]))
    assert Geofence(None, None).check(np.array([1e3, 1e3, 1e3])) is None


def test_camera_timeout_hovers_and_lands(tmp_path, firmware):
    video = support.write_video(tmp_path / "short.avi", frames=12, fps=30.0)  # 0.4 s of video
    vehicle = support.build_vehicle(tmp_path, firmware.uri, camera_source=str(video), camera_timeout_s=0.3,
                                    takeoff_duration_s=0.1, takeoff_hold_s=0.0)
    try:
        vehicle.start()
        events = _fly_until_must_land(vehicle, Setpoint(0.3, 0.0, 0.0, 0.5, 0.05))
        assert events.message.startswith("camera timeout: nothing new for")
        _assert_hovered_then_landed(firmware, vehicle)
    finally:
        vehicle.close()


def test_lost_link_stops_commanding_and_reports(tmp_path, firmware):
    vehicle = support.build_vehicle(tmp_path, firmware.uri)
    try:
        vehicle.start()
        vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.5, 0.1))
        firmware.drop_link("Too many packets lost!")
        events = vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.5, 0.2))
        assert events.must_land and "lost link to fake://" in events.message
        assert "Too many packets lost!" in events.message
        n = len(firmware.packets("hover"))
        vehicle.hover(0.1)
        vehicle.land()
        assert len(firmware.packets("hover")) == n, "no commands once the link is gone"
    finally:
        vehicle.close()


def test_silent_state_stream_is_a_lost_link(tmp_path, firmware):
    vehicle = support.build_vehicle(tmp_path, firmware.uri, state_timeout_s=0.2)
    try:
        vehicle.start()
        firmware.paused_logging = True
        events = _fly_until_must_land(vehicle, Setpoint(0.3, 0.0, 0.0, 0.5, 0.05))
        assert events.message.startswith("state estimate timeout")
    finally:
        vehicle.close()
    assert len(firmware.packets("stop")) == 1, "close() landed the vehicle that was still flying"


def test_staleness_counts_from_the_flight_start_when_nothing_came():
    assert staleness("camera", None, 10.0, 10.5, 1.0) is None
    assert staleness("camera", None, 10.0, 11.5, 1.0).startswith("camera timeout")
    assert staleness("camera", 11.2, 10.0, 11.5, 1.0) is None


class _Part:
    def __init__(self, fails: bool):
        self.fails, self.closed = fails, False

    def close(self):
        self.closed = True
        if self.fails:
            raise OSError("device gone")


def test_close_reports_a_failing_part_after_closing_the_others(tmp_path):
    from mononav_vehicles.crazyflie.errors import CrazyflieError

    vehicle = support.build_vehicle(tmp_path, "radio://0/80/2M/E7E7E7E7E7")
    keys, frames, link = _Part(False), _Part(True), _Part(False)
    vehicle._keys, vehicle._frames, vehicle._link = keys, frames, link
    with pytest.raises(CrazyflieError, match="closing the Crazyflie failed: camera: OSError: device gone"):
        vehicle.close()
    assert keys.closed and frames.closed and link.closed  # one failure does not leave the radio open
    vehicle.close()  # safe to call twice


# -- issue 24 item 2: the ending's last resort, the stop setpoint ---------------------------------
def test_a_hung_land_ends_in_the_stop_setpoint(tmp_path, firmware, monkeypatch):
    import threading

    from mononav_core.config_schema import RunSettings
    from mononav_core.episode.ending import CallLog, land

    settings = RunSettings.model_validate({"hover_before_land_s": 0.1, "ending": {"land_timeout_s": 0.5}})
    vehicle = support.build_vehicle(tmp_path, firmware.uri)
    release = threading.Event()
    try:
        vehicle.start()
        assert not vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.5, 0.1)).must_land
        assert firmware.state.motors_on
        monkeypatch.setattr(vehicle, "land", lambda: release.wait(60))  # a land that never returns
        log = CallLog()
        landing = land(vehicle, settings, True, log, lambda *_: None)
        assert landing.landed is False and log.motors_off is True, log.calls
        assert [(c["call"], c["ok"]) for c in log.calls] == [("hover", True), ("land", False), ("motors_off", True)]
        assert support.wait_until(lambda: len(firmware.packets("stop")) == 1, 5.0)
        assert not firmware.state.motors_on and not vehicle.streamer.running
    finally:
        release.set()
        vehicle.close()
    assert len(firmware.packets("stop")) == 1, "close() does not land again after the motors were cut"
    kinds = [r.kind for r in firmware.received if r.kind in ("hover", "stop")]
    assert kinds[-1] == "stop" and kinds.count("stop") == 1, "no setpoint after the stop setpoint"
