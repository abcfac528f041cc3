"""The verdict rule of `cablerepro.verdicts`, each verdict function made to come out each way on
constructed data."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_verdicts_frames import frame, gradient_levels_for_width

from cablerepro import notebook as nb
from cablerepro import paper, stats, verdicts
from cablerepro.verdicts import DOES_NOT, HOLDS, PARTLY, UNDECIDED

# --------------------------------------------------------------------------- the rule


def test_decide_every_branch():
    assert verdicts.decide(-2.0, -3.0, -1.0, "less") == HOLDS
    assert verdicts.decide(2.0, 1.0, 3.0, "greater") == HOLDS
    assert verdicts.decide_reason(2.0, 1.0, 3.0, "less") == "reverse"
    assert verdicts.decide(2.0, 1.0, 3.0, "less") == DOES_NOT
    # contains 0, excludes the claimed effect of 5: no difference of the claimed size
    assert verdicts.decide_reason(0.5, -1.0, 2.0, "greater", effect=5.0) == "no effect"
    assert verdicts.decide(0.5, -1.0, 2.0, "greater", effect=5.0) == DOES_NOT
    # contains 0 and the claimed effect: cannot tell
    assert verdicts.decide(0.5, -1.0, 8.0, "greater", effect=5.0) == UNDECIDED
    # no effect stated: an interval that contains 0 cannot decide
    assert verdicts.decide(-2.0, -3.0, 0.5, "less") == UNDECIDED
    assert verdicts.decide(float("nan"), 0, 1, "greater") == UNDECIDED
    assert verdicts.decide_reason(float("nan"), 0, 1, "greater") == "no data"
    with pytest.raises(ValueError, match="direction"):
        verdicts.decide(1, 0, 2, "bigger")


def test_the_four_outcomes_are_named_once():
    assert verdicts.VERDICTS == ("holds", "partly", "does not hold", "undecided")
    assert set(verdicts.REASONS.values()) == {HOLDS, DOES_NOT, UNDECIDED}


def _v(verdict, d=-1.0, lo=-2.0, hi=-0.5):
    return verdicts.Verdict("", "less", 0, 1, d, lo, hi, 0.95, 10, verdict)


def test_combine_every_outcome():
    h, d, u, p = _v(HOLDS), _v(DOES_NOT, 1, 0.5, 2), _v(UNDECIDED, -1, -2, 1), PARTLY
    assert verdicts.combine([h, h]) == HOLDS
    assert verdicts.combine([h, d]) == PARTLY
    assert verdicts.combine([h, u]) == PARTLY
    assert verdicts.combine([p, HOLDS]) == PARTLY
    assert verdicts.combine([d, u]) == DOES_NOT
    assert verdicts.combine([d, d]) == DOES_NOT
    assert verdicts.combine([u, UNDECIDED]) == UNDECIDED
    with pytest.raises(ValueError, match="no verdicts"):
        verdicts.combine([])
    with pytest.raises(ValueError, match="not a verdict"):
        verdicts.combine(["does not"])


def test_verdict_rejects_an_unknown_outcome():
    with pytest.raises(ValueError, match="not a verdict"):
        verdicts.Verdict("", "less", 0, 1, -1, -2, -0.5, 0.95, 10, "does not")


def test_sentence_says_each_verdict_once_and_why():
    cases = {"claimed side": (-1.0, -2.0, -0.5, 0.0), "reverse": (1.0, 0.5, 2.0, 0.0),
             "no effect": (0.1, -0.2, 0.3, 1.0), "no power": (0.1, -2.0, 2.0, 1.0)}
    for reason, (d, lo, hi, eff) in cases.items():
        v = verdicts.make_verdict("c", "less", d, 0.0, lo, hi, effect=eff)
        assert v.reason == reason
        s = v.sentence
        assert s.startswith(v.verdict + ":")
        for word in verdicts.VERDICTS:
            assert s.count(word) == (1 if word == v.verdict else 0), s


def test_sentence_reads_a_difference_with_a_miss_as_infinite():
    m = verdicts.MISS
    v = verdicts.make_verdict("c", "less", 10.0, 20.0, -m / 2, m / 2)
    assert "[−∞, +∞]" in v.sentence and "e+" not in v.sentence
    assert "= -10" in v.sentence  # the finite parts are printed as they are
    w = verdicts.make_verdict("c", "less", m, 5.0, m / 2, m)
    assert "= +∞" in w.sentence


def test_as_row_names_no_column_after_a_method():
    v = verdicts.make_verdict("c", "less", 1.0, 2.0, -2, -0.5, a_label="Ours", b_label="BBO")
    row = v.as_row()
    assert row["A"] == "Ours" and row["B"] == "BBO"
    assert not any(k.lower().startswith("ours") for k in row)


# --------------------------------------------------------------------------- compare


def test_compare_means_every_outcome():
    rng = np.random.default_rng(0)
    base = rng.normal(500, 50, 150)
    v = verdicts.compare(base - 100 + rng.normal(0, 5, 150), base, stats.nanmean, "less")
    assert v.verdict == HOLDS and v.hi < 0
    v = verdicts.compare(base + 100, base, stats.nanmean, "less")
    assert v.verdict == DOES_NOT and v.reason == "reverse"
    # the same up to tiny noise, many episodes: the claimed 10 % (50) is excluded
    v = verdicts.compare(base + rng.normal(0, 1, 150), base, stats.nanmean, "less")
    assert v.verdict == DOES_NOT and v.reason == "no effect" and v.effect == pytest.approx(
        0.1 * v.b)
    # few, noisy episodes: cannot tell
    small = rng.normal(500, 300, 8)
    v = verdicts.compare(small + rng.normal(0, 300, 8), small, stats.nanmean, "less")
    assert v.verdict == UNDECIDED and v.lo < 0 < v.hi


def test_compare_success_rates_and_nan_counts_as_miss():
    a = np.array([100.0] * 60 + [1000.0] * 40)  # 60 % within 125
    b = np.array([100.0] * 20 + [1000.0] * 80)  # 20 %
    v = verdicts.compare(a, b, stats.within(125), "greater")
    assert v.a == pytest.approx(60) and v.b == pytest.approx(20)
    assert v.verdict == HOLDS
    with_nan = a.copy()
    with_nan[:30] = np.nan
    assert stats.within(125)(with_nan, axis=0) == pytest.approx(30)
    v = verdicts.compare(b, a, stats.within(125), "greater")
    assert v.verdict == DOES_NOT


def test_compare_unpaired_and_paired_length_check():
    rng = np.random.default_rng(2)
    v = verdicts.compare(rng.normal(0, 10, (50, 3)), rng.normal(0, 1, (40, 3)), stats.spread,
                         "greater", paired=False)
    assert v.verdict == HOLDS
    with pytest.raises(ValueError, match="same length"):
        verdicts.compare(np.ones(3), np.ones(4), stats.nanmean, "less")


def test_compare_to_reference_and_spearman():
    rng = np.random.default_rng(3)
    s2 = rng.uniform(0, 0.5, 300)
    g1 = s2 + rng.normal(0, 0.05, 300)
    v = verdicts.compare_to(np.stack([s2, g1], 1), 0.0, stats.spearman, "greater")
    assert v.a > 0.8 and v.verdict == HOLDS
    v = verdicts.compare_to(np.stack([s2, rng.permutation(g1)], 1), 0.0, stats.spearman,
                            "greater")
    assert v.verdict == UNDECIDED  # no effect size stated
    v = verdicts.compare_to(np.stack([s2, rng.permutation(g1)], 1), 0.0, stats.spearman,
                            "greater", effect=0.5)
    assert v.verdict == DOES_NOT and v.reason == "no effect"
    v = verdicts.compare_to(np.stack([s2, -g1], 1), 0.0, stats.spearman, "greater")
    assert v.verdict == DOES_NOT and v.reason == "reverse"


# --------------------------------------------------------------------------- Fig. 2 and Fig. 4


def test_forward_model_baselines_every_outcome():
    rng = np.random.default_rng(5)
    mean_img = rng.uniform(0.010, 0.012, 400)
    background = mean_img + 0.001
    r = verdicts.forward_model_baselines(mean_img * 0.5, mean_img, background, n_boot=500)
    assert r["verdict"] == HOLDS and [p.verdict for p in r["parts"]] == [HOLDS, HOLDS]
    # lower than the background but not than the mean image (equal within tiny noise)
    r = verdicts.forward_model_baselines(mean_img + rng.normal(0, 1e-5, 400), mean_img,
                                         background + 0.002, n_boot=500)
    assert r["verdict"] == PARTLY
    assert [p.verdict for p in r["parts"]] == [DOES_NOT, HOLDS]
    r = verdicts.forward_model_baselines(background * 2, mean_img, background, n_boot=500)
    assert r["verdict"] == DOES_NOT
    few = rng.uniform(0.0, 0.02, 6)
    r = verdicts.forward_model_baselines(few[::-1], few, rng.uniform(0.0, 0.02, 6), n_boot=500)
    assert r["verdict"] == UNDECIDED


def test_solutions_change_test_every_outcome():
    rng = np.random.default_rng(6)
    centres = np.array([[0, 0, 0], [30, -20, 10], [-25, 15, 40]], float)
    moved = centres[:, None, :] + rng.normal(0, 5, (3, 40, 3))
    v = verdicts.solutions_change_test(moved, n_perm=500, n_boot=500)
    assert v.verdict == HOLDS and v.p_value < 0.05 and v.a > 30
    same = rng.normal(0, 2, (3, 200, 3))
    v = verdicts.solutions_change_test(same, n_perm=500, n_boot=500)
    assert v.verdict == DOES_NOT and v.p_value > 0.05 and v.reason == "no effect"
    wide = rng.normal(0, 40, (3, 3, 3))
    v = verdicts.solutions_change_test(wide, n_perm=500, n_boot=500)
    assert v.verdict == UNDECIDED
    with pytest.raises(ValueError, match="shape"):
        verdicts.solutions_change_test(np.zeros((3, 4)))
    with pytest.raises(ValueError, match="at least 2"):
        verdicts.solutions_change_test(np.zeros((1, 4, 3)))


# --------------------------------------------------------------------------- Table I claims


def test_compare_cells_accounts_for_seeds():
    rng = np.random.default_rng(7)
    seeds = np.repeat([0, 1, 2], [60, 30, 30])
    b = rng.lognormal(5, 0.3, seeds.size)
    # a per-seed offset: two seeds much better, one worse: seed spread is large
    off = np.select([seeds == 0, seeds == 1], [-150.0, -150.0], 200.0)
    v = verdicts.compare_cells(b + off, b, seeds, "emd_mean", "less", n_boot=500)
    assert v.n_seeds == 3 and v.seed_sd > 100 and v.boot_sd < 10
    assert v.verdict == UNDECIDED  # one seed of three reverses the sign
    v = verdicts.compare_cells(b - 100, b, seeds, "emd_mean", "less", n_boot=500)
    assert v.verdict == HOLDS and v.seed_sd < 1e-6
    v = verdicts.compare_cells(b + 100, b, seeds, "emd_mean", "less", n_boot=500)
    assert v.verdict == DOES_NOT


def _planner_frame(ours: float, bbo: float, gradient: float = 300.0, **kw):
    levels = {m: v for m, v in (("ours", ours), ("bbo", bbo), ("gradient", gradient))}
    return frame(levels, **kw)


def _alike_frame():
    """Ours and BBO alike in distribution but paired at random over 8 episodes with widely
    spread values (1 mm to 8 m, beyond every threshold of the range of units): every difference
    is 0 with a wide interval."""
    df = _planner_frame(5.0, 5.0, noise=0.0, episodes={0: 14})
    r = 2.0 ** np.arange(14)
    for pair in ("target_robot", "robot_inferred"):
        for m, vals in (("bbo", r), ("ours", np.roll(r, 7))):
            sel = df.method == m
            df.loc[sel, f"emd_{pair}_w2"] = vals ** 2
            df.loc[sel, f"emd_{pair}_w1"] = vals
    return df


def test_table1_verdicts_every_outcome():
    df = _planner_frame(5.0, 60.0, gradient=400.0, episodes={0: 60, 1: 30}, noise=0.2)
    claims = verdicts.table1_verdicts(df, width_px=320, n_boot=300)
    assert {c["verdict"] for c in claims.values()} == {HOLDS}
    assert all(v.n_seeds == 2 for v in claims["ours_best_on_robot"]["parts"])
    df = _planner_frame(60.0, 5.0, gradient=1.0, noise=0.2)
    claims = verdicts.table1_verdicts(df, width_px=320, n_boot=300)
    assert {c["verdict"] for c in claims.values()} == {DOES_NOT}
    claims = verdicts.table1_verdicts(_alike_frame(), width_px=320, n_boot=300)
    assert claims["ours_best_on_robot"]["verdict"] == UNDECIDED
    assert claims["ours_predicts_better"]["verdict"] == UNDECIDED
    # Ours better than BBO on the mean only (shares alike at this unit): partly
    df = _planner_frame(1.0, 10.0, gradient=400.0, noise=0.1)
    claims = verdicts.table1_verdicts(df, width_px=64, n_boot=300)
    parts = claims["ours_best_on_robot"]["parts"]
    assert parts[0].verdict == HOLDS and claims["ours_best_on_robot"]["verdict"] == PARTLY
    assert parts[1].verdict == DOES_NOT and parts[1].reason == "no effect"  # 100 % vs 100 %


def test_table1_verdicts_default_unit_is_the_fitted_one():
    levels = {**gradient_levels_for_width(200.0), "ours": 5.0, "bbo": 30.0}
    df = frame(levels, noise=0.0)
    claims = verdicts.table1_verdicts(df, n_boot=100)
    assert "ours_best_on_robot" in claims
    with pytest.raises(ValueError, match="width_px"):
        verdicts.table1_verdicts(df, width_px=0, n_boot=100)


def _range_frame(bbo_rms: float, far: bool):
    """Ours always at 2 mm RMS; BBO at `bbo_rms` mm (in half the episodes and far in the
    other half if `far`); Gradient set for a fitted width of 200 px."""
    levels = {**gradient_levels_for_width(200.0), ("target_robot", "ours"): 2.0,
              ("robot_inferred", "ours"): 2.0, ("target_inferred", "ours"): 2.0,
              ("target_robot", "bbo"): bbo_rms, ("robot_inferred", "bbo"): bbo_rms,
              ("target_inferred", "bbo"): bbo_rms}
    df = frame(levels, noise=0.0, episodes={0: 80})
    far = (df.method == "bbo") & (df.episode % 2 == 0) & far
    for pair in ("target_robot", "robot_inferred"):
        df.loc[far, f"emd_{pair}_w2"] = 1e9
        df.loc[far, f"emd_{pair}_w1"] = 1e5
    return df


def test_claim_verdicts_over_the_range():
    # Ours' shares (100 %) beat BBO's (0-50 %) at every width and both costs
    claims = verdicts.claim_verdicts(_range_frame(1e3, far=True), n_boot=200)
    best = claims["ours_best_on_robot"]
    assert best.verdict == HOLDS and best.n_units == 18
    assert set(best.at_fitted) == {"w2", "w1"} and len(best.grid) == 18 * 3
    assert best.sentence.startswith("holds:")
    # BBO at 20 mm RMS: within the thresholds of small widths (coarse pixels) as Ours is, not
    # within those of large ones: the shares differ only at some widths -> partly
    claims = verdicts.claim_verdicts(_range_frame(20.0, far=False), n_boot=200)
    best = claims["ours_best_on_robot"]
    assert best.verdict == PARTLY
    assert 0 < len(best.units_holding) < best.n_units
    w2_holding = sorted(w for c, w in best.units_holding if c == "w2")
    assert w2_holding and w2_holding[0] > 64 and w2_holding[-1] == 640
    assert best.n_units_partly == best.n_units - len(best.units_holding)
    assert best.sentence.startswith("partly:")
    # a claim that never holds
    df = _planner_frame(60.0, 5.0, gradient=1.0, noise=0.2)
    claims = verdicts.claim_verdicts(df, fits={c: _fixed_fit(c) for c in ("w2", "w1")},
                                     n_boot=200)
    assert claims["ours_best_on_robot"].verdict == DOES_NOT
    assert claims["ours_best_on_robot"].sentence.startswith("does not hold:")
    claims = verdicts.claim_verdicts(_alike_frame(), n_boot=200,
                                     fits={c: _fixed_fit(c) for c in ("w2", "w1")})
    assert claims["ours_predicts_better"].verdict == UNDECIDED
    summary = verdicts.claims_summary(claims)
    assert list(summary["verdict"]) == [c.verdict for c in claims.values()]


def _fixed_fit(cost):
    from cablerepro import units

    return units.UnitFit(cost, 200.0, 180.0, 220.0, 0.95, 0, 1, 0)


# --------------------------------------------------------------------------- Table I, ours


def test_table1_ours_and_side_by_side():
    floors = {"nothing": 200.0, "random": 300.0, "target_joints": 30.0, "oracle": 3.0}
    df = _planner_frame(5.0, 10.0, episodes={0: 40, 1: 20}, floors=floors,
                        nan={("ours", "target_robot"): 3})
    rows = verdicts.table1_ours(df, width_px=200, n_boot=200)
    assert len(rows) == 9 + 4
    tr_ours = next(r for r in rows if r["pair"] == "Target-Robot" and r["method"] == "Ours")
    assert tr_ours["n"] == 60 and tr_ours["n_missing"] == 6 and tr_ours["n_seeds"] == 2
    assert np.isfinite(tr_ours["w125_seed_sd"])
    s = 785 / 200
    assert tr_ours["emd_mean_paper_unit"] == pytest.approx(tr_ours["emd_mean"] / s ** 2)
    oracle = next(r for r in rows if r["method"] == "Oracle (simulator)")
    assert oracle["pair"] == "Target-Robot" and oracle["n_missing"] == 0
    side = verdicts.table1_side_by_side(df, width_px=200, n_boot=100)
    assert side.shape == (13, 8)
    assert side.iloc[0][("EMD mean ± std", "paper")] == "2103.1 ± 2842.9"
    orow = side[side[("", "method")] == "Oracle (simulator)"].iloc[0]
    assert orow[("EMD mean ± std", "paper")] == "" and orow[("", "EMD b/w")] == "Target-Robot"
    w1 = verdicts.table1_ours(df, cost="w1", width_px=200, n_boot=50, floors=False)
    assert len(w1) == 9 and w1[0]["unit"] == "mm"


def test_unit_free_scores_between_floor_and_oracle():
    floors = {"nothing": 200.0, "random": 300.0, "target_joints": 30.0, "oracle": 3.0}
    df = _planner_frame(3.0, 300.0, gradient=30.0, floors=floors, noise=0.0,
                        episodes={0: 30, 1: 20})
    sc = verdicts.unit_free_scores(df, n_boot=200).set_index("method")
    assert sc.loc["Random command", "score"] == pytest.approx(0.0)
    assert sc.loc["Oracle (simulator)", "score"] == pytest.approx(1.0)
    assert sc.loc["Ours", "score"] == pytest.approx(1.0)
    assert sc.loc["BBO", "score"] == pytest.approx(0.0)
    g = (300 ** 2 - 30 ** 2) / (300 ** 2 - 3 ** 2)
    assert sc.loc["Gradient", "score"] == pytest.approx(g)
    assert sc.loc["Gradient", "lo"] <= g <= sc.loc["Gradient", "hi"]
    with pytest.raises(ValueError, match="oracle"):
        verdicts.unit_free_scores(_planner_frame(3.0, 300.0, floors={"random": 300.0}))
    with pytest.raises(ValueError, match="inferred"):
        verdicts.unit_free_scores(df, pair="robot_inferred")


def test_evaluation_frame_errors_are_clear():
    df = _planner_frame(5.0, 10.0)
    with pytest.raises(ValueError, match="lacks column"):
        verdicts.table1_ours(df.drop(columns=["model_seed"]), width_px=200)
    dup = pd.concat([df, df.iloc[:1]])
    with pytest.raises(ValueError, match="duplicate"):
        verdicts.table1_ours(dup, width_px=200)


# --------------------------------------------------------------------------- the paper's numbers


def _table(gap: float, sd: float) -> dict:
    """A Table I whose methods differ by `gap` share points (and a mean EMD ratio of
    1 + gap / 10), the shares' std `sd` points, the EMDs' std 500 sd."""
    t = {}
    for pair in ("target_inferred", "target_robot", "robot_inferred"):
        for k, m in enumerate(("gradient", "bbo", "ours")):
            share = 30.0 + gap * k
            t[(pair, m)] = (1000.0 / (1 + gap / 10) ** k, sd * 500, share, sd, share, sd)
    return t


def test_paper_own_tests_holds_on_a_clear_gap_undecided_on_overlap():
    clear = verdicts.paper_own_tests(_table(20.0, 0.5))
    assert set(clear["verdict favourable"]) == {HOLDS}
    assert set(clear["verdict independent"]) == {HOLDS}
    overlap = verdicts.paper_own_tests(_table(1.0, 6.0))
    assert set(overlap["verdict independent"]) == {UNDECIDED}
    summ = verdicts.paper_own_summary(clear)
    assert all("holds under the most favourable pairing" in s for s in summ.values())
    summ = verdicts.paper_own_summary(overlap)
    assert all("undecided if the methods were independent" in s for s in summ.values())


def test_paper_own_tests_reverse_order_does_not_hold():
    t = _table(20.0, 0.5)
    t = {(p, m): t[(p, {"ours": "gradient", "gradient": "ours", "bbo": "bbo"}[m])]
         for p, m in t}
    f = verdicts.paper_own_tests(t)
    assert set(f["verdict independent"]) == {DOES_NOT}


def test_paper_own_tests_reads_the_printed_table():
    f = verdicts.paper_own_tests()
    assert len(f) == 3 * 3 * 3
    for _, r in f.iterrows():
        pair, stat, a, b = r["key"]
        col = "emd_mean" if stat == "emd_mean" else f"{stat}_mean"
        assert r["A value"] == paper.table1_value(pair, a, col)
        assert r["B value"] == paper.table1_value(pair, b, col)
    row = f[(f.pair == "Target-Robot") & (f.statistic == "share within 125") & (f.A == "Ours")
            & (f.B == "BBO")].iloc[0]
    assert row["A − B"] == pytest.approx(2.0)
    assert row["SE independent"] == pytest.approx(np.hypot(5.3, 5.2))
    assert row["SE rho=1"] == pytest.approx(0.1)
    # Frechet bound: the paired shares 30 % and 28 % correlate at most ~0.95
    assert 0.9 < row["rho max"] < 1.0 and 1.0 < row["SE favourable"] < 2.5
    assert row["verdict independent"] == UNDECIDED
    mean = f[(f.pair == "Target-Robot") & (f.statistic == "mean EMD") & (f.A == "Ours")
             & (f.B == "BBO")].iloc[0]
    assert mean["SE favourable"] == pytest.approx(abs(1531.6 - 1786.7) / np.sqrt(150))
    assert mean["SE independent"] == pytest.approx(np.hypot(1531.6, 1786.7) / np.sqrt(150))
    claims = verdicts.paper_own_claims(f)
    assert set(claims) == {n for n, _, _ in verdicts.TABLE1_CLAIMS}
    assert "key" not in verdicts.paper_own_table(f).columns


def test_paper_own_claims_partly_when_only_some_parts_hold():
    t = _table(20.0, 0.5)
    for pair in ("target_robot", "robot_inferred"):
        # the shares of Ours and BBO overlap; the means stay far apart
        bbo, ours = list(t[(pair, "bbo")]), list(t[(pair, "ours")])
        ours[2:] = [bbo[2] + 1.0, 6.0, bbo[4] + 1.0, 6.0]
        bbo[3] = bbo[5] = 6.0
        t[(pair, "bbo")], t[(pair, "ours")] = tuple(bbo), tuple(ours)
    claims = verdicts.paper_own_claims(verdicts.paper_own_tests(t))
    best = claims["ours_best_on_robot"]
    assert best["independent"] == PARTLY and best["independent_holding"] == ["mean EMD"]
    assert "partly if the methods were independent (only the mean EMD)" in best["sentence"]
    assert claims["gradient_local_minima"]["independent"] == HOLDS


# --------------------------------------------------------------------------- presentation


def test_format_duration_never_rounds_to_zero():
    assert nb.format_duration(36.2) == "36 s"
    assert nb.format_duration(0.4) == "400 ms"
    assert nb.format_duration(1e-5) == "< 1 ms"
    assert nb.format_duration(3.21) == "3.2 s"
    assert nb.format_duration(600) == "10.0 min"
    assert nb.format_duration(3 * 3600) == "3.0 h"
    assert nb.format_duration(0) == "0 s"
    with pytest.raises(ValueError):
        nb.format_duration(-1)


def test_scale_note_says_quick_numbers_only_prove_the_code_runs():
    from cablerepro.config import FULL, QUICK

    assert "only show that the code runs" in nb.scale_note(QUICK)
    assert "paper's sizes" in nb.scale_note(FULL)


# --- a second forward model beside the book's ---------------------------------------------
def _two_models(other_mm: float, base_mm: float = 100.0, n: int = 40, noise: float = 0.3):
    """The planners' rows under the book's model ('main') and under another ('kin') on the
    same episodes; every method at the given RMS shift."""
    a = frame({m: base_mm for m in ("ours", "bbo", "gradient")}, episodes={0: n}, noise=noise,
              rng_seed=1)
    b = frame({m: other_mm for m in ("ours", "bbo", "gradient")}, episodes={0: n}, noise=noise,
              rng_seed=2)
    return pd.concat([a, b.assign(model="kin")], ignore_index=True)


@pytest.mark.parametrize("other_mm, n, noise, verdict", [
    (60.0, 40, 0.3, HOLDS), (160.0, 40, 0.3, DOES_NOT), (100.0, 200, 0.1, DOES_NOT),
    (100.0, 10, 0.3, UNDECIDED)])
def test_model_comparison_comes_out_each_way(other_mm, n, noise, verdict):
    """A model whose planners land closer gives 'holds', one whose planners land farther
    'does not hold'; as close: 'does not hold' on many episodes, 'undecided' on few.  The
    medians are those of the rows."""
    df = _two_models(other_mm, n=n, noise=noise)
    out = verdicts.model_comparison(df, "kin", n_boot=500)
    assert list(out["key"]) == list(paper.TABLE1_METHODS) and (out["n_cells"] == n).all()
    assert (out["verdict"] == verdict).all(), out[["key", "verdict", "lo", "hi"]]
    for m in paper.TABLE1_METHODS:
        col = df[(df.method == m)]
        row = out.set_index("key").loc[m]
        assert row["base"] == pytest.approx(col[col.model == "main"]["emd_target_robot_w2"].median())
        assert row["other"] == pytest.approx(col[col.model == "kin"]["emd_target_robot_w2"].median())


def test_model_comparison_pairs_only_shared_cells_and_needs_some():
    df = _two_models(60.0)
    fewer = df[~((df.model == "kin") & (df.episode >= 10))]
    assert (verdicts.model_comparison(fewer, "kin", n_boot=200)["n_cells"] == 10).all()
    with pytest.raises(ValueError, match="share no"):
        verdicts.model_comparison(df[~((df.model == "kin") & (df.method == "bbo"))], "kin",
                                  n_boot=100)
