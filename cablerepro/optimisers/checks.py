"""What a planner refuses, and why: one error type and the checks of its inputs."""

from __future__ import annotations

import math

import numpy as np
import torch

from ..imaging import GRID_SHAPE
from ..kinematics import check_joints


class PlanInputError(ValueError):
    """Input a planner refuses: an image of the wrong shape or dtype, non-finite joints, ..."""


def check_image(img, name: str = "image", shape: tuple[int, int] = GRID_SHAPE) -> np.ndarray:
    """A model-grid image as float32 (H, W) in [0, 1]; (1, H, W) and (1, 1, H, W) accepted."""
    if isinstance(img, torch.Tensor):
        img = img.detach().cpu().numpy()
    a = np.asarray(img)
    if a.dtype.kind != "f":
        raise PlanInputError(
            f"{name} must be a float image in [0, 1] on the model grid, got dtype {a.dtype} "
            "(convert camera masks with cablerepro.imaging.to_grid)")
    while a.ndim > 2 and a.shape[0] == 1:
        a = a[0]
    if a.shape != tuple(shape):
        raise PlanInputError(f"{name} must have shape {tuple(shape)} (H, W), got {np.shape(img)}")
    if not np.all(np.isfinite(a)):
        raise PlanInputError(f"{name} contains NaN or infinite values")
    if a.min() < 0 or a.max() > 1:
        raise PlanInputError(f"{name} must lie in [0, 1], got [{a.min():g}, {a.max():g}]")
    return a.astype(np.float32)


def check_plan_joints(j, name: str) -> np.ndarray:
    """`kinematics.check_joints` (shape (3,), finite, within the joint limits, in degrees),
    its error raised as a PlanInputError that starts with `name`."""
    try:
        return check_joints(j)
    except ValueError as e:
        raise PlanInputError(f"{name}: {e}") from e


def check_sigma2_range(r) -> tuple[float, float]:
    """A sigma^2 band (lo, hi) with 0 <= lo <= hi, as two floats."""
    try:
        lo, hi = (float(v) for v in r)
    except (TypeError, ValueError) as e:
        raise PlanInputError(f"sigma2_range must be two numbers (lo, hi), got {r!r}") from e
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0 or hi < lo:
        raise PlanInputError(f"sigma2_range must satisfy 0 <= lo <= hi, got {r!r}")
    return lo, hi


def check_n_trials(n, what: str = "n_trials") -> int:
    """A trial budget: an integer >= 1."""
    try:
        v = int(n)
    except (TypeError, ValueError) as e:
        raise PlanInputError(f"{what} must be an integer >= 1, got {n!r}") from e
    if v < 1:
        raise PlanInputError(f"{what} must be >= 1, got {v}")
    return v
