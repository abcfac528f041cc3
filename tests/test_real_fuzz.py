"""Fuzzed targets through the command path (RealRig.move and ArmDriver.move_to) on the
emulated bus: no Goal Position outside the calibrated range ever arrives, every good target
moves the arm, and every bad one raises `JointTargetError` before any packet."""

from __future__ import annotations

import random
from fractions import Fraction

import numpy as np
import pytest

from cablerepro import kinematics
from cablerepro.kinematics import JointTargetError
from cablerepro.real import open_rig
from cablerepro.real.dynamixel import ArmDriver
from cablerepro.real.emulator import BusEmulator
from cablerepro.real.synthetic import EmulatedSetup

ZERO = (2048, 2100, 2000)
DIRECTION = (1, -1, 1)
SPAN = 1024  # 90 deg
ALLOWED = {i: (z - SPAN, z + SPAN) for i, z in zip((1, 2, 3), ZERO, strict=True)}


def _bad_scalar(rng: random.Random):
    """One value that is not a usable joint angle."""
    choices = [
        lambda: str(rng.uniform(-90, 90)), lambda: "", lambda: b"1", lambda: rng.random() < 0.5,
        lambda: np.bool_(rng.random() < 0.5), lambda: complex(rng.uniform(-9, 9), 0.0),
        lambda: complex(0, 1), lambda: np.complex128(rng.uniform(-9, 9)),
        lambda: np.timedelta64(rng.randrange(-90, 90), "s"),
        lambda: np.datetime64("2024-01-01"), lambda: [rng.uniform(-9, 9)],
        lambda: (1.0, 2.0), lambda: np.array([1.0]), lambda: None, lambda: {},
        lambda: 2 ** rng.randrange(1024, 5000), lambda: -(2 ** 1024),
        lambda: Fraction(2 ** 1100, 3), lambda: float("nan"), lambda: float("inf"),
        lambda: -float("inf"), lambda: rng.choice([-1, 1]) * rng.uniform(90.001, 1e6),
        lambda: rng.choice([-1, 1]) * 10 ** rng.randrange(3, 300), lambda: object(),
    ]
    return rng.choice(choices)()


def _good_target(rng: np.random.Generator) -> np.ndarray:
    return kinematics.random_target(rng, limit=80.0)


def bad_targets(seed: int, n: int) -> list:
    """`n` targets that must all be refused (with unit="deg"), of many kinds."""
    rng, nrng = random.Random(seed), np.random.default_rng(seed)
    out: list = []
    while len(out) < n:
        kind = rng.randrange(8)
        good = list(_good_target(nrng))
        if kind <= 2:  # one bad element among good ones
            good[rng.randrange(3)] = _bad_scalar(rng)
            out.append(good if rng.random() < 0.7 else tuple(good))
        elif kind == 3:  # a whole array of a wrong dtype
            dt = rng.choice(["?", "c16", "m8[s]", "M8[D]", "U8", "O"])
            arr = np.array([30, 0, 1], dtype="i8").astype(dt) if dt != "O" else np.array(
                ["30", 0, 1], dtype=object)
            out.append(arr)
        elif kind == 4:  # wrong shapes and nestings
            out.append(rng.choice([[], [0.0], good[:2], good + [0.0], [good], np.zeros((3, 1)),
                                   [good[0], [good[1]], good[2]], np.zeros((1, 3)), 30.0]))
        elif kind == 5:  # not a sequence of numbers at all
            out.append(rng.choice(["30,0,0", "left", b"\x00\x01\x02", None, {"j1": 1}, {1, 2, 3},
                                   iter([1.0, 2.0, 3.0]), object()]))
        elif kind == 6:  # real numbers, but outside the range of motion (or not finite)
            j = rng.randrange(3)
            good[j] = rng.choice([90.0 + rng.uniform(0.01, 500), -90.0 - rng.uniform(0.01, 500),
                                  np.nan, np.inf, 1e308 * 10])
            out.append(np.array(good))
        else:  # float arrays that overflow float64, and huge integers
            out.append(rng.choice([[2 ** 1024, 0, 0], [0, Fraction(2 ** 1100, 3), 0],
                                   [0, 0, -(10 ** 400)], [2 ** 63, 0, 0], np.array([2 ** 63], "u8")]))
    return out


def _check_goals(emu: BusEmulator) -> None:
    assert emu.violations == []
    for r in emu.goal_log:
        lo, hi = ALLOWED[r.dxl_id]
        assert lo <= r.ticks <= hi, r


def test_fuzz_driver_move_to():
    with BusEmulator((1, 2, 3), allowed=ALLOWED, instant=True,
                     start_ticks=dict(zip((1, 2, 3), ZERO, strict=True))) as emu:
        arm = ArmDriver(emu.port, 57600, (1, 2, 3), zero_ticks=ZERO, direction=DIRECTION)
        arm.open()
        try:
            bad = bad_targets(1, 400)
            for x in bad:
                n = len(emu.packets)
                with pytest.raises(JointTargetError):
                    arm.move_to(x, unit="deg")
                assert len(emu.packets) == n, repr(x)[:80]
            rng = np.random.default_rng(2)
            for _ in range(15):
                t = _good_target(rng)
                np.testing.assert_allclose(arm.move_to(t, unit="deg"), t, atol=1.2)
            assert emu.torque() == {1: 1, 2: 1, 3: 1}
        finally:
            arm.close()
        _check_goals(emu)
        assert len(emu.goal_log) >= 3 * 15


def test_fuzz_rig_move(tmp_path):
    with EmulatedSetup(tmp_path, zero_ticks=ZERO, direction=DIRECTION, speed_scale=50.0) as s:
        with open_rig(s.calibration_path, **s.rig_options()) as rig:
            rig.reset()
            rng = random.Random(3)
            good_rng = np.random.default_rng(4)
            bad = bad_targets(5, 300)
            # the unit: missing, unknown, or normalised numbers outside [0, 1]
            bad_units = [(list(_good_target(good_rng)), None), ([0.5, 0.5, 0.5], "rad"),
                         ([0.5, 0.5, 0.5], 1), ([30.0, 0.0, 0.0], "normalised"),
                         ([0.5, -0.1, 0.5], "normalised")]
            cases = [(x, "deg") for x in bad] + bad_units
            rng.shuffle(cases)
            named, moved = 0, 0
            for k, (x, unit) in enumerate(cases):
                n = len(s.emulator.packets)
                with pytest.raises(JointTargetError):
                    rig.move(x, unit=unit) if unit is not None else rig.move(x)
                named += 1
                assert len(s.emulator.packets) == n, repr(x)[:80]
                if k % 40 == 0:  # the rig goes on between refusals
                    t = _good_target(good_rng)
                    np.testing.assert_allclose(rig.move(t, unit="deg").joints, t, atol=1.2)
                    moved += 1
            obs = rig.move(kinematics.normalise([10.0, -20.0, 30.0]), unit="normalised")
            np.testing.assert_allclose(obs.joints, [10.0, -20.0, 30.0], atol=1.2)
            assert named == len(cases) and moved >= 5
            assert s.emulator.torque() == {1: 1, 2: 1, 3: 1}  # no refusal switched torque off
        _check_goals(s.emulator)
