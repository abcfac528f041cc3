"""Statistics of Table I (paper section V-D).

- `mean_std`: the "EMD mean +- std" column.
- `success_rate`: the share (%) of episodes with EMD <= t ("w/n 125", "w/n 175"), as
  mean +- std over B seeded bootstrap resamples of the episodes.
- `cdf`: the whole distribution, the share within every threshold of a grid, with
  bootstrap bands (beyond the paper).
- `hierarchical_counts` and the `weighted_*` statistics: a two-level bootstrap (resample the
  forward model's training seeds, then the episodes within each drawn seed), written as
  resampling counts so that every method measured on the same (seed, episode) cells is
  resampled with the same counts (paired).

A note on the paper's numbers: its bootstrap std matches sqrt(p (1 - p) / 75), i.e. resamples
of 75 episodes rather than 150 (e.g. 20.0 +- 4.6, 38.1 +- 5.6).  `resample_size` reproduces
that when set to n // 2; the default resamples n episodes, the usual bootstrap.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np

from .emd import COSTS
from .optimisers.references import REFERENCE_METHODS
from .paper import TABLE1_THRESHOLDS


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


def bootstrap_indices(n: int, n_boot: int, seed: int | np.random.Generator,
                      resample_size: int | None = None) -> np.ndarray:
    """(n_boot, resample_size) indices drawn with replacement, from `seed` (an int, or a
    Generator to draw several index sets from one stream).  The package's one bootstrap over
    episodes (`verdicts.compare` draws through it; `hierarchical_counts` is the two-level one)."""
    if n_boot < 1:
        raise ValueError("n_boot must be >= 1")
    size = n if resample_size is None else int(resample_size)
    if size < 1:
        raise ValueError("resample_size must be >= 1")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    return rng.integers(0, n, size=(n_boot, size))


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


def summarise(x, thresholds: Sequence[float] = TABLE1_THRESHOLDS, n_boot: int = 1000,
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


# --------------------------------------------------------------------------- two-level bootstrap


def hierarchical_counts(groups, n_boot: int, seed: int) -> np.ndarray:
    """Resampling counts (n_boot, N) of N cells, each labelled by its group (a model seed), as
    float64 whole numbers (ready for the matrix products of the `weighted_*` statistics).

    Each replicate draws the groups with replacement (as many as there are), then, for every
    draw of group g, its n_g cells with replacement; a cell's count is how often it was drawn.
    With one group this is the ordinary bootstrap of the cells.  Groups may differ in size."""
    g = np.asarray(groups).ravel()
    if g.size == 0:
        raise ValueError("no cells to resample")
    if n_boot < 1:
        raise ValueError("n_boot must be >= 1")
    rng = np.random.default_rng(seed)
    labels, inverse = np.unique(g, return_inverse=True)
    k = labels.size
    times = rng.multinomial(k, np.full(k, 1.0 / k), size=n_boot)  # (n_boot, k)
    counts = np.zeros((n_boot, g.size), np.float64)
    for j in range(k):
        cells = np.flatnonzero(inverse == j)
        n_j = cells.size
        counts[:, cells] = rng.multinomial(times[:, j] * n_j, np.full(n_j, 1.0 / n_j))
    return counts


def _weights(w, n: int) -> np.ndarray:
    a = np.asarray(w, np.float64)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != n:
        raise ValueError(f"weights must have shape (n_boot, {n}), got {np.shape(w)}")
    return a


def _wdot(w: np.ndarray, v: np.ndarray) -> np.ndarray:
    """w (n_boot, N) times v (N,) or (N, T).  A few columns go through einsum, which needs no
    BLAS threads (a matrix-vector product through BLAS is slow on a busy machine)."""
    if v.ndim == 1:
        return np.einsum("ij,j->i", w, v)
    if v.shape[1] <= 8:
        return np.einsum("ij,jk->ik", w, v)
    return w @ v


def weighted_mean(x, w) -> np.ndarray:
    """Mean of x (N,) under each row of weights w (n_boot, N), NaN left out; NaN where a row
    weighs no finite value."""
    x = np.asarray(x, np.float64).ravel()
    w = _weights(w, x.size)
    fin = np.isfinite(x)
    with np.errstate(invalid="ignore", divide="ignore"):
        return _wdot(w, np.where(fin, x, 0.0)) / _wdot(w, fin.astype(np.float64))


def weighted_share(x, w, thresholds) -> np.ndarray:
    """Share (%) of x (N,) <= each threshold (T,) under each row of w (n_boot, N): (n_boot, T).
    NaN (no cable in an image) counts as a miss."""
    x = np.asarray(x, np.float64).ravel()
    w = _weights(w, x.size)
    t = np.atleast_1d(np.asarray(thresholds, np.float64))
    hit = (np.nan_to_num(x, nan=np.inf)[:, None] <= t[None, :]).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return _wdot(w, hit) / w.sum(axis=1, keepdims=True) * 100.0


def weighted_median(x, w) -> np.ndarray:
    """Median of x (N,) under each row of integer weights w (n_boot, N), as np.median of the
    repeated values; NaN counts as a miss (+inf)."""
    x = np.nan_to_num(np.asarray(x, np.float64).ravel(), nan=np.inf)
    w = _weights(w, x.size)
    order = np.argsort(x, kind="stable")
    xs, cum = x[order], np.cumsum(w[:, order], axis=1)
    total = cum[:, -1:]
    lower = xs[np.argmax(cum >= total / 2.0, axis=1)]
    upper = xs[np.argmax(cum > total / 2.0, axis=1)]
    with np.errstate(invalid="ignore"):
        return np.where(np.isinf(lower) | np.isinf(upper), np.maximum(lower, upper),
                        (lower + upper) / 2.0)


# --------------------------------------------------------------------------- evaluation frames

EVALUATION_COLUMNS = ("episode", "method", "model", "model_seed")


def emd_column(pair: str, cost: str) -> str:
    """'emd_<pair>_<cost>', e.g. emd_target_robot_w2."""
    if cost not in COSTS:
        raise ValueError(f"cost must be one of {tuple(COSTS)}, got {cost!r}")
    return f"emd_{pair}_{cost}"


def evaluation_cells(df, pair: str, cost: str, methods, model: str = "main"
                     ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """The values of `methods` on one EMD pair and cost, aligned on common cells.

    `df` has one row per (episode, method, model, model_seed).  A cell is a (model seed,
    episode) of the planners under `model`; a floor or the oracle (model 'none', one row per
    episode) enters every cell of its episode.  Only floors asked: the cells are episodes (seed
    -1).  Cells where a method has no row are dropped; a NaN value (no cable in an image) is
    kept.  Returns ({method: values (N,)}, seeds (N,), episodes (N,))."""
    import pandas as pd

    col = emd_column(pair, cost)
    missing = [c for c in (*EVALUATION_COLUMNS, col) if c not in df.columns]
    if missing:
        raise ValueError(f"evaluation frame lacks column(s) {missing}")
    methods = list(dict.fromkeys(methods))
    if not methods:
        raise ValueError("no methods asked")
    planners = [m for m in methods if m not in REFERENCE_METHODS]
    floors = [m for m in methods if m in REFERENCE_METHODS]

    def table(rows, index):
        if rows.duplicated(index + ["method"]).any():
            dup = rows[rows.duplicated(index + ["method"], keep=False)].head(3)
            raise ValueError(f"evaluation frame has duplicate rows for {index + ['method']}: "
                             f"{dup[index + ['method']].to_dict('records')}")
        vals = rows.set_index(index + ["method"])[col].unstack("method")
        present = rows.assign(_p=1.0).set_index(index + ["method"])["_p"].unstack("method")
        return vals, present

    if planners:
        rows = df[df["method"].isin(planners) & (df["model"] == model)]
        if rows.empty:
            raise ValueError(f"no rows of methods {planners} under model {model!r}")
        vals, present = table(rows, ["model_seed", "episode"])
        vals = vals.reindex(columns=planners)
        present = present.reindex(columns=planners)
        keep = present.notna().all(axis=1)
        vals = vals[keep]
        if floors:
            frows = df[df["method"].isin(floors) & (df["model"] == "none")]
            if frows.empty:
                raise ValueError(f"no rows of {floors} (model 'none')")
            fv, fp = table(frows, ["episode"])
            fv, fp = fv.reindex(columns=floors), fp.reindex(columns=floors)
            fv = fv[fp.notna().all(axis=1)]
            ep = vals.index.get_level_values("episode")
            ok = np.isin(ep, fv.index.to_numpy())
            vals = vals[ok]
            fvals = fv.reindex(vals.index.get_level_values("episode"))
            fvals.index = vals.index
            vals = pd.concat([vals, fvals], axis=1)
        seeds = vals.index.get_level_values("model_seed").to_numpy()
        episodes = vals.index.get_level_values("episode").to_numpy()
    else:
        rows = df[df["method"].isin(floors) & (df["model"] == "none")]
        if rows.empty:
            raise ValueError(f"no rows of {floors} (model 'none')")
        vals, present = table(rows, ["episode"])
        vals = vals.reindex(columns=floors)[present.reindex(columns=floors).notna().all(axis=1)]
        episodes = vals.index.to_numpy()
        seeds = np.full(episodes.size, -1)
    if len(vals) == 0:
        raise ValueError(f"no (seed, episode) cell has a row for every one of {methods}")
    return ({m: vals[m].to_numpy(np.float64) for m in methods}, np.asarray(seeds),
            np.asarray(episodes))


# --------------------------------------------------------------------------- statistics of verdicts

def nanmean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean ignoring NaN (an EMD that could not be computed); NaN when all are NaN."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=axis)


def within(threshold: float) -> Callable[[np.ndarray], np.ndarray]:
    """The share (%) of values <= `threshold`; NaN (no cable in an image) counts as a miss."""
    def rate(x: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.mean(np.nan_to_num(x, nan=np.inf) <= threshold, axis=axis) * 100.0

    rate.__name__ = f"within_{threshold:g}"
    return rate


def spread(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Spread of a set of joint solutions (runs, 3): the root of the summed per-joint variance
    (deg), reducing `axis` (the runs)."""
    x = np.asarray(x, np.float64)
    return np.sqrt(np.sum(np.var(x, axis=axis), axis=-1))


def spearman(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Spearman rank correlation of the two columns of x (n, 2), reducing `axis` (the n
    points); for Fig. 5's 'g1 grows with sigma^2 along the Pareto front'."""
    x = np.asarray(x, np.float64)
    x = np.moveaxis(x, axis, -2)
    r = np.argsort(np.argsort(x, axis=-2), axis=-2).astype(np.float64)
    r -= r.mean(axis=-2, keepdims=True)
    num = np.sum(r[..., 0] * r[..., 1], axis=-1)
    den = np.sqrt(np.sum(r[..., 0] ** 2, axis=-1) * np.sum(r[..., 1] ** 2, axis=-1))
    with np.errstate(all="ignore"):
        return num / den


def interval(boot: np.ndarray, level: float) -> tuple[float, float]:
    """The central `level` interval of the finite bootstrap values; NaNs when none is."""
    boot = np.asarray(boot, np.float64)
    boot = boot[np.isfinite(boot)]
    if boot.size == 0:
        return float("nan"), float("nan")
    q = (1 - level) / 2
    return float(np.quantile(boot, q)), float(np.quantile(boot, 1 - q))


def boot_sd(boot: np.ndarray) -> float:
    """Std (ddof 1) of the finite bootstrap values; NaN when fewer than two."""
    b = np.asarray(boot, np.float64)
    b = b[np.isfinite(b)]
    return float(np.std(b, ddof=1)) if b.size > 1 else float("nan")
