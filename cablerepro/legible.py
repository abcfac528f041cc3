"""Figures as the book's reader sees them: every matplotlib figure a page shows is checked at
the size the page displays it (`install`, called by `notebook.setup`).

A figure is saved at its own width in pixels (inches × dpi, cropped to its content) and the
browser shrinks it to the text column, `COLUMN_PX` wide; a figure wider than that is shown
across the page (its cell tagged `FULL_WIDTH_TAG`), `FULL_WIDTH_PX` wide.  At that size every
text of the figure (titles, axis labels, tick labels, legends, annotations) must be at least
`MIN_PT` points high, and no two texts may overlap.  What breaks either rule is written, in
words, into the image's output metadata (`METADATA_KEY`), where the book's tests and the
build read it; the figure itself is shown as drawn.
"""

from __future__ import annotations

import base64
import math
import struct
from typing import Any

#: The width of the book's text column, in CSS pixels (the theme's, in a window 1366 px wide,
#: as the browser check renders the pages).
COLUMN_PX = 757
#: The width of a cell's output tagged `FULL_WIDTH_TAG` (the theme's full-width layout).
FULL_WIDTH_PX = 1030
FULL_WIDTH_TAG = "full-width"
#: The smallest text a figure may show, in points at the displayed size (1 pt = 4/3 CSS px).
MIN_PT = 8.0
#: Where a figure's problems go in its image output's metadata.
METADATA_KEY = "cablerepro_legibility"
_CSS_PX_PER_PT = 96 / 72


def png_width(data: bytes | str) -> int:
    """The width in pixels of a PNG image, given as bytes or base64 text."""
    raw = base64.b64decode(data[:48]) if isinstance(data, str) else data[:32]
    if raw[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG image (no PNG signature)")
    return struct.unpack(">I", raw[16:20])[0]


def displayed_width(natural_px: int) -> int:
    """The width at which the book shows an image `natural_px` wide: as it is where it fits
    the text column, else shrunk to the full page width."""
    return natural_px if natural_px <= COLUMN_PX else min(natural_px, FULL_WIDTH_PX)


def _drawn_tick_labels(axis: Any) -> list:
    lo, hi = sorted(axis.get_view_interval())
    locs = axis.get_majorticklocs()
    ticks = axis.get_major_ticks(len(locs))
    tol = 1e-9 * max(1.0, abs(hi - lo))
    out = []
    for loc, tick in zip(locs, ticks, strict=True):
        if lo - tol <= loc <= hi + tol:
            out += [t for t in (tick.label1, tick.label2) if t.get_visible()]
    return out


def figure_texts(fig: Any) -> list:
    """Every text the figure draws: its own, and each visible axes' titles, texts, legends,
    axis labels and the tick labels inside the view (not those of hidden axes)."""
    texts = list(fig.texts)
    for legend in fig.legends:
        texts += list(legend.get_texts()) + [legend.get_title()]
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        texts += [ax.title, ax._left_title, ax._right_title] + list(ax.texts)
        legend = ax.get_legend()
        if legend is not None and legend.get_visible():
            texts += list(legend.get_texts()) + [legend.get_title()]
        if ax.axison:
            for axis in (ax.xaxis, ax.yaxis):
                if axis.get_visible():
                    texts += [axis.label, axis.get_offset_text()] + _drawn_tick_labels(axis)
    return [t for t in texts if t.get_visible() and t.get_text().strip()]


def text_problems(fig: Any, natural_px: int) -> list[str]:
    """What is unreadable in `fig` once saved `natural_px` wide and shown by the book: texts
    below `MIN_PT` at the displayed size, and texts that overlap; empty when all is readable."""
    fig.canvas.draw()  # the texts where the saved image has them
    renderer = fig.canvas.get_renderer()
    scale = displayed_width(natural_px) / natural_px
    to_pt = fig.dpi / 72 * scale / _CSS_PX_PER_PT  # figure points -> displayed points
    texts = figure_texts(fig)
    out = []
    for t in texts:
        shown = t.get_fontsize() * to_pt
        if shown < MIN_PT - 1e-6:
            out.append(f"{t.get_text()[:40]!r} is {math.floor(10 * shown) / 10:.1f} pt as shown "
                       f"(at least {MIN_PT:g})")
    boxes = [t.get_window_extent(renderer).padded(-1) for t in texts]
    for i, a in enumerate(boxes):
        for j in range(i + 1, len(boxes)):
            if a.overlaps(boxes[j]):
                out.append(f"{texts[i].get_text()[:40]!r} overlaps {texts[j].get_text()[:40]!r}")
    return out


def install(shell: Any = None) -> None:
    """Check every figure the IPython `shell` shows as PNG (nothing without one;
    `notebook.setup` passes the running shell)."""
    if shell is None:
        return
    import matplotlib
    from matplotlib.figure import Figure

    if "inline" in str(matplotlib.get_backend()):
        # the inline backend registers its PNG printer when first loaded, which pyplot
        # otherwise leaves to the first figure
        import matplotlib_inline.backend_inline  # noqa: F401
    formatter = shell.display_formatter.formatters["image/png"]
    try:
        draw = formatter.lookup_by_type(Figure)
    except KeyError:  # figures are not shown as PNG here
        return
    if getattr(draw, "_legible", False):
        return

    def checked(fig: Figure) -> Any:
        data = draw(fig)
        if data is None:
            return None
        if isinstance(data, tuple):
            data, meta = data
        else:
            meta = {}
        problems = text_problems(fig, png_width(data))
        return data, {**(meta or {}), METADATA_KEY: problems}

    checked._legible = True
    formatter.for_type(Figure, checked)


def figure_outputs(path: Any) -> list[tuple[list[str], int, list | None]]:
    """(cell tags, width in px, problems, or None where the figure was not checked) of every
    PNG image an executed notebook shows."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    out = []
    for cell in nb.cells:
        for o in cell.get("outputs", []) if cell.cell_type == "code" else []:
            if "image/png" in o.get("data", {}):
                meta = o.get("metadata", {}).get("image/png", {})
                out.append((list(cell.metadata.get("tags", [])), png_width(o.data["image/png"]),
                            meta.get(METADATA_KEY)))
    return out


def page_problems(path: Any) -> list[str]:
    """Every figure problem of an executed notebook, as a sentence: figures not checked,
    texts too small or overlapping, and figures wider than the column not shown across the
    page; empty when every figure reads at its displayed size."""
    out = []
    for k, (tags, width, problems) in enumerate(figure_outputs(path), start=1):
        if problems is None:
            out.append(f"figure {k}: not checked (shown without `install`)")
            continue
        out += [f"figure {k}: {p}" for p in problems]
        if width > COLUMN_PX and FULL_WIDTH_TAG not in tags:
            out.append(f"figure {k}: {width} px wide in a cell not tagged {FULL_WIDTH_TAG!r} "
                       f"(it would be shrunk to the {COLUMN_PX} px column)")
    return out
