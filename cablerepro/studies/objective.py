"""BBO and Ours with the W2^2 objective beside the same planners with the paper's MSE, with
the book's model and with the state-space model (`entries`;
book/specification.md, section Method or model).

With a sharp prediction, the pixel MSE to I_target is lowest for an image with no cable at
all (a cable beside the target counts twice), so a more accurate model can plan worse under
it.  W2^2 (the EMD the book evaluates with) charges a prediction by where its cable lies.
Each comparison pairs two runs on the same (training seed, episode) cells: a planner with
one model under both objectives, with two models under one objective (and the other model
under W2^2 against the book's model under the MSE, as Table I plans it), and under W2^2
Ours against BBO with the same model.

`entries` gives the planners of such a run (`pipeline.arch_evaluation` runs them,
resumable; `cablerepro reproduce` keeps the runs without making them); `pairs` and
`compare` make the verdicts from any runs (`notebook.objective_answer` gathers the book's),
so the tests can give them constructed rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .. import verdicts
from ..config import Scale

if TYPE_CHECKING:
    import pandas as pd

#: The other architecture whose runs are compared with the book's model.
OTHER_ARCH = "state"
COST = "emd_target_robot_w2"
#: The method of a run's rows, per planner: BBO or Ours with the learned model and
#: the W2^2 objective (`optimisers.model_ops.OBJECTIVES`).
METHODS = {"bbo": "bbo_w2", "ours": "ours_w2"}
#: The artifact kind of such a run (a folder of episodes, as an evaluation's).
KIND = "objective"


def suffix(planner: str) -> str:
    """The artifact suffix of `planner`'s runs ("" for BBO); a ValueError naming the planners."""
    if planner not in METHODS:
        raise ValueError(f"unknown planner {planner!r} for the W2^2 objective; choose one of "
                         f"{tuple(METHODS)}")
    return "" if planner == "bbo" else f"-{planner}"


def entries(scale: Scale, planner: str = "bbo") -> list:
    """Table I's BBO (or Ours, `planner`) with the EMD the book evaluates with (W2^2 in mm^2
    against I_target; `model_ops.NO_CABLE_COST` for a predicted image with no cable) as its
    objective in place of the paper's pixel MSE (Ours: g1 the mean W2^2 of its m samples),
    with the scale's budget and the main run's seeds of that planner (rows
    `METHODS[planner]`): what `pipeline.arch_evaluation(..., methods=entries(...), kind=KIND,
    suffix=suffix(planner))` plans on the first `seed_episodes` episodes (`cablerepro
    evaluate --objective w2`)."""
    from ..episodes import PLAN_STREAMS, Entry
    from ..optimisers.planners import get_planner

    suffix(planner)
    if planner == "bbo":
        plan = get_planner("bbo", scale, n_trials=scale.n_trials, objective="w2")
    else:
        plan = get_planner("ours", scale, n_trials=scale.n_trials, m_samples=scale.m_samples,
                           sigma2_range=scale.sigma2_robot, objective="w2")
    return [Entry(METHODS[planner], plan, PLAN_STREAMS[planner])]


#: The planners compared, and their names in the rows' labels.
PLANNERS = {"bbo": "BBO", "ours": "Ours"}


@dataclass(frozen=True)
class Run:
    """One planner's rows of one run: `label` names the model and how the planners used it
    ("paper, mirror-averaged"), `objective` is "MSE" or "W2²", `planner` "bbo" or "ours"."""

    label: str
    objective: str
    rows: pd.DataFrame
    planner: str = "bbo"

    @property
    def name(self) -> str:
        return f"{PLANNERS[self.planner]}, {self.label}, {self.objective}"


@dataclass
class Answer:
    """The comparisons (`table`: one row each, `shown()` as a page shows it), a sentence per
    comparison, the mean plan time of each W2^2 run (s), the episodes and the oracle's
    median on them, and the runs each row compares (`pairs`)."""

    table: pd.DataFrame
    sentences: list[str] = field(default_factory=list)
    plan_s: dict[str, float] = field(default_factory=dict)
    episodes: list[int] = field(default_factory=list)
    oracle_median: float = float("nan")
    pairs: list[tuple[Run, Run]] = field(default_factory=list)  # (this run, against) per row

    def shown(self) -> pd.DataFrame:
        """`table` as a page shows it (the medians as numbers left out)."""
        return self.table.drop(columns=["this", "base"])

    @property
    def found(self) -> bool:
        return bool(self.sentences)

    def headline(self) -> str:
        """One paragraph: each other model under W2^2 against the book's model as Table I
        plans it (its planner under the MSE), and under W2^2 Ours against BBO."""
        if not self.found:
            return self.note()
        keep = [i for i, (run, base) in enumerate(self.pairs)
                if (run.planner == base.planner and run.label != base.label
                    and (run.objective, base.objective) == ("W2²", "MSE"))
                or (run.planner, base.planner) == ("ours", "bbo")]
        if not keep:
            return self.note()
        cells = ", ".join(sorted({str(int(self.table["cells"][i])) for i in keep}))
        return (f"On {cells} paired (seed, episode) cells:\n\n"
                + "\n".join(f"- {self.sentences[i]}." for i in keep))

    def note(self) -> str:
        """Every comparison as a list of sentences, and the oracle's median."""
        if not self.found:
            return ("No planner has been run with the W2² objective at this scale (the "
                    "Table I page, continued, says how).")
        cells = ", ".join(sorted({str(int(c)) for c in self.table["cells"]}))
        oracle = ("" if not np.isfinite(self.oracle_median) else
                  f"\n\nThe oracle's median on the same episodes is {self.oracle_median:,.0f} mm².")
        return (f"On {cells} paired (seed, episode) cells:\n\n"
                + "\n".join(f"- {s}." for s in self.sentences) + oracle)


def label(arch: str, mirror_average) -> str:
    from ..models import mirror_label

    return f"{arch}, {mirror_label(mirror_average or None)}"


def planner_rows(rows: pd.DataFrame, planner: str) -> pd.DataFrame:
    """`planner`'s rows, under the MSE (its Table I name) or W2^2 (`METHODS`)."""
    return rows[rows["method"].isin([planner, METHODS[planner]])]


def pairs(found: list[Run], book: str) -> list[tuple[Run, Run]]:
    """(this run, against) for the comparisons, per planner: every other model under the
    MSE against the book's (label `book`) under the MSE; each model under W2^2 against itself
    under the MSE; every other model under W2^2 against the book's under W2^2 and under the
    MSE.  Then, for each model with both planners under W2^2, Ours against BBO."""
    by = {(r.planner, r.label, r.objective): r for r in found}
    out = []
    for p in PLANNERS:
        mine = [r for r in found if r.planner == p]
        out += [(r, by[(p, book, "MSE")]) for r in mine
                if r.objective == "MSE" and r.label != book and (p, book, "MSE") in by]
        out += [(r, by[(p, r.label, "MSE")]) for r in mine
                if r.objective == "W2²" and (p, r.label, "MSE") in by]
        for r in mine:
            if r.objective == "W2²" and r.label != book:
                out += [(r, by[(p, book, o)]) for o in ("W2²", "MSE") if (p, book, o) in by]
    out += [(r, by[("bbo", r.label, "W2²")]) for r in found
            if r.planner == "ours" and r.objective == "W2²" and ("bbo", r.label, "W2²") in by]
    return out


def compare(pairs_: list[tuple[Run, Run]], *, n_boot: int = 2000, seed: int = 0) -> Answer:
    """The paired verdict "this run lands closer than the other" per pair
    (`verdicts.model_comparison` on the cells both have; no cable in view counts as a miss),
    with each side's count of outcomes with no cable in view."""
    import pandas as pd

    table, sentences = [], []
    for run, base in pairs_:  # one method name for both sides, which may be two planners
        a = run.rows.assign(model=run.name, method="bbo")
        b = base.rows.assign(model=base.name, method="bbo")
        cells = a.set_index(["model_seed", "episode"]).index.intersection(
            b.set_index(["model_seed", "episode"]).index)
        a = a[a.set_index(["model_seed", "episode"]).index.isin(cells)]
        b = b[b.set_index(["model_seed", "episode"]).index.isin(cells)]
        r = verdicts.model_comparison(pd.concat([b, a], ignore_index=True), run.name,
                                      base=base.name, n_boot=n_boot, seed=seed).iloc[0]
        empty = (int(a[COST].isna().sum()), int(b[COST].isna().sum()))
        table.append({"run": run.name, "against": base.name, "cells": int(r["n_cells"]),
                      "median W2² (mm²), this / against": f"{r['other']:,.0f} / {r['base']:,.0f}",
                      "difference, 95 % interval (mm²)": f"{r['lo']:,.0f} to {r['hi']:,.0f}",
                      "verdict": r["verdict"],
                      "no cable in view, this / against": f"{empty[0]} / {empty[1]}",
                      "this": r["other"], "base": r["base"]})
        sentences.append(f"“{run.name}” against “{base.name}”: **{r['verdict']}** "
                         f"(median W2² {r['other']:,.0f} against {r['base']:,.0f} mm²; "
                         f"outcomes with no cable in view {empty[0]} against {empty[1]})")
    plan_s = {run.name: float(run.rows["plan_s"].mean()) for run, _ in pairs_
              if run.objective == "W2²"}
    return Answer(pd.DataFrame(table), sentences, plan_s, pairs=list(pairs_))
