"""The book's text as a reader meets it: no verdict that repeats itself ("holds: holds"), no
duration rounded to zero ("0.0 minutes"), and every figure named by the paper's own number
(the one table of the six figures: `cablerepro.paper.FIGURES`).

Each check runs on the sources (book/*.md, the notebooks' markdown), on executed notebooks and
the built pages where a build exists, and on constructed text that must fail it."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import numpy as np
import pytest

from cablerepro import pages, paper, verdicts
from cablerepro.notebook import format_duration
from cablerepro.paths import ROOT

NOTEBOOKS = pages.notebook_sources()
MARKDOWN = sorted((ROOT / "book").glob("*.md")) + [ROOT / "README.md"]  # pages, not notebooks
BUILD = ROOT / "_build"

# --------------------------------------------------------------------------- the checks

_VERDICT_WORDS = "|".join(re.escape(v) for v in sorted(verdicts.VERDICTS, key=len, reverse=True))
_REPEAT = re.compile(rf"\b({_VERDICT_WORDS})\b[\s*_:;,.\-–—()]*\b\1\b", re.IGNORECASE)
_DOUBLE_WORD = re.compile(r"\b([A-Za-z]{3,})\s+\1\b", re.IGNORECASE)
_ZERO_DURATION = re.compile(
    r"(?<![\d.])0(?:\.0+)?\s*(?:minutes?|mins?|hours?|hrs?|h|seconds?|secs?|s|ms)\b"
    r"|(?<![\d.])0\.0+\s*(?:minutes?|mins?|hours?|seconds?)\b", re.IGNORECASE)
_DURATION_CONTEXT = re.compile(r"\b(took|took only|in|after|lasted|training|runs? for|wall)\b",
                               re.IGNORECASE)


def _plain(text: str) -> str:
    """Markdown emphasis and code marks removed, whitespace folded."""
    return re.sub(r"\s+", " ", re.sub(r"[*`]", "", text))


def repeats_itself(text: str) -> list[str]:
    """Verdict words said twice in a row ('holds: holds') and doubled words ('the the')."""
    t = _plain(text)
    return [m.group(0) for m in _REPEAT.finditer(t)] + [m.group(0) for m in
                                                        _DOUBLE_WORD.finditer(t)]


def zero_durations(text: str) -> list[str]:
    """Durations rounded to zero: '0.0 minutes', 'took 0 s' (a bare '0 s' needs a word that
    makes it a duration before it: 'took', 'training', ...)."""
    t = _plain(text)
    out = []
    for m in _ZERO_DURATION.finditer(t):
        before = t[max(0, m.start() - 40):m.start()]
        rounded = "." in m.group(0)
        if rounded or _DURATION_CONTEXT.search(before):
            out.append(t[max(0, m.start() - 20):m.end()])
    return out


_FIG = re.compile(r"\bFigs?\.\s*(\d+)")
_TITLE = re.compile(r"^#\s+(.*)$", re.MULTILINE)
_QUOTE = re.compile(r"\*\*Paper, Fig\.\s*(\d+)\.\*\*\s*(.+?)(?:\n\s*\n|$)", re.DOTALL)
_LINK = re.compile(r"(?:\{doc\}`([^`<]*)<[^>]*?(fig\d+_[A-Za-z0-9_]+)[^>]*>`"
                   r"|\[([^\]]*)\]\([^)]*?(fig\d+_[A-Za-z0-9_]+)[^)]*\))")


def _words(text: str, n: int = 8) -> list[str]:
    t = re.sub(r"\\[a-zA-Z]+|[${}^\\>*_~]", " ", text)
    return re.findall(r"[a-z0-9]+", t.lower())[:n]


def figure_problems(text: str, notebook: str | None = None) -> list[str]:
    """Where `text` names a figure by a number that is not the paper's: a number beyond the
    paper's six; a page title 'Fig. N' on the page of another figure; a '**Paper, Fig. N.**'
    quote whose caption is another figure's; a link to a figure's page whose text gives
    another number.  `notebook`: the page's stem, when the text is one page."""
    problems = []
    n_fig = len(paper.FIGURES)
    for m in _FIG.finditer(text):
        if not 1 <= int(m.group(1)) <= n_fig:
            problems.append(f"'{m.group(0)}': the paper has Figs. 1-{n_fig}")
    own = paper.figure_of_notebook(notebook) if notebook else None
    if notebook and re.match(r"fig\d+_", notebook):
        k = int(re.match(r"fig(\d+)_", notebook).group(1))
        if own is None or own.number != k:
            problems.append(f"page {notebook} is not the page of the paper's Fig. {k}")
    if own is not None:
        titles = _TITLE.findall(text)
        if not titles:
            problems.append(f"page {notebook} has no title")
        else:
            nums = [int(x) for x in _FIG.findall(titles[0])]
            if own.number not in nums:
                problems.append(f"page {notebook} shows Fig. {own.number} but is titled "
                                f"'{titles[0]}'")
    for m in _QUOTE.finditer(text):
        fig = int(m.group(1))
        if 1 <= fig <= n_fig:
            want = _words(paper.figure(fig).caption)
            got = _words(m.group(2))
            if got[:len(want)] != want[:len(got)] or len(got) < min(4, len(want)):
                problems.append(f"'Paper, Fig. {fig}.' quotes another caption: "
                                f"'{' '.join(got)}...'")
    for m in _LINK.finditer(text):
        label, target = (m.group(1), m.group(2)) if m.group(2) else (m.group(3), m.group(4))
        f = paper.figure_of_notebook(target)
        nums = [int(x) for x in _FIG.findall(label or "")]
        if f is not None and nums and f.number not in nums:
            problems.append(f"link '{label.strip()}' leads to the page of Fig. {f.number}")
    return problems


# --------------------------------------------------------------------------- the checks can fail


def test_repeat_check_catches_a_verdict_said_twice():
    assert repeats_itself("the claim **holds**: holds (difference -3)")
    assert repeats_itself("Verdict: does not hold — does not hold, the reverse")
    assert repeats_itself("it is the the same")
    assert not repeats_itself("holds: Ours − BBO = -3, all on the claimed side of 0")
    assert not repeats_itself("partly: it holds at 4 of 18 units")


def test_duration_check_catches_a_duration_rounded_to_zero():
    assert zero_durations("training took 0.0 minutes on two cores")
    assert zero_durations("the study ran in 0 min")
    assert zero_durations("training took 0 s")
    assert not zero_durations("training took 36 s")
    assert not zero_durations("joints at 0 deg, sigma^2 = 0.03")
    assert not zero_durations("the image at t = 0 s is the start")  # a time, not a duration


def test_figure_check_catches_wrong_numbers():
    good = "# Fig. 3: gradient descent\n\n> **Paper, Fig. 3.** Comparison of inferred image " \
           "$I_{inferred}$ with optimized joint angle\n\nSee {doc}`Fig. 4 <fig4_ik_and_solutions>`."
    assert figure_problems(good, "fig3_gradient_vs_bbo") == []
    assert figure_problems(good.replace("# Fig. 3", "# Fig. 4"), "fig3_gradient_vs_bbo")
    assert figure_problems(good.replace("**Paper, Fig. 3.**", "**Paper, Fig. 4.**"),
                           "fig3_gradient_vs_bbo")
    assert figure_problems(good.replace("{doc}`Fig. 4 <", "{doc}`Fig. 5 <"),
                           "fig3_gradient_vs_bbo")
    assert figure_problems("as in Fig. 7 of the paper")
    assert figure_problems("# Fig. 6: x", "fig7_emd_example")


def test_verdict_sentences_never_repeat_themselves():
    texts = []
    for d, lo, hi, eff in ((-1, -2, -0.5, 0), (1, 0.5, 2, 0), (0.1, -0.2, 0.3, 1),
                           (0.1, -2, 2, 1), (0.1, -2, 2, 0), (np.nan, np.nan, np.nan, 0)):
        v = verdicts.make_verdict("claim", "less", d, 0.0, lo, hi, effect=eff)
        texts += [v.sentence, f"**{v.verdict}**", v.verdict]
    texts += list(verdicts.paper_own_summary().values())
    from cablerepro import units

    fit = units.UnitFit("w2", 200.0, 180.0, 220.0, 0.95, 0, 1, 0)
    texts.append(fit.sentence)
    for v in verdicts.VERDICTS:
        cv = verdicts.ClaimVerdict("n", "c", v, {"w2": v, "w1": verdicts.UNDECIDED},
                                   (("w2", 640.0),) if v == verdicts.PARTLY else (), 18, 3,
                                   [], None)
        texts.append(cv.sentence)
    for t in texts:
        assert not repeats_itself(t), t


def test_format_duration_is_never_a_rounded_zero():
    for s in (1e-6, 4e-4, 0.03, 0.4, 2.0, 36.0, 59.9, 61.0, 700.0, 7300.0):
        assert not zero_durations(f"training took {format_duration(s)}"), s


# --------------------------------------------------------------------------- the book's sources


def _markdown_of(nb_path: Path) -> str:
    nb = pages.read_notebook(nb_path)
    return "\n\n".join(c.source for c in nb.cells if c.cell_type == "markdown")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_text(path):
    text = _markdown_of(path)
    assert figure_problems(text, path.stem) == []
    assert repeats_itself(text) == []
    assert zero_durations(text) == []


def test_every_figure_has_its_page():
    stems = {p.stem for p in NOTEBOOKS}
    for f in paper.FIGURES:
        assert f.notebook in stems, f"Fig. {f.number}: no page {f.notebook}"
    assert paper.TABLE1_NOTEBOOK in stems


@pytest.mark.parametrize("path", [p for p in MARKDOWN if p.exists()], ids=lambda p: p.name)
def test_markdown_text(path):
    text = path.read_text()
    assert figure_problems(text) == []
    assert repeats_itself(text) == []
    assert zero_durations(text) == []


# --------------------------------------------------------------------------- what a build shows


def _executed() -> list[Path]:
    return sorted(BUILD.glob("*/src/book/notebooks/*.ipynb")) if BUILD.exists() else []


def _outputs_text(nb_path: Path) -> str:
    """The prose an executed page shows: printed text and glued Markdown (tables are data,
    where a column of verdicts or method names legitimately repeats a word)."""
    nb = nbformat.read(nb_path, as_version=4)
    parts = []
    for c in nb.cells:
        for o in c.get("outputs", []):
            if "text" in o:
                parts.append(o["text"] if isinstance(o["text"], str) else "".join(o["text"]))
            for key in ("text/markdown",):
                v = o.get("data", {}).get(key)
                if v:
                    parts.append(v if isinstance(v, str) else "".join(v))
    return "\n".join(parts)


@pytest.mark.skipif(not _executed(), reason="no executed book under _build")
@pytest.mark.parametrize("path", _executed(), ids=lambda p: f"{p.parents[3].name}/{p.stem}")
def test_executed_outputs_text(path):
    text = _outputs_text(path)
    assert repeats_itself(text) == []
    assert zero_durations(text) == []


def _html() -> list[Path]:
    return sorted((BUILD / "html").rglob("*.html")) if (BUILD / "html").exists() else []


@pytest.mark.skipif(not _html(), reason="no built pages under _build/html")
@pytest.mark.parametrize("path", _html(), ids=lambda p: p.stem)
def test_built_pages_text(path):
    html = path.read_text(errors="replace")
    html = re.sub(r"<(script|style|table)\b.*?</\1>", " ", html, flags=re.DOTALL)
    text = re.sub(r"<[^>]+>", " ", html)
    assert repeats_itself(text) == []
    assert zero_durations(text) == []
