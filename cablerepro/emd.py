"""Earth Mover's Distance between cable images (paper section V-D; book/specification.md, "EMD").

Exact optimal transport with POT (`ot.emd2`) between the cable pixels of two images.  Each
image is a distribution: mass = pixel intensity, normalised to 1 on each side (a binary image
is uniform over its cable pixels).  The ground cost is POT's `ot.dist`: the squared Euclidean
distance between pixel centres (W2^2, POT's default) or the Euclidean distance (W1).

The evaluation (`emd_table`) brings both images to ONE common grid first, the model's
64 x 42 grid (`to_common_grid`): a camera mask goes through `imaging.to_grid`, the function
that made the training images, so the same cable state scores 0 whichever resolution it was
drawn at; a model output is on that grid already.  Cells of a model output at or below
`FLOOR` (0.1) carry no mass: a sigmoid is never exactly 0, and adding 0.005 to every cell of
a cable image would otherwise move the EMD by thousands of mm^2.  Values are in table units:
W2^2 in mm^2 (its square root is the RMS cable shift in mm) and W1 in mm, with cell centres
on the 785 x 515 mm table (12.27 mm a cell along both axes).  On this grid a cable's
position is known to about half a cell (6 mm), so W2^2 below about 40 mm^2 is within the
grid's rounding.

The paper gives its EMD in pixels of an image whose size it does not state; the book fits
that size (`cablerepro.units`).  `units="camera"` (px of a 640-px-wide view) and
`units="grid"` (cells of the images' own grid) remain for other uses.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import ot

from . import imaging
from .imaging import CAMERA_H, CAMERA_W, GRID_SHAPE
from .kinematics import WORKSPACE_MM

Metric = Literal["sqeuclidean", "euclidean"]
Units = Literal["camera", "grid", "mm"]
METRICS = ("sqeuclidean", "euclidean")
UNITS = ("camera", "grid", "mm")
#: The two costs the evaluation reports, by their short names: W2^2 (squared Euclidean ground
#: cost, mm^2; its square root is the RMS cable shift in mm) and W1 (Euclidean, mm).
COSTS = {"w2": "sqeuclidean", "w1": "euclidean"}
#: Below this intensity a model output's cell carries no mass (a sigmoid is never exactly 0).
FLOOR = 0.1


class EMDInputError(ValueError):
    """An image that has no EMD: wrong shape, not finite, negative, or without cable."""


def check_mass(img, name: str = "image") -> np.ndarray:
    """An EMD input: a 2-D, finite, non-negative image with some mass (any grid; a camera mask
    or a model output), as float64.  (A model-grid image for planning is checked by
    `optimisers.check_image`.)"""
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[0] == 1:  # a (1, H, W) model output
        a = a[0]
    if a.ndim != 2:
        raise EMDInputError(f"{name} must be a 2-D image (H, W), got shape {a.shape}")
    if a.dtype.kind not in "biuf":
        raise EMDInputError(f"{name} must be numeric, got dtype {a.dtype}")
    a = a.astype(np.float64)
    if not np.all(np.isfinite(a)):
        raise EMDInputError(f"{name} contains NaN or infinite values")
    if np.any(a < 0):
        raise EMDInputError(f"{name} has negative values (min {a.min():g}); mass must be >= 0")
    if a.sum() <= 0:
        raise EMDInputError(f"{name} is empty (no cable pixels): the EMD is undefined")
    return a


def signature(img, name: str = "image", floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The cable pixels of `img` (intensity > `floor`) as (points (n, 2) in (x, y) cell
    units, weights summing to 1)."""
    a = check_mass(img, name)
    if not 0 <= floor < 1:
        raise ValueError(f"floor must be in [0, 1), got {floor}")
    a = np.where(a > floor, a, 0.0)
    if a.sum() <= 0:
        raise EMDInputError(f"{name} has no pixel above floor {floor:g}: the EMD is undefined")
    ys, xs = np.nonzero(a)
    w = a[ys, xs]
    return np.stack([xs, ys], axis=1).astype(np.float64), w / w.sum()


def scale_factor(width: int, metric: Metric = "sqeuclidean", units: Units = "camera") -> float:
    """Factor from grid cells of an image `width` cells wide to the requested units."""
    _check_options(metric, units)
    if units == "grid":
        return 1.0
    if units == "mm":
        mm_per_cell = WORKSPACE_MM[0] / width
        return mm_per_cell**2 if metric == "sqeuclidean" else mm_per_cell
    px_per_cell = CAMERA_W / width
    return px_per_cell**2 if metric == "sqeuclidean" else px_per_cell


def _check_options(metric: str, units: str) -> None:
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; choose one of {METRICS}")
    if units not in UNITS:
        raise ValueError(f"unknown units {units!r}; choose one of {UNITS}")


def emd_points(xa: np.ndarray, wa: np.ndarray, xb: np.ndarray, wb: np.ndarray,
               metric: Metric = "sqeuclidean") -> float:
    """Exact EMD between two weighted point sets (weights each summing to 1), no rescaling."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; choose one of {METRICS}")
    cost = ot.dist(xa, xb, metric=metric)
    return float(ot.emd2(wa, wb, cost, numItermax=1_000_000))


def _camera_signature(img, name: str, floor: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Cable pixels of `img` with their centres in camera px (640 px across the workspace)."""
    arr = check_mass(img, name)
    h, w = arr.shape
    if abs(h / w - CAMERA_H / CAMERA_W) > 0.02:
        raise EMDInputError(f"{name} of shape {arr.shape} does not have the camera's aspect "
                            f"{CAMERA_W} x {CAMERA_H}; use units='grid'")
    x, wt = signature(arr, name, floor)
    return (x + 0.5) * np.array([CAMERA_W / w, CAMERA_H / h]), wt


def emd(a, b, metric: Metric = "sqeuclidean", units: Units = "camera",
        floor: float = 0.0) -> float:
    """EMD between two cable images (section V-D).

    `metric`: "sqeuclidean" (W2^2, the default of `ot.dist`) or "euclidean" (W1).
    `units`: "camera" (px of the 640-px-wide camera view; see the module docstring) or
    "grid" (cells of the images' own grid; both images must then have the same shape).
    With "camera" the two images may come from different grids of the workspace (e.g. a
    model output on 64 x 42 and a finer camera mask): each pixel centre is mapped to camera
    coordinates.  On one grid this equals the grid value times `scale_factor`.
    `floor`: pixels at or below this intensity carry no mass (default 0: every pixel with
    any intensity counts, as specified).  A model output (sigmoid) is never exactly 0, so a
    faint haze over the whole grid carries mass far from the cable; a floor such as 0.05
    ignores it.
    """
    _check_options(metric, units)
    if units == "mm":
        return emd_mm(a, b, metric, floor)
    if units == "grid":
        a = check_mass(a, "first image")
        b = check_mass(b, "second image")
        if a.shape != b.shape:
            raise EMDInputError(f"with units='grid' the images must have the same shape, "
                                f"got {a.shape} and {b.shape}")
        xa, wa = signature(a, "first image", floor)
        xb, wb = signature(b, "second image", floor)
    else:
        xa, wa = _camera_signature(a, "first image", floor)
        xb, wb = _camera_signature(b, "second image", floor)
    return emd_points(xa, wa, xb, wb, metric)


def emd_many(pairs, metric: Metric = "sqeuclidean", units: Units = "camera",
             floor: float = 0.0) -> np.ndarray:
    """EMD of each (a, b) pair, as an array."""
    return np.array([emd(a, b, metric, units, floor) for a, b in pairs], dtype=np.float64)


# ----------------------------------------------------------------------- one common grid


def to_common_grid(img, name: str = "image", shape: tuple[int, int] = GRID_SHAPE) -> np.ndarray:
    """Bring one image to the common grid of every EMD of the evaluation: the model's grid.

    - a camera-resolution mask (uint8 0/255, the rig's dilated cable mask, any size larger than
      the grid with the camera's aspect) goes through `imaging.to_grid`, the very function that
      made the training images, so the same cable state gives the same grid image whether it
      was drawn on the camera or on the model grid;
    - an image already on the grid (a binary grid image, or a model output in [0, 1]) is kept.
    """
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[0] == 1:
        a = a[0]
    if a.ndim != 2:
        raise EMDInputError(f"{name} must be a 2-D image, got shape {a.shape}")
    if a.shape == tuple(shape):
        if a.dtype.kind not in "biuf" or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise EMDInputError(f"{name} must be a finite, non-negative numeric image")
        return a.astype(np.float64)
    if a.dtype != np.uint8:
        raise EMDInputError(f"{name} of shape {a.shape} is not on the {shape[1]} x {shape[0]} grid; "
                            "only a uint8 camera mask (0/255) is brought to it")
    if abs(a.shape[0] / a.shape[1] - shape[0] / shape[1]) > 0.02 or a.shape[1] < shape[1]:
        raise EMDInputError(f"{name} of shape {a.shape} does not cover the workspace at the "
                            f"grid's aspect {shape[1]} x {shape[0]}")
    return imaging.to_grid(a, shape).astype(np.float64)


def emd_mm(a, b, metric: Metric = "sqeuclidean", floor: float = 0.0) -> float:
    """EMD in table units between two images on ONE grid (shape must match): W2^2 in mm^2
    for "sqeuclidean", W1 in mm for "euclidean".  Cell centres are placed on the 785 x 515 mm
    table (12.27 mm a cell on the 64 x 42 grid, the same along both axes)."""
    a = check_mass(a, "first image")
    b = check_mass(b, "second image")
    if a.shape != b.shape:
        raise EMDInputError(f"both images must be on one grid, got {a.shape} and {b.shape}: "
                            "bring them to it with emd.to_common_grid first")
    h, w = a.shape
    xa, wa = signature(a, "first image", floor)
    xb, wb = signature(b, "second image", floor)
    cell = np.array([WORKSPACE_MM[0] / w, WORKSPACE_MM[1] / h])
    return emd_points((xa + 0.5) * cell, wa, (xb + 0.5) * cell, wb, metric)


def emd_table(a, b, floor: float = FLOOR) -> dict[str, float]:
    """Both costs of section V-D between two images brought to the common grid:
    {"w2": W2^2 in mm^2, "w1": W1 in mm}; NaN for both when either image has no cable above
    `floor` (the EMD is undefined; the statistics count it as a miss).  Masses: a binary
    mask's mass is uniform over its cable cells; a model output's is its intensity above the
    floor; each side normalised to 1."""
    ga = np.clip(to_common_grid(a, "first image"), 0, 1)
    gb = np.clip(to_common_grid(b, "second image"), 0, 1)
    if not (ga > floor).any() or not (gb > floor).any():
        return {"w2": float("nan"), "w1": float("nan")}
    xa, wa = signature(ga, "first image", floor)
    xb, wb = signature(gb, "second image", floor)
    h, w = ga.shape
    cell = np.array([WORKSPACE_MM[0] / w, WORKSPACE_MM[1] / h])
    xa, xb = (xa + 0.5) * cell, (xb + 0.5) * cell
    return {k: emd_points(xa, wa, xb, wb, m) for k, m in COSTS.items()}
