"""`cablerepro.units`: the paper's EMD unit fitted to its Gradient rows, and the curves."""

from __future__ import annotations

import numpy as np
import pytest
from test_verdicts_frames import frame, gradient_levels_for_width

from cablerepro import paper, units


def test_conversions():
    assert units.mm_per_px(785) == pytest.approx(1.0)
    assert units.paper_to_mm(125, 392.5, "w2") == pytest.approx(500.0)
    assert units.paper_to_mm(125, 392.5, "w1") == pytest.approx(250.0)
    assert units.mm_to_paper(units.paper_to_mm(7.0, 200, "w2"), 200, "w2") == pytest.approx(7.0)
    assert units.to_axis(400.0, "w2") == pytest.approx(20.0)
    assert units.to_axis(400.0, "w1") == pytest.approx(400.0)
    with pytest.raises(ValueError, match="width_px"):
        units.mm_per_px(0)
    with pytest.raises(ValueError, match="cost"):
        units.paper_to_mm(1, 100, "w3")


def test_fit_recovers_the_width_it_was_built_with():
    df = frame({**gradient_levels_for_width(200.0), "ours": 5.0, "bbo": 8.0}, noise=0.0)
    fit = units.fit_paper_unit(df, "w2", n_boot=200)
    assert fit.width_px == pytest.approx(200.0)
    assert fit.lo == pytest.approx(200.0) and fit.hi == pytest.approx(200.0)
    assert fit.row_widths["target_inferred"] == pytest.approx(200.0)
    s = 785 / 200
    assert fit.thresholds()[125.0] == pytest.approx(125 * s ** 2)
    assert fit.thresholds_axis()[175.0] == pytest.approx(np.sqrt(175) * s)
    assert "200 px" in fit.sentence
    # W1 of the same frame: W1 = r, the paper's means are r^2 / s^2 in W2 terms, so the W1
    # width is whatever makes mean(r) = paper * s1; check the closed form
    fit1 = units.fit_paper_unit(df, "w1", n_boot=50)
    r = np.array([gradient_levels_for_width(200.0)[(p, "gradient")] for p, _ in units.FIT_ROWS])
    pm = np.array([paper.table1_value(p, m, "emd_mean") for p, m in units.FIT_ROWS])
    s1 = np.exp(np.mean(np.log(r / pm)))
    assert fit1.width_px == pytest.approx(785 / s1)


def test_fit_interval_covers_the_truth_with_noise_and_seeds():
    df = frame({**gradient_levels_for_width(256.0), "ours": 5.0, "bbo": 8.0}, noise=0.4,
               episodes={0: 150, 1: 50, 2: 50}, rng_seed=3)
    fit = units.fit_paper_unit(df, "w2", n_boot=500)
    assert fit.n_seeds == 3 and fit.n_cells == 250
    # lognormal noise raises the mean of r^2 by exp(2 * 0.4^2): the width shrinks by
    # exp(0.4^2) = 1.17; the interval is around that, and not degenerate
    expect = 256.0 / np.exp(0.4 ** 2)
    assert fit.lo < fit.width_px < fit.hi
    assert fit.lo < expect * 1.1 and fit.hi > expect * 0.9


def test_fit_needs_positive_gradient_means():
    df = frame({"gradient": 0.0, "ours": 5.0, "bbo": 8.0}, noise=0.0)
    with pytest.raises(ValueError, match="positive"):
        units.fit_paper_unit(df, "w2", n_boot=10)


def test_fit_rests_on_the_row_that_has_values_when_the_other_has_none():
    df = frame({**gradient_levels_for_width(200.0), "ours": 5.0, "bbo": 8.0}, noise=0.0)
    tr_only = df.copy()
    tr_only.loc[tr_only.method == "gradient", "emd_target_inferred_w2"] = np.nan
    fit = units.fit_paper_unit(tr_only, "w2", n_boot=50)
    assert np.isnan(fit.row_widths["target_inferred"])
    assert fit.width_px == pytest.approx(fit.row_widths["target_robot"])
    assert fit.width_px == pytest.approx(units.fit_paper_unit(df, "w2", n_boot=50).row_widths["target_robot"])


def test_predictions_mark_the_fitted_rows_and_convert():
    df = frame({**gradient_levels_for_width(200.0), "ours": 5.0, "bbo": 8.0}, noise=0.0)
    fit = units.fit_paper_unit(df, "w2", n_boot=50)
    pr = units.paper_unit_predictions(df, fit, n_boot=50)
    assert len(pr) == 9 and list(pr["role"]).count("fitted") == 2
    g = pr[pr.role == "fitted"]
    assert np.allclose(g["ratio"], 1.0)
    ours_tr = pr[(pr.pair == "Target-Robot") & (pr.method == "Ours")].iloc[0]
    assert ours_tr["ours_mean"] == pytest.approx(25.0)
    assert ours_tr["ours_mean_paper_unit"] == pytest.approx(25.0 / (785 / 200) ** 2)
    assert ours_tr["ours_w125"] == 100.0 and ours_tr["diff_w125"] == pytest.approx(100 - 30.0)


def test_share_curves_and_paper_points():
    floors = {"random": 300.0, "oracle": 3.0}
    df = frame({"gradient": 100.0, "ours": 10.0, "bbo": 30.0}, noise=0.0, floors=floors,
               episodes={0: 20, 1: 10})
    c = units.share_curves(df, "w2", thresholds_mm=[5.0, 10.0, 20.0, 50.0, 400.0], n_boot=100)
    assert c["axis_label"].startswith("RMS")
    ours = c["curves"][("target_robot", "ours")]
    assert list(ours["share"]) == [0, 100, 100, 100, 100] and ours["n_seeds"] == 2
    assert list(c["curves"][("target_robot", "oracle")]["share"]) == [100] * 5
    assert list(c["curves"][("target_robot", "random")]["share"]) == [0, 0, 0, 0, 100]
    assert ("target_inferred", "oracle") not in c["curves"]
    assert np.all(ours["lo"] <= ours["share"]) and np.all(ours["share"] <= ours["hi"])
    c1 = units.share_curves(df, "w1", n_boot=20)
    assert c1["thresholds_mm"].size == 200
    fit = units.UnitFit("w2", 200.0, 180.0, 220.0, 0.95, 0, 1, 0)
    pts = units.paper_points(fit)
    assert len(pts) == 18
    p0 = pts[0]
    assert p0["x_lo_mm"] < p0["x_mm"] < p0["x_hi_mm"]
    assert p0["x_mm"] == pytest.approx(np.sqrt(125) * 785 / 200)
    assert p0["share"] == paper.table1_value("target_inferred", "gradient", "w125_mean")
    with pytest.raises(ValueError, match="thresholds"):
        units.share_curves(df, "w2", thresholds_mm=[np.nan])
