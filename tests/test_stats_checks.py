"""Table I's statistics (`cablerepro.stats`) at their edges: ties with the threshold, one
value, one resample, bad arguments, the CDF band against the bootstrap quantiles it names,
and the row format."""

from __future__ import annotations

import numpy as np
import pytest

from cablerepro import stats as S
from cablerepro.paper import TABLE1_THRESHOLDS


def test_a_value_at_the_threshold_is_within():
    x = np.array([125.0, 125.0, 175.0, 200.0])
    r = S.success_rate(x, 125.0, n_boot=50, seed=0)
    assert r["rate"] == 50.0 and r["threshold"] == 125.0 and r["n"] == 4 and r["n_boot"] == 50
    c = S.cdf(x, [125.0, 175.0], n_boot=50, seed=0)
    assert c["cdf"].tolist() == [50.0, 75.0]


def test_one_value_and_one_resample():
    assert S.mean_std([3.0]) == (3.0, 0.0)
    assert S.mean_std([1.0, 3.0]) == (2.0, pytest.approx(np.sqrt(2.0)))
    r = S.success_rate([100.0, 200.0], 125.0, n_boot=1, seed=0)
    assert r["std"] == 0.0 and r["n_boot"] == 1
    c = S.cdf([100.0, 200.0], [150.0], n_boot=1, seed=0)
    assert c["std"].tolist() == [0.0]
    assert S.bootstrap_indices(5, 1, 0).shape == (1, 5)
    assert S.bootstrap_indices(5, 3, 0, resample_size=1).shape == (3, 1)
    idx = S.bootstrap_indices(4, 2000, 0)
    assert idx.min() == 0 and idx.max() == 3


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="n_boot must be >= 1"):
        S.bootstrap_indices(5, 0, 0)
    with pytest.raises(ValueError, match="resample_size must be >= 1"):
        S.bootstrap_indices(5, 2, 0, resample_size=0)
    for t in ([], [np.nan], [1.0, np.inf]):
        with pytest.raises(ValueError, match="thresholds must be a non-empty finite grid"):
            S.cdf([1.0, 2.0], t)
    for level in (0.0, 1.0, 1.5):
        with pytest.raises(ValueError, match=r"level must be in \(0, 1\)"):
            S.cdf([1.0, 2.0], [1.5], level=level)
    with pytest.raises(ValueError, match="NaN"):
        S.mean_std([1.0, np.nan])


def test_default_cdf_grid_spans_the_data():
    x = np.array([20.0, 50.0, 3000.0])
    c = S.cdf(x, n_boot=20)
    assert len(c["thresholds"]) == 200
    assert c["thresholds"][0] == pytest.approx(20.0) and c["thresholds"][-1] == pytest.approx(3000.0)
    flat = S.cdf([5.0, 5.0], n_boot=20)["thresholds"]  # a constant sample: one decade above it
    assert flat[0] == pytest.approx(5.0) and flat[-1] == pytest.approx(50.0)
    tiny = S.cdf([0.0, 1e-5], n_boot=20)["thresholds"]
    assert tiny[0] == pytest.approx(1e-3) and tiny[-1] == pytest.approx(1e-2)


@pytest.mark.parametrize("resample_size", [None, 20])
@pytest.mark.parametrize("level", [0.95, 0.8])
def test_cdf_band_is_the_central_quantiles_of_the_bootstrap_curves(level, resample_size):
    """lo / hi are the (1 - level) / 2 and 1 - (1 - level) / 2 quantiles, over the resamples
    of `bootstrap_indices`, of the share <= t; mean and std are theirs too."""
    rng = np.random.default_rng(5)
    x = rng.lognormal(5, 1, 60)
    t = np.array([60.0, 125.0, 175.0, 400.0])
    c = S.cdf(x, t, n_boot=300, seed=7, level=level, resample_size=resample_size)
    idx = S.bootstrap_indices(60, 300, 7, resample_size)
    curves = np.array([[np.mean(x[i] <= tk) * 100 for tk in t] for i in idx])
    q = (1 - level) / 2
    assert np.allclose(c["lo"], np.quantile(curves, q, axis=0))
    assert np.allclose(c["hi"], np.quantile(curves, 1 - q, axis=0))
    assert np.allclose(c["mean"], curves.mean(axis=0))
    assert np.allclose(c["std"], curves.std(axis=0, ddof=1))
    assert c["level"] == level and c["n"] == 60 and c["n_boot"] == 300


def test_summarise_passes_its_options_and_formats_the_row():
    x = np.array([100.0, 120.0, 150.0, 200.0, 1000.0, 90.0, 130.0, 180.0, 60.0, 5000.0])
    row = S.summarise(x, n_boot=200, seed=3, resample_size=5)
    for t in TABLE1_THRESHOLDS:
        assert row["within"][t] == S.success_rate(x, t, 200, 3, 5)
    summary = {"mean": 712.25, "std": 10.04, "within": {125.0: {"mean": 40.0, "std": 4.56},
                                                         175.0: {"mean": 62.5, "std": 5.0}}}
    assert S.format_row(summary) == "712.2 +- 10.0 | 40.0 +- 4.6 | 62.5 +- 5.0"


def test_evaluation_cells_name_what_they_cannot_align():
    import pandas as pd

    row = {"episode": 0, "method": "bbo", "model": "main", "model_seed": 0,
           "emd_target_robot_w2": 1.0}
    df = pd.DataFrame([row, {**row, "episode": 1}])
    with pytest.raises(ValueError, match="^no methods asked$"):
        S.evaluation_cells(df, "target_robot", "w2", [])
    dup = pd.DataFrame([row, row])
    with pytest.raises(ValueError, match=r"^evaluation frame has duplicate rows for \['model_seed', "
                                         r"'episode', 'method'\]: \[\{'model_seed': 0, 'episode': 0"):
        S.evaluation_cells(dup, "target_robot", "w2", ["bbo"])
    with pytest.raises(ValueError, match=r"^no \(seed, episode\) cell has a row for every one of"):
        S.evaluation_cells(pd.DataFrame([row, {**row, "method": "ours", "episode": 1}]),
                           "target_robot", "w2", ["bbo", "ours"])
    with pytest.raises(ValueError, match=r"^weights must have shape \(n_boot, 3\), got \(2, 2\)$"):
        S.weighted_mean(np.ones(3), np.ones((2, 2)))
