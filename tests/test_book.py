"""The book: every notebook of the table of contents is there and parametrised, executed
notebooks are checked (the verdict rule is tested in test_verdicts.py)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

from cablerepro import bookbuild, pages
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
    path = ROOT / (rel + ".md")
    assert pages.is_text_notebook(path), f"{path} is listed in _toc.yml but is no text notebook"
    nb = pages.read_notebook(path)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, f"{path} has no code cell"
    first = code[0]
    assert "parameters" in first.metadata.get("tags", []), f"{path}: first code cell not tagged"
    ns: dict = {}
    exec(first.source, ns)  # noqa: S102 - the parameters cell is plain assignments
    assert ns.get("scale") in ("quick", "full")


@pytest.mark.parametrize("rel", TOC_NOTEBOOKS)
def test_toc_notebook_is_stored_as_text_without_outputs(rel):
    """Each page is a MyST Markdown notebook: readable diffs, no outputs to commit by accident
    (and no .ipynb of it is tracked by git)."""
    import subprocess

    text = (ROOT / (rel + ".md")).read_text()
    assert "```{code-cell}" in text and '"outputs"' not in text
    nb = pages.read_notebook(ROOT / (rel + ".md"))
    assert "papermill" not in nb.metadata
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code")
    tracked = subprocess.run(["git", "ls-files", "book/notebooks"], cwd=ROOT, capture_output=True,
                             text=True).stdout.split()
    if tracked:  # a git checkout
        assert not [t for t in tracked if t.endswith(".ipynb")], tracked


def test_a_text_notebook_round_trips_and_a_plain_page_is_refused(tmp_path):
    nb = new_notebook(cells=[new_markdown_cell("# t"), new_code_cell("scale = 'quick'"),
                             new_code_cell("x = 1", outputs=[new_output("stream", text="1")])])
    nb.cells[1].metadata["tags"] = ["parameters"]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    src = pages.write_text_notebook(nb, tmp_path / "page.md")
    assert pages.is_text_notebook(src)
    back = pages.read_notebook(src)
    assert [c.source for c in back.cells] == ["# t", "scale = 'quick'", "x = 1"]
    assert back.cells[1].metadata["tags"] == ["parameters"] and not back.cells[2].outputs
    out = pages.to_notebook(src, tmp_path / "page.ipynb")
    assert nbformat.read(out, as_version=4).cells[2].source == "x = 1"
    (tmp_path / "plain.md").write_text("# just a page\n")
    with pytest.raises(pages.NotebookSourceError, match="not a MyST Markdown notebook"):
        pages.read_notebook(tmp_path / "plain.md")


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
    # the cell papermill injects is hidden from the page, and nothing else is
    bookbuild.hide_injected_parameters(out)
    tags = [c["metadata"].get("tags", []) for c in json.loads(out.read_text())["cells"]]
    assert [("remove-cell" in t) for t in tags] == [("injected-parameters" in t) for t in tags]
    assert sum("remove-cell" in t for t in tags) == 1


STAGED = ROOT / "_build" / "quick" / "src"
# `make test` sets this after executing the quick book: then a missing notebook fails.
REQUIRE_BOOK = os.environ.get("CABLEREPRO_BOOK_CHECKS") == "1"


def executed_quick(rel: str) -> Path:
    """The notebook `rel` as executed at quick scale; a skip (a failure under `make test`)
    where it was not executed."""
    path = STAGED / (rel + ".ipynb")
    if not path.exists():
        if REQUIRE_BOOK:
            pytest.fail(f"{path} was not executed (make notebooks-quick)")
        pytest.skip(f"{path} was not executed (`make test` executes the quick book first)")
    return path


@pytest.mark.parametrize("rel", TOC_NOTEBOOKS)
def test_executed_quick_notebooks_pass_the_check(rel):
    bookbuild.check_executed(executed_quick(rel))


@pytest.mark.parametrize("rel", TOC_NOTEBOOKS)
def test_every_glue_a_page_shows_is_glued_by_its_code(rel):
    """A {glue:...}`name` in a page's prose needs a glue("name", ...) among its outputs (the
    full build's -W would fail on it; this finds it at quick scale, in `make test`)."""
    import re

    nb = nbformat.read(executed_quick(rel), as_version=4)
    shown = {m.group(1) for c in nb.cells if c.cell_type == "markdown"
             for m in re.finditer(r"\{glue(?::\w+)?\}`([^`:]+)", c.source)}
    glued = {o.get("metadata", {}).get("scrapbook", {}).get("name")
             for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])}
    assert shown - glued == set(), f"{rel}: shown but never glued: {sorted(shown - glued)}"
