"""Tables as the book's reader sees them: every pandas DataFrame a page displays is rendered
by `readable` (`install`, called by `notebook.setup`): column names in words (`HEADERS`, else
the name with its underscores as spaces), numbers formatted for reading (`cell`), no
0, 1, 2 ... index, no NaN, no code backticks.  The frame itself is left as it is: the code
that reads it keeps its names and full precision."""

from __future__ import annotations

import html
import math
import numbers
from typing import Any

import numpy as np

#: The column names of the results' tables, in words.
HEADERS = {
    "val_mse": "validation MSE",
    "val_loss": "validation MSE",
    "train_seconds": "training (s)",
    "ratio_to_floor": "÷ noise floor",
    "ratio_to_mean_image": "÷ mean image",
    "floor_mse": "noise floor (MSE)",
    "decode_ms_per_200": "decode (ms per 200)",
    "decode_x_paper": "decode ÷ paper model's",
    "block_artefact_ratio_7x8": "block artefact (7 × 8 cells)",
    "block_artefact_ratio_2x2": "block artefact (2 × 2 sub-pixels)",
    "best_epoch": "best epoch",
    "n_train": "training pairs",
    "n_val": "validation pairs",
    "n_cells": "cells",
    "n_seeds": "seeds",
    "seed_sd": "s.d. over seeds",
    "sigma_deg": "σ (deg)",
    "image_change": "change of Iₜ",
    "output_shape": "output shape",
    "width_px": "width (px)",
    "paper_mean": "paper: mean",
    "paper_w125": "paper: within 125 (%)",
    "paper_w175": "paper: within 175 (%)",
    "ours_mean_paper_unit": "here: mean (paper unit)",
    "ours_w125": "here: within 125 (%)",
    "ours_w175": "here: within 175 (%)",
}
#: The images' and joints' symbols as a header can show them (no maths there).
SYMBOLS = (("I_t+1", "Iₜ₊₁"), ("J_t+1", "Jₜ₊₁"), ("I_t", "Iₜ"), ("J_t", "Jₜ"))
#: What an empty cell shows.
MISSING = "–"


def header(name: Any) -> str:
    """A column name in words."""
    if isinstance(name, tuple):  # one level of a MultiIndex at a time
        return " ".join(header(n) for n in name if str(n))
    text = str(name)
    if text in HEADERS:
        return HEADERS[text]
    text = text.replace("`", "")
    for raw, shown in SYMBOLS:
        text = text.replace(raw, shown)
    # a field's name (no spaces) in words; a header already in words keeps its symbols
    return text if " " in text else text.replace("_", " ")


def cell(x: Any) -> str:
    """One value as the reader reads it (HTML-escaped): missing as a dash, whole numbers
    with thousands separators, other numbers to 3 significant digits (at least to the
    units), yes/no for truth values, text without code backticks."""
    if x is None:
        return MISSING
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, numbers.Integral):
        return f"{int(x):,}"
    if isinstance(x, numbers.Real):
        v = float(x)
        if math.isnan(v):
            return MISSING
        if math.isinf(v):
            return "∞" if v > 0 else "−∞"
        if v.is_integer() and abs(v) < 1e15:
            return f"{int(v):,}"
        a = abs(v)
        if a >= 100:
            return f"{v:,.0f}"
        if a >= 1:
            return f"{v:.{2 if a < 10 else 1}f}"
        return f"{v:.3g}"
    text = str(x)
    if text in ("nan", "NaN", "None"):
        return MISSING
    return html.escape(text.replace("`", ""))


def readable(df) -> Any:
    """`df` as a pandas Styler for the page: the index hidden when it only counts rows
    (otherwise it becomes the first column), headers in words, every cell by `cell`."""
    import pandas as pd

    frame = df
    if not (isinstance(df.index, pd.RangeIndex) and df.index.name is None):
        unnamed = all(n is None for n in df.index.names)
        frame = df.reset_index()
        if unnamed and df.index.nlevels == 1 and df.columns.nlevels == 1:
            frame = frame.rename(columns={frame.columns[0]: ""})  # "index" says nothing
    frame = frame.copy()
    if frame.columns.nlevels > 1:
        frame.columns = pd.MultiIndex.from_tuples(
            [tuple(header(x) if str(x) else "" for x in c) for c in frame.columns])
    else:
        names = [header(c) for c in frame.columns]
        seen: dict[str, int] = {}
        for i, c in enumerate(names):  # two raw names in the same words: keep them apart
            seen[c] = seen.get(c, 0) + 1
            names[i] = c if seen[c] == 1 else f"{c} ({seen[c]})"
        frame.columns = names
    # the class the book's theme styles pandas tables by
    return frame.style.hide(axis="index").format(cell).set_table_attributes('class="dataframe"')


def readable_html(df) -> str:
    """The HTML of `readable(df)`."""
    return readable(df).to_html()


def install(shell: Any = None) -> None:
    """Render every DataFrame the IPython `shell` displays with `readable` (nothing without
    one; `notebook.setup` passes the running shell)."""
    if shell is None:
        return
    import pandas as pd

    shell.display_formatter.formatters["text/html"].for_type(pd.DataFrame, readable_html)
