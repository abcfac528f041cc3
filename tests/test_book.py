"""The book: every notebook of the table of contents is there and parametrised, executed
notebooks are checked, and the verdict rule of `cablerepro.verdicts`."""

from __future__ import annotations

import json
import os
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

from cablerepro import bookbuild, verdicts
from cablerepro.paths import ROOT

TOC_NOTEBOOKS = [f for f in bookbuild.toc_files(ROOT) if f.startswith("book/notebooks/")]


def test_toc_lists_every_paper_item():
    names = {Path(f).name for f in TOC_NOTEBOOKS}
    for stem in ("fig1_rig_and_images", "fig2_forward_model", "fig3_gradient_vs_bbo",
                 "fig4_ik_and_solutions", "fig5_pareto_front", "fig6_table1_robot_experiment",
                 "beyond_the_paper"):
        assert stem in names
    assert "book/real_rig" in bookbuild.toc_files(ROOT)


@pytest.mark.parametrize("rel", TOC_NOTEBOOKS)
def test_toc_notebook_exists_with_scale_parameter(rel):
    path = ROOT / (rel + ".ipynb")
    assert path.exists(), f"{path} is listed in _toc.yml but missing"
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{path} has no code cell"
    first = code[0]
    assert "parameters" in first.metadata.get("tags", []), f"{path}: first code cell not tagged"
    ns: dict = {}
    exec(first.source, ns)  # noqa: S102 - the parameters cell is plain assignments
    assert ns.get("scale") in ("quick", "full")


@pytest.mark.parametrize("rel", TOC_NOTEBOOKS)
def test_toc_notebook_is_stored_unexecuted(rel):
    nb = nbformat.read(ROOT / (rel + ".ipynb"), as_version=4)
    assert "papermill" not in nb.metadata
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")


def _nb(outputs, papermill=True):
    nb = new_notebook(cells=[new_markdown_cell("# t"), new_code_cell("x = 1", outputs=outputs)])
    if papermill:
        nb.metadata["papermill"] = {"exception": None, "parameters": {"scale": "quick"}}
    return nb


def _write(tmp_path, name, nb) -> Path:
    p = tmp_path / name
    nbformat.write(nb, p)
    return p


def test_check_executed_rejects_error_output(tmp_path):
    err = new_output("error", ename="ValueError", evalue="boom", traceback=[])
    p = _write(tmp_path, "err.ipynb",
               _nb([new_output("stream", name="stdout", text="hi\n"), err]))
    with pytest.raises(bookbuild.NotebookCheckError, match="error"):
        bookbuild.check_executed(p)


def test_check_executed_rejects_no_outputs(tmp_path):
    p = _write(tmp_path, "empty.ipynb", _nb([]))
    with pytest.raises(bookbuild.NotebookCheckError, match="no code cell has any output"):
        bookbuild.check_executed(p)


def test_check_executed_rejects_missing_papermill_metadata(tmp_path):
    p = _write(tmp_path, "nopm.ipynb",
               _nb([new_output("stream", name="stdout", text="hi\n")], papermill=False))
    with pytest.raises(bookbuild.NotebookCheckError, match="papermill"):
        bookbuild.check_executed(p)


def test_check_executed_passes_a_papermill_run(tmp_path):
    papermill = pytest.importorskip("papermill")
    from jupyter_client.kernelspec import NoSuchKernel, find_kernel_specs

    if "python3" not in find_kernel_specs():
        pytest.skip("no python3 kernel installed")
    src = new_notebook(cells=[new_code_cell('scale = "full"', metadata={"tags": ["parameters"]}),
                              new_code_cell("print(scale)")])
    src.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                  "language": "python"}
    inp = _write(tmp_path, "tiny.ipynb", src)
    out = tmp_path / "tiny.out.ipynb"
    try:
        papermill.execute_notebook(str(inp), str(out), parameters={"scale": "quick"},
                                   kernel_name="python3", progress_bar=False, cwd=str(tmp_path))
    except NoSuchKernel:
        pytest.skip("no python3 kernel")
    bookbuild.check_executed(out)
    nb = json.loads(out.read_text())
    assert nb["metadata"]["papermill"]["parameters"] == {"scale": "quick"}
    assert any("quick" in "".join(o.get("text", "")) for c in nb["cells"]
               for o in c.get("outputs", []))


STAGED = ROOT / "_build" / "quick" / "src"
# `make test` sets this after executing the quick book: then a missing notebook fails.
REQUIRE_BOOK = os.environ.get("CABLEREPRO_BOOK_CHECKS") == "1"


@pytest.mark.parametrize("rel", TOC_NOTEBOOKS)
def test_executed_quick_notebooks_pass_the_check(rel):
    path = STAGED / (rel + ".ipynb")
    if not path.exists():
        if REQUIRE_BOOK:
            pytest.fail(f"{path} was not executed (make notebooks-quick)")
        pytest.skip(f"{path} was not executed (`make test` executes the quick book first)")
    bookbuild.check_executed(path)


# --------------------------------------------------------------------------- verdicts


def test_decide_rule():
    assert verdicts.decide(-2.0, -3.0, -1.0, "less") == verdicts.HOLDS
    assert verdicts.decide(-2.0, -3.0, 0.5, "less") == verdicts.PARTLY
    assert verdicts.decide(2.0, 1.0, 3.0, "less") == verdicts.DOES_NOT
    assert verdicts.decide(0.0, -1.0, 1.0, "greater") == verdicts.DOES_NOT
    assert verdicts.decide(2.0, 1.0, 3.0, "greater") == verdicts.HOLDS
    assert verdicts.decide(float("nan"), 0, 1, "greater") == verdicts.DOES_NOT
    with pytest.raises(ValueError):
        verdicts.decide(1, 0, 2, "bigger")


def test_compare_means_holds_partly_does_not():
    rng = np.random.default_rng(0)
    base = rng.normal(500, 50, 150)
    clearly_lower = base - 100 + rng.normal(0, 5, 150)
    v = verdicts.compare(clearly_lower, base, verdicts.nanmean, "less")
    assert v.verdict == verdicts.HOLDS and v.hi < 0
    noise = rng.normal(0, 30, 150)
    slightly_lower = base - 2.0 + (noise - noise.mean())  # mean difference exactly -2
    v = verdicts.compare(slightly_lower, base, verdicts.nanmean, "less", seed=1)
    assert v.difference < 0 and v.lo < 0 < v.hi and v.verdict == verdicts.PARTLY
    v = verdicts.compare(base + 100, base, verdicts.nanmean, "less")
    assert v.verdict == verdicts.DOES_NOT


def test_compare_success_rates_and_nan_counts_as_miss():
    a = np.array([100.0] * 60 + [1000.0] * 40)  # 60 % within 125
    b = np.array([100.0] * 20 + [1000.0] * 80)  # 20 %
    v = verdicts.compare(a, b, verdicts.within(125), "greater")
    assert v.a == pytest.approx(60) and v.b == pytest.approx(20)
    assert v.verdict == verdicts.HOLDS
    with_nan = a.copy()
    with_nan[:30] = np.nan
    assert verdicts.within(125)(with_nan, axis=0) == pytest.approx(30)
    v = verdicts.compare(b, a, verdicts.within(125), "greater")
    assert v.verdict == verdicts.DOES_NOT


def test_compare_unpaired_and_paired_length_check():
    rng = np.random.default_rng(2)
    v = verdicts.compare(rng.normal(0, 10, (50, 3)), rng.normal(0, 1, (40, 3)), verdicts.spread,
                         "greater", paired=False)
    assert v.verdict == verdicts.HOLDS
    with pytest.raises(ValueError, match="same length"):
        verdicts.compare(np.ones(3), np.ones(4), verdicts.nanmean, "less")


def test_compare_to_reference_and_spearman():
    rng = np.random.default_rng(3)
    s2 = rng.uniform(0, 0.5, 300)
    g1 = s2 + rng.normal(0, 0.05, 300)
    v = verdicts.compare_to(np.stack([s2, g1], 1), 0.0, verdicts.spearman, "greater")
    assert v.a > 0.8 and v.verdict == verdicts.HOLDS
    v = verdicts.compare_to(np.stack([s2, rng.permutation(g1)], 1), 0.0, verdicts.spearman,
                            "greater")
    assert v.verdict in (verdicts.PARTLY, verdicts.DOES_NOT)


def test_combine():
    h = verdicts.Verdict("", "less", 0, 1, -1, -2, -0.5, 0.95, 10, verdicts.HOLDS)
    p = verdicts.Verdict("", "less", 0, 1, -1, -2, 0.5, 0.95, 10, verdicts.PARTLY)
    d = verdicts.Verdict("", "less", 1, 0, 1, 0.5, 2, 0.95, 10, verdicts.DOES_NOT)
    assert verdicts.combine([h, h]) == verdicts.HOLDS
    assert verdicts.combine([h, d]) == verdicts.PARTLY
    assert verdicts.combine([p]) == verdicts.PARTLY
    assert verdicts.combine([d, d]) == verdicts.DOES_NOT


def test_paper_table1_is_complete_and_ordered_as_the_paper():
    assert len(verdicts.PAPER_TABLE1) == 9
    rows = verdicts.paper_table1_rows()
    assert [r["method"] for r in rows[:3]] == ["Gradient", "BBO", "Ours"]
    assert rows[0]["emd_mean"] == 2103.1 and rows[-1]["w175_mean"] == 64.7
    assert verdicts.paper_direction("target_robot", "w175", "ours", "bbo") == "greater"
    assert verdicts.paper_direction("target_inferred", "emd_mean", "gradient", "bbo") == "greater"


def _fake_evaluation(better: str, n: int = 60):
    import pandas as pd

    rng = np.random.default_rng(4)
    rows = []
    for e in range(n):
        for m in verdicts.TABLE1_METHODS:
            shift = {"gradient": 2000.0, "bbo": 400.0, "ours": 400.0}[m]
            if m == better:
                shift -= 300.0
            rows.append({"episode": e, "method": m,
                         **{f"emd_{a}_{b}": abs(rng.normal(shift, 50.0))
                            for a, b in verdicts.TABLE1_PAIRS}})
    return pd.DataFrame(rows)


def test_table1_verdicts_on_constructed_data():
    claims = verdicts.table1_verdicts(_fake_evaluation("ours"), n_boot=300)
    assert claims["gradient_local_minima"]["verdict"] == verdicts.HOLDS
    assert claims["ours_predicts_better"]["parts"][0].verdict == verdicts.HOLDS
    claims = verdicts.table1_verdicts(_fake_evaluation("bbo"), n_boot=300)
    assert claims["ours_predicts_better"]["parts"][0].verdict == verdicts.DOES_NOT
    side = verdicts.table1_side_by_side(_fake_evaluation("ours"), n_boot=100)
    assert side.shape == (9, 8)


def test_scale_note_says_quick_numbers_only_prove_the_code_runs():
    from cablerepro.config import FULL, QUICK

    assert "only show that the code runs" in verdicts.scale_note(QUICK)
    assert "paper's sizes" in verdicts.scale_note(FULL)
