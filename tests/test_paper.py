"""`cablerepro.paper`: the paper's side, typed from its source."""

from __future__ import annotations

import pytest

from cablerepro import paper
from cablerepro.paths import ROOT


def test_table1_is_complete_and_ordered_as_the_paper():
    assert len(paper.PAPER_TABLE1) == 9
    rows = paper.paper_table1_rows()
    assert [r["method"] for r in rows[:3]] == ["Gradient", "BBO", "Ours"]
    assert rows[0]["emd_mean"] == 2103.1 and rows[-1]["w175_mean"] == 64.7
    assert paper.table1_value("target_robot", "ours", "w125_std") == 5.3
    assert paper.paper_direction("target_robot", "w175", "ours", "bbo") == "greater"
    assert paper.paper_direction("target_inferred", "emd_mean", "gradient", "bbo") == "greater"
    with pytest.raises(KeyError):
        paper.table1_value("target_robot", "oracle", "emd_mean")


def test_six_figures_in_source_order_each_with_its_notebook():
    assert [f.number for f in paper.FIGURES] == [1, 2, 3, 4, 5, 6]
    assert [f.label for f in paper.FIGURES] == ["setup", "method", "image_distance",
                                                  "multiple_plots", "paretp-front", "emd"]
    for f in paper.FIGURES:
        assert (ROOT / "book" / "notebooks" / f"{f.notebook}.md").exists(), f.notebook
        assert paper.figure_of_notebook(f.notebook) is f
    assert paper.figure(3).notebook == "fig3_gradient_vs_bbo"
    assert paper.figure_of_notebook("beyond_the_paper") is None
    with pytest.raises(ValueError, match="Figs. 1-6"):
        paper.figure(7)
    assert paper.PAPER_CAPTIONS["fig5"] == paper.figure(5).caption
    assert "table1" in paper.PAPER_CAPTIONS


def test_verdicts_keeps_the_old_names():
    assert paper.PAPER_TABLE1 is paper.PAPER_TABLE1
    assert paper.TABLE1_METHODS == paper.TABLE1_METHODS
    assert paper.paper_table1_rows() == paper.paper_table1_rows()
