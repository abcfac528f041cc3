"""Tables as the reader sees them (`readable`): headers in words, numbers for reading, no
counting index, no NaN, no code backticks; and every table of the executed quick book."""

from __future__ import annotations

import re

import nbformat
import numpy as np
import pandas as pd
import pytest

from cablerepro import readable as rd
from tests.test_book import TOC_NOTEBOOKS, executed_quick


@pytest.mark.parametrize("x, shown", [
    (None, "–"), (float("nan"), "–"), (np.nan, "–"), ("nan", "–"),
    (True, "yes"), (np.bool_(False), "no"),
    (12000, "12,000"), (np.int64(9999), "9,999"), (12345.6, "12,346"), (12.0, "12"),
    (0.0077123, "0.00771"), (1.2345, "1.23"), (12.345, "12.3"), (-0.000123, "-0.000123"),
    (float("inf"), "∞"), ("`Ensemble` of <2>", "Ensemble of &lt;2&gt;"),
])
def test_cell(x, shown):
    assert rd.cell(x) == shown


def test_header_maps_known_names_and_spells_out_the_rest():
    assert rd.header("val_mse") == "validation MSE"
    assert rd.header("some_new_field") == "some new field"
    assert rd.header(("", "ratio_to_floor")) == "÷ noise floor"
    # a header already in words keeps its words; the symbols show as subscripts
    assert rd.header("cells changed in I_t") == "cells changed in Iₜ"
    assert rd.header("J_t+1 error") == "Jₜ₊₁ error"


def _cells(html: str, tag: str) -> list[str]:
    found = re.findall(rf"<{tag}\b[^>]*>(.*?)</{tag}>", html, re.S)
    return [re.sub(r"<[^>]+>", "", m).strip() for m in found]


def test_a_counted_index_is_hidden_and_a_named_one_kept():
    df = pd.DataFrame({"val_mse": [0.01, np.nan], "n_train": [9999, 21999]})
    html = rd.readable_html(df)
    assert _cells(html, "th") == ["validation MSE", "training pairs"]
    assert _cells(html, "td") == ["0.01", "9,999", "–", "21,999"]
    assert 'class="dataframe"' in html
    named = rd.readable_html(df.set_index(pd.Index(["a", "b"], name="variant")))
    assert _cells(named, "th")[0] == "variant" and _cells(named, "td")[0] == "a"
    unnamed = rd.readable_html(df.set_index(pd.Index(["a", "b"])))
    assert _cells(unnamed, "th")[0] == "" and _cells(unnamed, "td")[0] == "a"


def test_names_that_read_the_same_stay_apart_and_the_frame_is_untouched():
    df = pd.DataFrame({"val_mse": [1.0], "val_loss": [2.0]})
    assert _cells(rd.readable_html(df), "th") == ["validation MSE", "validation MSE (2)"]
    assert list(df.columns) == ["val_mse", "val_loss"]


def test_two_level_headers_keep_their_levels():
    cols = pd.MultiIndex.from_tuples([("Target-Robot", "val_mse"), ("Target-Robot", "n_train")])
    html = rd.readable_html(pd.DataFrame([[0.5, 10]], columns=cols))
    assert "Target-Robot" in _cells(html, "th") and "training pairs" in _cells(html, "th")


def test_install_outside_ipython_does_nothing():
    rd.install()  # no running IPython shell here: no error, nothing registered


@pytest.mark.parametrize("rel", TOC_NOTEBOOKS)
def test_every_table_of_the_executed_quick_book_is_readable(rel):
    nb = nbformat.read(executed_quick(rel), as_version=4)
    for c in nb.cells:
        for o in c.get("outputs", []) if c.cell_type == "code" else []:
            html = o.get("data", {}).get("text/html", "")
            html = "".join(html) if isinstance(html, list) else html
            if "<table" not in html:
                continue
            heads, cells = _cells(html, "th"), _cells(html, "td")
            assert not [h for h in heads if "_" in h or "`" in h], f"{rel}: raw header in {heads}"
            assert not [x for x in cells if x in ("NaN", "nan", "None") or "`" in x], \
                f"{rel}: a raw cell in a table headed {heads}"
            assert not re.search(r"<tbody>\s*<tr>\s*<th", html), \
                f"{rel}: a table headed {heads} shows an index column"
