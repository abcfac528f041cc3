"""Statistics of Table I (paper section V-D; book/specification.md, section Statistics).

- `mean_std`: the "EMD mean +- std" column.
- `success_rate`: the share (%) of episodes with EMD <= t ("w/n 125", "w/n 175"), as
  mean +- std over B seeded bootstrap resamples of the episodes.
- `cdf`: the whole distribution, the share within every threshold of a grid, with
  bootstrap bands (beyond the paper).

A note on the paper's numbers: its bootstrap std matches sqrt(p (1 - p) / 75), i.e. resamples
of 75 episodes rather than 150 (e.g. 20.0 +- 4.6, 38.1 +- 5.6).  `resample_size` reproduces
that when set to n // 2; the default resamples n episodes, the usual bootstrap.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

PAPER_THRESHOLDS = (125.0, 175.0)


def _values(x, name: str = "values") -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).ravel()
    if a.size == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return a


def mean_std(x, ddof: int = 1) -> tuple[float, float]:
    """Mean and standard deviation (sample std, ddof=1, by default; 0 for a single value)."""
    a = _values(x)
    std = float(a.std(ddof=ddof)) if a.size > ddof else 0.0
    return float(a.mean()), std


def bootstrap_indices(n: int, n_boot: int, seed: int,
                      resample_size: int | None = None) -> np.ndarray:
    """(n_boot, resample_size) indices drawn with replacement, seeded."""
    if n_boot < 1:
        raise ValueError("n_boot must be >= 1")
    size = n if resample_size is None else int(resample_size)
    if size < 1:
        raise ValueError("resample_size must be >= 1")
    return np.random.default_rng(seed).integers(0, n, size=(n_boot, size))


def success_rate(x, threshold: float, n_boot: int = 1000, seed: int = 0,
                 resample_size: int | None = None) -> dict:
    """Share (%) of values <= `threshold`: the point estimate and the bootstrap mean +- std."""
    a = _values(x)
    hit = (a <= threshold).astype(np.float64)
    boot = hit[bootstrap_indices(a.size, n_boot, seed, resample_size)].mean(axis=1) * 100.0
    return {"threshold": float(threshold), "rate": float(hit.mean() * 100.0),
            "mean": float(boot.mean()), "std": float(boot.std(ddof=1)) if n_boot > 1 else 0.0,
            "n": int(a.size), "n_boot": int(n_boot)}


def cdf(x, thresholds: Sequence[float] | np.ndarray | None = None, n_boot: int = 1000,
        seed: int = 0, level: float = 0.95, resample_size: int | None = None) -> dict:
    """Share (%) of values <= t for every t of `thresholds` (default: 200 log-spaced
    points over the data's range), with the bootstrap mean, std and a central `level` band."""
    a = _values(x)
    if thresholds is None:
        lo = max(float(a.min()), 1e-3)
        hi = max(float(a.max()), lo * 10)
        thresholds = np.geomspace(lo, hi, 200)
    t = np.asarray(thresholds, dtype=np.float64).ravel()
    if t.size == 0 or not np.all(np.isfinite(t)):
        raise ValueError("thresholds must be a non-empty finite grid")
    if not 0 < level < 1:
        raise ValueError("level must be in (0, 1)")
    srt = np.sort(a)
    point = np.searchsorted(srt, t, side="right") / a.size * 100.0
    idx = bootstrap_indices(a.size, n_boot, seed, resample_size)
    boot = np.sort(a[idx], axis=1)
    counts = np.stack([np.searchsorted(row, t, side="right") for row in boot])
    curves = counts / idx.shape[1] * 100.0
    q = (1 - level) / 2
    return {"thresholds": t, "cdf": point, "mean": curves.mean(axis=0),
            "std": curves.std(axis=0, ddof=1) if n_boot > 1 else np.zeros_like(t),
            "lo": np.quantile(curves, q, axis=0), "hi": np.quantile(curves, 1 - q, axis=0),
            "level": level, "n": int(a.size), "n_boot": int(n_boot)}


def summarise(x, thresholds: Sequence[float] = PAPER_THRESHOLDS, n_boot: int = 1000,
              seed: int = 0, resample_size: int | None = None) -> dict:
    """One row of Table I: mean, std and the bootstrap success rates at each threshold."""
    m, s = mean_std(x)
    return {"mean": m, "std": s,
            "within": {float(t): success_rate(x, t, n_boot, seed, resample_size)
                       for t in thresholds}}


def format_row(summary: dict) -> str:
    """'mean +- std | r1 +- s1 | r2 +- s2' as in Table I."""
    parts = [f"{summary['mean']:.1f} +- {summary['std']:.1f}"]
    parts += [f"{v['mean']:.1f} +- {v['std']:.1f}" for v in summary["within"].values()]
    return " | ".join(parts)
