"""The core vehicle contract suite, run on the Crazyflie vehicle against the fake firmware."""

from __future__ import annotations

import importlib.util
import itertools
import sys
from pathlib import Path

import pytest

pytest.importorskip("cflib")
pytest.importorskip("cv2")

from mononav_core.testing.vehicles import VehicleContract  # noqa: E402
from mononav_core.types import Setpoint  # noqa: E402


def _support():
    name = "crazyflie_test_support"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(f"{name}.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


support = _support()
_counter = itertools.count()


class TestCrazyflieContract(VehicleContract):
    setpoint = Setpoint(vx_m_s=0.1, vy_m_s=0.0, yaw_rate_rad_s=0.0, height_m=0.4, duration_s=0.1)

    @pytest.fixture
    def make_vehicle(self, tmp_path):
        firmwares = []

        def make():
            fw = support.fake.FakeFirmware(name=f"contract-{next(_counter)}")
            support.fake.register(fw)
            firmwares.append(fw)
            return support.build_vehicle(tmp_path, fw.uri, height_m=0.4)

        yield make
        for fw in firmwares:
            support.fake.unregister(fw)
