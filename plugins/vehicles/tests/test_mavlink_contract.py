"""The core vehicle contract suite (mononav_core.testing.vehicles), run on the MAVLink vehicle
against the stand-in (real MAVLink 2 over 127.0.0.1, PX4 flavour; the combination tests fly the
ArduPilot one), with the sim-rendered camera that also gives it ground truth."""

from __future__ import annotations

import contextlib

import pytest

pytest.importorskip("pymavlink")

from mononav_core.testing.vehicles import VehicleContract  # noqa: E402
from mononav_core.types import Setpoint  # noqa: E402

from test_mavlink_helpers import build_vehicle, running_standin  # noqa: E402


class TestMavlinkContract(VehicleContract):
    setpoint = Setpoint(vx_m_s=0.1, vy_m_s=0.0, yaw_rate_rad_s=0.0, height_m=0.4, duration_s=0.1)

    @pytest.fixture
    def make_vehicle(self):
        with contextlib.ExitStack() as stack:
            def make():
                standin = stack.enter_context(running_standin("px4"))
                return build_vehicle(standin.connection_for_vehicle, height_m=0.4)

            yield make
