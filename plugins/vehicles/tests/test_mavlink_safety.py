"""The MAVLink vehicle's failsafes against the stand-in, each on a real link over 127.0.0.1:
no position estimate, dry run, heartbeat loss, the pilot's mode switch, low battery, a lost
estimate in flight, the geofence, and non-finite setpoints."""

from __future__ import annotations

import math
import threading

import pytest

pytest.importorskip("pymavlink")

from mononav_core.types import Setpoint  # noqa: E402
from mononav_vehicles.mavlink.errors import MavlinkError  # noqa: E402
from mononav_vehicles.mavlink.standin import CMD_SET_MESSAGE_INTERVAL  # noqa: E402

from test_mavlink_helpers import build_vehicle, running_standin, wait_until  # noqa: E402

FAST = dict(height_m=0.3, height_gain_per_s=3.0)


def _flying(standin, **overrides):
    vehicle = build_vehicle(standin.connection_for_vehicle, **{**FAST, **overrides})
    vehicle.start()
    return vehicle


def _apply_until_land(vehicle, setpoint=Setpoint(0.3, 0.0, 0.0, 0.3, 0.2), steps=30):
    for _ in range(steps):
        events = vehicle.apply(setpoint)
        if events.must_land:
            return events
    pytest.fail("the vehicle never asked to land")


def _land_and_check_touchdown(vehicle, standin):
    vehicle.hover(0.1)
    vehicle.land()
    assert wait_until(lambda: standin.on_ground and not standin.armed, 10.0), standin.events
    assert standin.mode in ("LAND", "AUTO.LAND")


def test_refuses_to_start_without_a_position_estimate():
    with running_standin("ardupilot", position_estimate=False) as standin:
        vehicle = build_vehicle(standin.connection_for_vehicle, estimator_timeout_s=1.0)
        with pytest.raises(MavlinkError, match="refusing to start without a position estimate.*relative horizontal"):
            vehicle.start()
        vehicle.close()
        assert not standin.armed
        assert {c.fields["command"] for c in standin.commands()} == {CMD_SET_MESSAGE_INTERVAL}, "only asked for streams"


def test_refuses_an_autopilot_that_is_already_armed():
    with running_standin("px4") as standin:
        standin.armed = True  # someone is flying it
        vehicle = build_vehicle(standin.connection_for_vehicle)
        with pytest.raises(MavlinkError, match="already armed"):
            vehicle.start()
        vehicle.close()
        assert not standin.commands(), "nothing commanded"


def test_dry_run_sends_nothing_that_moves_motors():
    with running_standin("px4") as standin:
        vehicle = build_vehicle(standin.connection_for_vehicle, fly=False)
        try:
            vehicle.start()
            for _ in range(3):
                assert not vehicle.apply(Setpoint(0.5, 0.0, 0.5, 0.5, 0.2)).must_land
            assert vehicle.observe().frame is not None, "camera and state still run"
            vehicle.hover(0.1)
            vehicle.land()
        finally:
            vehicle.close()
        kinds = {r.type for r in standin.received}
        assert kinds <= {"HEARTBEAT", "COMMAND_LONG"}, kinds
        assert {c.fields["command"] for c in standin.commands()} == {CMD_SET_MESSAGE_INTERVAL}
        assert not standin.armed and standin.mode == "POSCTL" and standin.on_ground


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_heartbeat_loss_lands(flavour):
    with running_standin(flavour) as standin:
        vehicle = _flying(standin)
        try:
            standin.silence()  # the autopilot's transmitter goes quiet; it still hears us
            silent_s = standin.time_s()
            events = _apply_until_land(vehicle)
            assert events.message.startswith("link lost:"), events.message
            _land_and_check_touchdown(vehicle, standin)
        finally:
            vehicle.close()
        land_cmds = [c for c in standin.commands() if c.fields["command"] in (176, 21) and c.time_s - standin._t0 > silent_s]
        assert land_cmds, "the land command went out over the half-dead link"
        assert any(e["event"] == "link_lost" for e in vehicle.events)


@pytest.mark.parametrize("flavour, pilot_mode", [("ardupilot", "LOITER"), ("px4", "POSCTL")])
def test_pilot_mode_switch_is_a_manual_override_never_fought(flavour, pilot_mode):
    with running_standin(flavour) as standin:
        vehicle = _flying(standin)
        try:
            switched = []

            def switch():  # the time first, then the switch: whatever follows it is stamped after
                switched.append(standin.time_s())
                standin.pilot_mode(pilot_mode)

            threading.Timer(0.3, switch).start()
            events = vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.3, 3.0))
            assert events.must_land and events.message.startswith("manual override:"), events.message
            assert pilot_mode in events.message
            vehicle.hover(0.3)
            vehicle.land()
            vehicle.motors_off()  # the ending's last resort never disarms the pilot's aircraft
        finally:
            vehicle.close()
        override = [e for e in vehicle.events if e["event"] == "manual_override"]
        assert len(override) == 1
        override_ms = override[0]["time_s"] * 1000
        stamps = [s.fields["time_boot_ms"] for s in standin.messages("SET_POSITION_TARGET_LOCAL_NED")]
        assert stamps and max(stamps) <= override_ms, "no setpoint after the override was seen"
        after = [c for c in standin.commands() if c.time_s - standin._t0 >= switched[0]]
        assert not after, [c.fields for c in after]
        assert standin.mode == pilot_mode and standin.armed and not standin.on_ground, "the pilot keeps the aircraft"
        assert any(e["event"] == "land" and "not commanded" in e["message"] for e in vehicle.events)


@pytest.mark.parametrize("flavour, muted, reason", [
    ("ardupilot", None, "link lost: position telemetry timeout"),
    ("px4", None, "link lost: position telemetry timeout"),
    ("ardupilot", ["EKF_STATUS_REPORT"], "link lost: estimator status (EKF_STATUS_REPORT) timeout"),
    ("px4", ["ESTIMATOR_STATUS"], "link lost: estimator status (ESTIMATOR_STATUS) timeout"),
])
def test_telemetry_loss_with_the_heartbeat_alive_lands(flavour, muted, reason):
    """The autopilot keeps sending HEARTBEAT (no heartbeat failsafe) but the pose, or the
    estimator's health, stops coming: land all the same."""
    with running_standin(flavour) as standin:
        vehicle = _flying(standin)
        try:
            standin.mute_streams(messages=muted)
            events = _apply_until_land(vehicle)
            assert events.message.startswith(reason), events.message
            assert vehicle.clock_s() - vehicle.link.heartbeat_s < vehicle.params.heartbeat_timeout_s, "heartbeat alive"
            _land_and_check_touchdown(vehicle, standin)
        finally:
            vehicle.close()
        assert any(e["event"] == "link_lost" and e["message"].startswith(reason) for e in vehicle.events)


def test_low_battery_lands():
    with running_standin("ardupilot") as standin:
        vehicle = _flying(standin, battery_min_percent=20)
        try:
            standin.set_battery(14.2, 12)
            events = _apply_until_land(vehicle)
            assert events.message == "battery low: 12 % remaining, below 20 %"
            _land_and_check_touchdown(vehicle, standin)
        finally:
            vehicle.close()


def test_low_voltage_lands_after_its_filter():
    with running_standin("px4") as standin:
        vehicle = _flying(standin, battery_min_v=14.8, battery_low_duration_s=0.3)
        try:
            standin.set_battery(14.0)
            events = _apply_until_land(vehicle)
            assert events.message.startswith("battery low: 14.00 V below 14.80 V"), events.message
            _land_and_check_touchdown(vehicle, standin)
        finally:
            vehicle.close()


def test_losing_the_position_estimate_in_flight_lands():
    with running_standin("px4") as standin:
        vehicle = _flying(standin)
        try:
            standin.set_position_estimate(False)
            events = _apply_until_land(vehicle)
            assert ("estimate no longer good enough" in events.message
                    or "position telemetry timeout" in events.message), events.message
            _land_and_check_touchdown(vehicle, standin)
        finally:
            vehicle.close()


def test_non_finite_setpoint_is_refused_then_the_geofence_lands():
    with running_standin("ardupilot") as standin:
        vehicle = _flying(standin, geofence_max_m=[0.4, 10.0, 2.0])
        try:
            with pytest.raises(ValueError, match="non-finite"):
                vehicle.apply(Setpoint(math.nan, 0.0, 0.0, 0.3, 0.2))
            events = _apply_until_land(vehicle, Setpoint(0.8, 0.0, 0.0, 0.3, 0.2))
            assert events.message.startswith("geofence exit"), events.message
            _land_and_check_touchdown(vehicle, standin)
        finally:
            vehicle.close()
        assert vehicle.observe().state.position_m[0] < 0.4 + 0.8 * 0.3, "stopped soon after the boundary"
        for s in standin.messages("SET_POSITION_TARGET_LOCAL_NED"):
            assert all(math.isfinite(s.fields[k]) for k in ("vx", "vy", "vz", "yaw_rate"))


# -- issue 24 item 2: the ending's last resort, a force disarm ------------------------------------
@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_a_hung_land_ends_in_a_force_disarm(flavour, monkeypatch):
    from mononav_core.config_schema import RunSettings
    from mononav_core.episode.ending import CallLog, land
    from mononav_vehicles.mavlink.vehicle import _CMD_ARM_DISARM

    settings = RunSettings.model_validate({"hover_before_land_s": 0.1, "ending": {"land_timeout_s": 0.5}})
    with running_standin(flavour) as standin:
        vehicle = _flying(standin)
        release = threading.Event()
        try:
            assert not vehicle.apply(Setpoint(0.3, 0.0, 0.0, 0.3, 0.2)).must_land
            monkeypatch.setattr(vehicle, "land", lambda: release.wait(60))  # a land that never returns
            log = CallLog()
            landing = land(vehicle, settings, True, log, lambda *_: None)
            assert landing.landed is False and log.motors_off is True, log.calls
            assert [(c["call"], c["ok"]) for c in log.calls] == [("hover", True), ("land", False), ("motors_off", True)]
            assert not standin.armed
        finally:
            release.set()
            vehicle.close()
        disarm = [c for c in standin.commands(_CMD_ARM_DISARM) if c.fields["param1"] == 0]
        assert len(disarm) == 1 and disarm[0].fields["param2"] == 21196, [c.fields for c in disarm]
        assert any(what == "disarmed (disarm command)" for _, what in standin.events), standin.events
        # By arrival order, not time: messages read in one stand-in cycle share its timestamp.
        received = list(standin.received)
        at = next(i for i, r in enumerate(received) if r is disarm[0])
        assert any(r.type == "SET_POSITION_TARGET_LOCAL_NED" for r in received[:at]), "the stream ran before it"
        after = [r.type for r in received[at + 1:] if r.type in ("SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG")]
        assert not after, f"the stream ended before the disarm and nothing was commanded after it: {after}"
        assert any(e["event"] == "motors_off" for e in vehicle.events)
