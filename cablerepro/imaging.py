"""The imaging pipeline shared by the simulator and the real camera (paper IV-B, Fig. 1):
RGB -> threshold so only the cable remains -> `cv2.dilate` with a 3x3 kernel -> the model grid.

The camera view covers the 785 x 515 mm workspace at 640 x 420 px (1.227 mm/px); the model
grid is 64 x 42 cells, the same aspect, 10 camera px (12.27 mm) per cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .kinematics import WORKSPACE_MM

CAMERA_W, CAMERA_H = 640, 420
GRID_W, GRID_H = 64, 42
GRID_SHAPE = (GRID_H, GRID_W)
PX_PER_MM = CAMERA_W / WORKSPACE_MM[0]
CAMERA_PX_PER_CELL = CAMERA_W / GRID_W  # 10
DEFAULT_THRESHOLD = 90  # grey level: darker than this is cable
GRID_COVERAGE = 0.1  # a grid cell is cable when at least this share of it is


def mm_to_px(points_mm) -> np.ndarray:
    """Table coordinates (mm, y into the workspace) to camera pixels (x right, y down)."""
    p = np.asarray(points_mm, dtype=np.float64)
    u = p[..., 0] * PX_PER_MM
    v = (WORKSPACE_MM[1] - p[..., 1]) * PX_PER_MM
    return np.stack([u, v], axis=-1)


def check_rgb(rgb) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"an RGB frame must have shape (H, W, 3), got {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"an RGB frame must be uint8, got {rgb.dtype}")
    return rgb


def binarise(rgb, threshold: int = DEFAULT_THRESHOLD) -> np.ndarray:
    """Cable mask (uint8, 0 or 255): pixels whose grey level is below `threshold`."""
    rgb = check_rgb(rgb)
    if not 0 < threshold < 256:
        raise ValueError(f"threshold must be in (0, 256), got {threshold}")
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    _, mask = cv2.threshold(grey, threshold - 1, 255, cv2.THRESH_BINARY_INV)
    return mask


def dilate(mask: np.ndarray) -> np.ndarray:
    """Thicken the cable as the paper does: `cv2.dilate` with a (3, 3) kernel."""
    return cv2.dilate(mask, np.ones((3, 3), np.uint8), iterations=1)


def to_grid(mask: np.ndarray, shape: tuple[int, int] = GRID_SHAPE) -> np.ndarray:
    """Camera-resolution mask to the model grid: float32 {0, 1}, shape (H, W).  A cell is
    cable when at least `GRID_COVERAGE` of its area is."""
    h, w = shape
    cover = cv2.resize(mask.astype(np.float32) / 255.0, (w, h), interpolation=cv2.INTER_AREA)
    return (cover >= GRID_COVERAGE).astype(np.float32)


def coverage(mask: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Share of each cell of a (coarser) grid that a camera-resolution mask covers, float32."""
    h, w = shape
    return cv2.resize(mask.astype(np.float32) / 255.0, (w, h), interpolation=cv2.INTER_AREA)


@dataclass(frozen=True)
class Processed:
    binary: np.ndarray  # camera resolution, uint8 0/255
    dilated: np.ndarray  # camera resolution, uint8 0/255
    grid: np.ndarray  # model grid, float32 0/1


def process(rgb, threshold: int = DEFAULT_THRESHOLD,
            shape: tuple[int, int] = GRID_SHAPE) -> Processed:
    """The whole pipeline, keeping every stage (Fig. 1 shows them)."""
    binary = binarise(rgb, threshold)
    dilated = dilate(binary)
    return Processed(binary, dilated, to_grid(dilated, shape))


def rgb_to_grid(rgb, threshold: int = DEFAULT_THRESHOLD,
                shape: tuple[int, int] = GRID_SHAPE) -> np.ndarray:
    return process(rgb, threshold, shape).grid
