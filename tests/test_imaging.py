import cv2
import numpy as np
import pytest

from cablerepro import imaging as im


def frame_with_line(p0_mm, p1_mm, grey=30, arm_grey=170):
    rgb = np.full((im.CAMERA_H, im.CAMERA_W, 3), 200, np.uint8)
    a, b = im.mm_to_px([p0_mm, p1_mm]).round().astype(int)
    cv2.line(rgb, tuple(map(int, a)), tuple(map(int, b)), (grey,) * 3, 3)
    cv2.rectangle(rgb, (10, 10), (60, 60), (arm_grey,) * 3, -1)  # something that is not cable
    return rgb


def test_pipeline_keeps_only_the_cable_and_thickens_it():
    rgb = frame_with_line((100, 100), (600, 100))
    p = im.process(rgb)
    assert p.binary.dtype == np.uint8 and set(np.unique(p.binary)) == {0, 255}
    assert p.binary[10:60, 10:60].max() == 0  # the light object is not cable
    assert (p.dilated > 0).sum() > (p.binary > 0).sum()  # dilate 3x3 thickens
    assert p.grid.shape == im.GRID_SHAPE and p.grid.dtype == np.float32
    rows = np.flatnonzero(p.grid.any(axis=1))
    expected_row = int((515 - 100) * im.PX_PER_MM / im.CAMERA_PX_PER_CELL)
    assert abs(rows.mean() - expected_row) <= 1
    cols = np.flatnonzero(p.grid.any(axis=0))
    assert cols.min() <= int(100 * im.PX_PER_MM / 10) + 1 and cols.max() >= int(600 * im.PX_PER_MM / 10) - 1


def test_grid_keeps_workspace_aspect():
    assert abs(im.GRID_W / im.GRID_H - 785 / 515) < 0.01
    assert abs(im.CAMERA_W / im.CAMERA_H - 785 / 515) < 0.01


@pytest.mark.parametrize("bad", [np.zeros((10, 10), np.uint8), np.zeros((10, 10, 3), np.float32),
                                 np.zeros((10, 10, 4), np.uint8)])
def test_bad_frames_are_refused(bad):
    with pytest.raises(ValueError, match="RGB frame"):
        im.binarise(bad)
