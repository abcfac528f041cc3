"""Table I's verdicts: our Table I at a unit (`table1_ours`, `table1_side_by_side`), the
claims of section V-D decided at the fitted unit and over the declared range of units
(`table1_verdicts`, `claim_verdicts`), each method's place between the random floor and the
oracle (`unit_free_scores`) and Table I with another forward model (`model_comparison`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .. import stats, units
from ..emd import COSTS
from ..optimisers.references import REFERENCE_METHODS
from ..paper import (
    TABLE1_METHODS,
    TABLE1_PAIR_LABELS,
    TABLE1_PAIRS,
    TABLE1_THRESHOLDS,
    paper_table1_rows,
    table1_value,
)
from . import (
    DEFAULT_REL_EFFECT,
    DOES_NOT,
    HOLDS,
    METHOD_LABELS,
    PARTLY,
    Verdict,
    combine,
    compare,
    default_effect,
    make_verdict,
    shown,
)

if TYPE_CHECKING:
    import pandas as pd

#: An EMD that could not be computed (an image without cable) counts as a miss at every
#: threshold; it is left out of the mean, and the count is reported.
MISS = 1e300


def as_misses(x) -> np.ndarray:
    """EMD values with NaN replaced by `MISS` (for success rates and CDFs)."""
    a = np.asarray(x, np.float64)
    return np.where(np.isfinite(a), a, MISS)


def _unit(df, cost: str, width_px: float | None, fit=None, n_boot: int = 1000,
          seed: int = 0, model: str = "main") -> tuple[float, object]:
    if width_px is not None:
        units.mm_per_px(width_px)
        return float(width_px), fit
    if fit is None:
        fit = units.fit_paper_unit(df, cost, n_boot=n_boot, seed=seed, model=model)
    if fit.cost != cost:
        raise ValueError(f"the unit fit is for cost {fit.cost!r}, not {cost!r}")
    return fit.width_px, fit


def stat_of(stat: str, x: np.ndarray, w: np.ndarray, width_px: float, cost: str) -> np.ndarray:
    """Statistic `stat` ('emd_mean', 'median', 'w<t>') of x under each row of weights w."""
    if stat == "emd_mean":
        return stats.weighted_mean(x, w)
    if stat == "median":
        return stats.weighted_median(x, w)
    if stat.startswith("w") and stat[1:].replace(".", "").isdigit():
        t = units.threshold_mm(float(stat[1:]), width_px, cost)
        return stats.weighted_share(x, w, [t])[:, 0]
    raise ValueError(f"unknown statistic {stat!r} (emd_mean, median, w125, w175, ...)")


def table1_ours(df, cost: str = "w2", width_px: float | None = None, n_boot: int = 1000,
                seed: int = 0, model: str = "main", fit=None, floors: bool = True) -> list[dict]:
    """Our Table I: per pair and method the EMD mean +- std (finite values, pooled over model
    seeds) in mm^2 ('w2') or mm ('w1') and in the paper's unit at width `width_px` (default:
    the width fitted to the paper, `units.fit_paper_unit`), and the shares within the paper's
    thresholds at that unit, as mean +- std of a two-level bootstrap (model seeds, then
    episodes), with the spread over model seeds beside it.  `floors`: add the floors and the
    oracle on Target-Robot."""
    width, _ = _unit(df, cost, width_px, fit, n_boot, seed, model)
    rows = []
    present = set(df["method"].unique())
    for a, b in TABLE1_PAIRS:
        pair = f"{a}_{b}"
        ms = list(TABLE1_METHODS)
        if floors and pair == "target_robot":
            ms += [m for m in REFERENCE_METHODS if m in present]
        vals, seeds, _ = stats.evaluation_cells(df, pair, cost, ms, model)
        counts = stats.hierarchical_counts(seeds, n_boot, seed)
        useeds = np.unique(seeds)
        for m in ms:
            x = vals[m]
            fin = x[np.isfinite(x)]
            mean, std = stats.mean_std(fin) if fin.size else (float("nan"), float("nan"))
            row = {"pair": TABLE1_PAIR_LABELS[(a, b)], "method": METHOD_LABELS[m],
                   "cost": cost, "unit": units.COST_UNIT[cost], "width_px": width,
                   "emd_mean": mean, "emd_std": std,
                   "emd_mean_paper_unit": float(units.mm_to_paper(mean, width, cost)),
                   "emd_std_paper_unit": float(units.mm_to_paper(std, width, cost)),
                   "n": int(x.size), "n_missing": int(x.size - fin.size),
                   "n_seeds": int(useeds.size)}
            for t in TABLE1_THRESHOLDS:
                key = f"w{t:g}"
                boot = stat_of(key, x, counts, width, cost)
                per_seed = [float(stat_of(key, x, (seeds == s)[None].astype(float), width, cost)[0])
                            for s in useeds]
                row[f"{key}_mean"] = float(np.mean(boot))
                row[f"{key}_std"] = float(np.std(boot, ddof=1)) if n_boot > 1 else 0.0
                row[f"{key}_seed_sd"] = (float(np.std(per_seed, ddof=1)) if len(per_seed) > 1
                                         else float("nan"))
            rows.append(row)
    return rows


def table1_side_by_side(df, cost: str = "w2", width_px: float | None = None, n_boot: int = 1000,
                        seed: int = 0, model: str = "main", fit=None, floors: bool = True) -> pd.DataFrame:
    """Table I in full, the paper's numbers beside ours (EMD in the paper's unit at the given
    or fitted width), as a pandas DataFrame of strings; the floors and the oracle follow on
    Target-Robot, with no paper value."""
    import pandas as pd

    paper_rows = {(r["pair"], r["method"]): r for r in paper_table1_rows()}
    ours = table1_ours(df, cost, width_px, n_boot, seed, model, fit, floors)
    out = []
    for o in ours:
        p = paper_rows.get((o["pair"], o["method"]))

        def cell(mean, std, fmt=".1f"):
            return f"{mean:{fmt}} ± {std:{fmt}}"

        out.append({
            ("", "EMD b/w"): o["pair"], ("", "method"): o["method"],
            ("EMD mean ± std", "paper"): cell(p["emd_mean"], p["emd_std"]) if p else "",
            ("EMD mean ± std", "ours"): cell(o["emd_mean_paper_unit"], o["emd_std_paper_unit"]),
            ("w/n 125 (%)", "paper"): cell(p["w125_mean"], p["w125_std"]) if p else "",
            ("w/n 125 (%)", "ours"): cell(o["w125_mean"], o["w125_std"]),
            ("w/n 175 (%)", "paper"): cell(p["w175_mean"], p["w175_std"]) if p else "",
            ("w/n 175 (%)", "ours"): cell(o["w175_mean"], o["w175_std"]),
        })
    frame = pd.DataFrame(out)
    frame.columns = pd.MultiIndex.from_tuples(frame.columns)
    return frame


# --------------------------------------------------------------------------- Table I claims

STAT_LABELS = {"emd_mean": "mean EMD", "median": "median EMD", "w125": "share within 125",
               "w175": "share within 175"}
STATS = ("emd_mean", "w125", "w175")

#: The claims of section V-D about Table I, each decided on the comparison the paper makes:
#: (name, sentence, [(pair, stat, A, B), ...]); the claimed direction of a part: A better
#: than B (a smaller mean EMD, a larger share), the order of Table I.
TABLE1_CLAIMS = (
    ("gradient_local_minima",
     "With gradient-based methods the Target-Inferred EMD is much larger than with the other "
     "two (gradient descent falls into local minima)",
     [("target_inferred", "emd_mean", "bbo", "gradient"),
      ("target_inferred", "emd_mean", "ours", "gradient")]),
    ("ours_predicts_better",
     "Between Robot-Inferred, Ours has a smaller mean EMD and larger shares within 125 and "
     "175 than BBO",
     [("robot_inferred", s, "ours", "bbo") for s in STATS]),
    ("ours_best_on_robot",
     "When the robot performs the motion (Target-Robot), Ours performs better than BBO (the "
     "deterministic approach)",
     [("target_robot", s, "ours", "bbo") for s in STATS]),
)
CLAIM_TITLES = {"gradient_local_minima": "Gradient's Target-Inferred EMD much larger",
                "ours_predicts_better": "Ours predicts better (Robot-Inferred, vs BBO)",
                "ours_best_on_robot": "Ours best on the robot (Target-Robot, vs BBO)"}


def stat_direction(stat: str) -> str:
    """A better: a smaller EMD ('less') or a larger share ('greater')."""
    return "less" if stat in ("emd_mean", "median") else "greater"


def paper_effect(pair: str, stat: str, a: str, b: str, ours_b: float) -> float:
    """The claimed effect of a Table I part in our numbers: a share's difference in points as
    printed; a mean's relative difference |paper_a / paper_b - 1| times our B."""
    if stat == "emd_mean":
        pa, pb = (table1_value(pair, m, "emd_mean") for m in (a, b))
        return abs(pa / pb - 1.0) * abs(ours_b) if np.isfinite(ours_b) else 0.0
    return abs(table1_value(pair, a, f"{stat}_mean") - table1_value(pair, b, f"{stat}_mean"))


def part_label(pair: str, stat: str, a: str, b: str) -> str:
    d = stat_direction(stat)
    return (f"{pair.replace('_', '-')}: {STAT_LABELS[stat]} of {METHOD_LABELS[a]} "
            f"{'>' if d == 'greater' else '<'} {METHOD_LABELS[b]}")


#: Added to the bootstrap seed of B's resamples in an unpaired comparison.
UNPAIRED_SEED = 7919


def main_seed_counts(seeds, n_boot: int, seed: int) -> np.ndarray:
    """Bootstrap counts (n_boot, N) over the episodes of the seed with most cells only (the
    others weigh 0): the episode spread of one model."""
    seeds = np.asarray(seeds)
    useeds, n_per = np.unique(seeds, return_counts=True)
    cells = np.flatnonzero(seeds == useeds[np.argmax(n_per)])
    full = np.zeros((n_boot, seeds.size))
    full[:, cells] = stats.hierarchical_counts(np.zeros(cells.size), n_boot, seed)
    return full


def compare_cells(xa, xb, seeds, stat: str, direction: str, *, width_px: float = 640.0,
                  cost: str = "w2", counts=None, n_boot: int = 2000, seed: int = 0,
                  level: float = 0.95, effect: float | None = None, claim: str = "",
                  a_label: str = "A", b_label: str = "B", episode_counts=None,
                  paired: bool = True, counts_b=None, episode_counts_b=None) -> Verdict:
    """Compare A and B measured on (model seed, episode) cells: `stat` 'emd_mean', 'median'
    or 'w<t>' (share within paper threshold t at `width_px`, `cost`).  The interval is a
    two-level bootstrap (seeds, then episodes within seed; `counts` from
    `stats.hierarchical_counts(seeds, ...)` to share resamples between calls); the seed spread
    is the std over seeds of the per-seed difference, the episode spread that of an episode
    bootstrap on the seed with most cells.  `effect` default: 10 % of B's statistic.

    `paired`: A and B were measured on the same episodes (the paired protocol), so one
    resample serves both; unpaired (the paper's protocol: each method its own episodes),
    B is resampled independently of A (`counts_b`, `episode_counts_b`; drawn here when not
    given), the independent form of the comparison."""
    xa, xb = np.asarray(xa, np.float64), np.asarray(xb, np.float64)
    seeds = np.asarray(seeds)
    if not (xa.shape == xb.shape == seeds.shape) or xa.ndim != 1:
        raise ValueError("xa, xb and seeds must be 1-D arrays of the same length")
    if counts is None:
        counts = stats.hierarchical_counts(seeds, n_boot, seed)
    if paired:
        counts_b = counts
    elif counts_b is None:
        counts_b = stats.hierarchical_counts(seeds, counts.shape[0], seed + UNPAIRED_SEED)
    ones = np.ones((1, xa.size))
    sa = float(stat_of(stat, xa, ones, width_px, cost)[0])
    sb = float(stat_of(stat, xb, ones, width_px, cost)[0])
    with np.errstate(invalid="ignore"):
        boot = stat_of(stat, xa, counts, width_px, cost) - stat_of(stat, xb, counts_b, width_px, cost)
    lo, hi = stats.interval(boot, level)
    useeds = np.unique(seeds)
    per_seed = []
    for s in useeds:
        w = (seeds == s)[None].astype(np.float64)
        per_seed.append(float(stat_of(stat, xa, w, width_px, cost)[0]
                              - stat_of(stat, xb, w, width_px, cost)[0]))
    if episode_counts is None:
        episode_counts = main_seed_counts(seeds, counts.shape[0], seed + 1)
    if paired:
        episode_counts_b = episode_counts
    elif episode_counts_b is None:
        episode_counts_b = main_seed_counts(seeds, counts.shape[0], seed + 1 + UNPAIRED_SEED)
    with np.errstate(invalid="ignore"):
        eboot = (stat_of(stat, xa, episode_counts, width_px, cost)
                 - stat_of(stat, xb, episode_counts_b, width_px, cost))
    eff = default_effect(sb, effect, DEFAULT_REL_EFFECT)
    return make_verdict(claim, direction, sa, sb, lo, hi, level=level, n_boot=counts.shape[0],
                        effect=eff, a_label=a_label, b_label=b_label,
                        seed_sd=float(np.std(per_seed, ddof=1)) if len(per_seed) > 1
                        else float("nan"),
                        boot_sd=stats.boot_sd(eboot), n_seeds=int(useeds.size))


def is_paired(df) -> bool:
    """Whether an evaluation's rows were measured under the paired protocol (every method on
    the same episode); rows of the paper's protocol carry each method's own `draw`."""
    return "draw" not in df.columns or bool(df["draw"].isna().all())


def _claim_parts(df, parts, cost: str, width_px: float, n_boot: int, seed: int, level: float,
                 model: str, cache: dict) -> list[Verdict]:
    out = []
    paired = is_paired(df)
    for pair, stat, a, b in parts:
        key = (pair, a, b)
        if key not in cache:
            vals, seeds, _ = stats.evaluation_cells(df, pair, cost, [a, b], model)
            cache[key] = (vals, seeds, stats.hierarchical_counts(seeds, n_boot, seed),
                          main_seed_counts(seeds, n_boot, seed + 1))
            if not paired:
                cache[key] += (stats.hierarchical_counts(seeds, n_boot, seed + UNPAIRED_SEED),
                               main_seed_counts(seeds, n_boot, seed + 1 + UNPAIRED_SEED))
        vals, seeds, counts, ep_counts, *unpaired = cache[key]
        ones = np.ones((1, seeds.size))
        ours_b = float(stat_of(stat, vals[b], ones, width_px, cost)[0])
        out.append(compare_cells(vals[a], vals[b], seeds, stat, stat_direction(stat),
                                 width_px=width_px, cost=cost, counts=counts, seed=seed,
                                 level=level, effect=paper_effect(pair, stat, a, b, ours_b),
                                 claim=part_label(pair, stat, a, b),
                                 a_label=METHOD_LABELS[a], b_label=METHOD_LABELS[b],
                                 episode_counts=ep_counts, paired=paired,
                                 counts_b=unpaired[0] if unpaired else None,
                                 episode_counts_b=unpaired[1] if unpaired else None))
    return out


def table1_verdicts(df, cost: str = "w2", width_px: float | None = None, n_boot: int = 2000,
                    seed: int = 0, level: float = 0.95, model: str = "main",
                    fit=None) -> dict[str, dict]:
    """Every claim of `TABLE1_CLAIMS` judged at one unit (default: W2^2 at the fitted width):
    name -> {"claim", "parts": [Verdict], "verdict"}.  For the verdict over the declared range
    of units, see `claim_verdicts`."""
    width, _ = _unit(df, cost, width_px, fit, n_boot, seed, model)
    cache: dict = {}
    out = {}
    for name, sentence, parts in TABLE1_CLAIMS:
        vs = _claim_parts(df, parts, cost, width, n_boot, seed, level, model, cache)
        out[name] = {"claim": sentence, "parts": vs, "verdict": combine(vs)}
    return out


@dataclass(frozen=True)
class ClaimVerdict:
    """A Table I claim decided at the fitted unit and over the declared range of units."""

    name: str
    claim: str
    verdict: str  # over every unit tried (both costs, the fitted width and the range)
    at_fitted: dict  # cost -> verdict at the fitted width
    units_holding: tuple  # (cost, width_px) where it holds
    n_units: int
    n_units_partly: int  # units where some part holds, not all
    parts: list  # [Verdict] at the fitted width of the first cost
    grid: object = field(repr=False)  # pandas DataFrame, one row per (cost, width, part)

    @property
    def sentence(self) -> str:
        fitted = ", ".join(f"{units.COST_LABEL[c].split(' ')[0]} {v}"
                           for c, v in self.at_fitted.items())
        if self.verdict == HOLDS:
            body = f"it holds at every one of the {self.n_units} units tried"
        elif self.verdict == PARTLY:
            where = "; ".join(f"{units.COST_LABEL[c].split(' ')[0]} at {w:.0f} px"
                              for c, w in self.units_holding)
            body = (f"it holds at {len(self.units_holding)} of {self.n_units} units"
                    + (f" ({where})" if where else "")
                    + (f", in some of its parts at {self.n_units_partly} more"
                       if self.n_units_partly else ""))
        elif self.verdict == DOES_NOT:
            body = f"at none of the {self.n_units} units tried is it borne out"
        else:
            body = f"at none of the {self.n_units} units tried can the data tell"
        return f"{self.verdict}: {body}; at the fitted unit: {fitted}"


def claim_verdicts(df, fits: dict | None = None, widths: Sequence[float] = units.PAPER_WIDTHS,
                   costs: Sequence[str] = COSTS, n_boot: int = 2000, seed: int = 0,
                   level: float = 0.95, model: str = "main") -> dict[str, ClaimVerdict]:
    """Every claim of `TABLE1_CLAIMS` at the fitted width and at each width of `widths`, for
    each cost: it holds only if it holds at every unit, partly if at some, else by the rule
    (`combine`).  `fits`: {cost: UnitFit} (default: fitted here).  Intervals account for the
    model seeds (two-level bootstrap); each part reports seed and episode spreads."""
    import pandas as pd

    if fits is None:
        fits = {c: units.fit_paper_unit(df, c, n_boot=n_boot, seed=seed, model=model)
                for c in costs}
    out = {}
    for name, sentence, parts in TABLE1_CLAIMS:
        rows, unit_verdicts, holding, first_parts, at_fitted = [], [], [], None, {}
        for cost in costs:
            cache: dict = {}
            grid_w = [(fits[cost].width_px, True)] + [(float(w), False) for w in widths]
            mean_cache: dict = {}  # a mean does not depend on the width
            for width, is_fit in grid_w:
                pv = []
                for part in parts:
                    if part[1] == "emd_mean":
                        if part not in mean_cache:
                            mean_cache[part] = _claim_parts(df, [part], cost, width, n_boot,
                                                            seed, level, model, cache)[0]
                        pv.append(mean_cache[part])
                    else:
                        pv += _claim_parts(df, [part], cost, width, n_boot, seed, level, model,
                                           cache)
                uv = combine(pv)
                unit_verdicts.append(uv)
                if uv == HOLDS:
                    holding.append((cost, width))
                if is_fit:
                    at_fitted[cost] = uv
                    if first_parts is None:
                        first_parts = pv
                for v in pv:
                    rows.append({"cost": cost, "width_px": width, "fitted": is_fit,
                                 **v.as_row()})
        out[name] = ClaimVerdict(name, sentence, combine(unit_verdicts), at_fitted,
                                 tuple(holding), len(unit_verdicts),
                                 sum(v == PARTLY for v in unit_verdicts), first_parts or [],
                                 pd.DataFrame(rows))
    return out


def claims_summary(claims: dict[str, ClaimVerdict]) -> pd.DataFrame:
    """One row per claim: its verdict over the range, at the fitted unit per cost, and the
    sentence."""
    import pandas as pd

    return pd.DataFrame([{"claim": CLAIM_TITLES.get(k, k), "verdict": c.verdict,
                          **{f"at fitted {cost}": v for cost, v in c.at_fitted.items()},
                          "why": c.sentence} for k, c in claims.items()])


# --------------------------------------------------------------------------- unit-free score


def unit_free_scores(df, pair: str = "target_robot", cost: str = "w2", n_boot: int = 2000,
                     seed: int = 0, level: float = 0.95, model: str = "main",
                     methods: Sequence[str] = TABLE1_METHODS) -> pd.DataFrame:
    """Each method's place between the random floor (0) and the oracle (1) on the median EMD:
    score = (median_random - median_m) / (median_random - median_oracle).  A miss (NaN) counts
    as +inf in the median.  The planners of `methods` under `model` (those `df` holds), the
    floors and the oracle are taken on the same (model seed, episode) cells and resampled
    together (two-level bootstrap).  Returns
    a DataFrame: method (its label), key (its name in the evaluation, e.g. "bbo"), median
    (mm^2 | mm), score, lo, hi (central `level` interval), seed_sd (spread of the per-seed
    score)."""
    import pandas as pd

    if "inferred" in pair:
        raise ValueError(f"the floors and the oracle have no inferred image: no score on {pair}")
    present = set(df["method"].unique())
    for need in ("random", "oracle"):
        if need not in present:
            raise ValueError(f"the unit-free score needs the {need!r} rows")
    ms = [m for m in (*methods, *REFERENCE_METHODS) if m in present]
    vals, seeds, _ = stats.evaluation_cells(df, pair, cost, ms, model)
    counts = stats.hierarchical_counts(seeds, n_boot, seed)
    ones = np.ones((1, seeds.size))
    useeds = np.unique(seeds)

    def score(med, w):
        r, o = med["random"](w), med["oracle"](w)
        with np.errstate(invalid="ignore", divide="ignore"):
            return {m: (r - f(w)) / (r - o) for m, f in med.items()}

    med = {m: (lambda w, x=vals[m]: stats.weighted_median(x, w)) for m in ms}
    point, boot = score(med, ones), score(med, counts)
    per_seed = [score(med, (seeds == s)[None].astype(float)) for s in useeds]
    rows = []
    for m in ms:
        lo, hi = stats.interval(boot[m], level)
        ps = [float(p[m][0]) for p in per_seed]
        rows.append({"method": METHOD_LABELS[m], "key": m, "median": float(med[m](ones)[0]),
                     "unit": units.COST_UNIT[cost], "score": float(point[m][0]), "lo": lo,
                     "hi": hi, "seed_sd": float(np.std(ps, ddof=1)) if len(ps) > 1
                     else float("nan"), "n_cells": int(seeds.size),
                     "n_seeds": int(useeds.size)})
    return pd.DataFrame(rows)


def model_comparison(df, other: str, base: str = "main", pair: str = "target_robot",
                     cost: str = "w2", n_boot: int = 2000, seed: int = 0,
                     level: float = 0.95) -> pd.DataFrame:
    """Does a planner land closer to I_target with the forward model `other` than with
    `base`?  Per method of Table I, on the (model seed, episode) cells both models have: the
    median EMD of each (a miss counts as +inf), and the paired verdict 'the median under
    `other` is less than under `base`' (bootstrap over those cells; claimed effect 10 % of
    the base median).  Returns a DataFrame: method (label), key, n_cells, base, other (the
    medians), lo, hi (interval of other - base), verdict, sentence."""
    import pandas as pd

    rows = []
    for m in TABLE1_METHODS:
        if not (df["method"] == m).any():
            continue
        a = df[(df["method"] == m) & (df["model"] == other)].set_index(["model_seed", "episode"])
        b = df[(df["method"] == m) & (df["model"] == base)].set_index(["model_seed", "episode"])
        common = a.index.intersection(b.index)
        if common.empty:
            raise ValueError(f"models {base!r} and {other!r} share no (model seed, episode) "
                             f"cell for {m!r}")
        col = stats.emd_column(pair, cost)
        xa, xb = as_misses(a.loc[common, col]), as_misses(b.loc[common, col])
        with np.errstate(all="ignore"):  # misses make some bootstrap differences huge
            ver = compare(xa, xb, lambda x, axis: np.median(x, axis=axis), "less",
                          paired=True, n_boot=n_boot, seed=seed, level=level, a_label=other,
                          b_label=base, claim=f"{METHOD_LABELS[m]} lands closer with "
                          f"{other!r} than with {base!r}")

        rows.append({"method": METHOD_LABELS[m], "key": m, "n_cells": int(len(common)),
                     "base": shown(ver.b), "other": shown(ver.a), "lo": shown(ver.lo),
                     "hi": shown(ver.hi),
                     "verdict": ver.verdict, "sentence": ver.sentence})
    if not rows:
        raise ValueError("the frame holds no Table I planner rows")
    return pd.DataFrame(rows)

