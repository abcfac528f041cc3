"""Display helpers of the book's pages (cablerepro.notebook): which members of a front are
shown, which start is flagged as showing almost no cable, and the verdict table."""

import numpy as np
import pytest

from cablerepro import notebook as nb
from cablerepro import verdicts


def test_spread_members_spread_over_the_values_not_the_count():
    s2 = np.array([0.0, 0.001, 0.002, 0.003, 0.004, 0.25, 0.5])
    pick = nb.spread_members(s2, 3)
    assert list(pick) == [0, 5, 6]  # evenly along index would give [0, 3, 6]
    assert len(set(nb.spread_members(np.array([0.1, 0.1, 0.1]), 3))) == 3
    assert len(nb.spread_members(s2, 20)) == len(s2)
    with pytest.raises(ValueError, match="k must"):
        nb.spread_members(s2, 0)
    with pytest.raises(ValueError, match="finite"):
        nb.spread_members(np.array([0.1, np.nan]), 2)


def test_little_cable_flags_an_image_with_almost_no_cable():
    ref = np.zeros((42, 64))
    ref[10, 10:42] = 1  # 32 cable cells
    few = np.zeros((42, 64))
    few[41, 5:8] = 1  # 3 cells
    many = np.zeros((42, 64))
    many[20, 0:30] = 1
    assert list(nb.little_cable(np.stack([few, many]), ref)) == [True, False]
    assert bool(nb.little_cable(few, ref))


def test_verdict_table_keeps_small_numbers_and_drops_empty_columns():
    v = verdicts.make_verdict("MSE: A < B", "less", 0.01118, 0.01125, -1e-4, -2e-5)
    t = nb.verdict_table([v])
    assert t.loc[0, "A value"] == "0.0112" and t.loc[0, "verdict"] == verdicts.HOLDS
    assert "seed spread" not in t.columns  # NaN for a single model seed


def test_share_power_note_only_where_successes_are_few():
    note = nb.share_power_note(1, 2, 150, verdicts.DOES_NOT, ("Ours", "BBO"), '"175"')
    assert "no power" in note and "1 (Ours) and 2 (BBO) of 150" in note
    assert nb.share_power_note(30, 40, 150, verdicts.HOLDS) == ""


def test_glue_names_of_ablation_rows_are_plain_and_distinct():
    names = ["unet", "unet, mirror-averaged", "unet, ensemble of 2",
             "unet, ensemble of 2, mirror-averaged", "kin, no arm maps"]
    got = [nb.glue_name(v) for v in names]
    assert got == ["unet", "unet_mirror", "unet_ensemble_of_2", "unet_ensemble_of_2_mirror",
                   "kin_no_arm_maps"]
    with pytest.raises(ValueError, match="no glue name"):
        nb.glue_name(", ")


def test_subset_label_names_how_rows_differ_from_table_i():
    import pandas as pd

    rows = [("main", 0, e) for e in range(10)] + [("main", s, e) for s in (1, 2) for e in range(3)]
    df = pd.DataFrame(rows + [("none", -1, e) for e in range(10)],
                      columns=["model", "model_seed", "episode"])
    assert nb.subset_label(df, df) == ""
    assert nb.subset_label(df[df.model == "main"], df) == ""  # the floors are not Table I's rows
    one = df[df.model_seed.isin([0, -1])]
    assert nb.subset_label(one, df) == ("not Table I's numbers: training seed 0 only (Table I "
                                        "pools seeds 0, 1 and 2), 10 episodes")
    first = df[df.episode < 3]
    assert nb.subset_label(first, df) == "not Table I's numbers: 3 of the 10 episodes"
    other = df.assign(model=df.model.replace({"main": "paper"}))
    assert "planned with the paper model" in nb.subset_label(other, df)
    with pytest.raises(ValueError, match="only floors"):
        nb.subset_label(df[df.model == "none"], df)
