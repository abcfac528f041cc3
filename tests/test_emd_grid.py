"""Every EMD of the evaluation on one common grid, in table units (section V-D)."""

import math

import numpy as np
import pytest

from cablerepro import imaging
from cablerepro.emd import EMDInputError, emd, emd_mm, emd_table, to_common_grid
from cablerepro.kinematics import WORKSPACE_MM
from cablerepro.rigfactory import make_rig

CELL_MM = WORKSPACE_MM[0] / imaging.GRID_W  # 12.27 mm, also WORKSPACE_MM[1] / GRID_H


def test_the_same_cable_state_on_the_camera_and_the_model_grid_scores_zero():
    """A rig's camera mask and the model-grid image of the same state are one image on the
    common grid, so their EMD is exactly 0 (scored on two grids, the mismatch alone would cost
    about 41 px^2)."""
    rig = make_rig("sim:default", seed=3)
    for _ in range(3):
        obs = rig.move(np.random.default_rng(_).uniform(-60, 60, 3))
        mask = imaging.process(obs.rgb).dilated  # camera resolution, uint8 0/255
        assert mask.shape == (imaging.CAMERA_H, imaging.CAMERA_W)
        assert np.array_equal(to_common_grid(mask), obs.image)
        v = emd_table(mask, obs.image)
        # identical grids: 0 up to the exact solver's floating-point rounding
        assert v["w2"] == pytest.approx(0.0, abs=1e-4) and v["w1"] == pytest.approx(0.0, abs=1e-3)


def test_a_shift_by_whole_cells_costs_the_shift_in_mm():
    a = np.zeros(imaging.GRID_SHAPE)
    a[10:12, 5:30] = 1
    for dx, dy in ((1, 0), (0, 2), (3, 4)):
        b = np.roll(np.roll(a, dy, axis=0), dx, axis=1)
        d = math.hypot(dx, dy) * CELL_MM
        v = emd_table(a, b)
        assert v["w2"] == pytest.approx(d**2, rel=1e-3)
        assert v["w1"] == pytest.approx(d, rel=1e-3)
        assert emd_mm(a, b, "sqeuclidean") == pytest.approx(d**2, rel=1e-3)
        assert emd(a, b, units="mm") == pytest.approx(d**2, rel=1e-3)


def test_model_output_mass_is_its_intensity_above_the_floor():
    a = np.zeros(imaging.GRID_SHAPE)
    a[20, 10] = 1.0
    b = np.full(imaging.GRID_SHAPE, 0.05)  # haze below the floor carries nothing
    b[20, 12] = 0.9
    assert emd_table(a, b)["w1"] == pytest.approx(2 * CELL_MM, rel=1e-6)
    b[20, 8] = 0.9  # two equal blobs either side: half the mass each way
    assert emd_table(a, b)["w1"] == pytest.approx(2 * CELL_MM, rel=1e-6)
    b[20, 8] = 0.3  # mass follows intensity: 3:1 between the blobs
    assert emd_table(a, b)["w2"] == pytest.approx((2 * CELL_MM) ** 2, rel=1e-6)


def test_no_cable_is_nan_and_bad_images_are_named():
    a = np.zeros(imaging.GRID_SHAPE)
    b = a.copy()
    b[3, 3] = 1
    assert all(math.isnan(v) for v in emd_table(a, b).values())
    with pytest.raises(EMDInputError, match="one grid"):
        emd_mm(b, np.ones((105, 160)))
    with pytest.raises(EMDInputError, match="uint8 camera mask"):
        to_common_grid(np.ones((105, 160), np.float32))
    with pytest.raises(EMDInputError, match="finite"):
        to_common_grid(np.full(imaging.GRID_SHAPE, np.nan))
    with pytest.raises(EMDInputError, match="aspect"):
        to_common_grid(np.zeros((420, 420), np.uint8))
