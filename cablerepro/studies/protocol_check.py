"""What the paired design buys: the robot experiment under the paper's protocol beside the
paired run, on the simulator and on as many episodes (book/specification.md, Protocols).

Under the paired protocol every method is executed from the same restored state, so the
episode-to-episode spread of the targets cancels in a difference; under the paper's
protocol (each method its own six random steps, `protocols.paper_episode`) it does not, and
the verdicts use the independent form.  `comparison` sets the two side by side for the
comparisons of Table I and the floor a method must beat: each difference with its interval,
the interval's width and the smallest difference that design detects."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .. import stats, verdicts
from .method_or_model import detectable

if TYPE_CHECKING:
    import pandas as pd

#: (A, B): Table I's claim on the robot (Ours against BBO) and each planner against going
#: back to the target's joints.
COMPARISONS = (("ours", "bbo"), ("ours", "target_joints"), ("bbo", "target_joints"))
PAIR = "target_robot"


def paired_rows(df, n_episodes: int, model_seed: int) -> pd.DataFrame:
    """The rows of a paired evaluation that the paper's protocol has beside it: the first
    `n_episodes` episodes, the planners of the model trained with `model_seed` and the
    floors."""
    keep = (df["episode"] < n_episodes) & (
        (df["model"] == "none") | ((df["model"] == "main") & (df["model_seed"] == model_seed)))
    return df[keep]


def _one(df, a: str, b: str, stat: str, width_px: float, paired: bool, n_boot: int,
         seed: int, level: float) -> verdicts.Verdict:
    vals, seeds, _ = stats.evaluation_cells(df, PAIR, "w2", [a, b], "main")
    return verdicts.compare_cells(
        vals[a], vals[b], seeds, stat, verdicts.stat_direction(stat), width_px=width_px,
        cost="w2", n_boot=n_boot, seed=seed, level=level, paired=paired,
        claim=f"{verdicts.METHOD_LABELS[a]} vs {verdicts.METHOD_LABELS[b]}: "
              f"{verdicts.STAT_LABELS[stat]}",
        a_label=verdicts.METHOD_LABELS[a], b_label=verdicts.METHOD_LABELS[b])


def comparison(paired_df, paper_df, width_px: float, *, model_seed: int = 0,
               n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> pd.DataFrame:
    """One row per (comparison, statistic, design) on Target-Robot (W2² at `width_px`):
    the difference A - B, its interval, the interval's width, the smallest detectable
    difference (`method_or_model.detectable`) and the verdict.  `paper_df`: a run of the
    paper's protocol (`verdicts.is_paired` false); `paired_df`: the paired evaluation, cut
    to as many episodes (`paired_rows`)."""
    import pandas as pd

    if verdicts.is_paired(paper_df):
        raise ValueError("paper_df holds a paired run: pass a run of the paper's protocol "
                         "(evaluate(..., protocol='paper'))")
    if not verdicts.is_paired(paired_df):
        raise ValueError("paired_df holds a run of the paper's protocol, not a paired one")
    n = int(paper_df["episode"].nunique())
    paired_df = paired_rows(paired_df, n, model_seed)
    rows = []
    for a, b in COMPARISONS:
        for stat in verdicts.STATS:
            for design, df, is_paired in (("paired", paired_df, True),
                                          ("paper's protocol", paper_df, False)):
                v = _one(df, a, b, stat, width_px, is_paired, n_boot, seed, level)
                rows.append({"comparison": f"{v.a_label} vs {v.b_label}",
                             "statistic": verdicts.STAT_LABELS[stat], "design": design,
                             "episodes": n, "difference": v.difference, "lo": v.lo, "hi": v.hi,
                             "width": v.hi - v.lo, "detectable": detectable(v),
                             "verdict": v.verdict})
    return pd.DataFrame(rows)


def width_ratios(table) -> pd.DataFrame:
    """Per (comparison, statistic): how many times wider the paper's protocol's interval is
    than the paired one's, and the episodes per method it would need for the paired width
    (the width shrinks as one over the root of the episodes)."""
    import pandas as pd

    out = []
    for (comp, stat), g in table.groupby(["comparison", "statistic"], sort=False):
        w = g.set_index("design")["width"]
        ratio = float(w["paper's protocol"] / w["paired"]) if w["paired"] > 0 else float("nan")
        n = int(g["episodes"].iloc[0])
        out.append({"comparison": comp, "statistic": stat, "width ratio": ratio,
                    "episodes for the paired width": float(np.ceil(n * ratio ** 2))
                    if np.isfinite(ratio) else float("nan")})
    return pd.DataFrame(out)
