"""`check_rig(rig)`: does a rig keep the `cablerepro.rig.Rig` contract?  In the manner of
Gymnasium's `check_env`, for the simulator, the real arm and a lab's own rig alike:

- `reset` and `observe` return an `Observation` of the documented shapes, dtypes and ranges
  (rgb (CAMERA_H, CAMERA_W, 3) uint8; image (GRID_H, GRID_W) float32 in {0, 1}; joints (3,)
  float64, finite, within the range of motion; mask None or (CAMERA_H, CAMERA_W) uint8 in
  {0, 255});
- a move to a valid target, in degrees and normalised, returns such an observation whose
  joints are near the target;
- targets out of the range of motion (each joint, both signs), non-finite, of the wrong
  shape or type, in an unknown unit, normalised beyond [0, 1], outside the workspace (where
  the rig checks it) or without a unit (where the rig requires one) raise
  `JointTargetError`, which names the joint and the limit for a joint out of range, and
  leave the rig's state unchanged;
- where the rig supports snapshots: `snapshot()` is a dict of plain numpy arrays and a copy,
  `restore` returns to the observation of the snapshot, and the same move from a restored
  snapshot gives the identical observation;
- `close()` may be called twice.

It moves the rig (small moves near home) and, by default, closes it at the end.
"""

from __future__ import annotations

import math

import numpy as np

from .imaging import CAMERA_H, CAMERA_W, GRID_SHAPE
from .kinematics import JOINT_LIMIT_DEG, N_JOINTS, JointTargetError, normalise
from .rig import Observation, Rig

__all__ = ["DEFAULT_TARGETS", "RigCheckError", "check_rig"]

#: valid targets (deg) inside the range of motion and the workspace, close to home
DEFAULT_TARGETS = ((20.0, -30.0, 15.0), (-15.0, 25.0, -10.0), (-25.0, 20.0, 30.0))


class RigCheckError(AssertionError):
    """A rig that breaks the `Rig` contract; the message says which check and how."""


def _fail(rig, what: str) -> RigCheckError:
    return RigCheckError(f"check_rig({type(rig).__name__}): {what}")


def _check_array(rig, where: str, name: str, a, shape, dtype) -> np.ndarray:
    if not isinstance(a, np.ndarray):
        raise _fail(rig, f"{where}: {name} is a {type(a).__name__}, not a numpy array")
    if a.shape != shape:
        raise _fail(rig, f"{where}: {name} has shape {a.shape}, expected {shape}")
    if a.dtype != dtype:
        raise _fail(rig, f"{where}: {name} has dtype {a.dtype}, expected {np.dtype(dtype)}")
    return a


def check_observation(rig: Rig, obs, where: str, slack_deg: float) -> Observation:
    """The documented shape, dtype and range of every field of `obs`; joints may exceed the
    range of motion by `slack_deg` (measured, not commanded)."""
    if not isinstance(obs, Observation):
        raise _fail(rig, f"{where} returned a {type(obs).__name__}, not an Observation")
    _check_array(rig, where, "rgb", obs.rgb, (CAMERA_H, CAMERA_W, 3), np.uint8)
    image = _check_array(rig, where, "image", obs.image, GRID_SHAPE, np.float32)
    if not np.all((image == 0) | (image == 1)):
        raise _fail(rig, f"{where}: image holds values other than 0 and 1")
    joints = _check_array(rig, where, "joints", obs.joints, (N_JOINTS,), np.float64)
    if not np.all(np.isfinite(joints)):
        raise _fail(rig, f"{where}: joints {joints.tolist()} are not finite")
    limit = rig.joint_limit_deg + slack_deg
    if np.any(np.abs(joints) > limit):
        raise _fail(rig, f"{where}: joints {joints.tolist()} deg lie outside +-{limit:g} deg")
    if obs.mask is not None:
        mask = _check_array(rig, where, "mask", obs.mask, (CAMERA_H, CAMERA_W), np.uint8)
        if not np.all((mask == 0) | (mask == 255)):
            raise _fail(rig, f"{where}: mask holds values other than 0 and 255")
    return obs


def _same_observation(a: Observation, b: Observation) -> bool:
    same_mask = (a.mask is None and b.mask is None) or (
        a.mask is not None and b.mask is not None and np.array_equal(a.mask, b.mask))
    return (np.array_equal(a.rgb, b.rgb) and np.array_equal(a.image, b.image)
            and np.array_equal(a.joints, b.joints) and same_mask)


def _snapshot(rig) -> dict[str, np.ndarray]:
    snap = rig.snapshot()
    if not isinstance(snap, dict) or not snap:
        raise _fail(rig, f"snapshot() returned a {type(snap).__name__}, not a non-empty dict")
    for k, v in snap.items():
        if not isinstance(k, str) or not isinstance(v, np.ndarray) or v.dtype == object:
            raise _fail(rig, f"snapshot() entry {k!r} is not a plain numpy array (an .npz "
                             "file must be able to hold it)")
    return snap


def _same_snapshot(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def _bad_targets(rig: Rig, base: np.ndarray) -> list[tuple[str, object, dict, tuple]]:
    """(what, target, move options, (joint, limit) the message must name or ())."""
    limit = float(rig.joint_limit_deg)
    cases: list[tuple[str, object, dict, tuple]] = []
    for k in range(N_JOINTS):
        for sign in (1.0, -1.0):
            t = base.copy()
            t[k] = sign * (limit + 1.0)
            cases.append((f"joint {k + 1} at {t[k]:g} deg", t, {"unit": "deg"}, (k + 1, limit)))
    for v in (math.nan, math.inf, -math.inf):
        t = base.copy()
        t[1] = v
        cases.append((f"a {v} joint", t, {"unit": "deg"}, ()))
    for t in ([0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [[0.0, 0.0, 0.0]], [], np.zeros((3, 1))):
        cases.append((f"shape {np.shape(t)}", t, {"unit": "deg"}, ()))
    for t in ("left", None, [True, False, True], ["10", "0", "0"], [1.0 + 1j, 0.0, 0.0]):
        cases.append((f"the target {t!r}", t, {"unit": "deg"}, ()))
    cases.append(("the unit 'rad'", base.copy(), {"unit": "rad"}, ()))
    cases.append(("normalised joints beyond [0, 1]", np.array([1.5, 0.5, 0.5]),
                  {"unit": "normalised"}, ()))
    if rig.check_workspace:
        cases.append(("an end-effector outside the workspace", np.array([limit, limit, 0.0]),
                      {"unit": "deg"}, ()))
    if rig.default_unit is None:
        cases.append(("no unit (the rig requires one)", base.copy(), {}, ()))
    return cases


def _names_joint(msg: str, joint: int, limit: float) -> bool:
    named = f"joint {joint}" in msg or f"joint(s) [{joint}]" in msg
    return named and f"{limit:g}" in msg


def check_rig(rig: Rig, *, seed: int = 0, targets=DEFAULT_TARGETS, tolerance_deg: float = 5.0,
              still_deg: float = 0.5, close: bool = True) -> None:
    """Run the contract checks of the module docstring on `rig`; raise `RigCheckError` at the
    first one that fails.  `targets`: three valid targets (deg) to move to (the last one for
    the snapshot check); a move must end within `tolerance_deg` of its target, and a refused
    target must leave the joints within `still_deg` (exactly the same state, for a rig with
    snapshots).  With `close`, the rig is closed (twice) at the end."""
    if not isinstance(rig, Rig):
        raise RigCheckError(f"check_rig: a {type(rig).__name__} is not a cablerepro.rig.Rig")
    limit = rig.joint_limit_deg
    if not (isinstance(limit, int | float) and 0 < limit <= JOINT_LIMIT_DEG):
        raise _fail(rig, f"joint_limit_deg {limit!r} is not in (0, {JOINT_LIMIT_DEG:g}]")
    if rig.supports_snapshot and not (callable(getattr(rig, "snapshot", None))
                                      and callable(getattr(rig, "restore", None))):
        raise _fail(rig, "supports_snapshot is true but snapshot()/restore() are missing")
    targets = [np.asarray(t, np.float64) for t in targets]
    if len(targets) != 3:
        raise RigCheckError(f"check_rig needs three targets, got {len(targets)}")
    for t in targets:
        try:
            rig.validate_target(t, "deg")
        except JointTargetError as e:
            raise RigCheckError(f"check_rig: the target {t.tolist()} is not valid on this rig "
                                f"({e}); pass targets= that are") from e

    obs = check_observation(rig, rig.reset(seed=seed), f"reset(seed={seed})", tolerance_deg)
    again = check_observation(rig, rig.observe(), "observe()", tolerance_deg)
    if np.max(np.abs(again.joints - obs.joints)) > still_deg:
        raise _fail(rig, f"observe() after reset() reports joints {again.joints.tolist()}, "
                         f"reset() {obs.joints.tolist()}: nothing moved in between")

    for t, unit in ((targets[0], "deg"), (targets[1], "normalised")):
        command = t if unit == "deg" else normalise(t)
        where = f"move({np.round(command, 4).tolist()}, unit={unit!r})"
        obs = check_observation(rig, rig.move(command, unit=unit), where, tolerance_deg)
        if np.max(np.abs(obs.joints - t)) > tolerance_deg:
            raise _fail(rig, f"{where} ended at {obs.joints.tolist()} deg, more than "
                             f"{tolerance_deg:g} deg from the target {t.tolist()}")

    before_obs = rig.observe()
    before_snap = _snapshot(rig) if rig.supports_snapshot else None
    for what, target, options, named in _bad_targets(rig, targets[0]):
        try:
            rig.move(target, **options)
        except JointTargetError as e:
            if named and not _names_joint(str(e), *named):
                raise _fail(rig, f"the refusal of {what} does not name joint {named[0]} and "
                                 f"the limit {named[1]:g} deg: {e}") from e
        except Exception as e:  # noqa: BLE001 - any other error is a broken contract
            raise _fail(rig, f"move() with {what} raised {type(e).__name__} ({e}), not "
                             "JointTargetError") from e
        else:
            raise _fail(rig, f"move() with {what} did not raise JointTargetError")
        if before_snap is not None and not _same_snapshot(before_snap, _snapshot(rig)):
            raise _fail(rig, f"the refused move with {what} changed the rig's state")
        now = rig.observe()
        if np.max(np.abs(now.joints - before_obs.joints)) > still_deg:
            raise _fail(rig, f"the refused move with {what} moved the joints from "
                             f"{before_obs.joints.tolist()} to {now.joints.tolist()}")

    if rig.supports_snapshot:
        snap = _snapshot(rig)
        kept = {k: v.copy() for k, v in snap.items()}
        at_snap = rig.observe()
        first = rig.move(targets[2], unit="deg")
        if not _same_snapshot(snap, kept):
            raise _fail(rig, "a move changed an earlier snapshot(): it must be a copy")
        rig.restore(snap)
        if not _same_observation(rig.observe(), at_snap):
            raise _fail(rig, "observe() after restore() differs from the observation at the "
                             "snapshot")
        second = rig.move(targets[2], unit="deg")
        if not _same_observation(first, second):
            raise _fail(rig, "the same move from the same restored snapshot gave another "
                             "observation")

    if close:
        try:
            rig.close()
            rig.close()
        except Exception as e:  # noqa: BLE001 - any error here is a broken contract
            raise _fail(rig, f"close() twice raised {type(e).__name__}: {e}") from e
