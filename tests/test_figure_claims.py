"""The figures' claims (`verdicts.figure_claims`): each claim decided on constructed data so
that its outcomes can come out, the summary's table of them, and on the executed book the
summary and each figure's page giving the same verdicts."""

from __future__ import annotations

import re

import nbformat
import numpy as np
import pandas as pd
import pytest

from cablerepro import paper
from cablerepro.verdicts import DOES_NOT, HOLDS, PARTLY, UNDECIDED, Verdict, combine
from cablerepro.verdicts import figure_claims as fc
from tests.test_book import executed_quick

RNG = np.random.default_rng(11)


@pytest.fixture(autouse=True)
def _seeded():
    """Each test draws the same numbers whatever ran before it."""
    global RNG
    RNG = np.random.default_rng(11)


def _images(n: int, error_model: float, methods=("bbo", "ours")) -> dict:
    """Robot images of random cable cells; the model's prediction wrong in a share
    `error_model` of the cells, the start image (the still cable) in a share of 0.3."""
    shape = (n, 16, 16)
    out = {"start": np.zeros(shape), "target": (RNG.random(shape) < 0.2).astype(float)}
    for m in methods:
        robot = (RNG.random(shape) < 0.2).astype(float)
        out[f"{m}_robot"] = robot
        out[f"{m}_inferred"] = np.where(RNG.random(shape) < error_model, 1 - robot, robot)
        out["start"] = np.where(RNG.random(shape) < 0.3, 1 - robot, robot)
    return out


def test_fig2_holds_when_the_prediction_beats_the_still_cable_and_not_when_it_is_worse():
    good = fc.fig2_claims(fc.prediction_errors(_images(60, 0.02), ("bbo", "ours")), seed=1)
    assert good["fig2_dynamics"].verdict == HOLDS and good["fig2_baselines"].verdict == HOLDS
    bad = fc.fig2_claims(fc.prediction_errors(_images(60, 0.6), ("bbo", "ours")), seed=1)
    assert bad["fig2_dynamics"].verdict == DOES_NOT and bad["fig2_baselines"].verdict == DOES_NOT
    # four executions, the prediction better on two and worse on two, by a lot
    swing = np.array([0.01, 0.05, 0.01, 0.05])
    few = fc.fig2_claims({"model": swing, "still": swing[::-1], "mean": swing[::-1],
                          "background": swing[::-1]}, seed=1)
    assert few["fig2_dynamics"].verdict == UNDECIDED and few["fig2_baselines"].verdict == UNDECIDED


def test_prediction_errors_use_each_methods_own_start_under_the_paper_protocol():
    images = _images(5, 0.1, ("bbo",))
    images["bbo_start"] = images["bbo_robot"].copy()  # this method's own start: the outcome
    assert np.all(fc.prediction_errors(images, ("bbo",))["still"] == 0)


def _fig3(bbo_mse, gradient_mse, dt_mse, bbo_emd, gradient_emd):
    arrays = {"bbo_mse": bbo_mse, "gradient_mse": gradient_mse, "gradient_dt_mse": dt_mse}
    n = len(bbo_emd)
    rows = pd.DataFrame({"episode": np.r_[np.arange(n), np.arange(n)],
                         "method": ["bbo"] * n + ["gradient"] * n,
                         "emd_target_inferred_w2": np.r_[bbo_emd, gradient_emd]})
    return fc.fig3_claims(arrays, rows, 100.0, seed=2)


def test_fig3_holds_partly_and_undecided():
    g = RNG.uniform(0.01, 0.02, 30)
    near, far = RNG.uniform(0, 90, 80), RNG.uniform(110, 300, 80)
    both = _fig3(g * 0.5, g, g + RNG.normal(0, 0.005, 30), near, far)
    assert both["fig3_bbo"].verdict == HOLDS and both["fig3_dt"].verdict == UNDECIDED
    mse_only = _fig3(g * 0.5, g, g * 0.8, far, near)  # BBO's predictions miss the target
    assert mse_only["fig3_bbo"].verdict == PARTLY
    assert [v.verdict for v in mse_only["fig3_bbo"].parts] == [HOLDS, DOES_NOT]
    assert mse_only["fig3_dt"].verdict == HOLDS
    # the share's claimed effect is the paper's own difference of Table I
    effect = mse_only["fig3_bbo"].parts[1].effect
    assert effect == pytest.approx(paper.table1_value("target_inferred", "bbo", "w175_mean")
                                   - paper.table1_value("target_inferred", "gradient", "w175_mean"))


def _clusters(n: int, centres, spread: float) -> np.ndarray:
    c = np.asarray(centres, float)[RNG.integers(0, len(centres), n)]
    return c + RNG.normal(0, spread, (n, 3))


def test_fig4_holds_for_a_region_against_spots_and_partly_when_the_gradient_spreads():
    starts, runs = 3, 60
    bbo = np.stack([RNG.uniform(-80, 80, (runs, 3)) + 0 * s for s in range(starts)])
    spots = np.stack([_clusters(runs, [[-60, 20, 10], [40, -50, 30], [10, 60, -60]], 1.0)
                      for _ in range(starts)])
    out = fc.fig4_claims({"bbo": bbo, "gradient": spots}, seed=3)
    assert out["fig4_region"].verdict == HOLDS
    assert len(out["fig4_region"].parts) == 2 * starts
    # BBO in one narrow spot per start, the gradient spread out: its crowding does not exceed BBO's
    narrow = np.stack([_clusters(runs, [[30 * s - 30, 0, 0]], 1.0) for s in range(starts)])
    swapped = fc.fig4_claims({"bbo": narrow, "gradient": spots}, seed=3)
    assert swapped["fig4_region"].verdict == PARTLY
    assert swapped["fig4_change"].verdict == HOLDS  # the spots move 30 deg between starts
    same = fc.fig4_claims({"bbo": np.stack([narrow[0]] * starts), "gradient": spots}, seed=3)
    assert same["fig4_change"].verdict == DOES_NOT


def test_fig4_clips_the_gradients_solutions_to_the_range_of_motion_unless_given_as_executed():
    grad = np.array([[[200.0, -150.0, 10.0]]])
    assert fc.fig4_executed({"gradient": grad}, 90.0).tolist() == [[[90.0, -90.0, 10.0]]]
    given = {"gradient": grad, "gradient_executed": np.zeros((1, 1, 3))}
    assert fc.fig4_executed(given, 90.0).tolist() == [[[0.0, 0.0, 0.0]]]


def test_fig4_needs_two_starts_of_two_runs_for_the_change_claim():
    one = fc.fig4_claims({"bbo": RNG.uniform(-80, 80, (1, 30, 3)),
                          "gradient": RNG.uniform(-80, 80, (1, 30, 3))}, seed=0)
    assert set(one) == {"fig4_region"}


@pytest.mark.parametrize("g1, verdict", [
    (lambda s: s + RNG.normal(0, 0.01, s.size), HOLDS),
    (lambda s: 1 - s + RNG.normal(0, 0.01, s.size), DOES_NOT),
])
def test_fig5_follows_the_rank_correlation(g1, verdict):
    s2 = RNG.uniform(0, 0.5, 200)
    assert fc.fig5_claims({"sigma2": s2, "g1": g1(s2)}, seed=4)["fig5_loss"].verdict == verdict


def test_fig5_is_undecided_on_a_handful_of_unrelated_trials():
    s2 = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    g1 = np.array([0.3, 0.1, 0.5, 0.2, 0.4])
    assert fc.fig5_claims({"sigma2": s2, "g1": g1}, seed=4)["fig5_loss"].verdict == UNDECIDED


def _verdict(verdict: str, a=0.5, b=0.25, lo=0.1, hi=0.4) -> Verdict:
    return Verdict("c", "greater", a, b, a - b, lo, hi, 0.95, 100, verdict, 0.0, "claimed side")


def test_the_summary_table_links_each_claim_and_reads_each_kind_of_number():
    claims = {
        "x": fc.FigureClaim("x", 3, "A claim", "says so",
                            (_verdict(HOLDS, 50, 25, 10, 40), _verdict(DOES_NOT)),
                            ("share", "mse"), ("share: A vs B", "MSE: A | B")),
        "y": fc.FigureClaim("y", 2, "Another", "gives no number", (_verdict(UNDECIDED),),
                            ("deg",), ("distance",)),
    }
    md = fc.figure_claims_markdown(claims)
    lines = md.splitlines()
    heads = [i for i, line in enumerate(lines) if line.startswith("{doc}")]
    assert len(heads) == 2 and "<fig2_forward_model>" in lines[heads[0]]  # figure order
    assert "{doc}`Fig. 3: A claim <fig3_gradient_vs_bbo>`: **partly**.  The paper says so." in md
    assert "| share: A vs B | 50.0 % vs 25.0 % | +25.0 points (+10.0 to +40.0) | **holds** |" in md
    assert "| MSE: A \\| B | 0.5000 vs 0.2500 | +0.2500 (+0.1000 to +0.4000) | **does not hold** |" in md
    assert "| distance | 0.5 deg vs 0.2 deg | +0.2 deg (+0.1 to +0.4) | **undecided** |" in md


def test_a_claim_needs_a_kind_and_a_label_for_every_part_and_the_summary_every_figure():
    with pytest.raises(ValueError, match="has no judged part"):
        fc.FigureClaim("x", 3, "t", "p", (), (), ())
    with pytest.raises(ValueError, match="1 parts, 2 kinds"):
        fc.FigureClaim("x", 3, "t", "p", (_verdict(HOLDS),), ("mse", "mse"), ("a",))
    with pytest.raises(ValueError, match="unknown number kinds"):
        fc.FigureClaim("x", 3, "t", "p", (_verdict(HOLDS),), ("metres",), ("a",))
    with pytest.raises(ValueError, match="missing \\[4\\]"):
        fc.judge_figures({}, None, 1.0, {3: {}, 5: {}})
    with pytest.raises(ValueError, match="no figure claim"):
        fc.figure_claims_markdown({})


# ----------------------------------------------------------------------- on the executed book

#: Per claim, the glued verdicts of its figure's page that decide it (their first word).
PAGE_VERDICTS = {"fig2_dynamics": ("fig2_forward_model", ["still_sentence"]),
                 "fig2_baselines": ("fig2_forward_model", ["baseline_sentence"]),
                 "fig3_bbo": ("fig3_gradient_vs_bbo", ["bbo_sentence", "emd_sentence"]),
                 "fig3_dt": ("fig3_gradient_vs_bbo", ["dt_sentence"]),
                 "fig4_region": ("fig4_ik_and_solutions", ["spread_verdict"]),
                 "fig4_change": ("fig4_ik_and_solutions", ["change_sentence"]),
                 "fig5_loss": ("fig5_pareto_front", ["rho_sentence"])}


def _glued(rel: str) -> dict[str, str]:
    nb = nbformat.read(executed_quick(rel), as_version=4)
    out = {}
    for c in nb.cells:
        for o in c.get("outputs", []) if c.cell_type == "code" else []:
            key = o.get("metadata", {}).get("scrapbook", {}).get("name")
            texts = [v for k, v in o.get("data", {}).items() if k.endswith("text/markdown")]
            if key and texts:
                out[key] = "".join(texts[0]) if isinstance(texts[0], list) else texts[0]
    return out


def _first_verdict(text: str) -> str:
    text = text.strip().strip("*")
    found = [v for v in (DOES_NOT, HOLDS, PARTLY, UNDECIDED) if text.startswith(v)]
    assert found, f"no verdict at the start of {text[:60]!r}"
    return found[0]


def test_the_summary_gives_every_figure_claim_the_verdict_of_its_page():
    summary = _glued("book/notebooks/summary")["figure_claims"]
    shown = dict(re.findall(r"\{doc\}`Fig\. \d: ([^<]+?) <[^>]+>`: \*\*([a-z ]+)\*\*", summary))
    by_title = {t: name for name, t in fc.TITLES.items()}
    assert set(shown) <= set(by_title), set(shown) - set(by_title)
    expected = {}
    for name, (page, keys) in PAGE_VERDICTS.items():
        glued = _glued(f"book/notebooks/{page}")
        if name == "fig4_change" and glued["change_sentence"].startswith("not measured"):
            continue
        expected[name] = combine([_first_verdict(glued[k]) for k in keys])
    assert {by_title[t]: v for t, v in shown.items()} == expected


def test_the_answer_counts_the_papers_claims_each_way_with_links():
    from types import SimpleNamespace

    from cablerepro.verdicts import headline

    table1 = {"gradient_local_minima": SimpleNamespace(at_fitted={"w2": HOLDS}),
              "ours_best_on_robot": SimpleNamespace(at_fitted={"w2": UNDECIDED})}
    figures = {
        "fig5_loss": fc.FigureClaim("fig5_loss", 5, "t", "p", (_verdict(HOLDS),), ("rho",), ("a",)),
        "fig3_dt": fc.FigureClaim("fig3_dt", 3, "t", "p", (_verdict(DOES_NOT),), ("mse",), ("a",)),
        "fig2_baselines": fc.FigureClaim("fig2_baselines", 2, "t", "p", (_verdict(HOLDS),),
                                         ("mse",), ("a",), of_paper=False),
    }
    text = headline.tally_markdown(table1, figures, prefix="notebooks/")
    assert text.startswith("Of the paper's 4 claims judged here")
    assert ("**2 hold**: {doc}`gradient descent's predictions miss the target most "
            "<notebooks/fig6_table1_robot_experiment>` (Table I), {doc}`the expected loss grows "
            "with σ² <notebooks/fig5_pareto_front>` (Fig. 5); **1 does not hold**: ") in text
    assert text.endswith("; and **1 is undecided**: {doc}`Ours lands the cable nearer the "
                         "target than BBO <notebooks/fig6_table1_robot_experiment>` (Table I).")
    assert "beat images that need no model" not in text  # the book's own check is no claim
    one = headline.tally_markdown({}, {"fig5_loss": figures["fig5_loss"]})
    assert one == ("Of the paper's 1 claim judged here (Table I's at the fitted unit), **1 "
                   "holds**: {doc}`the expected loss grows with σ² <fig5_pareto_front>` (Fig. 5).")
    with pytest.raises(ValueError, match="no claim was decided"):
        headline.tally_markdown({}, {"fig2_baselines": figures["fig2_baselines"]})
