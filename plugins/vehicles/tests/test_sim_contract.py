"""The simulator vehicle passes the vehicle contract suite."""

from __future__ import annotations

import pytest

from mononav_vehicles.cameras import WOLFWHOOP_WT05  # the vehicles plugin's named camera
from mononav_core.interfaces import Context
from mononav_core.testing.vehicles import VehicleContract
from mononav_vehicles.sim import SimVehicle

SMALL_CAMERA = WOLFWHOOP_WT05.scaled(160, 120).to_dict()


class TestSimVehicleContract(VehicleContract):
    @pytest.fixture
    def make_vehicle(self):
        params = SimVehicle.Params.model_validate(
            {"world": {"family": "straight-hallway"}, "camera": {"intrinsics": SMALL_CAMERA}}
        )
        return lambda: SimVehicle(params, Context(seed=3))


def test_sim_is_registered_as_a_vehicle_plugin():
    from importlib.metadata import entry_points

    (ep,) = [e for e in entry_points(group="mononav.vehicles") if e.name == "sim"]
    assert ep.load() is SimVehicle
    assert "ground_truth" in SimVehicle.provides
