"""Kinematics of the planar 3-DoF arm (paper section IV-A; book/specification.md, section The rig).

Coordinates are millimetres on the table: the workspace is the rectangle
[0, 785] x [0, 515]; the arm's base sits at the middle of the long edge y = 0 and, with
all joints at 0 deg, the arm points straight into the workspace (+y).  Joint angles are
in degrees, each relative to the previous link, positive counter-clockwise.
"""

from __future__ import annotations

import numbers

import numpy as np

LINK_LENGTHS_MM = (80.0, 70.0, 70.0)  # 220 mm in all, as in the paper
WORKSPACE_MM = (785.0, 515.0)  # width (x) and depth (y) of the table area the camera sees
BASE_MM = (WORKSPACE_MM[0] / 2.0, 0.0)
JOINT_LIMIT_DEG = 90.0  # each joint's range of motion is [-90, 90] deg
N_JOINTS = 3


class JointTargetError(ValueError):
    """A joint target that must never reach the arm: wrong shape, not finite, out of range."""


UNITS = ("deg", "normalised")  # degrees in [-90, 90], or (deg + 90) / 180 in [0, 1]


def _short_repr(x, n: int = 60) -> str:
    """repr(x) cut to `n` characters; never raises (a huge int has no repr in Python 3.11+)."""
    try:
        r = repr(x)
    except Exception:  # noqa: BLE001 - e.g. ValueError: exceeds the limit for integer digits
        return f"<{type(x).__name__}>"
    return r if len(r) <= n else r[:n - 3] + "..."


def _real_scalar(x, k: int) -> float:
    """One joint value as a float: a real number (int, float, Fraction, numpy real scalar),
    never a bool, complex, string, timedelta or anything nested."""
    if isinstance(x, np.ndarray) and x.ndim == 0:
        x = x[()]
    if isinstance(x, np.generic):
        ok = x.dtype.kind in "iuf"
    else:
        ok = isinstance(x, numbers.Real) and not isinstance(x, bool)
    if not ok:
        raise JointTargetError(f"joint target is not numeric: joint {k + 1} is {_short_repr(x)} "
                               f"({type(x).__name__}), not a real number")
    try:
        return float(x)
    except (OverflowError, TypeError, ValueError) as e:
        raise JointTargetError(f"joint {k + 1} of the target ({type(x).__name__}) cannot be "
                               f"represented as a float: {e}") from e


def _real_vector(joints) -> np.ndarray:
    """The target as float64, accepting only real numbers: a list/tuple of them, or a numpy
    (or array-like) array of an integer or floating dtype."""
    if isinstance(joints, (str, bytes, bytearray)) or joints is None:
        raise JointTargetError(f"joint target {_short_repr(joints)} is not numeric: "
                               f"give {N_JOINTS} real numbers")
    if isinstance(joints, (list, tuple)) and not any(
            isinstance(x, (list, tuple)) or (isinstance(x, np.ndarray) and x.ndim) for x in joints):
        return np.array([_real_scalar(x, k) for k, x in enumerate(joints)], dtype=np.float64)
    try:
        a = np.asarray(joints)
    except Exception as e:  # noqa: BLE001 - any failure to convert is a bad target
        raise JointTargetError(f"joint target {_short_repr(joints)} is not numeric: {e}") from e
    if a.dtype.kind == "O" and a.ndim == 1:
        return np.array([_real_scalar(x, k) for k, x in enumerate(a.tolist())], dtype=np.float64)
    if a.dtype.kind not in "iuf":
        raise JointTargetError(f"joint target of dtype {a.dtype} is not real numbers "
                               "(bool, complex, time, string and object arrays are refused)")
    with np.errstate(over="ignore"):
        return a.astype(np.float64)  # float128 beyond float64 becomes inf: refused below


def check_joints(joints_deg, *, limit: float = JOINT_LIMIT_DEG, workspace: bool = False,
                 unit: str = "deg") -> np.ndarray:
    """Validate a joint target and return it in degrees as a float64 array of shape (3,).

    Only real numbers are accepted (ints, floats, Fractions, numpy integer or floating
    arrays); bools, complex numbers, strings, timedeltas, nested lists and numbers too large
    for a float are refused.  `unit` says what the numbers are: "deg" (degrees) or
    "normalised" ([0, 1], `normalise`), which is converted to degrees.  Raises
    `JointTargetError` naming the problem when the target has the wrong type or shape, is
    NaN or infinite, lies outside [-limit, limit] deg, or (with `workspace=True`) puts the
    end-effector outside the workspace.  Never clips.
    """
    if not isinstance(unit, str) or unit not in UNITS:
        raise JointTargetError(f"unit must be one of {UNITS}, got {_short_repr(unit)}")
    j = _real_vector(joints_deg)
    if j.shape != (N_JOINTS,):
        raise JointTargetError(f"joint target must have shape ({N_JOINTS},), got {j.shape}")
    if not np.all(np.isfinite(j)):
        raise JointTargetError(f"joint target {j.tolist()} is not finite")
    if unit == "normalised":
        if np.any((j < 0) | (j > 1)):
            raise JointTargetError(f"normalised joint target {j.tolist()} is outside [0, 1]")
        j = denormalise(j)
    bad = np.abs(j) > limit
    if np.any(bad):
        idx = [int(i) + 1 for i in np.flatnonzero(bad)]
        raise JointTargetError(
            f"joint target {j.tolist()} deg is outside the range of motion "
            f"[-{limit:g}, {limit:g}] deg at joint(s) {idx}"
        )
    if workspace and not in_workspace(j):
        x, y = end_effector(j)
        raise JointTargetError(
            f"joint target {j.tolist()} deg puts the end-effector at ({x:.1f}, {y:.1f}) mm, "
            f"outside the {WORKSPACE_MM[0]:g} x {WORKSPACE_MM[1]:g} mm workspace"
        )
    return j


def joint_positions(joints_deg) -> np.ndarray:
    """Positions (mm) of base, joint 2, joint 3 and end-effector: shape (..., 4, 2)."""
    j = np.radians(np.asarray(joints_deg, dtype=np.float64))
    heading = np.pi / 2 + np.cumsum(j, axis=-1)  # 0 deg points along +y
    steps = np.stack([np.cos(heading), np.sin(heading)], axis=-1) * np.asarray(LINK_LENGTHS_MM)[:, None]
    pts = np.cumsum(steps, axis=-2) + np.asarray(BASE_MM)
    base = np.broadcast_to(np.asarray(BASE_MM), pts[..., :1, :].shape)
    return np.concatenate([base, pts], axis=-2)


def end_effector(joints_deg) -> np.ndarray:
    """Forward kinematics: end-effector position (mm), shape (..., 2)."""
    return joint_positions(joints_deg)[..., -1, :]


def in_workspace(joints_deg, margin_mm: float = 0.0) -> np.ndarray | bool:
    """Whether the end-effector lies inside the workspace rectangle (shrunk by `margin_mm`)."""
    p = end_effector(joints_deg)
    w, h = WORKSPACE_MM
    ok = (
        (p[..., 0] >= margin_mm) & (p[..., 0] <= w - margin_mm)
        & (p[..., 1] >= margin_mm) & (p[..., 1] <= h - margin_mm)
    )
    return bool(ok) if ok.ndim == 0 else ok


def toward_workspace(target_deg, start_deg, steps: int = 200) -> np.ndarray:
    """`target_deg` if its end-effector lies inside the workspace, else the point nearest to
    it on the straight way (in joint space) from `start_deg`, which must lie inside, whose
    end-effector does: the last of `steps` equal steps from the target back to the start."""
    target = np.asarray(target_deg, np.float64)
    start = np.asarray(start_deg, np.float64)
    if in_workspace(target):
        return target
    if not in_workspace(start):
        raise ValueError(f"start {start.tolist()} deg is itself outside the workspace")
    t = np.linspace(1.0, 0.0, int(steps) + 1)[:, None]
    inside = in_workspace(start + t * (target - start))
    return start + t[int(np.argmax(inside))] * (target - start)


def normalise(joints_deg) -> np.ndarray:
    """Degrees in [-90, 90] to [0, 1], as the model sees them: (deg + 90) / 180."""
    return (np.asarray(joints_deg, dtype=np.float64) + JOINT_LIMIT_DEG) / (2 * JOINT_LIMIT_DEG)


def denormalise(joints01) -> np.ndarray:
    """Inverse of `normalise`."""
    return np.asarray(joints01, dtype=np.float64) * (2 * JOINT_LIMIT_DEG) - JOINT_LIMIT_DEG


def random_target(rng: np.random.Generator, limit: float = JOINT_LIMIT_DEG) -> np.ndarray:
    """Section IV-B: each joint uniform in [-limit, limit] deg, re-drawn until the
    end-effector is inside the workspace."""
    while True:
        j = rng.uniform(-limit, limit, size=N_JOINTS)
        if in_workspace(j):
            return j


def approximate_ik(point_mm, delta_mm: float = 5.0, step_deg: float = 2.0,
                   limit: float = JOINT_LIMIT_DEG) -> np.ndarray:
    """Grid-search IK (paper section V-B): every joint triple on a `step_deg` grid in
    [-limit, limit] whose end-effector lies within +-`delta_mm` (per axis) of `point_mm`.
    Returns an array of shape (n, 3) in degrees."""
    p = np.asarray(point_mm, dtype=np.float64)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise ValueError(f"point must be a finite (x, y) in mm, got {point_mm!r}")
    if delta_mm <= 0 or step_deg <= 0:
        raise ValueError("delta_mm and step_deg must be positive")
    axis = np.arange(-limit, limit + 1e-9, step_deg)
    j1, j2 = np.meshgrid(axis, axis, indexing="ij")
    out = []
    for a3 in axis:  # one slice at a time keeps memory small
        grid = np.stack([j1, j2, np.full_like(j1, a3)], axis=-1).reshape(-1, 3)
        d = np.abs(end_effector(grid) - p)
        out.append(grid[(d[:, 0] <= delta_mm) & (d[:, 1] <= delta_mm)])
    return np.concatenate(out, axis=0)
