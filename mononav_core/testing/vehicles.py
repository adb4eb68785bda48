"""Contract suite for vehicles: behaviour every :class:`~mononav_core.interfaces.Vehicle` must show.

Use it from a plugin's tests::

    from mononav_core.testing.vehicles import VehicleContract

    class TestMyVehicle(VehicleContract):
        @pytest.fixture
        def make_vehicle(self):
            return lambda: MyVehicle(MyVehicle.Params(...), Context(seed=0))

``make_vehicle`` returns a fresh, *unstarted* vehicle on each call; the suite starts, flies,
lands and closes it (and closes it again: close must be safe twice). Playback vehicles
(``commands_ignored``) must keep working whatever setpoints they get. Vehicles that provide
``ground_truth`` are checked for consistent ground truth. The class attributes size the
flights; a vehicle that needs gentler or longer ones can override them.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterator, Optional

import numpy as np
import pytest
from pydantic import BaseModel

from ..camera import KINECT
from ..geometry import is_rigid
from ..interfaces import GROUND_TRUTH, Vehicle
from ..types import Frame, Observation, Setpoint, StepEvents, VehicleState

__all__ = ["VehicleContract"]


class VehicleContract:
    """Base test class: subclass it and provide the ``make_vehicle`` fixture (``() -> Vehicle``)."""

    #: The gentle setpoint the suite flies (slow forward at the usual flight height).
    setpoint = Setpoint(vx_m_s=0.1, vy_m_s=0.0, yaw_rate_rad_s=0.0, height_m=0.4, duration_s=0.25)
    #: How many setpoints to fly while waiting for frames.
    max_steps = 16
    #: Frames the suite wants to see within ``max_steps`` setpoints.
    frames_wanted = 2
    #: Allowed difference between the clock advance of a simulated ``apply`` and its duration.
    clock_tolerance_s = 1e-6

    @pytest.fixture
    def make_vehicle(self) -> Callable[[], Vehicle[Any]]:
        raise NotImplementedError("a VehicleContract subclass must provide the make_vehicle fixture")

    @pytest.fixture
    def vehicle(self, make_vehicle: Callable[[], Vehicle[Any]]) -> Iterator[Vehicle[Any]]:
        v = make_vehicle()
        yield v
        v.close()

    # -- helpers ------------------------------------------------------------------------------
    def fly_until_frames(self, vehicle: Vehicle[Any], wanted: int) -> tuple[list[Observation], list[StepEvents]]:
        """Fly ``setpoint`` until ``wanted`` frames arrived (or ``max_steps``); observations and events."""
        observations, events = [vehicle.observe()], []
        for _ in range(self.max_steps):
            if sum(o.frame is not None for o in observations) >= wanted or vehicle.finished():
                break
            ev = vehicle.apply(self.setpoint)
            events.append(ev)
            if ev.collision or ev.must_land:
                break
            observations.append(vehicle.observe())
        return observations, events

    @staticmethod
    def assert_state(state: Optional[VehicleState], where: str) -> None:
        assert isinstance(state, VehicleState), f"{where}: expected a VehicleState, got {type(state).__name__}"
        assert math.isfinite(state.time_s), f"{where}: time_s is not finite"
        assert is_rigid(state.T_world_body), f"{where}: T_world_body is not a rigid 4x4 transform"
        v = np.asarray(state.velocity_body_m_s)
        assert v.shape == (3,) and np.all(np.isfinite(v)), f"{where}: velocity_body_m_s must be 3 finite numbers"

    # -- the contract -------------------------------------------------------------------------
    def test_is_a_vehicle_with_params(self, vehicle: Vehicle[Any]) -> None:
        assert isinstance(vehicle, Vehicle)
        assert issubclass(type(vehicle).Params, BaseModel)
        assert isinstance(vehicle.is_simulated, bool) and isinstance(vehicle.commands_ignored, bool)
        assert isinstance(vehicle.finished(), bool)

    def test_camera_and_mount(self, vehicle: Vehicle[Any]) -> None:
        cam = vehicle.camera
        assert cam.width > 0 and cam.height > 0
        centre = cam.unproject(np.array([[cam.cx, cam.cy]]))
        assert np.all(np.isfinite(centre)) and centre[0, 2] > 0, "the principal point must look forward"
        assert is_rigid(vehicle.T_body_camera)

    def test_default_goal_is_none_or_a_point(self, vehicle: Vehicle[Any]) -> None:
        goal = vehicle.default_goal_world_m
        if goal is not None:
            goal = np.asarray(goal)
            assert goal.shape == (3,) and np.all(np.isfinite(goal))

    def test_start_returns_a_rigid_state(self, vehicle: Vehicle[Any]) -> None:
        state = vehicle.start()
        self.assert_state(state, "start()")
        self.assert_state(vehicle.observe().state, "observe().state after start()")

    def test_clock_is_monotonic(self, vehicle: Vehicle[Any]) -> None:
        times = [vehicle.clock_s()]
        vehicle.start()
        times.append(vehicle.clock_s())
        for _ in range(3):
            before = vehicle.clock_s()
            ev = vehicle.apply(self.setpoint)
            after = vehicle.clock_s()
            times += [vehicle.observe().state.time_s, after]
            if vehicle.is_simulated and not (ev.collision or ev.must_land or vehicle.commands_ignored):
                assert after - before == pytest.approx(self.setpoint.duration_s, abs=self.clock_tolerance_s), (
                    "a simulated apply() must advance the clock by the setpoint duration"
                )
        vehicle.hover(0.2)
        times.append(vehicle.clock_s())
        vehicle.land()
        times.append(vehicle.clock_s())
        assert all(math.isfinite(t) for t in times)
        assert all(b >= a for a, b in zip(times, times[1:])), f"clock went backwards: {times}"

    def test_frames_match_the_camera(self, vehicle: Vehicle[Any]) -> None:
        vehicle.start()
        observations, events = self.fly_until_frames(vehicle, self.frames_wanted)
        assert all(isinstance(ev, StepEvents) for ev in events)
        frames = [o.frame for o in observations if o.frame is not None]
        assert len(frames) >= min(1, self.frames_wanted), f"no frame within {self.max_steps} setpoints"
        cam = vehicle.camera
        for f in frames:
            assert isinstance(f, Frame)
            assert f.image.dtype == np.uint8, f"frame {f.index}: image dtype {f.image.dtype}, expected uint8"
            assert f.image.shape == (cam.height, cam.width, 3), (
                f"frame {f.index}: image shape {f.image.shape} does not match the camera {cam.width}x{cam.height}"
            )
            assert f.camera.shape == cam.shape
            assert is_rigid(f.T_world_camera), f"frame {f.index}: T_world_camera is not rigid"
            assert math.isfinite(f.timestamp_s) and f.timestamp_s <= vehicle.clock_s() + 1e-9
        assert all(b.index > a.index for a, b in zip(frames, frames[1:])), "frame indices must increase"
        assert all(b.timestamp_s >= a.timestamp_s for a, b in zip(frames, frames[1:])), "frame times must not decrease"
        for o in observations:
            self.assert_state(o.state, "observe().state")

    def test_ground_truth_when_provided(self, vehicle: Vehicle[Any]) -> None:
        vehicle.start()
        observations, _ = self.fly_until_frames(vehicle, 1)
        with_frame = [o for o in observations if o.frame is not None]
        if GROUND_TRUTH not in type(vehicle).provides:
            assert vehicle.true_state() is None or isinstance(vehicle.true_state(), VehicleState)
            assert isinstance(vehicle.ground_truth_summary(), dict)
            return
        assert with_frame, "a ground-truth vehicle delivered no frame"
        gt = with_frame[-1].ground_truth
        assert gt is not None, "a vehicle that provides ground_truth must attach it to observations"
        assert is_rigid(gt.T_world_body) and is_rigid(gt.T_world_camera)
        cam = vehicle.camera
        if gt.depth_m is not None:
            assert gt.depth_m.dtype == np.float32 and gt.depth_m.shape == cam.shape
        if gt.render_depth is not None:
            small = KINECT.scaled(80, 60)
            depth = gt.render_depth(small, gt.T_world_camera)
            assert depth.dtype == np.float32 and depth.shape == (60, 80)
            finite = depth[np.isfinite(depth)]
            assert finite.size > 0 and np.all(finite > 0), "rendered ground-truth depth must be positive where valid"
        if vehicle.is_simulated:
            self.assert_state(vehicle.true_state(), "true_state()")
        summary = vehicle.ground_truth_summary()
        assert isinstance(summary, dict)
        assert "min_clearance_m" not in summary, (
            "ground_truth_summary(): the measured true clearance is called 'min_true_clearance_m' "
            "('min_clearance_m' is the planner's margin; the core still reads a vehicle's old key)")
        clearance = summary.get("min_true_clearance_m")
        if clearance is not None:
            assert clearance >= 0
        point = summary.get("collision_point_world_m")
        assert point is None or len(point) == 3

    def test_setpoints_keep_it_working(self, vehicle: Vehicle[Any]) -> None:
        """Any setpoint (zero, turning, sideways; wild ones for playback vehicles) keeps the
        vehicle answering with events and observations."""
        vehicle.start()
        h = self.setpoint.height_m
        setpoints = [
            Setpoint(0.0, 0.0, 0.0, h, 0.1),
            Setpoint(0.0, 0.05, 0.3, h, 0.1),
        ]
        if vehicle.commands_ignored:
            setpoints += [Setpoint(5.0, -5.0, 10.0, 3.0, 0.2), Setpoint(-5.0, 5.0, -10.0, 0.0, 0.2)]
        for sp in setpoints:
            ev = vehicle.apply(sp)
            assert isinstance(ev, StepEvents)
            self.assert_state(vehicle.observe().state, f"observe() after {sp}")
            if ev.collision or ev.must_land or vehicle.finished():
                break

    def test_hover_land_and_close_twice(self, make_vehicle: Callable[[], Vehicle[Any]]) -> None:
        v = make_vehicle()
        v.start()
        v.apply(self.setpoint)
        v.hover(0.2)
        v.land()
        v.close()
        v.close()

    def test_close_without_start_is_safe(self, make_vehicle: Callable[[], Vehicle[Any]]) -> None:
        v = make_vehicle()
        v.close()
        v.close()
