"""Manual override keys typed into a pseudo-terminal, checked on the setpoints the firmware receives."""

from __future__ import annotations

import math
import os
import pty
import termios
import time

import numpy as np
import pytest

pytest.importorskip("cflib")
pytest.importorskip("cv2")




import crazyflie_test_support as support  # noqa: E402
fake = support.fake

from mononav_core.types import Setpoint  # noqa: E402
from mononav_vehicles.crazyflie.errors import CrazyflieError  # noqa: E402
from mononav_vehicles.crazyflie.keyboard import KeyReader, terminal_available  # noqa: E402

_LONG_SETPOINT_S = 30.0  # a setpoint a key must cut short: flown out, it would last this long


@pytest.fixture
def terminal():
    """(master fd to type into, slave device path the vehicle reads)."""
    master, slave = pty.openpty()
    path = os.ttyname(slave)
    yield master, path
    os.close(master)
    os.close(slave)




def _keyboard_vehicle(tmp_path, firmware, device, **overrides):
    params = dict(keyboard="auto", keyboard_device=device, autonomy_at_start=False, manual_speed_m_s=0.5,
                  manual_yaw_rate_rad_s=0.7, manual_duration_s=0.4)
    params.update(overrides)
    return support.build_vehicle(tmp_path, firmware.uri, **params)


def test_key_reader_reads_a_pty_and_restores_its_mode(terminal):
    master, path = terminal
    assert terminal_available(path)
    fd = os.open(path, os.O_RDONLY | os.O_NOCTTY)
    before = termios.tcgetattr(fd)
    keys = []
    reader = KeyReader(keys.append, device_path=path)
    reader.start()
    during = termios.tcgetattr(fd)
    assert not during[3] & termios.ICANON and not during[3] & termios.ECHO, "cbreak mode: single keys, no echo"
    os.write(master, b"wAd")
    assert support.wait_until(lambda: len(keys) == 3)
    reader.close()
    reader.close()  # safe twice
    assert keys == ["w", "a", "d"]
    assert termios.tcgetattr(fd) == before, "the terminal mode is restored"
    os.close(fd)


def test_not_a_terminal(tmp_path):
    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    assert not terminal_available(str(plain))
    assert not terminal_available(str(tmp_path / "missing"))


def test_g_starts_autonomy_and_a_flies_the_left_primitive(tmp_path, firmware, terminal):
    master, path = terminal
    vehicle = _keyboard_vehicle(tmp_path, firmware, path)
    try:
        vehicle.start()
        planned = Setpoint(0.2, 0.0, 0.0, 0.5, 0.15)
        t0 = time.monotonic()
        events = vehicle.apply(planned)
        assert "press g" in events.message
        assert all(r.values[0] == 0.0 for r in support.hover_packets(firmware, t0)), "hovering before 'g'"
        os.write(master, b"g")
        assert support.wait_until(lambda: vehicle._autonomy)
        t1 = time.monotonic()
        assert vehicle.apply(planned).message == ""
        assert any(r.values[0] == pytest.approx(0.2) for r in support.hover_packets(firmware, t1)), \
            "planner setpoint flown"
        # 'a' overrides the planner with the left-most primitive for manual_duration_s. Told
        # apart by what was sent, in order, not by when: a loaded machine shifts the times.
        t2 = time.monotonic()  # before the key: the whole primitive is flown after this
        os.write(master, b"a")
        assert support.wait_until(lambda: vehicle._manual is not None)
        for _ in range(5):
            vehicle.apply(planned)  # the planner keeps asking for 0.2 m/s straight, 0.75 s in all
        flown = support.hover_packets(firmware, t2)
        manual = [i for i, r in enumerate(flown) if r.values[0] == pytest.approx(0.5)]
        assert manual, "V of the manual primitive, not the planner's 0.2"
        assert manual == list(range(manual[0], manual[-1] + 1)), "one primitive, never the planner's in between"
        assert len(manual) <= 0.4 * 20 + 2, "for T = 0.4 s at most (the stream sends one setpoint a period)"
        yaw = np.array([flown[i].values[2] for i in manual])
        peak = math.degrees(0.7) * 1.25  # A, through the yaw-rate gain
        assert np.all(yaw >= 0) and yaw.max() <= peak * (1 + 1e-5) and yaw.max() > 0.5 * peak, \
            f"a: turning left, up to A: {yaw}"
        after = flown[manual[-1] + 1:]
        assert after and after[0].values[0] == pytest.approx(0.2), "back to the planner after T"
        assert [k for _, k, _ in vehicle.key_log] == ["g", "a"]
    finally:
        vehicle.close()


def test_d_turns_right_and_c_stops_and_lands(tmp_path, firmware, terminal):
    master, path = terminal
    vehicle = _keyboard_vehicle(tmp_path, firmware, path)
    try:
        vehicle.start()
        t0 = time.monotonic()  # before the key: the whole 0.4 s primitive is flown after this
        os.write(master, b"d")
        assert support.wait_until(lambda: vehicle._manual is not None)
        vehicle.apply(Setpoint(0.0, 0.0, 0.0, 0.5, 0.5))
        yaw = np.array([r.values[2] for r in support.hover_packets(firmware, t0)])
        assert yaw.min() < -0.5 * math.degrees(0.7) * 1.25 and np.all(yaw <= 0), "d: turning right"
        os.write(master, b"c")
        events = vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.5, _LONG_SETPOINT_S))  # cut short by the key
        assert events.must_land and events.message == "manual stop (c): landing"
        vehicle.land()
        assert len(firmware.packets("stop")) == 1
    finally:
        vehicle.close()


def test_q_cuts_the_motors_at_once(tmp_path, firmware, terminal):
    master, path = terminal
    vehicle = _keyboard_vehicle(tmp_path, firmware, path, autonomy_at_start=True)
    try:
        vehicle.start()
        t_key = time.monotonic()
        os.write(master, b"q")
        events = vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.5, _LONG_SETPOINT_S))
        # apply did not fly its setpoint out: the key cut it short. The setpoint's own length is
        # the bound, not a latency figure: only a setpoint flown to its end reaches it, however
        # slowly a loaded machine delivers the key.
        assert time.monotonic() - t_key < _LONG_SETPOINT_S, "apply returns when q arrives"
        assert events.must_land and events.message.startswith("emergency stop (q)")
        stops = firmware.packets("stop")
        assert len(stops) == 1 and stops[0].time_s >= t_key
        n = len(firmware.packets("hover"))
        vehicle.hover(0.1)
        vehicle.land()
        time.sleep(0.1)
        assert len(firmware.packets("hover")) == n, "no setpoint after the emergency stop"
        assert all(r.time_s <= stops[0].time_s for r in firmware.packets("hover"))
    finally:
        vehicle.close()
    assert len(firmware.packets("stop")) == 1


def test_no_terminal_and_no_autonomy_at_start_is_refused(tmp_path, firmware):
    vehicle = support.build_vehicle(tmp_path, firmware.uri, keyboard="off", autonomy_at_start=False)
    with pytest.raises(CrazyflieError, match="autonomy_at_start"):
        vehicle.start()
    assert firmware.packets("hover") == []
