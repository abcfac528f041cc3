"""`cablerepro.stats`: Table I's statistics and the two-level bootstrap."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cablerepro import stats


def test_mean_std_and_success_rate():
    m, s = stats.mean_std([1.0, 2.0, 3.0])
    assert m == 2.0 and s == pytest.approx(1.0)
    r = stats.success_rate(np.array([100.0] * 30 + [300.0] * 70), 125.0, n_boot=500)
    assert r["rate"] == pytest.approx(30.0) and abs(r["mean"] - 30.0) < 1.5
    assert r["std"] == pytest.approx(np.sqrt(0.3 * 0.7 / 100) * 100, rel=0.2)
    half = stats.success_rate(np.array([100.0] * 30 + [300.0] * 70), 125.0, n_boot=500,
                              resample_size=50)
    assert half["std"] > r["std"] * 1.2
    with pytest.raises(ValueError, match="NaN"):
        stats.success_rate([1.0, np.nan], 125.0)


def test_hierarchical_counts_resample_seeds_then_episodes():
    groups = np.repeat([0, 1, 2], [6, 3, 3])
    c = stats.hierarchical_counts(groups, 400, 0)
    assert c.shape == (400, 12) and np.array_equal(c, np.round(c))
    # every replicate draws 3 seeds: the total is the sum of the drawn seeds' sizes
    totals = c.sum(axis=1)
    assert set(np.unique(totals)) <= {9, 12, 15, 18}
    # a replicate that never drew seed 0 gives its cells count 0
    assert np.any(c[:, :6].sum(axis=1) == 0)
    one = stats.hierarchical_counts(np.zeros(10), 300, 1)
    assert np.all(one.sum(axis=1) == 10)
    assert np.array_equal(stats.hierarchical_counts(groups, 5, 3),
                          stats.hierarchical_counts(groups, 5, 3))
    with pytest.raises(ValueError):
        stats.hierarchical_counts([], 10, 0)


def test_weighted_statistics_match_numpy_on_repeated_values():
    rng = np.random.default_rng(0)
    x = rng.normal(10, 3, 9)
    x[2] = np.nan
    w = rng.integers(0, 4, size=(50, 9))
    w[:, 0] += 1
    for row, m in zip(w, stats.weighted_mean(x, w), strict=True):
        rep = np.repeat(x, row)
        assert m == pytest.approx(np.nanmean(rep))
    med = stats.weighted_median(x, w)
    for row, m in zip(w, med, strict=True):
        rep = np.repeat(np.nan_to_num(x, nan=np.inf), row)
        assert m == pytest.approx(np.median(rep))
    sh = stats.weighted_share(x, w, [9.0, 11.0])
    for row, s in zip(w, sh, strict=True):
        rep = np.repeat(np.nan_to_num(x, nan=np.inf), row)
        assert s == pytest.approx([np.mean(rep <= 9.0) * 100, np.mean(rep <= 11.0) * 100])
    with pytest.raises(ValueError, match="shape"):
        stats.weighted_mean(x, np.ones((2, 3)))


def _df():
    rows = []
    for s, n in ((0, 4), (1, 2)):
        for e in range(n):
            for m in ("gradient", "bbo", "ours"):
                rows.append({"episode": e, "method": m, "model": "main", "model_seed": s,
                             "emd_target_robot_w2": 10.0 * s + e})
    for e in range(4):
        rows.append({"episode": e, "method": "random", "model": "none", "model_seed": -1,
                     "emd_target_robot_w2": 100.0 + e})
    return pd.DataFrame(rows)


def test_evaluation_cells_align_planners_and_floors():
    vals, seeds, eps = stats.evaluation_cells(_df(), "target_robot", "w2", ["ours", "random"])
    assert list(seeds) == [0, 0, 0, 0, 1, 1] and list(eps) == [0, 1, 2, 3, 0, 1]
    assert list(vals["ours"]) == [0, 1, 2, 3, 10, 11]
    assert list(vals["random"]) == [100, 101, 102, 103, 100, 101]
    vals, seeds, _ = stats.evaluation_cells(_df(), "target_robot", "w2", ["random"])
    assert list(seeds) == [-1] * 4
    df = _df()
    df = df[~((df.method == "bbo") & (df.model_seed == 1) & (df.episode == 1))]
    vals, seeds, _ = stats.evaluation_cells(df, "target_robot", "w2", ["ours", "bbo"])
    assert len(seeds) == 5  # the cell without a BBO row is dropped
    with pytest.raises(ValueError, match="cost"):
        stats.evaluation_cells(df, "target_robot", "w3", ["ours"])
    with pytest.raises(ValueError, match="lacks"):
        stats.evaluation_cells(df, "target_inferred", "w2", ["ours"])
    with pytest.raises(ValueError, match="model 'paper'"):
        stats.evaluation_cells(df, "target_robot", "w2", ["ours"], model="paper")
