"""The simulated rig (book/specification.md, sections The simulator and Noise knobs)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

from cablerepro import imaging, kinematics
from cablerepro.kinematics import JointTargetError
from cablerepro.sim import SimRig
from cablerepro.simconfig import NOISE_LEVELS, SimConfig, sim_config
from cablerepro.simmotion import joint_trajectory, render_rgb

# Big fast moves: every joint swings by 100-150 deg as fast as the servos go.
FAST_MOVES = [(60.0, -50.0, 40.0), (-70.0, 60.0, -80.0), (80.0, 20.0, 70.0), (-40.0, -80.0, 10.0)]


@pytest.fixture(scope="module")
def zero_rig() -> SimRig:
    return SimRig(sim_config("zero"), seed=11)


@pytest.fixture(scope="module")
def noisy_rig() -> SimRig:
    return SimRig(sim_config("default"), seed=12)


def _same_snapshot(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_config_levels():
    zero, default, high = (sim_config(n) for n in NOISE_LEVELS)
    for name in SimConfig.NOISE_FIELDS:
        assert getattr(zero, name) == 0.0
        assert 0.0 < getattr(default, name) < getattr(high, name)
    assert default == SimConfig()
    assert default.n_segments >= 25 and default.cable_length_mm == 250.0
    with pytest.raises(ValueError, match="unknown noise level"):
        sim_config("loud")
    with pytest.raises(ValueError, match="must be >= 0"):
        SimConfig(friction_jitter=-0.1)


def test_trajectory_is_smooth_and_ends_on_target():
    start, end = np.array([0.0, 10.0, -20.0]), np.array([90.0, -90.0, 0.0])
    traj = joint_trajectory(start, end, 0.001, 0.4, delay_s=[0.0, 0.01, 0.02])
    assert np.array_equal(traj[0], start) and np.array_equal(traj[-1], end)
    assert len(traj) == 421  # the slowest joint starts 20 ms late
    speed = np.diff(traj, axis=0) / 0.001
    assert np.all(np.abs(speed[:3]) < 1.0) and np.all(np.abs(speed[-3:]) < 1.0)  # at rest
    assert np.abs(speed).max() == pytest.approx(1.875 * 100 / 0.4, rel=0.01)  # min-jerk peak


def test_observation_shapes_and_pipeline(zero_rig):
    obs = zero_rig.observe()
    assert obs.rgb.shape == (imaging.CAMERA_H, imaging.CAMERA_W, 3) and obs.rgb.dtype == np.uint8
    assert obs.image.shape == imaging.GRID_SHAPE and obs.image.dtype == np.float32
    assert np.array_equal(obs.image, imaging.rgb_to_grid(obs.rgb))
    assert set(np.unique(obs.image)) <= {0.0, 1.0} and obs.image.sum() >= 10
    assert obs.joints.shape == (3,)
    before = zero_rig.snapshot()
    assert np.array_equal(zero_rig.observe().image, obs.image)
    assert _same_snapshot(before, zero_rig.snapshot())  # observing moves nothing


def test_render_threshold_keeps_only_the_cable():
    joints = np.array([30.0, -45.0, 60.0])
    arm_only = render_rgb(joints, np.empty((0, 2)))
    assert imaging.binarise(arm_only).max() == 0  # table, base and arm are all removed
    line = np.array([[100.0, 400.0], [300.0, 400.0]])
    frame = render_rgb(joints, line)
    mask = imaging.binarise(frame)
    (u0, v), (u1, _) = np.round(imaging.mm_to_px(line)).astype(int)
    assert mask[v, u0 + 2:u1 - 2].min() == 255 and mask.sum() / 255 < (u1 - u0 + 6) * 6
    assert mask[: v - 5].max() == 0 and mask[v + 5:].max() == 0


@pytest.mark.parametrize("level", ["default", "high"])
def test_length_preserved_through_fast_moves(level):
    """Within 1 % at every check during the motion and the slide to rest, over many large fast
    moves at the servo's speed, and within 1 % at rest."""
    rig = SimRig(sim_config(level, stretch_check_steps=5), seed=21)
    rng = np.random.default_rng(21)
    targets = FAST_MOVES + [kinematics.random_target(rng) for _ in range(16)]
    limit = rig.config.max_joint_speed_deg_s
    for target in targets:
        start = rig.joints.copy()
        rig.move(target)
        info = rig.last_move
        assert info.max_stretch <= 0.01
        assert abs(rig.cable_length() / 250.0 - 1.0) <= 0.01
        assert info.max_gap_mm < 0.1 * rig.config.segment_mm
        assert not info.capped
        # no joint is faster than the servo allows
        assert info.motion_s >= 1.875 * np.abs(info.reached - start).max() / limit - 0.01
        if level == "default":
            assert np.allclose(info.reached, target, atol=1.0)


def test_comes_to_rest_before_the_cap(noisy_rig):
    rng = np.random.default_rng(0)
    cfg = noisy_rig.config
    for _ in range(5):
        noisy_rig.move(kinematics.random_target(rng))
        info = noisy_rig.last_move
        assert not info.capped and 0 < info.settle_s < cfg.settle_cap_s
        assert info.motion_s >= cfg.move_duration_s * 0.8
        snap = noisy_rig.snapshot()
        speed = np.hypot(snap["seg_vel"][:, 0], snap["seg_vel"][:, 1])
        assert speed.max() < cfg.settle_speed_mm_s


def test_inertia_fast_and_slow_moves_differ(zero_rig):
    zero_rig.move([0.0, 0.0, 0.0])
    snap = zero_rig.snapshot()
    target = [-70.0, 60.0, -60.0]
    zero_rig.move(target)
    fast = zero_rig.cable_points()
    zero_rig.restore(snap)
    zero_rig.move(target, duration_s=5.0)
    slow = zero_rig.cable_points()
    assert zero_rig.last_move.motion_s == pytest.approx(5.0, abs=0.01)
    assert np.array_equal(fast[0], slow[0]) or np.allclose(fast[0], slow[0], atol=0.5)  # same arm
    assert np.mean(np.linalg.norm(fast - slow, axis=1)) > 20.0


def test_knobs_on_repeats_differ_knobs_zero_repeats_identical():
    target = [50.0, -30.0, 70.0]
    for level, differ in (("default", True), ("zero", False)):
        rig = SimRig(sim_config(level), seed=5)
        rig.move([-40.0, 20.0, 10.0])
        snap = rig.snapshot()
        images, points = [], []
        for _ in range(3):
            rig.restore(snap, stream=False)  # same physical state, fresh noise
            obs = rig.move(target)
            images.append(obs.image)
            points.append(rig.cable_points())
        same = [np.array_equal(images[0], im) for im in images[1:]]
        if differ:
            assert not any(same), level
            assert min(np.abs(points[0] - p).max() for p in points[1:]) > 2.0
        else:
            assert all(same) and all(np.array_equal(points[0], p) for p in points[1:])


def test_restore_with_its_stream_repeats_exactly(noisy_rig):
    snap = noisy_rig.snapshot()
    first = noisy_rig.move([20.0, 40.0, -60.0])
    noisy_rig.restore(snap)
    again = noisy_rig.move([20.0, 40.0, -60.0])
    assert np.array_equal(first.rgb, again.rgb) and np.array_equal(first.joints, again.joints)


@pytest.mark.parametrize("target, message", [
    ([91.0, 0.0, 0.0], "outside the range"),
    ([0.0, -90.5, 0.0], "outside the range"),
    ([0.0, float("nan"), 0.0], "not finite"),
    ([0.0, 0.0, float("inf")], "not finite"),
    ([0.0, 0.0], "shape"),
    ([[0.0, 0.0, 0.0]], "shape"),
    (["a", 0.0, 0.0], "not numeric"),
])
def test_invalid_targets_raise_and_nothing_moves(noisy_rig, target, message):
    before = noisy_rig.snapshot()
    obs = noisy_rig.observe()
    with pytest.raises(JointTargetError, match=message):
        noisy_rig.move(target)
    assert _same_snapshot(before, noisy_rig.snapshot())
    assert np.array_equal(noisy_rig.observe().rgb, obs.rgb)


def test_bad_duration_and_bad_snapshot_raise(zero_rig):
    with pytest.raises(ValueError, match="duration_s"):
        zero_rig.move([0.0, 0.0, 0.0], duration_s=0.0)
    snap = zero_rig.snapshot()
    with pytest.raises(ValueError, match="not a SimRig snapshot"):
        zero_rig.restore({"seg_pos": snap["seg_pos"]})
    bad = dict(snap, seg_pos=snap["seg_pos"][:-1])
    with pytest.raises(ValueError, match="segments"):
        zero_rig.restore(bad)
    assert _same_snapshot(snap, zero_rig.snapshot())


def test_reset_is_seeded():
    a, b = SimRig(sim_config("default"), seed=3), SimRig(sim_config("default"), seed=3)
    assert np.array_equal(a.observe().rgb, b.observe().rgb)
    assert _same_snapshot(a.snapshot(), b.snapshot())
    c = SimRig(sim_config("default"), seed=4)
    assert not np.array_equal(a.observe().image, c.observe().image)
    assert not np.array_equal(a.observe().joints, c.observe().joints)


def test_snapshot_restores_in_a_fresh_rig(noisy_rig):
    noisy_rig.move([10.0, -60.0, 45.0])
    snap = noisy_rig.snapshot()
    expected = noisy_rig.move([-30.0, 70.0, 20.0])
    fresh = SimRig(sim_config("default"), seed=999)
    fresh.restore(snap)
    got = fresh.move([-30.0, 70.0, 20.0])
    assert np.array_equal(expected.rgb, got.rgb) and np.array_equal(expected.joints, got.joints)
    assert _same_snapshot(noisy_rig.snapshot(), fresh.snapshot())


def test_snapshot_restores_in_another_process(tmp_path, noisy_rig):
    noisy_rig.move([-20.0, 30.0, -40.0])
    path = tmp_path / "snap.npz"
    np.savez(path, **noisy_rig.snapshot())
    targets = [[40.0, 40.0, -10.0], [-60.0, -20.0, 80.0]]
    expected = [noisy_rig.move(t).rgb for t in targets]
    script = textwrap.dedent(f"""
        import numpy as np
        from cablerepro.sim import SimRig
        from cablerepro.simconfig import sim_config
        rig = SimRig(sim_config("default"), seed=1)
        with np.load({str(path)!r}) as f:
            rig.restore(dict(f))
        np.savez({str(tmp_path / "out.npz")!r}, *[rig.move(t).rgb for t in {targets!r}])
    """)
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)
    with np.load(tmp_path / "out.npz") as f:
        got = [f[f"arr_{i}"] for i in range(len(targets))]
    assert all(np.array_equal(e, g) for e, g in zip(expected, got, strict=True))
