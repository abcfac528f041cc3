"""The main pages (the introduction, the summary and each figure's page; not their
continuation pages, the specification or the rig's manual) speak to a reader of the paper:
no code identifiers in their prose or in the sentences their code glues into it."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest

from cablerepro import pages, paper
from cablerepro.paths import ROOT
from tests.test_book import executed_quick

MAIN_PAGES = ["book/intro", "book/notebooks/summary"] + [
    f"book/notebooks/{f.notebook}" for f in paper.FIGURES]
#: Inline code a reader may type: the commands that build the book and run the study.
COMMANDS = ("make ", "cablerepro ")
_INLINE_CODE = re.compile(r"(?<![}\w`])`([^`\n]+)`")


def code_in_prose(markdown: str) -> list[str]:
    """The inline code spans of `markdown` (roles such as {glue:text}`x` and fenced blocks
    aside) that are not commands."""
    text = re.sub(r"```.*?```", "", markdown, flags=re.S)
    return [c for c in _INLINE_CODE.findall(text) if not c.startswith(COMMANDS)]


def test_the_check_finds_identifiers_and_lets_roles_and_commands_pass():
    text = ("The model (`cablerepro.models`) uses {glue:text}`n_params:,.0f` weights; run "
            "`make book`.\n```{code-cell}\nx = `not prose`\n```\n{doc}`page`")
    assert code_in_prose(text) == ["cablerepro.models"]


def _prose(path: Path) -> str:
    if pages.is_text_notebook(path):
        nb = pages.read_notebook(path)
        return "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    return path.read_text()


@pytest.mark.parametrize("rel", MAIN_PAGES)
def test_main_page_prose_names_no_code(rel):
    assert code_in_prose(_prose(ROOT / (rel + ".md"))) == []


@pytest.mark.parametrize("rel", MAIN_PAGES)
def test_main_page_glued_sentences_name_no_code(rel):
    nb = nbformat.read(executed_quick(rel), as_version=4)
    found = []
    for c in nb.cells:
        for o in c.get("outputs", []) if c.cell_type == "code" else []:
            for kind, v in o.get("data", {}).items():
                if "markdown" in kind:
                    found += code_in_prose("".join(v) if isinstance(v, list) else v)
    assert found == []
