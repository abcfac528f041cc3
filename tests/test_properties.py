"""Properties the maths guarantees, checked on generated inputs (Hypothesis): the EMD of
section V-D, the arm's kinematics and the joint normalisation of the model's inputs."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from cablerepro import kinematics as K
from cablerepro.emd import emd
from cablerepro.imaging import GRID_SHAPE

FAST = settings(max_examples=25, deadline=None, database=None)
H, W = 12, 18


@st.composite
def cable(draw, h: int = H, w: int = W, margin: int = 0):
    """A non-empty image (0/1 or intensities) inside the grid shrunk by `margin` cells."""
    img = draw(arrays(np.float64, (h - 2 * margin, w - 2 * margin),
                      elements=st.sampled_from([0.0, 0.0, 0.0, 0.5, 1.0])))
    if img.sum() == 0:
        img[draw(st.integers(0, img.shape[0] - 1)), draw(st.integers(0, img.shape[1] - 1))] = 1.0
    out = np.zeros((h, w))
    out[margin:h - margin, margin:w - margin] = img
    return out


@FAST
@given(cable(), cable())
def test_emd_is_symmetric(a, b):
    for metric in ("sqeuclidean", "euclidean"):
        ab, ba = emd(a, b, metric, "grid"), emd(b, a, metric, "grid")
        assert abs(ab - ba) <= 1e-9 * max(1.0, ab)


@FAST
@given(cable())
def test_emd_of_an_image_with_itself_is_zero(a):
    assert emd(a, a, units="grid") <= 1e-12
    assert emd(a, a * 0.3, units="grid") <= 1e-12  # only the distribution of mass counts


@FAST
@given(cable(margin=3), st.integers(-3, 3), st.integers(-3, 3))
def test_a_translation_by_dx_dy_cells_costs_dx2_plus_dy2(a, dx, dy):
    b = np.roll(a, (dy, dx), axis=(0, 1))  # nothing wraps: the margin is 3 cells
    assert b.sum() == a.sum()
    assert np.isclose(emd(a, b, "sqeuclidean", "grid"), dx**2 + dy**2, atol=1e-9)
    assert np.isclose(emd(a, b, "euclidean", "grid"), np.hypot(dx, dy), atol=1e-9)


@FAST
@given(cable(8, 10), st.integers(4, GRID_SHAPE[0] - 12), st.integers(4, GRID_SHAPE[1] - 14),
       st.integers(-4, 4), st.integers(-4, 4))
def test_on_the_model_grid_camera_units_are_10_px_a_cell(patch, r, c, dx, dy):
    a = np.zeros(GRID_SHAPE)
    a[r:r + 8, c:c + 10] = patch
    b = np.roll(a, (dy, dx), axis=(0, 1))
    assert np.isclose(emd(a, b), 100.0 * (dx**2 + dy**2), atol=1e-6)


joints = arrays(np.float64, 3, elements=st.floats(-90, 90, allow_nan=False, allow_subnormal=False))


@FAST
@given(joints)
def test_normalise_round_trip_and_range(j):
    n = K.normalise(j)
    assert np.all((n >= 0) & (n <= 1))
    assert np.allclose(K.denormalise(n), j, atol=1e-9)
    assert np.allclose(K.normalise(K.denormalise(n)), n, atol=1e-12)


@FAST
@given(arrays(np.float64, 3, elements=st.floats(0, 1, allow_nan=False, allow_subnormal=False)))
def test_denormalise_round_trip(n):
    assert np.allclose(K.normalise(K.denormalise(n)), n, atol=1e-12)
    assert np.all(np.abs(K.denormalise(n)) <= 90 + 1e-9)


@settings(max_examples=10, deadline=None, database=None)
@given(st.lists(st.integers(0, 30), min_size=3, max_size=3))
def test_forward_then_grid_ik_finds_the_joints_again(k):
    """approximate_ik (section V-B) of the end-effector of joints on its grid returns those
    joints, and every solution it returns reaches the point within +-delta."""
    step = 6.0
    j = -90.0 + step * np.asarray(k, dtype=np.float64)
    p = K.end_effector(j)
    sols = K.approximate_ik(p, delta_mm=5.0, step_deg=step)
    assert np.any(np.all(np.isclose(sols, j), axis=1))
    assert np.all(np.abs(K.end_effector(sols) - p) <= 5.0 + 1e-9)


@FAST
@given(joints)
def test_forward_kinematics_keeps_the_link_lengths(j):
    pts = K.joint_positions(j)
    assert np.allclose(np.linalg.norm(np.diff(pts, axis=0), axis=1), K.LINK_LENGTHS_MM)
    assert np.allclose(pts[0], K.BASE_MM)
