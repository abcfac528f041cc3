"""The EMD's options and errors, each shown to matter: the floor on either image and in both
units, the camera mapping of mixed grids, the unit factors, and errors that name the image."""

from __future__ import annotations

import numpy as np
import pytest

from cablerepro import emd as E
from cablerepro.imaging import GRID_SHAPE


def _cable(shape=GRID_SHAPE, row=20, c0=10, c1=30) -> np.ndarray:
    a = np.zeros(shape)
    a[row, c0:c1] = 1.0
    return a


def _hazy(a: np.ndarray, level: float = 0.05) -> np.ndarray:
    b = a.copy()
    b[2:6, 50:60] = level  # faint mass far from the cable
    return b


@pytest.mark.parametrize("units", ["grid", "camera", "mm"])
def test_the_floor_drops_faint_mass_on_either_image(units):
    a, b = _cable(), _cable(row=22)
    clean = E.emd(a, b, units=units)
    assert clean > 0
    for x, y in ((_hazy(a), b), (a, _hazy(b))):
        assert E.emd(x, y, units=units) > 2 * clean  # the haze costs without a floor
        assert E.emd(x, y, units=units, floor=0.1) == pytest.approx(clean, rel=1e-9)


def test_the_floor_is_strict_and_checked():
    a = _cable()
    a[20, 10:20] = 0.5  # half the cable exactly at the floor
    left, right = _cable(c0=10, c1=20), _cable(c0=20, c1=30)
    assert E.emd(a, right, units="grid", floor=0.5) == pytest.approx(0.0, abs=1e-12)
    assert E.emd(a, left, units="grid", floor=0.5) > 1
    x, w = E.signature(a)  # by default every cell with any mass counts
    assert len(x) == 20 and np.isclose(w.sum(), 1.0) and np.isclose(w.max() / w.min(), 2.0)
    pts = np.array([[0.0, 0.0], [3.0, 4.0]])
    assert E.emd_points(pts[:1], np.ones(1), pts[1:], np.ones(1)) == pytest.approx(25.0)  # W2^2
    for bad in (1.0, -0.1, 1.5):
        with pytest.raises(ValueError, match="floor must be in"):
            E.signature(a, floor=bad)


def test_a_model_output_with_a_leading_axis_is_an_image():
    a, b = _cable(), _cable(row=23)
    assert E.emd(a[None], b) == E.emd(a, b)
    assert E.emd(a, b[None], units="grid") == E.emd(a, b, units="grid")


def test_mixed_grids_map_cell_centres_to_the_camera():
    """The same cable on the 64 x 42 grid and on a 128 x 84 grid (2 x 2 cells each) is the
    same cable in camera px: only the 2 x 2 split inside each coarse cell costs."""
    a = _cable()
    fine = np.kron(a, np.ones((2, 2)))
    d = E.emd(a, fine)
    assert d == pytest.approx(2 * 2.5**2, rel=1e-9)  # each fine centre is 2.5 px off per axis
    assert E.emd(fine, a) == pytest.approx(d, rel=1e-9)


def test_unit_factors():
    assert E.scale_factor(64) == pytest.approx(100.0)
    assert E.scale_factor(64, "euclidean") == pytest.approx(10.0)
    assert E.scale_factor(128) == pytest.approx(25.0)
    assert E.scale_factor(64, units="grid") == 1.0
    assert E.scale_factor(64, "euclidean", "grid") == 1.0
    a, b = _cable(), _cable(row=24, c0=12, c1=32)
    for metric in E.METRICS:
        assert E.emd(a, b, metric) == pytest.approx(
            E.emd(a, b, metric, "grid") * E.scale_factor(64, metric), rel=1e-9)
    with pytest.raises(ValueError, match="unknown metric"):
        E.scale_factor(64, "manhattan")
    assert E.scale_factor(64, units="mm") == pytest.approx((785.0 / 64) ** 2)
    assert E.scale_factor(64, "euclidean", "mm") == pytest.approx(785.0 / 64)
    with pytest.raises(ValueError, match="unknown units"):
        E.scale_factor(64, units="inch")
    with pytest.raises(ValueError, match="unknown metric"):
        E.emd_points(np.zeros((1, 2)), np.ones(1), np.zeros((1, 2)), np.ones(1), "manhattan")


@pytest.mark.parametrize("units", ["grid", "camera", "mm"])
def test_errors_name_the_image(units):
    good, empty = _cable(), np.zeros(GRID_SHAPE)
    for first, second, which in ((empty, good, "first image"), (good, empty, "second image")):
        with pytest.raises(E.EMDInputError, match=which):
            E.emd(first, second, units=units)
    faint = _hazy(np.zeros(GRID_SHAPE))
    for first, second, which in ((faint, good, "first image"), (good, faint, "second image")):
        with pytest.raises(E.EMDInputError, match=f"{which} has no pixel above floor"):
            E.emd(first, second, units=units, floor=0.1)
    with pytest.raises(E.EMDInputError, match="second image must be numeric"):
        E.emd(good, good.astype(str), units=units)


def test_the_common_grid_names_what_it_refuses_and_drops_a_leading_axis():
    a = _cable()
    np.testing.assert_array_equal(E.to_common_grid(a[None]), E.to_common_grid(a))
    with pytest.raises(E.EMDInputError, match="^image must be a 2-D image"):
        E.to_common_grid(np.stack([a, a]))
    with pytest.raises(E.EMDInputError, match=r"^mine of shape \(40, 64\) is not on the 64 x 42 "
                                              r"grid; only a uint8 camera mask \(0/255\) is brought to it$"):
        E.to_common_grid(np.zeros((40, 64)), "mine")
    with pytest.raises(E.EMDInputError, match="does not cover the workspace at the grid's "
                                              "aspect 64 x 42$"):
        E.to_common_grid(np.zeros((300, 160), np.uint8))
    for first, second, which in ((a[:40], a, "first image"), (a, a[:40], "second image")):
        with pytest.raises(E.EMDInputError, match=f"^{which} of shape"):
            E.emd_table(first, second)
    with pytest.raises(E.EMDInputError, match="^image is empty"):
        E.check_mass(np.zeros(GRID_SHAPE))


def test_no_cable_gives_nan_for_both_costs():
    out = E.emd_table(np.zeros(GRID_SHAPE), _cable())
    assert sorted(out) == ["w1", "w2"] and all(np.isnan(v) for v in out.values())


def test_emd_many_is_emd_of_each_pair():
    a, b, c = _cable(), _cable(row=22), _hazy(_cable(row=25))
    pairs = [(a, b), (b, c), (c, a)]
    for kw in ({}, {"metric": "euclidean"}, {"units": "grid"}, {"floor": 0.1}):
        got = E.emd_many(pairs, **kw)
        assert got.dtype == np.float64 and got.shape == (3,)
        assert np.allclose(got, [E.emd(x, y, **kw) for x, y in pairs], rtol=1e-12)
    assert not np.allclose(E.emd_many(pairs), E.emd_many(pairs, floor=0.1))
