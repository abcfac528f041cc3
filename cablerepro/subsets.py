"""Which numbers of the robot experiment are Table I's, and where a page shows others.

Table I is computed on every planner row of the robot experiment (every training seed of the
forward model, each on its episodes) with the floors and the oracle: the canonical rows.
Pages also quote parts of it (one training seed, the first episodes of a study), and such a
number must be labelled where it appears (`notebook.subset_label`).  This module lists the
parts a page may quote (`subsets`), the Table I quantities of any rows (`quantities`: per EMD
pair and method the mean, the median and the shares within the paper's thresholds), and the
numbers a page glues that belong to a part and not to Table I (`unlabelled_numbers`)."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from . import pages, stats, units
from .config import Scale
from .optimisers.references import REFERENCE_METHODS
from .paper import TABLE1_METHODS, TABLE1_PAIRS

#: The words every label of a part carries (`notebook.subset_label`, the method-or-model
#: answer).
LABEL = "not Table I's numbers"
#: Two glued numbers are the same quantity when they agree to this relative tolerance.
RTOL = 1e-9


def subsets(df: Any, scale: Scale) -> dict[str, Any]:
    """The parts of the robot experiment `df` (`pipeline.evaluation_frame`) a page may quote:
    each training seed alone, and the first episodes of each study that plans on fewer than
    all of them (`scale.sim_episodes`, `protocol_episodes`, `seed_episodes`), at the scale's
    own seed and at every seed; {name: rows}, each with the floors of its episodes."""
    planners = df[df.model != "none"]
    seeds = sorted(int(s) for s in planners.model_seed.unique())
    n_all = int(planners.episode.nunique())
    out: dict[str, Any] = {}
    if len(seeds) > 1:
        for s in seeds:
            out[f"training seed {s}"] = _with_floors(df, planners[planners.model_seed == s])
    for n in sorted({scale.sim_episodes, scale.protocol_episodes, scale.seed_episodes}):
        if not 0 < n < n_all:
            continue
        first = sorted(planners.episode.unique())[:n]
        part = planners[planners.episode.isin(first)]
        out[f"first {n} episodes"] = _with_floors(df, part)
        own = part[part.model_seed == scale.seed]
        if len(seeds) > 1 and len(own):
            out[f"first {n} episodes, training seed {scale.seed}"] = _with_floors(df, own)
    return out


def _with_floors(df: Any, planners: Any) -> Any:
    import pandas as pd

    floors = df[(df.model == "none") & df.episode.isin(planners.episode.unique())]
    return pd.concat([planners, floors], ignore_index=True)


def quantities(rows: Any, fit: units.UnitFit) -> dict[tuple[str, str, str], float]:
    """Table I's quantities of `rows` under W2² at the fitted unit `fit`: per EMD pair and
    method (the planners, and on Target-Robot the floors and the oracle), over all its rows,
    the mean of the finite EMDs in mm² and in the paper's unit, the median in mm² (NaN, no
    cable in an image, as a miss and, separately, left out) and the share (%) within each of
    the paper's thresholds; {(pair, method, statistic): value}."""
    if fit.cost != "w2":
        raise ValueError(f"the quantities are W2²'s; got a {fit.cost} fit")
    out: dict[tuple[str, str, str], float] = {}
    thresholds = fit.thresholds()
    for a, b in TABLE1_PAIRS:
        pair = f"{a}_{b}"
        column = stats.emd_column(pair, "w2")
        methods = list(TABLE1_METHODS) + (list(REFERENCE_METHODS) if pair == "target_robot" else [])
        for m in methods:
            x = rows.loc[rows.method == m, column].to_numpy(np.float64)
            if not x.size:
                continue
            finite = x[np.isfinite(x)]
            if finite.size:
                mean = float(finite.mean())
                out[(pair, m, "mean")] = mean
                out[(pair, m, "mean, paper unit")] = float(fit.to_paper(mean))
                out[(pair, m, "median of the finite")] = float(np.median(finite))
            out[(pair, m, "median")] = float(np.median(np.nan_to_num(x, nan=np.inf)))
            for t, mm in thresholds.items():
                out[(pair, m, f"share within {t:g}")] = float(stats.within(mm)(x))
    return out


def distinctive(value: float) -> bool:
    """Whether `value` could only come from the rows it was computed on: finite and not a
    multiple of one half (a share of a few episodes, a count)."""
    return math.isfinite(value) and abs(2 * value - round(2 * value)) > 1e-6


def glued_numbers(nb: Any) -> dict[str, float]:
    """The numbers an executed notebook glues (`myst_nb.glue` of a number): {name: value}."""
    out = {}
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        for o in cell.get("outputs", []):
            name = o.get("metadata", {}).get("scrapbook", {}).get("name")
            data = o.get("data", {})
            if not name or any(k.endswith("text/markdown") for k in data):
                continue
            text = data.get("application/papermill.record/text/plain")
            text = "".join(text) if isinstance(text, list) else text
            if text is not None and re.fullmatch(r"-?(\d+\.?\d*(e[-+]?\d+)?|inf|nan)", text.strip()):
                out[name] = float(text)
    return out


def unlabelled_numbers(nb: Any, canonical: Mapping[tuple, float],
                       parts: Mapping[str, Mapping[tuple, float]]) -> list[str]:
    """The numbers the executed page `nb` glues that are a part's Table I quantity (`parts`:
    {name: quantities}) and no quantity of Table I itself (`canonical`), when the page says
    nowhere that it quotes a part (`LABEL`): one line per number, naming its quantity."""
    if LABEL in pages.page_text(nb):
        return []
    found = []
    table1 = [v for v in canonical.values() if math.isfinite(v)]
    for name, value in glued_numbers(nb).items():
        if not distinctive(value) or _close(value, table1):
            continue
        for part, qs in parts.items():
            hits = [k for k, v in qs.items() if distinctive(v) and _close(value, [v])]
            if hits:
                pair, method, stat = hits[0]
                found.append(f"{name} = {value:g}: {stat} of {method} ({pair}) over the {part}")
                break
    return found


def _close(value: float, others: Iterable[float]) -> bool:
    return any(math.isclose(value, o, rel_tol=RTOL, abs_tol=1e-12) for o in others)
