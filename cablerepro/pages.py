"""The book's notebooks as text: MyST Markdown notebooks (jupytext), one per figure or table.

Every notebook of the book is stored as `book/notebooks/<name>.md`, a MyST Markdown notebook
(`jupytext`'s "myst" format): prose in Markdown, code in `{code-cell}` blocks, the cell tags
(the papermill `parameters` cell) in the blocks' options.  A change to a page is a readable
text diff, and no executed output can be committed with it.  `bookbuild` turns each into an
.ipynb (`to_notebook`) that papermill executes; JupyterLab opens the text file as a notebook
(jupytext's contents manager) and saves back to it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .paths import ROOT

if TYPE_CHECKING:
    import nbformat

NOTEBOOK_DIR = ROOT / "book" / "notebooks"
#: The jupytext format of the stored notebooks.
TEXT_FORMAT = "md:myst"


class NotebookSourceError(ValueError):
    """A page that should be a text notebook and is not one."""


def is_text_notebook(path: str | Path) -> bool:
    """Whether `path` is a MyST Markdown notebook (its front matter names a kernel)."""
    path = Path(path)
    if path.suffix != ".md" or not path.is_file():
        return False
    head = path.read_text(encoding="utf-8")[:2000]
    return head.startswith("---") and "kernelspec:" in head and "jupytext:" in head


def read_notebook(path: str | Path) -> Any:
    """The nbformat notebook of a text notebook (no outputs: the text holds none)."""
    import jupytext

    path = Path(path)
    if not is_text_notebook(path):
        raise NotebookSourceError(f"{path} is not a MyST Markdown notebook (a .md file whose "
                                  "front matter has 'jupytext' and 'kernelspec')")
    return jupytext.read(path, fmt=TEXT_FORMAT)


#: Cell tags that choose what a page shows: a "sim-only" cell (what only a simulator gives:
#: the oracle, paired execution, the ablation, the noise floor, the simulator's studies) is
#: left out of a page built from a rig run, and a "rig-only" cell (what such a page says
#: instead, first of all what it leaves out) out of the simulator's.
SIM_ONLY, RIG_ONLY = "sim-only", "rig-only"


def select_cells(nb: nbformat.NotebookNode, on_rig: bool) -> nbformat.NotebookNode:
    """`nb` with the cells of the other kind of build removed (`SIM_ONLY`, `RIG_ONLY`)."""
    drop = SIM_ONLY if on_rig else RIG_ONLY
    nb.cells = [c for c in nb.cells if drop not in c.get("metadata", {}).get("tags", [])]
    return nb


def to_notebook(src: str | Path, dest: str | Path, *, on_rig: bool = False) -> Path:
    """Write the text notebook `src` as an .ipynb at `dest` (for papermill), with the cells
    of a simulator build, or of a rig run's with `on_rig` (`select_cells`)."""
    import nbformat

    nb = select_cells(read_notebook(src), on_rig)
    nb.metadata.pop("jupytext", None)
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, dest)
    return dest


def write_text_notebook(nb, dest: str | Path) -> Path:
    """Store an nbformat notebook as a MyST Markdown notebook (outputs dropped)."""
    import jupytext

    for cell in nb.cells:
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    nb.metadata.setdefault("jupytext", {})["formats"] = TEXT_FORMAT
    jupytext.write(nb, Path(dest), fmt=TEXT_FORMAT)
    return Path(dest)


def notebook_sources(folder: str | Path = NOTEBOOK_DIR) -> list[Path]:
    """The text notebooks in `folder`, sorted."""
    return sorted(p for p in Path(folder).glob("*.md") if is_text_notebook(p))


#: Reading speed of a page's prose, in words per minute.
WORDS_PER_MINUTE = 200
_FENCE = re.compile(r"```.*?```", re.S)
_TABLE_ROW = re.compile(r"^\s*\|.*\|\s*$", re.M)


def prose_words(nb: nbformat.NotebookNode) -> int:
    """The words a reader reads on an executed page: its Markdown cells (fenced blocks
    aside) and the Markdown its code wrote or glued into them; tables (a Markdown table's
    rows too) and code are not prose."""
    words = 0
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            words += len(_TABLE_ROW.sub("", _FENCE.sub("", cell.source)).split())
            continue
        for text in markdown_outputs(cell):
            words += len(_TABLE_ROW.sub("", text).split())
    return words


def markdown_outputs(cell: nbformat.NotebookNode) -> list[str]:
    """The Markdown a code cell wrote or glued (myst-nb keeps a glued value under a
    papermill-prefixed type, e.g. "application/papermill.record/text/markdown")."""
    out = []
    for o in cell.get("outputs", []) if cell.cell_type == "code" else []:
        for kind, v in o.get("data", {}).items():
            if kind.endswith("text/markdown"):
                out.append("".join(v) if isinstance(v, list) else v)
    return out


def page_text(nb: nbformat.NotebookNode) -> str:
    """An executed page's prose and every sentence it writes or glues."""
    text = [c.source for c in nb.cells if c.cell_type == "markdown"]
    return "\n".join(text + [t for c in nb.cells for t in markdown_outputs(c)])


def reading_minutes(nb: nbformat.NotebookNode) -> float:
    """How long the prose of an executed page takes to read at `WORDS_PER_MINUTE`."""
    return prose_words(nb) / WORDS_PER_MINUTE
