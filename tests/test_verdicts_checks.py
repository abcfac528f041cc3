"""The verdict rule of `cablerepro.verdicts` on constructed data: every outcome, the fields of
a Verdict, unpaired and multi-column samples, NaN statistics, ties with a threshold, and
Table I's options."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from cablerepro import paper, stats
from cablerepro import verdicts as V


def test_compare_to_reports_the_difference_and_its_settings():
    x = np.random.default_rng(0).normal(5.0, 1.0, 200)
    v = V.compare_to(x, 3.0, np.mean, "greater", claim="mean above 3", n_boot=300, seed=1, level=0.9)
    assert v.a == pytest.approx(x.mean()) and v.b == 3.0
    assert v.difference == pytest.approx(x.mean() - 3.0)
    assert v.lo < v.difference < v.hi and v.lo > 0
    assert (v.claim, v.direction, v.level, v.n_boot, v.verdict) == ("mean above 3", "greater", 0.9, 300,
                                                                     V.HOLDS)
    assert "holds" in v.sentence and "90 %" in v.sentence
    assert V.compare_to(x, 3.0, np.mean, "less", n_boot=300).verdict == V.DOES_NOT
    # 0.01 above the reference, with the default claimed effect (10 % of 5, 0.5) excluded
    close = V.compare_to(x, x.mean() - 0.01, np.mean, "greater", n_boot=300)
    assert (close.verdict, close.reason) == (V.DOES_NOT, "no effect")
    # no claimed effect: an interval about 0 cannot tell
    none = V.compare_to(x, x.mean() - 0.01, np.mean, "greater", n_boot=300, effect=0.0)
    assert (none.verdict, none.reason) == (V.UNDECIDED, "no power")


@pytest.mark.parametrize("paired", [True, False])
def test_compare_every_outcome(paired):
    rng = np.random.default_rng(1)
    a = rng.normal(0.0, 1.0, 150)
    far = a - 1.0 + rng.normal(0, 0.1, 150)
    near = rng.normal(0, 1.0, 150)
    near += a.mean() - 0.05 - near.mean()  # 0.05 below a: the right way, but well inside the noise
    assert V.compare(a, far, np.mean, "greater", paired=paired, n_boot=400).verdict == V.HOLDS
    # the claimed effect (10 % of |b|, about 0.005) lies inside the interval: no power
    assert V.compare(a, near, np.mean, "greater", paired=paired, n_boot=400).verdict == V.UNDECIDED
    # a claimed effect of 1.0 the interval excludes: the data rule the claim out
    v = V.compare(a, near, np.mean, "greater", paired=paired, n_boot=400, effect=1.0)
    assert (v.verdict, v.reason) == (V.DOES_NOT, "no effect")
    assert V.compare(a, far, np.mean, "less", paired=paired, n_boot=400).verdict == V.DOES_NOT
    # partly belongs to a claim of several parts
    assert V.combine([V.HOLDS, V.UNDECIDED]) == V.PARTLY


def test_unpaired_samples_may_differ_in_length_and_resample_apart():
    rng = np.random.default_rng(2)
    a, b = rng.normal(1.0, 1.0, 80), rng.normal(0.0, 1.0, 50)
    v = V.compare(a, b, np.mean, "greater", paired=False, n_boot=2000, seed=0)
    assert v.difference == pytest.approx(a.mean() - b.mean())
    se = np.sqrt(a.var(ddof=1) / 80 + b.var(ddof=1) / 50)  # independent samples
    assert (v.hi - v.lo) / (2 * 1.96) == pytest.approx(se, rel=0.15)
    with pytest.raises(ValueError, match="same length"):
        V.compare(a, b, np.mean, "greater", paired=True)


def test_bad_arguments_are_named():
    a = np.ones(5)
    for level in (0.0, 1.0, 2.0):
        with pytest.raises(ValueError, match=r"level must be in \(0, 1\)"):
            V.compare(a, a, np.mean, "greater", level=level)
    with pytest.raises(ValueError, match="direction must be one of"):
        V.compare(a, a, np.mean, "bigger")
    with pytest.raises(ValueError, match="direction must be one of"):
        V.decide(1.0, 0.5, 1.5, "bigger")
    with pytest.raises(ValueError, match="a is empty"):
        V.compare([], a, np.mean, "greater", paired=False)
    with pytest.raises(ValueError, match="b is empty"):
        V.compare(a, [], np.mean, "greater", paired=False)


def test_a_statistic_over_several_columns():
    """Fig. 5's spread of (runs, 3) joint solutions: the statistic reduces the runs only."""
    rng = np.random.default_rng(3)
    wide, tight = rng.normal(0, 10, (60, 3)), rng.normal(0, 2, (60, 3))
    v = V.compare(wide, tight, stats.spread, "greater", paired=False, n_boot=300)
    assert v.a == pytest.approx(stats.spread(wide)) and v.b == pytest.approx(stats.spread(tight))
    assert v.a == pytest.approx(np.sqrt(np.var(wide, axis=0).sum()))
    assert v.verdict == V.HOLDS
    r = np.stack([np.arange(30.0), np.arange(30.0) ** 2], axis=1)
    assert stats.spearman(r) == pytest.approx(1.0)
    assert stats.spearman(r * [1, -1]) == pytest.approx(-1.0)
    assert stats.spearman(np.stack([r, r * [1, -1]]), axis=1) == pytest.approx([1.0, -1.0])


def test_nan_statistics_and_edges_of_the_interval():
    x = np.full(10, np.nan)
    v = V.compare_to(x, 0.0, stats.nanmean, "greater", n_boot=50)
    assert np.isnan(v.lo) and np.isnan(v.hi) and (v.verdict, v.reason) == (V.UNDECIDED, "no data")
    one = V.compare_to(np.array([2.0, 2.0]), 1.0, np.mean, "greater", n_boot=1)
    assert one.lo == one.hi == pytest.approx(1.0) and one.verdict == V.HOLDS
    assert V.decide(1.0, 0.0, 2.0, "greater") == V.UNDECIDED  # an interval touching 0
    assert V.decide(-1.0, -2.0, 0.0, "less") == V.UNDECIDED
    assert V.decide(0.1, 0.0, 0.2, "greater", effect=0.5) == V.DOES_NOT
    assert V.decide(-1.0, -2.0, -0.5, "less") == V.HOLDS


def test_within_counts_ties_and_nan_and_reduces_one_axis():
    w = stats.within(125.0)
    assert w(np.array([125.0, 200.0, np.nan, 10.0])) == 50.0
    assert w(np.array([[125.0, 300.0], [1.0, 2.0]]), axis=1).tolist() == [50.0, 100.0]
    assert w.__name__ == "within_125"
    assert stats.nanmean(np.array([[1.0, np.nan], [np.nan, np.nan]]), axis=1)[0] == 1.0
    assert V.as_misses([np.nan, 3]).tolist() == [V.MISS, 3.0]


def test_table1_options_are_checked():
    """Table I's own options (its agreement with a plain recomputation is in test_table1)."""
    df = pd.DataFrame([{"episode": e, "method": m, "model": "main", "model_seed": 0,
                        **{f"emd_{a}_{b}_w2": 1000.0 + e for a, b in paper.TABLE1_PAIRS}}
                       for e in range(5) for m in paper.TABLE1_METHODS])
    with pytest.raises(ValueError, match="width_px must be a positive number"):
        V.table1_ours(df, width_px=-1.0)
    with pytest.raises(ValueError, match="cost must be one of"):
        V.table1_ours(df, cost="w3", width_px=200.0)
    rows = V.table1_ours(df, width_px=200.0, n_boot=50)
    assert {r["method"] for r in rows} == set(V.TABLE1_METHOD_LABELS.values())
