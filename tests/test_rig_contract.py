"""The rig contract (`cablerepro.rigcheck.check_rig`) on the simulator and the emulated real
rig, the checker catching broken rigs, the rig factory's specs, and the simulator's output
pinned to what it gave before targets were validated in `Rig.move`."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from cablerepro import kinematics
from cablerepro.kinematics import JointTargetError
from cablerepro.rig import Observation, Rig
from cablerepro.rigcheck import DEFAULT_TARGETS, RigCheckError, check_rig
from cablerepro.rigfactory import make_rig
from cablerepro.sim import SimRig
from cablerepro.simconfig import NOISE_LEVELS, sim_config
from cablerepro.store import package_versions

# --- the contract on the project's rigs -----------------------------------------------------


@pytest.mark.parametrize("level", ["zero", "default"])
def test_the_simulator_keeps_the_contract(level):
    check_rig(make_rig(f"sim:{level}", seed=3))


def test_the_emulated_real_rig_keeps_the_contract(setup):
    rig = make_rig(f"real:{setup.calibration_path}", **setup.rig_options())
    check_rig(rig)
    assert setup.emulator.torque() == {1: 0, 2: 0, 3: 0}  # closed: torque off
    # The bus saw home and the two valid targets, nothing of the refused ones (the
    # workspace refusal included, whose joints the servos would accept).
    ticks = np.array([r.ticks for r in setup.emulator.goal_log]).reshape(-1, 3)
    goals = (ticks - setup.zero) * setup.direction * (360.0 / 4096)
    np.testing.assert_allclose(goals, [(0.0, 0.0, 0.0), *DEFAULT_TARGETS[:2]], atol=0.1)


def test_validation_is_declared_per_rig():
    sim = make_rig("sim:zero")
    assert (sim.joint_limit_deg, sim.check_workspace, sim.default_unit) == (90.0, False, "deg")
    assert sim.supports_snapshot
    # the simulator executes commands beyond the workspace (the planners clip to the joint
    # range only) and refuses the joint range like every rig
    sim.move([90.0, 90.0, 0.0])
    with pytest.raises(JointTargetError, match=r"\[-90, 90\] deg at joint\(s\) \[2\]"):
        sim.move([0.0, 90.5, 0.0])


# --- the checker fails on broken rigs -------------------------------------------------------


class WideOpen(SimRig):
    """Skips the rig's validation for a looser one of its own."""

    def move(self, target, *, unit=None, **options):
        return self._move(kinematics.check_joints(target, limit=180.0, unit=unit or "deg"),
                          **options)


class Cropped(SimRig):
    """Returns an image one row short."""

    def observe(self):
        obs = super().observe()
        return Observation(rgb=obs.rgb, image=obs.image[:-1], joints=obs.joints)


class CountsRefusals(SimRig):
    """Draws from its random stream before the validation, so a refusal changes its state."""

    def move(self, target, **kw):
        self.n_moves += 1
        return super().move(target, **kw)


class ForgetsTheStream(SimRig):
    """Restores the bodies but not the random stream."""

    def restore(self, snap, **kw):
        super().restore(snap, stream=False)


class CloseOnce(SimRig):
    closed = False

    def close(self):
        if self.closed:
            raise RuntimeError("already closed")
        self.closed = True


@pytest.mark.parametrize("cls, message", [
    (WideOpen, "joint 1 at 91 deg did not raise JointTargetError"),
    (Cropped, r"reset\(seed=0\): image has shape \(41, 64\), expected \(42, 64\)"),
    (CountsRefusals, "changed the rig's state"),
    (ForgetsTheStream, "from the same restored snapshot gave another observation"),
    (CloseOnce, "close\\(\\) twice raised RuntimeError"),
])
def test_the_checker_catches_a_broken_rig(cls, message):
    with pytest.raises(RigCheckError, match=message):
        check_rig(cls(sim_config("default"), seed=1))


def test_the_checker_refuses_what_is_not_a_rig():
    with pytest.raises(RigCheckError, match="is not a cablerepro.rig.Rig"):
        check_rig(object())
    with pytest.raises(RigCheckError, match="pass targets="):
        check_rig(make_rig("sim:zero"), targets=[(0, 0, 0), (0, 0, 0), (95, 0, 0)])


def test_a_rig_without_its_own_move_cannot_be_made():
    class NoMove(Rig):
        def reset(self, seed=None): ...
        def observe(self): ...
        def close(self): ...

    with pytest.raises(TypeError, match="_move"):
        NoMove()


# --- the factory ----------------------------------------------------------------------------


@pytest.mark.parametrize("level", NOISE_LEVELS)
def test_sim_specs_are_the_noise_levels(level):
    rig = make_rig(f"sim:{level}", seed=5, stretch_check_steps=5)
    assert isinstance(rig, SimRig) and rig.seed == 5
    assert rig.config == sim_config(level, stretch_check_steps=5)


def test_import_spec_builds_any_rig():
    rig = make_rig("import:cablerepro.sim:SimRig", seed=2)
    assert isinstance(rig, SimRig) and rig.seed == 2
    with pytest.raises(TypeError, match="not a cablerepro.rig.Rig"):
        make_rig("import:cablerepro.simconfig:sim_config")


@pytest.mark.parametrize("spec", ["sim", "sim:loud", "sim:", "gym:CartPole", "import:os",
                                  "", 3, None])
def test_bad_specs_name_the_known_forms(spec):
    with pytest.raises(ValueError, match=r"known forms are 'sim:<level>', 'real:<path to "
                                         r"rig.json>', 'import:<module>:<callable>'"):
        make_rig(spec)


def test_real_spec_reads_the_calibration_file(tmp_path):
    from cablerepro.real import CalibrationError

    with pytest.raises(CalibrationError, match="does not exist"):
        make_rig(f"real:{tmp_path / 'rig.json'}")


# --- the simulator's output is what it was --------------------------------------------------

MOVES = (((60.0, -50.0, 40.0), {"unit": "deg"}), ((0.7, 0.2, 0.5), {"unit": "normalised"}),
         ((-30.0, 45.0, -10.0), {"duration_s": 2.0}))
# sha256 of the observations and the final snapshot of MOVES from a seeded reset, recorded
# with SimRig(config=sim_config(level), seed=7) before the validation moved into Rig.move,
# in the environment of environment.lock
PINNED = {"zero": "94d893bef2404d04d6e0d25420f89c487c98f4e61b16ae059f015927ff559f24",
          "default": "8f008bc19afeea4807f6df3e1e60819e785dd022c08acf2e65be5054ca6d6072"}
PINNED_VERSIONS = {"numpy": "2.4.6", "pymunk": "7.4.0", "opencv": "5.1.0"}


@pytest.mark.parametrize("level", sorted(PINNED))
def test_the_simulator_gives_the_pinned_observations(level):
    versions = {k: v for k, v in package_versions().items() if k in PINNED_VERSIONS}
    if versions != PINNED_VERSIONS:
        pytest.skip(f"pinned with {PINNED_VERSIONS}, this environment has {versions}")
    rig = make_rig(f"sim:{level}", seed=7)
    h = hashlib.sha256()
    for obs in [rig.observe(), *(rig.move(t, **kw) for t, kw in MOVES)]:
        for a in (obs.rgb, obs.image, obs.joints):
            h.update(a.tobytes())
    for k, v in sorted(rig.snapshot().items()):
        h.update(k.encode())
        h.update(v.tobytes())
    assert h.hexdigest() == PINNED[level]
