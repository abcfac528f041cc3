"""Where a planner's solutions lie in joint space (the paper's Fig. 4): one region or a few
narrow locations.

The range of motion, [-90, 90] deg per joint, is cut into cubes `CELL_DEG` wide (18 per joint
at 10 deg).  A set of solutions J* (runs, 3), clipped to the range as a rig would execute
them, occupies some cubes:

- `crowding`: the mean share of the other runs that lie in a run's own cube or a touching one;
  a set "distributed as a region" is sparse (near 0), one that "converges within a narrow
  range" crowded (near 1), however far outside the range its unclipped values lie.  A mean
  over runs, it resamples well (a bootstrap copy of a run adds about 1/runs).
- `locations`: how many groups of touching occupied cubes (26-neighbours) hold at least
  `MIN_LOCATION_SHARE` of the runs each, the paper's "several locations".
- `occupied_cells` and `ik_share`: how many cubes the set occupies, and the share of the cubes
  holding an approximate IK solution that it reaches (descriptive: a count of distinct cubes
  shrinks under resampling, so neither is bootstrapped).

Each statistic takes a batch axis like `stats` (`axis` reduces the runs; a bootstrap batch
has shape (n_boot, runs, 3) and `axis=1`).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .kinematics import JOINT_LIMIT_DEG

#: The width of a joint-space cube (deg): a "narrow range" fits in one or two.
CELL_DEG = 10.0
_N = int(round(2 * JOINT_LIMIT_DEG / CELL_DEG))
_NEIGHBOURS = np.ones((3, 3, 3), bool)  # cubes that share a face, an edge or a corner touch
#: The smallest share of the runs a group of touching cubes must hold to count as a location.
MIN_LOCATION_SHARE = 0.05


def cell_index(x: np.ndarray) -> np.ndarray:
    """The cube of each solution (..., 3) deg, clipped to the range of motion -> (...) ints."""
    x = np.asarray(x, np.float64)
    if x.shape[-1] != 3:
        raise ValueError(f"solutions must end in 3 joints, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("solutions contain NaN or infinite values")
    k = np.floor((np.clip(x, -JOINT_LIMIT_DEG, JOINT_LIMIT_DEG) + JOINT_LIMIT_DEG) / CELL_DEG)
    k = np.clip(k.astype(np.int64), 0, _N - 1)
    return (k[..., 0] * _N + k[..., 1]) * _N + k[..., 2]


def crowding(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """The mean over runs of the share of the other runs in the same or a touching cube,
    reducing `axis` (the runs)."""
    ids, shape = _batches(x, axis)
    runs = ids.shape[-1]
    if runs < 2:
        raise ValueError("crowding needs at least 2 runs")
    out = np.empty(len(ids))
    for k in range(0, len(ids), 250):  # in batches, to bound the memory of the grids
        b = ids[k:k + 250]
        rows = np.arange(len(b))[:, None]
        grid = np.zeros((len(b), _N ** 3))
        np.add.at(grid, (rows, b), 1.0)
        near = ndimage.uniform_filter(grid.reshape(-1, _N, _N, _N), size=(1, 3, 3, 3),
                                      mode="constant") * 27  # runs in the 3 x 3 x 3 block
        near = near.reshape(len(b), -1)[rows, b]
        out[k:k + 250] = (np.rint(near) - 1).mean(axis=-1) / (runs - 1)
    return out.reshape(shape)


def _batches(x: np.ndarray, axis: int) -> tuple[np.ndarray, tuple[int, ...]]:
    ids = np.moveaxis(cell_index(x), axis, -1)
    return ids.reshape(-1, ids.shape[-1]), ids.shape[:-1]


def occupied_cells(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """The number of cubes the solutions occupy, reducing `axis` (the runs)."""
    ids, shape = _batches(x, axis)
    s = np.sort(ids, axis=-1)
    n = 1 + np.count_nonzero(np.diff(s, axis=-1), axis=-1)
    return n.reshape(shape).astype(np.float64)


def _grid(ids: np.ndarray) -> np.ndarray:
    grid = np.zeros(_N ** 3, bool)
    grid[ids] = True
    return grid.reshape(_N, _N, _N)


def locations(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """The number of groups of touching occupied cubes that hold at least
    `MIN_LOCATION_SHARE` of the runs each, reducing `axis` (the runs)."""
    ids, shape = _batches(x, axis)
    n = []
    for row in ids:
        labels, _ = ndimage.label(_grid(row), structure=_NEIGHBOURS)
        sizes = np.bincount(labels.reshape(-1)[row])  # runs per group (group 0 is empty)
        n.append(int(np.sum(sizes[1:] >= MIN_LOCATION_SHARE * len(row))))
    return np.asarray(n, np.float64).reshape(shape)


def ik_share(x: np.ndarray, ik: np.ndarray, axis: int = 0) -> np.ndarray:
    """The share (0-1) of the cubes holding an IK solution (`ik`, (n, 3) deg) that the
    solutions reach, reducing `axis` (the runs)."""
    region = np.unique(cell_index(ik))
    if region.size == 0:
        raise ValueError("no IK solution: the IK region is empty")
    ids, shape = _batches(x, axis)
    hit = np.isin(ids, region)
    counts = np.array([np.unique(row[h]).size for row, h in zip(ids, hit, strict=True)])
    return (counts / region.size).reshape(shape)
