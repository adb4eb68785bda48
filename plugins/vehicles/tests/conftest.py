"""Fixtures shared by the vehicle plugins' tests."""

from __future__ import annotations

import pytest


@pytest.fixture
def firmware(request):
    """A fake Crazyflie (tests/crazyflie_fake_crtp.py, needs cflib) registered under the test's name
    for the test. An indirect parameter sets the CRTP protocol version it reports (10 unless given)."""
    import crazyflie_fake_crtp as fake

    protocol = getattr(request, "param", None)
    name = request.node.name if protocol is None else f"{request.node.name}-{protocol}"
    fw = fake.FakeFirmware(name=name, protocol_version=10 if protocol is None else protocol)
    fake.register(fw)
    yield fw
    fake.unregister(fw)
