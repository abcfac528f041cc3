"""EMD (section V-D) and the statistics of Table I."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from cablerepro import emd as E
from cablerepro import stats as S
from cablerepro.imaging import CAMERA_H, CAMERA_W, GRID_SHAPE, dilate, to_grid


def cable_mask(offset=(0.0, 0.0), bend=1.0) -> np.ndarray:
    """A cable polyline drawn at camera resolution, dilated as the rig does."""
    s = np.linspace(0.0, 1.0, 80)
    x = 150 + 300 * s + offset[0]
    y = 200 + bend * np.sin(3 * s) * 60 + offset[1]
    m = np.zeros((CAMERA_H, CAMERA_W), np.uint8)
    cv2.polylines(m, [np.round(np.stack([x, y], 1)).astype(np.int32)], False, 255, 3)
    return dilate(m)


def grid_cable(offset=(0.0, 0.0), bend=1.0, shape=GRID_SHAPE) -> np.ndarray:
    return to_grid(cable_mask(offset, bend), shape)


def random_blob(rng, shape=GRID_SHAPE, n=40) -> np.ndarray:
    img = np.zeros(shape, np.float32)
    ys = rng.integers(5, shape[0] - 5, n)
    xs = rng.integers(5, shape[1] - 5, n)
    img[ys, xs] = rng.uniform(0.2, 1.0, n)
    return img


def test_zero_for_identical_images():
    a = grid_cable()
    assert E.emd(a, a) == pytest.approx(0.0, abs=1e-9)
    assert E.emd(a, a, metric="euclidean") == pytest.approx(0.0, abs=1e-9)


def test_symmetric():
    rng = np.random.default_rng(0)
    a, b = random_blob(rng), random_blob(rng)
    assert E.emd(a, b) == pytest.approx(E.emd(b, a), rel=1e-9)
    assert E.emd(a, b) > 0


@pytest.mark.parametrize("k", [1, 2, 5])
def test_rigid_shift_of_k_px_costs_k_squared(k):
    a = grid_cable()
    b = np.roll(a, k, axis=1)  # the cable is far from the edge: nothing wraps
    assert a[:, -k:].sum() == 0
    assert E.emd(a, b, units="grid") == pytest.approx(k**2, rel=1e-9)
    assert E.emd(a, b) == pytest.approx(k**2 * 100.0, rel=1e-9)  # 10 camera px per cell
    assert E.emd(a, b, metric="euclidean", units="grid") == pytest.approx(k, rel=1e-9)
    assert E.emd(a, b, metric="euclidean") == pytest.approx(10.0 * k, rel=1e-9)
    c = np.roll(np.roll(a, 3, axis=0), 4, axis=1)
    assert E.emd(a, c, units="grid") == pytest.approx(25.0, rel=1e-9)


def test_mass_is_intensity_normalised():
    a = grid_cable()
    assert E.emd(a, 0.3 * a) == pytest.approx(0.0, abs=1e-9)  # scale of the mass is irrelevant
    b = np.zeros(GRID_SHAPE, np.float32)
    b[10, 10], b[10, 14] = 3.0, 1.0  # mass 3/4 at x=10, 1/4 at x=14
    c = np.zeros(GRID_SHAPE, np.float32)
    c[10, 10] = 1.0
    assert E.emd(b, c, units="grid") == pytest.approx(0.25 * 16.0)


def test_faint_haze_carries_mass_unless_floored():
    a = grid_cable()
    hazy = np.clip(a + 0.02, 0, 1)  # a sigmoid output is never exactly 0
    assert E.emd(a, hazy) > 100.0  # the haze is far from the cable
    assert E.emd(a, hazy, floor=0.05) == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(E.EMDInputError, match="floor"):
        E.emd(a, 0.01 * a, floor=0.05)


def test_agrees_with_cv2_emd():
    rng = np.random.default_rng(1)
    for _ in range(3):
        a, b = random_blob(rng), random_blob(rng)
        sigs = []
        for img in (a, b):
            ys, xs = np.nonzero(img)
            w = img[ys, xs] / img[ys, xs].sum()
            sigs.append(np.stack([w, xs, ys], 1).astype(np.float32))
        ref, _, _ = cv2.EMD(sigs[0], sigs[1], cv2.DIST_L2)
        # cv2 works in float32 and with DIST_L2 returns the Euclidean W1
        assert E.emd(a, b, metric="euclidean", units="grid") == pytest.approx(ref, rel=1e-4)
        cost = np.square(np.linalg.norm(sigs[0][:, None, 1:] - sigs[1][None, :, 1:], axis=2))
        ref2, _, _ = cv2.EMD(sigs[0], sigs[1], cv2.DIST_USER, cost=cost.astype(np.float32))
        assert E.emd(a, b, units="grid") == pytest.approx(ref2, rel=1e-4)


PAIRS = [((5, 3), 1.0), ((12, -7), 0.7), ((30, 20), 0.3), ((3, 1), 1.1), ((0, 0), 0.8)]


def test_rescaling_between_grids_agrees():
    """The same cable pair rendered on 64 x 42 and 128 x 84, EMDs rescaled to camera px.

    Tolerance: the two W2 (square roots) must agree within half a coarse cell, 5.5 camera px
    (measured at most 5.1).  A cable rasterised on a grid of cell size c moves by up to
    about c / 2 from its true position, so W2 cannot be known better than that; the
    triangle inequality bounds the difference by W2(a64, a128) + W2(b64, b128), which is
    checked too.  A wrong rescaling factor (x5 or x20 instead of x10 per cell) fails both."""
    a = cable_mask()
    for off, bend in PAIRS:
        b = cable_mask(off, bend)
        a64, b64 = to_grid(a, (42, 64)), to_grid(b, (42, 64))
        a128, b128 = to_grid(a, (84, 128)), to_grid(b, (84, 128))
        w64, w128 = np.sqrt(E.emd(a64, b64)), np.sqrt(E.emd(a128, b128))
        assert abs(w64 - w128) <= 5.5
        bound = np.sqrt(E.emd(a64, a128)) + np.sqrt(E.emd(b64, b128))
        assert abs(w64 - w128) <= bound + 1e-9
        # mixed grids are mapped to the same camera coordinates
        assert abs(np.sqrt(E.emd(a64, b128)) - w128) <= np.sqrt(E.emd(a64, a128)) + 1e-9
    # the large displacement agrees within 10 % in px^2
    b = cable_mask((30, 20), 0.3)
    v64 = E.emd(to_grid(a, (42, 64)), to_grid(b, (42, 64)))
    v128 = E.emd(to_grid(a, (84, 128)), to_grid(b, (84, 128)))
    assert v64 == pytest.approx(v128, rel=0.10)
    # a single grid: camera units are grid units times the scale factor
    assert E.emd(a64, b64) == pytest.approx(E.emd(a64, b64, units="grid") * 100.0)


def test_bad_inputs_get_clear_errors():
    a = grid_cable()
    with pytest.raises(E.EMDInputError, match="empty"):
        E.emd(a, np.zeros_like(a))
    with pytest.raises(E.EMDInputError, match="same shape"):
        E.emd(a, np.ones((20, 30), np.float32), units="grid")
    with pytest.raises(E.EMDInputError, match="aspect"):
        E.emd(a, np.ones((20, 64), np.float32))
    with pytest.raises(E.EMDInputError, match="2-D"):
        E.emd(a, np.ones((2, 42, 64), np.float32))
    bad = a.copy()
    bad[0, 0] = -1
    with pytest.raises(E.EMDInputError, match="negative"):
        E.emd(a, bad)
    bad[0, 0] = np.nan
    with pytest.raises(E.EMDInputError, match="NaN"):
        E.emd(bad, a)
    with pytest.raises(ValueError, match="metric"):
        E.emd(a, a, metric="cityblock")
    with pytest.raises(ValueError, match="units"):
        E.emd(a, a, units="inch")


# ----------------------------------------------------------------------------- statistics


def test_mean_std_and_success_rates():
    x = np.array([100.0, 120.0, 150.0, 200.0, 1000.0, 90.0, 130.0, 180.0, 60.0, 5000.0])
    m, s = S.mean_std(x)
    assert m == pytest.approx(x.mean()) and s == pytest.approx(x.std(ddof=1))
    r = S.success_rate(x, 125, n_boot=2000, seed=0)
    assert r["rate"] == pytest.approx(40.0)
    assert r["mean"] == pytest.approx(40.0, abs=1.0)
    assert r["std"] == pytest.approx(np.sqrt(0.4 * 0.6 / 10) * 100, rel=0.1)  # binomial
    a, b = S.success_rate(x, 125, n_boot=200, seed=3), S.success_rate(x, 125, n_boot=200, seed=4)
    assert a == S.success_rate(x.copy(), 125, n_boot=200, seed=3)  # seeded: reproducible
    assert a["rate"] == b["rate"] == 40.0 and a["mean"] != b["mean"]  # the seed picks the resamples
    half = S.success_rate(x, 125, n_boot=2000, seed=0, resample_size=5)
    assert half["std"] == pytest.approx(np.sqrt(0.4 * 0.6 / 5) * 100, rel=0.1)
    row = S.summarise(x, n_boot=100)
    assert set(row["within"]) == {125.0, 175.0}
    assert "+-" in S.format_row(row)


def test_cdf_with_bands():
    rng = np.random.default_rng(0)
    x = rng.lognormal(5, 1, 150)
    t = np.array([50.0, 125.0, 175.0, 1000.0])
    c = S.cdf(x, t, n_boot=500, seed=0)
    assert np.allclose(c["cdf"], [(x <= v).mean() * 100 for v in t])
    assert np.all(np.diff(c["cdf"]) >= 0)
    assert np.all(c["lo"] <= c["cdf"] + 1e-9) and np.all(c["cdf"] <= c["hi"] + 1e-9)
    r = S.success_rate(x, 125.0, n_boot=500, seed=0)
    assert c["mean"][1] == pytest.approx(r["mean"]) and c["std"][1] == pytest.approx(r["std"])
    assert len(S.cdf(x, n_boot=10)["thresholds"]) == 200
    with pytest.raises(ValueError, match="NaN"):
        S.cdf([1.0, np.nan])
    with pytest.raises(ValueError, match="empty"):
        S.mean_std([])
