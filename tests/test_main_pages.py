"""The main pages (the introduction, the summary and each figure's page; not their
continuation pages, the specification or the rig's manual) speak to a reader of the paper:
no code identifiers, file names or hashes in their prose or in the sentences their code glues
into it, and each reads in minutes (detail goes to the continuation pages)."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest

from cablerepro import pages, paper
from cablerepro.paths import ROOT
from tests.test_book import executed_quick

#: The longest a main page's prose may take to read (`pages.reading_minutes`).
MAX_READING_MINUTES = 8.0
MAIN_PAGES = ["book/intro", "book/notebooks/summary"] + [
    f"book/notebooks/{f.notebook}" for f in paper.FIGURES]
#: Inline code a reader may type: the commands that build the book and run the study.
COMMANDS = ("make ", "cablerepro ")
_INLINE_CODE = re.compile(r"(?<![}\w`])`([^`\n]+)`")
_ROLE = re.compile(r"\{[\w:-]+\}`[^`\n]*`")


def code_in_prose(markdown: str) -> list[str]:
    """The inline code spans of `markdown` (roles such as {glue:text}`x` and fenced blocks
    aside) that are not commands."""
    text = _ROLE.sub("", re.sub(r"```.*?```", "", markdown, flags=re.S))
    return [c for c in _INLINE_CODE.findall(text) if not c.startswith(COMMANDS)]


_NAMES = re.compile(r"\b[\w-]+\.(?:json|pt|npz|py|yml|csv|ipynb)\b|\b[0-9a-f]{10,}\b")


def names_in_prose(markdown: str) -> list[str]:
    """File names and hashes in `markdown`, outside fenced blocks and commands."""
    text = _ROLE.sub(lambda m: m.group(0).split("`")[1], re.sub(r"```.*?```", "", markdown,
                                                                 flags=re.S))
    text = _INLINE_CODE.sub(lambda m: "" if m.group(1).startswith(COMMANDS) else m.group(0), text)
    return _NAMES.findall(text)


#: Wording about the study's own past (what was done before and what is done now): a page says
#: what the study is, not how it came to be.
_HISTORY = re.compile(
    r"\b(?:previously|formerly|no longer|used to|until now|as before|this time|"
    r"earlier (?:version|build|run|recipe|model|page)s?|the (?:old|former|new) (?:recipe|model|"
    r"version|run|page|build|table)|now (?:uses?|gives?|trains?|shows?|is|are)|"
    r"(?:was|were|has been|have been) (?:changed|replaced|removed|fixed|rerun|retrained))\b",
    re.I)


def history_in_prose(text: str) -> list[str]:
    """The phrases of `text` that tell the study's history instead of its result."""
    return [m.group(0) for m in _HISTORY.finditer(re.sub(r"```.*?```", "", text, flags=re.S))]


def test_the_history_check_finds_wording_about_the_past_and_lets_results_pass():
    text = ("The model now uses 22 epochs; previously it was replaced by the old recipe.  The "
            "cable still lies before the target, and the new plan is clipped once.")
    assert history_in_prose(text) == ["now uses", "previously", "was replaced", "the old recipe"]


def test_the_name_check_finds_files_and_hashes_outside_commands():
    text = "the checkpoint model-full-18c5b64f6067.pt, SHA-256 9a06a0425209; `make book RIG=real:rig.json`"
    assert names_in_prose(text) == ["model-full-18c5b64f6067.pt", "9a06a0425209"]


def test_the_check_finds_identifiers_and_lets_roles_and_commands_pass():
    text = ("The model (`cablerepro.models`) uses {glue:text}`n_params:,.0f` weights; run "
            "`make book`.\n```{code-cell}\nx = `not prose`\n```\n{doc}`page`, "
            "{doc}`a page <there>` (Fig. 2), {doc}`another <here>` and `store.find`")
    assert code_in_prose(text) == ["cablerepro.models", "store.find"]


def _prose(path: Path) -> str:
    if pages.is_text_notebook(path):
        nb = pages.read_notebook(path)
        return "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    return path.read_text()


@pytest.mark.parametrize("rel", MAIN_PAGES)
def test_main_page_prose_names_no_code(rel):
    prose = _prose(ROOT / (rel + ".md"))
    assert code_in_prose(prose) == [] and names_in_prose(prose) == []


@pytest.mark.parametrize("rel", MAIN_PAGES)
def test_main_page_glued_sentences_name_no_code(rel):
    nb = nbformat.read(executed_quick(rel), as_version=4)
    found = []
    for c in nb.cells:
        for o in c.get("outputs", []) if c.cell_type == "code" else []:
            for kind, v in o.get("data", {}).items():
                if "markdown" in kind:
                    text = "".join(v) if isinstance(v, list) else v
                    found += code_in_prose(text) + names_in_prose(text)
    assert found == []


@pytest.mark.parametrize("rel", MAIN_PAGES)
def test_main_page_tells_no_history(rel):
    """On the executed page: its prose and every sentence its code wrote."""
    nb = nbformat.read(executed_quick(rel), as_version=4)
    assert history_in_prose(pages.page_text(nb)) == []


def test_the_reading_time_counts_prose_and_glued_sentences_not_code_or_tables():
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("one two three\n```{code-cell}\nnot prose at all\n```"),
        nbformat.v4.new_code_cell("x = 1", outputs=[
            nbformat.v4.new_output("display_data", data={"text/markdown": "four five",
                                                          "text/html": "<table>six</table>"}),
            nbformat.v4.new_output("display_data", data={
                "application/papermill.record/text/markdown": "glued sentence\n\n| a | b |\n|---|---|"}),
            nbformat.v4.new_output("execute_result", data={"text/plain": "seven"})]),
    ])
    assert pages.prose_words(nb) == 7
    assert pages.reading_minutes(nb) == 7 / pages.WORDS_PER_MINUTE


def _executed(rel: str, scale: str) -> Path:
    if scale == "quick":
        return executed_quick(rel)
    path = ROOT / "_build" / scale / "src" / (rel + ".ipynb")  # left by `make book`
    if not path.exists() or "papermill" not in nbformat.read(path, as_version=4).metadata:
        pytest.skip(f"{path} was not executed at {scale} scale (make book)")
    return path


@pytest.mark.parametrize("scale", ["quick", "full"])
@pytest.mark.parametrize("rel", MAIN_PAGES)
def test_main_page_reads_in_minutes(rel, scale):
    """At quick scale (CI) and, where `make book` ran here, at full scale, whose verdict
    sentences are longer."""
    minutes = pages.reading_minutes(nbformat.read(_executed(rel, scale), as_version=4))
    assert minutes <= MAX_READING_MINUTES, (
        f"{rel} takes {minutes:.1f} min to read; move detail to its continuation page")


#: Maths written as code text: a power or subscript on a letter, Greek letters spelled out,
#: ASCII comparisons and square roots.
_ASCII_MATHS = re.compile(r"\w\^\w|\b[A-Za-z]_[A-Za-z0-9{]|\b(?:sigma|eps|theta|mu)\b|<=|>=|\bsqrt\(")


def ascii_maths(markdown: str) -> list[str]:
    """The maths of `markdown` written in ASCII instead of typeset ($...$), outside code."""
    text = re.sub(r"```.*?```|`[^`\n]*`|\$\$.*?\$\$|\$[^$]+\$|\{[a-z:]+\}`[^`]*`", "",
                  markdown, flags=re.S)
    return [m.group(0) for m in _ASCII_MATHS.finditer(text)]


def test_the_ascii_maths_check_finds_maths_outside_dollars_and_code():
    text = "with sigma^2 = 0 and I_t, but $\\sigma^2$, `I_t` and {glue:text}`g_1` are fine; x <= 2"
    assert ascii_maths(text) == ["sigma", "I_t", "<="]


@pytest.mark.parametrize("rel", MAIN_PAGES + ["book/specification"])
def test_maths_in_prose_is_typeset(rel):
    assert ascii_maths(_prose(ROOT / (rel + ".md"))) == []


#: Pages that quote numbers from a part of the robot experiment other than Table I's, and the
#: label they must print beside them (`notebook.subset_label`, the method-or-model answer).
SUBSET_PAGES = ["book/notebooks/fig3_gradient_vs_bbo", "book/notebooks/beyond_the_paper",
                "book/notebooks/summary", "book/notebooks/method_or_model",
                "book/notebooks/fig6_table1_robot_experiment"]


@pytest.mark.parametrize("rel", SUBSET_PAGES)
def test_numbers_from_another_part_of_the_experiment_are_labelled(rel):
    nb = nbformat.read(executed_quick(rel), as_version=4)
    assert "not Table I's numbers" in "\n".join(t for c in nb.cells for t in pages.markdown_outputs(c))
