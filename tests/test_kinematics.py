import numpy as np
import pytest

from cablerepro import kinematics as k


def test_forward_kinematics_straight_and_folded():
    assert np.allclose(k.end_effector([0, 0, 0]), [392.5, 220.0])
    # joint 1 at +90 deg points the straight arm along -x
    assert np.allclose(k.end_effector([90, 0, 0]), [392.5 - 220.0, 0.0], atol=1e-9)
    # folding joint 2 back by 90 deg: 80 up, then 140 along -x
    assert np.allclose(k.end_effector([0, 90, 0]), [392.5 - 140.0, 80.0], atol=1e-9)
    pts = k.joint_positions([10, -20, 30])
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.allclose(seg, k.LINK_LENGTHS_MM)


@pytest.mark.parametrize("bad, match", [
    ([0, 0, 91], "outside the range of motion"),
    ([-90.5, 0, 0], "joint\\(s\\) \\[1\\]"),
    ([0, np.nan, 0], "not finite"),
    ([0, np.inf, 0], "not finite"),
    ([0, 0], "shape"),
    ([[0, 0, 0]], "shape"),
    ("abc", "not numeric|shape"),
])
def test_check_joints_refuses(bad, match):
    with pytest.raises(k.JointTargetError, match=match):
        k.check_joints(bad)


def test_check_joints_accepts_limits_and_never_clips():
    j = k.check_joints([90, -90, 0])
    assert j.tolist() == [90.0, -90.0, 0.0]


def test_workspace_check():
    assert k.in_workspace([0, 0, 0])  # straight ahead: (392.5, 220) mm
    assert not k.in_workspace([90, 90, 0])  # folded back behind the base: y = -140 mm
    assert not k.in_workspace([0, 0, 0], margin_mm=221)  # 220 mm from the base edge
    # against the rectangle, computed here from the link lengths
    j = np.random.default_rng(0).uniform(-90, 90, (500, 3))
    h = np.pi / 2 + np.cumsum(np.radians(j), axis=1)
    x = k.BASE_MM[0] + (np.cos(h) * k.LINK_LENGTHS_MM).sum(1)
    y = k.BASE_MM[1] + (np.sin(h) * k.LINK_LENGTHS_MM).sum(1)
    inside = (x >= 0) & (x <= k.WORKSPACE_MM[0]) & (y >= 0) & (y <= k.WORKSPACE_MM[1])
    assert 0 < inside.sum() < len(j)
    assert np.array_equal(k.in_workspace(j), inside)
    with pytest.raises(k.JointTargetError, match="workspace"):
        k.check_joints([90, 90, 90], workspace=True)


def test_normalise_round_trip():
    deg = np.array([-90.0, 0.0, 45.0])
    assert np.allclose(k.normalise(deg), [0.0, 0.5, 0.75])
    assert np.allclose(k.denormalise(k.normalise(deg)), deg)


def test_random_target_inside_workspace():
    rng = np.random.default_rng(0)
    for _ in range(50):
        j = k.random_target(rng)
        assert np.all(np.abs(j) <= 90) and k.in_workspace(j)


def test_approximate_ik_solutions_reach_the_point():
    goal = k.end_effector([20, -30, 40])
    sols = k.approximate_ik(goal, delta_mm=4.0, step_deg=2.0)
    assert len(sols) > 10  # a redundant arm: many triples reach one point
    assert np.all(np.abs(k.end_effector(sols) - goal) <= 4.0 + 1e-9)
    assert np.ptp(sols[:, 0]) > 20  # they spread along the self-motion manifold
    with pytest.raises(ValueError):
        k.approximate_ik([np.nan, 0])
