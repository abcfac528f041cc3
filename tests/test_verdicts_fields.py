"""What the verdict functions record besides the verdict word: seeded intervals, the Fig. 2
comparison paired over the same validation samples, the Fig. 4 test's effect and interval,
and the fields and durations the pages show."""

from __future__ import annotations

import numpy as np
import pytest

from cablerepro import notebook
from cablerepro import verdicts as V
from cablerepro.stats import nanmean


def test_an_unpaired_comparison_is_reproducible_from_its_seed():
    rng = np.random.default_rng(0)
    a, b = rng.normal(1.0, 1.0, 40), rng.normal(1.2, 1.0, 55)
    one = V.compare(a, b, nanmean, "less", paired=False, seed=3)
    assert (one.lo, one.hi) == (V.compare(a, b, nanmean, "less", paired=False, seed=3).lo,
                                V.compare(a, b, nanmean, "less", paired=False, seed=3).hi)
    other = V.compare(a, b, nanmean, "less", paired=False, seed=4)
    assert (one.lo, one.hi) != (other.lo, other.hi)
    with pytest.raises(ValueError, match=r"^level must be in \(0, 1\)$"):
        V.compare(a, b, nanmean, "less", level=1.5)


def test_fig2_compares_the_model_with_each_baseline_on_the_same_samples():
    """Per-sample MSEs that differ a lot between samples but little between the model and a
    baseline on each: only the paired interval, the one the docstring promises, excludes 0."""
    rng = np.random.default_rng(1)
    base = rng.uniform(0.002, 0.03, 300)
    model = base - 0.0004 + rng.normal(0, 1e-5, 300)
    out = V.forward_model_baselines(model, base, base + 0.001, n_boot=1000)
    first, second = out["parts"]
    assert first.hi < 0 and first.hi - first.lo < 1e-4  # the paired interval: narrow, below 0
    assert (first.a_label, first.b_label) == ("model", "mean image")
    assert first.claim == "validation MSE: model < mean image"
    assert second.b_label == "all-background image" and second.hi < first.lo
    unpaired = V.compare(model, base, nanmean, "less", paired=False, n_boot=1000)
    assert unpaired.hi > 0  # what an unpaired bootstrap would have said


def test_the_fig4_test_records_its_effect_and_interval():
    rng = np.random.default_rng(2)
    offsets = np.array([0.0, 25.0, -25.0, 50.0])[:, None, None]
    solutions = offsets + rng.normal(0, 5, (4, 30, 3))
    v = V.solutions_change_test(solutions, n_perm=500, n_boot=500)
    assert v.verdict == V.HOLDS and v.reason == "claimed side"
    assert v.difference == pytest.approx(v.a - v.b)
    assert np.isfinite(v.lo) and np.isfinite(v.hi) and v.lo <= v.difference <= v.hi


def test_the_fields_and_durations_the_pages_show():
    v = V.compare(np.arange(10.0), np.arange(10.0) + 1, nanmean, "less", claim="c")
    assert list(v.as_row())[:3] == ["claim", "A", "B"] and v.as_row()["claim"] == "c"
    assert notebook.format_duration(119.4) == "119 s" and notebook.format_duration(120) == "2.0 min"


def test_the_unit_free_scores_seed_spread_is_the_sample_sd_of_the_per_seed_scores():
    from test_verdicts_frames import frame

    df = frame({"gradient": 50.0, "bbo": 20.0, "ours": 15.0}, episodes={0: 30, 1: 30, 2: 30},
               floors={"random": 80.0, "oracle": 5.0})
    out = V.unit_free_scores(df, n_boot=200).set_index("key")
    col = "emd_target_robot_w2"
    floors = df[df.model == "none"].set_index("episode")
    per_seed = []
    for s in (0, 1, 2):
        rows = df[(df.model == "main") & (df.model_seed == s)]
        r = np.median(floors[floors.method == "random"][col].loc[rows.episode.unique()])
        o = np.median(floors[floors.method == "oracle"][col].loc[rows.episode.unique()])
        m = np.median(rows[rows.method == "ours"][col])
        per_seed.append((r - m) / (r - o))
    assert out.loc["ours", "seed_sd"] == pytest.approx(np.std(per_seed, ddof=1), rel=1e-9)
    assert out.loc["ours", "n_seeds"] == 3
