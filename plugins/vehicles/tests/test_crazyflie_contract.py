"""The core vehicle contract suite, run on the Crazyflie vehicle against the fake firmware."""

from __future__ import annotations

import itertools

import pytest

pytest.importorskip("cflib")
pytest.importorskip("cv2")

from mononav_core.testing.vehicles import VehicleContract  # noqa: E402
from mononav_core.types import Setpoint  # noqa: E402




import crazyflie_test_support as support  # noqa: E402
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
