"""Earth Mover's Distance between cable images (paper section V-D; book/specification.md, section EMD).

Exact optimal transport with POT (`ot.emd2`) between the cable pixels of two images.  Each
image is a distribution: mass = pixel intensity, normalised to 1 on each side (a binary image
is uniform over its cable pixels).  The ground cost is POT's default `ot.dist`, the
squared Euclidean distance between pixel centres, so the EMD is W2^2; `metric="euclidean"`
gives W1 instead.

Units.  The paper reports EMD in pixels of its camera image.  With `units="camera"` (the
default) the cost is expressed in pixels of the 640-px-wide camera view of the workspace
(1.227 mm/px): an image of width W is on a grid of 640 / W camera px per cell (10 for the
64 x 42 model grid), so W2^2 computed on the grid is multiplied by (640 / W)^2 and W1 by
640 / W.  Then 125 and 175 mean an RMS cable shift of about 11-13 camera px (14-16 mm).
`units="grid"` returns the value in cells of the image's own grid.

Resolution matters near the paper's thresholds.  On the 64 x 42 grid a cell is 10 camera
px, so W2 is only known to within about half a cell (measured: |W2(64 x 42) - W2(128 x 84)|
<= 5.1 camera px for the same cable pair rendered on both grids, tests/test_emd.py), and
W2^2 = 125-175 px^2 is W2 = 11-13 px, about one cell: small EMDs come out biased upwards on
the coarse grid (e.g. 148 vs 97 vs 44 px^2 for one slightly shifted cable on 64 x 42,
128 x 84 and 320 x 210).  Images on finer grids can be passed as they are (the camera
mapping handles mixed grids), at a cost of about 2 ms (128 x 84) to 50 ms (320 x 210) a pair.

Model outputs.  With mass = intensity, the faint haze of a sigmoid output counts: adding
0.005 to every cell of a cable image gives an EMD of about 4,000 px^2 against the clean image
(0.02: about 10,800), far above the thresholds.  `floor` drops pixels at or below an
intensity before the masses are normalised.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import ot

from .imaging import CAMERA_H, CAMERA_W

Metric = Literal["sqeuclidean", "euclidean"]
Units = Literal["camera", "grid"]
METRICS = ("sqeuclidean", "euclidean")
UNITS = ("camera", "grid")


class EMDInputError(ValueError):
    """An image that has no EMD: wrong shape, not finite, negative, or without cable."""


def check_image(img, name: str = "image") -> np.ndarray:
    """A 2-D, finite, non-negative image with some mass, as float64."""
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
    a = check_image(img, name)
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
    arr = check_image(img, name)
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
    if units == "grid":
        a = check_image(a, "first image")
        b = check_image(b, "second image")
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
