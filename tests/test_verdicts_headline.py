"""The summary page's table of the Table I claims (`verdicts.headline`), on constructed
verdicts: numbers in the paper's unit, each claim's verdict at the fitted unit and over the
range, every outcome reachable, links to the Table I page."""

from __future__ import annotations

import pandas as pd
import pytest

from cablerepro import units, verdicts
from cablerepro.paper import table1_value
from cablerepro.verdicts import headline
from cablerepro.verdicts.table1 import TABLE1_CLAIMS, ClaimVerdict

FIT = units.UnitFit("w2", width_px=200.0, lo=180.0, hi=220.0, level=0.95, n_boot=10,
                    n_seeds=1, n_cells=1)


def _claim(name: str, part_verdicts: list[str], range_verdicts: dict[float, list[str]]):
    """A claim whose parts at the fitted unit and whose grid over other widths are given."""
    parts = next(p for n, _s, p in TABLE1_CLAIMS if n == name)
    vs = [verdicts.Verdict(f"part {i}", "less", 1000.0, 800.0, 200.0, -50.0, 450.0, 0.95, 10, v,
                           a_label="Ours", b_label="BBO")
          for i, v in enumerate(part_verdicts)]
    rows = [{"cost": "w2", "width_px": 200.0, "verdict": v} for v in part_verdicts]
    rows += [{"cost": "w2", "width_px": w, "verdict": v} for w, vv in range_verdicts.items()
             for v in vv]
    rows += [{"cost": "w1", "width_px": 99.0, "verdict": "holds"} for _ in parts]
    fitted = verdicts.combine(part_verdicts)
    return ClaimVerdict(name, "", fitted, {"w2": fitted, "w1": "holds"}, (), 1, 0, vs,
                        pd.DataFrame(rows)), parts


@pytest.mark.parametrize("fitted, others, overall", [
    (["holds"] * 3, {64.0: ["holds"] * 3}, "holds"),
    (["holds", "undecided", "undecided"], {64.0: ["undecided"] * 3}, "partly"),
    (["undecided"] * 3, {64.0: ["does not hold", "undecided", "undecided"]}, "does not hold"),
    (["undecided"] * 3, {64.0: ["undecided"] * 3}, "undecided"),
])
def test_the_range_verdict_joins_parts_then_units_and_ignores_w1(fitted, others, overall):
    c, _ = _claim("ours_best_on_robot", fitted, others)
    assert headline.range_verdict(c) == overall
    assert headline.range_verdict(c, "w1") == "holds"


def test_rows_give_the_papers_numbers_ours_in_its_unit_and_the_verdicts():
    c, parts = _claim("ours_best_on_robot", ["undecided", "holds", "does not hold"],
                      {64.0: ["undecided"] * 3})
    rows = headline.headline_rows({"ours_best_on_robot": c}, FIT)
    assert len(rows) == len(parts) == 3
    first = rows[0]
    pair, stat, a, b = parts[0]
    assert stat == "emd_mean"
    assert first["paper"] == f"{table1_value(pair, a, 'emd_mean'):,.0f} vs " \
                             f"{table1_value(pair, b, 'emd_mean'):,.0f}"
    mean_a = float(FIT.to_paper(1000.0))
    assert first["here"].startswith(f"{mean_a:,.0f} vs ")
    assert first["claim, at the fitted unit"] == "partly"
    assert first["claim, over the range of units"] == "partly"
    assert [r["this part"] for r in rows] == ["undecided", "holds", "does not hold"]
    assert rows[1]["claim"] == "" and rows[1]["here"] == "1000.0 % vs 800.0 %"


def test_the_markdown_links_each_claim_and_refuses_a_w1_fit_or_nothing():
    c, _ = _claim("gradient_local_minima", ["holds", "holds"], {})
    md = headline.headline_markdown({"gradient_local_minima": c}, FIT)
    assert md.startswith("{doc}`Gradient's Target-Inferred EMD much larger "
                         "<fig6_table1_robot_experiment>`: **holds** at the fitted unit, "
                         "**holds** over the range of units.")
    lines = md.splitlines()
    assert lines[2].startswith("| part | the paper | this study |") and len(lines) == 6  # two parts
    with pytest.raises(ValueError, match="w2 unit"):
        headline.headline_rows({}, units.UnitFit("w1", 1.0, 1.0, 1.0, 0.95, 1, 1, 1))
    with pytest.raises(ValueError, match="no Table I claim"):
        headline.headline_markdown({}, FIT)
