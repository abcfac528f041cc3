"""The figure check: text sizes at the displayed size, overlaps, hidden axes, PNG widths."""

from __future__ import annotations

import base64
import io

import nbformat
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cablerepro import legible
from tests.test_book import TOC_NOTEBOOKS, executed_quick


def _figure(width_in: float, dpi: float = 110, **text) -> tuple[Figure, int]:
    fig = Figure(figsize=(width_in, 3), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("joint angle (deg)", fontsize=text.get("label", 12))
    ax.tick_params(labelsize=text.get("ticks", 12))
    fig.canvas.draw()
    return fig, int(round(width_in * dpi))


def test_png_width_reads_the_header_of_bytes_and_of_base64():
    fig, _ = _figure(3.0, dpi=100)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    assert legible.png_width(buf.getvalue()) == 300
    assert legible.png_width(base64.b64encode(buf.getvalue()).decode()) == 300
    with pytest.raises(ValueError, match="not a PNG"):
        legible.png_width(b"GIF89a" + b"\0" * 40)


def test_an_image_is_shown_as_it_is_in_the_column_and_shrunk_to_the_page_beyond():
    assert legible.displayed_width(600) == 600
    assert legible.displayed_width(legible.COLUMN_PX + 1) == legible.COLUMN_PX + 1
    assert legible.displayed_width(3000) == legible.FULL_WIDTH_PX


def test_readable_text_passes_and_small_text_is_named_with_its_shown_size():
    fig, px = _figure(6.5, label=9, ticks=9)  # 715 px: shown as it is, 9 pt -> 10.3 pt
    assert legible.text_problems(fig, px) == []
    fig, px = _figure(16.0, label=9, ticks=12)  # 1760 px shown at 1030: 9 pt -> 6.0 pt
    problems = legible.text_problems(fig, px)
    assert problems and all("pt as shown" in p for p in problems)
    assert any("'joint angle (deg)' is 6.0 pt" in p for p in problems)


def test_overlapping_texts_are_found():
    fig, px = _figure(6.5)
    ax = fig.axes[0]
    ax.text(0.5, 0.5, "first label", fontsize=12)
    ax.text(0.52, 0.5, "second label", fontsize=12)
    fig.canvas.draw()
    assert any("'first label' overlaps 'second label'" in p for p in legible.text_problems(fig, px))


def test_the_texts_of_hidden_axes_and_ticks_outside_the_view_are_not_counted():
    fig, px = _figure(6.5, ticks=2)
    assert legible.text_problems(fig, px)  # the 2 pt tick labels
    fig.axes[0].axis("off")
    fig.axes[0].set_title("")
    assert legible.text_problems(fig, px) == []
    texts = legible.figure_texts(_figure(6.5)[0])
    assert all(t.get_text().strip() for t in texts)


def test_page_problems_name_unchecked_unreadable_and_narrow_figures(tmp_path):
    def image(width, problems, tags):
        fig, _ = _figure(width / 100, dpi=100)
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        meta = {} if problems is None else {"image/png": {legible.METADATA_KEY: problems}}
        out = nbformat.v4.new_output("display_data", metadata=meta,
                                     data={"image/png": base64.b64encode(buf.getvalue()).decode()})
        return nbformat.v4.new_code_cell("plot()", outputs=[out], metadata={"tags": tags})

    nb = nbformat.v4.new_notebook(cells=[
        image(700, [], []), image(1200, [], [legible.FULL_WIDTH_TAG]),
        image(1200, ["'x' is 6.0 pt as shown (at least 8)"], []), image(500, None, [])])
    path = tmp_path / "page.ipynb"
    nbformat.write(nb, path)
    assert legible.page_problems(path) == [
        "figure 3: 'x' is 6.0 pt as shown (at least 8)",
        "figure 3: 1200 px wide in a cell not tagged 'full-width' (it would be shrunk to the "
        "757 px column)",
        "figure 4: not checked (shown without `install`)"]


@pytest.mark.parametrize("rel", TOC_NOTEBOOKS)
def test_every_figure_of_the_book_reads_at_its_displayed_size(rel):
    """Checked when shown, every text at least 8 pt as the page shows it and none overlapping,
    and a figure wider than the text column shown across the page."""
    assert legible.page_problems(executed_quick(rel)) == []
