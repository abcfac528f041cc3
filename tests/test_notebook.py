"""The notebooks' shared preamble (`cablerepro.notebook`)."""

from __future__ import annotations

import matplotlib
import numpy as np
import pandas as pd
import pytest

from cablerepro import notebook as nb
from cablerepro.config import QUICK


def test_setup_gives_the_scale_with_its_seed_and_the_plot_style(monkeypatch):
    import myst_nb

    glued = {}
    monkeypatch.setattr(myst_nb, "glue", lambda name, value, display: glued.update({name: value}))
    matplotlib.rcParams["font.size"] = 14
    assert nb.setup("quick") == QUICK
    assert nb.setup("quick", seed=4) == QUICK.replace(seed=4)
    assert nb.setup(QUICK, seed=2).seed == 2
    assert matplotlib.rcParams["font.size"] == nb.RC_PARAMS["font.size"] != 14
    assert "scale_note" in glued and "quick" in glued["scale_note"].data.lower()
    glued.clear()
    nb.setup("quick", glue=False)
    assert glued == {}
    with pytest.raises(ValueError, match="unknown scale"):
        nb.setup("medium", glue=False)


def test_a_missing_figure_array_names_the_figure_and_what_there_is():
    arrays = nb.FigureArrays({"g1": np.zeros(3), "sigma2": np.ones(3)}, "Fig. 5")
    assert arrays["g1"].shape == (3,)
    with pytest.raises(KeyError, match=r"'front' is not in the Fig. 5 results .*'g1', 'sigma2'"):
        arrays["front"]
    with pytest.raises(ValueError, match="Fig. 7"):
        nb.figure_arrays(7, QUICK)


def test_column_is_in_episode_order_and_names_what_is_missing():
    df = pd.DataFrame({"episode": [1, 0, 1, 0], "method": ["bbo", "bbo", "ours", "ours"],
                       "emd": [3.0, 1.0, 4.0, 2.0]})
    assert nb.column(df, "emd", "bbo").tolist() == [1.0, 3.0]
    assert nb.column(df, "emd", "ours").dtype == np.float64
    with pytest.raises(KeyError, match="no column 'mse'"):
        nb.column(df, "mse", "bbo")
    with pytest.raises(KeyError, match="no rows of method 'gradient'"):
        nb.column(df, "emd", "gradient")
