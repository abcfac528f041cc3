"""What every page of the book does first, in one place (the notebooks' shared preamble).

    from cablerepro import notebook as nb

    SCALE = nb.setup(scale)                      # the scale, plot style, the "scale_note" glue
    arrays, meta = nb.figure_arrays(3, SCALE)    # the data behind the paper's Fig. 3, 4 or 5
    df, images, joints = nb.evaluation(SCALE)    # the robot experiment (section V-D)
    x = nb.column(df, "emd_target_robot", "ours")

`scale` is the notebook's papermill parameter ("quick" or "full").  The figures are numbered
as in the paper's source (book/specification.md, section Figures).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .config import Scale, get_scale

#: Plot style of every page.
RC_PARAMS = {"figure.dpi": 110, "font.size": 9}
#: One colour per method of Table I, the same on every page.
METHOD_COLOURS = {"gradient": "tab:red", "gradient_dt": "tab:orange", "bbo": "tab:blue",
                  "ours": "tab:green"}


def _figure_artifacts() -> dict[int, Callable[[Scale], Path]]:
    from . import pipeline

    return {3: pipeline.fig4, 4: pipeline.fig5, 5: pipeline.fig6}


def setup(scale: str | Scale, seed: int | None = None, *, glue: bool = True) -> Scale:
    """The page's Scale (from its papermill parameter), the book's plot style, and the
    "scale_note" glued for the page's prose (`glue=False` outside a book build)."""
    import matplotlib.pyplot as plt

    from . import verdicts

    if isinstance(scale, Scale):
        scale_obj = scale if seed is None else scale.replace(seed=seed)
    else:
        scale_obj = get_scale(scale, seed)
    plt.rcParams.update(RC_PARAMS)
    if glue:
        from IPython.display import Markdown
        from myst_nb import glue as _glue

        _glue("scale_note", Markdown(verdicts.scale_note(scale_obj)), display=False)
    return scale_obj


class FigureArrays(dict):
    """The arrays of a figure's artifact; a missing name is a KeyError that says which figure
    and which names there are (instead of per-notebook fallbacks)."""

    def __init__(self, arrays: Mapping[str, np.ndarray], figure: str):
        super().__init__(arrays)
        self.figure = figure

    def __missing__(self, name: str) -> np.ndarray:
        raise KeyError(f"{name!r} is not in the {self.figure} results (they hold {sorted(self)})")


def figure_arrays(number: int, scale: Scale) -> tuple[FigureArrays, dict]:
    """(arrays, meta) of the paper's Fig. `number` (3, 4 or 5), computed if missing."""
    from . import pipeline

    artifacts = _figure_artifacts()
    if number not in artifacts:
        raise ValueError(f"no figure artifact for Fig. {number}; there are Figs. {sorted(artifacts)}")
    arrays, meta = pipeline.load_npz(artifacts[number](scale))
    return FigureArrays(arrays, f"Fig. {number}"), meta


def evaluation(scale: Scale) -> tuple[Any, dict, dict]:
    """(rows, images, joints) of the robot experiment of section V-D for `scale`, computed if
    missing (`experiment.load_evaluation`)."""
    from . import pipeline
    from .experiment import load_evaluation

    return load_evaluation(pipeline.evaluation(scale))


def column(df: Any, name: str, method: str) -> np.ndarray:
    """Column `name` of method `method`'s rows, in episode order, as float64."""
    if name not in df.columns:
        raise KeyError(f"no column {name!r} in the evaluation (it has {sorted(df.columns)})")
    rows = df[df["method"] == method]
    if rows.empty:
        raise KeyError(f"no rows of method {method!r} (there are {sorted(set(df['method']))})")
    return rows.sort_values("episode")[name].to_numpy(np.float64)
