"""Fixtures shared by the real-rig tests: the emulated bus, a driver opened on it, and the
whole emulated rig (bus, software camera, calibration file).  Each asserts at teardown that
no goal outside the range of motion reached a servo.  The real-rig modules are imported
inside the fixtures, so the other tests do not load them."""

from __future__ import annotations

import pytest


@pytest.fixture
def emu():
    from cablerepro.real.emulator import BusEmulator
    from cablerepro.real.synthetic import EMULATED_IDS, EMULATED_ZERO_TICKS, allowed_ticks

    e = BusEmulator(EMULATED_IDS, allowed=allowed_ticks(), speed_scale=20.0,
                    start_ticks=dict(zip(EMULATED_IDS, EMULATED_ZERO_TICKS, strict=True))).start()
    yield e
    assert e.violations == []  # no goal outside the range of motion ever arrived
    e.stop()


@pytest.fixture
def arm(emu):
    from cablerepro.real.dynamixel import ArmDriver
    from cablerepro.real.synthetic import EMULATED_DIRECTION, EMULATED_IDS, EMULATED_ZERO_TICKS

    a = ArmDriver(emu.port, 57600, EMULATED_IDS, zero_ticks=EMULATED_ZERO_TICKS,
                  direction=EMULATED_DIRECTION, retries=3)
    a.open()
    yield a
    a.close()


@pytest.fixture
def setup(tmp_path):
    from cablerepro.real.synthetic import EmulatedSetup

    with EmulatedSetup(tmp_path) as s:
        yield s
        assert s.emulator.violations == []
