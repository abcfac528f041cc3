"""Verdicts on the paper's claims, decided from numbers by one rule.

The paper's side (Table I as printed, the captions, the six figures) lives in
`cablerepro.paper`; its names are importable from here too.

**The rule.**  A claim part says that a statistic (a mean EMD, a share within a threshold, a
spread, ...) of A is larger ('greater') or smaller ('less') than that of B.  We estimate the
difference A - B, a central interval for it (95 % by default: a paired bootstrap over episodes,
over model seeds then episodes where there are several seeds, or a normal interval where only
printed numbers exist), and the *claimed effect* delta > 0: the smallest difference the claim
means (for Table I, the paper's own difference: in points for a share, as a fraction of B for
a mean; elsewhere 10 % of B's statistic unless stated).  With the interval turned so that the
claimed side is positive, [lo, hi]:

- **holds**: lo > 0, the whole interval lies on the claimed side of 0;
- **does not hold**: hi < 0 (the reverse, significantly), or the interval contains 0 but
  hi < delta (no difference of the claimed size: the data exclude the claimed effect);
- **undecided**: the interval contains both 0 and delta: the test has no power to tell (also
  when there are no finite numbers);
- **partly** is for claims of several parts, or one claim decided at several units: some part
  (unit) holds, not all.

**Model seeds.**  Where the forward model was trained with several seeds (perhaps on fewer
episodes for the extra seeds), a statistic is computed over all (seed, episode) cells pooled;
its interval comes from a two-level bootstrap (seeds drawn with replacement, then episodes
within each drawn seed, the methods paired within episode: `stats.hierarchical_counts`), so a
verdict accounts for both; each `Verdict` reports the spread over seeds (std of the per-seed
difference) beside the spread over episodes (bootstrap on the seed with most episodes).

`combine` turns several verdicts into one: holds if all hold; partly if some hold (or are
partly); otherwise does not hold if any does not hold; otherwise undecided.  A claim decided
over a range of units is combined the same way: it holds only if it holds at every unit.

Nothing is written by hand in a notebook: the notebooks call these functions and glue
`Verdict.verdict` or `Verdict.sentence` (which words the verdict once) into their prose.
"""

from __future__ import annotations

import statistics as _pystats
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from . import stats, units
from .paper import (  # noqa: F401 - the paper's side, importable from here as before
    FIGURES,
    PAPER_CAPTIONS,
    PAPER_TABLE1,
    TABLE1_EPISODES,
    TABLE1_METHOD_LABELS,
    TABLE1_METHODS,
    TABLE1_PAIR_LABELS,
    TABLE1_PAIRS,
    TABLE1_THRESHOLDS,
    paper_direction,
    paper_table1_rows,
    table1_value,
)

HOLDS, PARTLY, DOES_NOT, UNDECIDED = "holds", "partly", "does not hold", "undecided"
VERDICTS = (HOLDS, PARTLY, DOES_NOT, UNDECIDED)
DIRECTIONS = ("greater", "less")
#: The claimed effect where a claim states none: this fraction of B's statistic [choice].
DEFAULT_REL_EFFECT = 0.10
#: Why a verdict came out as it did (`Verdict.reason`).
REASONS = {"claimed side": HOLDS, "reverse": DOES_NOT, "no effect": DOES_NOT,
           "no power": UNDECIDED, "no data": UNDECIDED}

FLOOR_LABELS = {"nothing": "Do nothing", "random": "Random command",
                "target_joints": "Target's joints", "oracle": "Oracle (simulator)"}
#: BBO and Ours planned on the simulator itself, and with the learned model at their budget
#: (`cablerepro.method_or_model`).
SIM_LABELS = {"bbo_sim": "BBO, simulator as model", "ours_sim": "Ours, simulator as model",
              "bbo_sim_w2": "BBO, simulator, W2² objective",
              "ours_sim_w2": "Ours, simulator, W2² objective",
              "ours_sim_w2_matched": "Ours, simulator, W2², matched band",
              "bbo_short": "BBO, learned, short budget", "ours_short": "Ours, learned, short budget"}
METHOD_LABELS = {**TABLE1_METHOD_LABELS, **FLOOR_LABELS, **SIM_LABELS}

# --------------------------------------------------------------------------- the rule


def _oriented(difference: float, lo: float, hi: float, direction: str):
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
    sign = 1.0 if direction == "greater" else -1.0
    a, b = sign * lo, sign * hi
    return sign * difference, min(a, b), max(a, b)


def decide_reason(difference: float, lo: float, hi: float, direction: str,
                  effect: float = 0.0) -> str:
    """The branch of the rule (module docstring) a comparison falls in: 'claimed side',
    'reverse', 'no effect', 'no power' or 'no data'."""
    _, olo, ohi = _oriented(difference, lo, hi, direction)
    if not np.all(np.isfinite([difference, lo, hi])):
        return "no data"
    if olo > 0:
        return "claimed side"
    if ohi < 0:
        return "reverse"
    eff = abs(float(effect)) if np.isfinite(effect) else 0.0
    if eff > 0 and ohi < eff:
        return "no effect"
    return "no power"


def decide(difference: float, lo: float, hi: float, direction: str, effect: float = 0.0) -> str:
    """The verdict of one comparison: holds / does not hold / undecided (module docstring).
    `effect`: the claimed effect delta (a magnitude); 0 means none stated, so an interval that
    contains 0 is undecided."""
    return REASONS[decide_reason(difference, lo, hi, direction, effect)]


def combine(verdicts: Sequence) -> str:
    """One verdict from several (parts of a claim, or one claim at several units): holds if all
    hold; partly if some hold or are partly; else does not hold if any does not; else
    undecided.  Accepts `Verdict`s or verdict strings."""
    vs = [v if isinstance(v, str) else v.verdict for v in verdicts]
    if not vs:
        raise ValueError("no verdicts to combine")
    bad = [v for v in vs if v not in VERDICTS]
    if bad:
        raise ValueError(f"not a verdict: {bad[0]!r} (verdicts are {VERDICTS})")
    if all(v == HOLDS for v in vs):
        return HOLDS
    if any(v in (HOLDS, PARTLY) for v in vs):
        return PARTLY
    if any(v == DOES_NOT for v in vs):
        return DOES_NOT
    return UNDECIDED


def shown(x: float) -> float:
    """A statistic as tables and sentences show it: one that involves a miss (`MISS`) is
    infinite."""
    return float(np.sign(x) * np.inf) if abs(x) >= MISS / 4 else float(x)


def _g(x: float) -> str:
    """A signed number for a sentence (`shown`: a miss reads as an infinity)."""
    x = shown(x)
    if np.isnan(x):
        return "n/a"
    if np.isinf(x):
        return "+∞" if x > 0 else "−∞"
    return f"{x:+.3g}"


@dataclass(frozen=True)
class Verdict:
    """A claim part 'statistic(A) is `direction` than statistic(B)' judged from the numbers."""

    claim: str
    direction: str
    a: float  # statistic of A
    b: float  # statistic of B (or the fixed reference)
    difference: float  # a - b
    lo: float  # central interval of the difference
    hi: float
    level: float
    n_boot: int
    verdict: str
    effect: float = 0.0  # the claimed effect delta (magnitude, in the unit of the difference)
    reason: str = ""
    a_label: str = "A"
    b_label: str = "B"
    seed_sd: float = float("nan")  # spread over model seeds of the per-seed difference
    boot_sd: float = float("nan")  # bootstrap spread over episodes (one seed)
    n_seeds: int = 1
    p_value: float = float("nan")  # where the test is a permutation test

    def __post_init__(self):
        if self.verdict not in VERDICTS:
            raise ValueError(f"not a verdict: {self.verdict!r} (verdicts are {VERDICTS})")
        if not self.reason:
            object.__setattr__(self, "reason", decide_reason(
                self.difference, self.lo, self.hi, self.direction, self.effect))

    @property
    def sentence(self) -> str:
        """The verdict and its grounds, the verdict word said once."""
        iv = f"{self.level * 100:.0f} % interval [{_g(self.lo)}, {_g(self.hi)}]"
        d = f"{self.a_label} − {self.b_label} = {_g(self.difference)}"
        if self.reason == "no data":
            body = "there are no finite numbers to compare"
        elif self.reason == "claimed side":
            body = f"{d}, {iv}, entirely on the claimed side of 0"
        elif self.reason == "reverse":
            body = f"the reverse is true: {d}, {iv}, entirely on the other side of 0"
        elif self.reason == "no effect":
            body = (f"no difference of the claimed size: {d}, {iv}, contains 0 but not the "
                    f"claimed {self.effect:.3g}")
        else:
            eff = (f"both 0 and the claimed {self.effect:.3g}" if self.effect > 0
                   else "0 (no effect size stated)")
            body = f"the data cannot tell: {d}, {iv}, contains {eff}"
        if np.isfinite(self.p_value):
            body += f"; permutation p = {self.p_value:.3g}"
        if self.n_seeds > 1 and np.isfinite(self.seed_sd):
            body += (f"; spread over {self.n_seeds} model seeds {self.seed_sd:.3g}, over "
                     f"episodes {self.boot_sd:.3g}")
        return f"{self.verdict}: {body}"

    def as_row(self) -> dict:
        return {"claim": self.claim, "A": self.a_label, "B": self.b_label, "A value": self.a,
                "B value": self.b, "A − B": self.difference, "interval lo": self.lo,
                "interval hi": self.hi, "claimed effect": self.effect,
                "seed spread": self.seed_sd, "episode spread": self.boot_sd,
                "verdict": self.verdict}


def make_verdict(claim: str, direction: str, a: float, b: float, lo: float, hi: float, *,
                 level: float = 0.95, n_boot: int = 0, effect: float = 0.0, **extra) -> Verdict:
    """A `Verdict` from a statistic of A and B and an interval of A - B, decided by the rule."""
    diff = float(a) - float(b)
    eff = abs(float(effect)) if np.isfinite(effect) else 0.0
    return Verdict(claim, direction, float(a), float(b), diff, float(lo), float(hi), level,
                   n_boot, decide(diff, lo, hi, direction, eff), eff, **extra)


# --------------------------------------------------------------------------- statistics


def nanmean(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Mean ignoring NaN (an EMD that could not be computed); NaN when all are NaN."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(x, axis=axis)


def within(threshold: float) -> Callable[[np.ndarray], np.ndarray]:
    """The share (%) of values <= `threshold`; NaN (no cable in an image) counts as a miss."""
    def rate(x: np.ndarray, axis: int = -1) -> np.ndarray:
        return np.mean(np.nan_to_num(x, nan=np.inf) <= threshold, axis=axis) * 100.0

    rate.__name__ = f"within_{threshold:g}"
    return rate


def spread(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Spread of a set of joint solutions (runs, 3): the root of the summed per-joint variance
    (deg), reducing `axis` (the runs)."""
    x = np.asarray(x, np.float64)
    return np.sqrt(np.sum(np.var(x, axis=axis), axis=-1))


def spearman(x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Spearman rank correlation of the two columns of x (n, 2), reducing `axis` (the n
    points); for Fig. 5's 'g1 grows with sigma^2 along the Pareto front'."""
    x = np.asarray(x, np.float64)
    x = np.moveaxis(x, axis, -2)
    r = np.argsort(np.argsort(x, axis=-2), axis=-2).astype(np.float64)
    r -= r.mean(axis=-2, keepdims=True)
    num = np.sum(r[..., 0] * r[..., 1], axis=-1)
    den = np.sqrt(np.sum(r[..., 0] ** 2, axis=-1) * np.sum(r[..., 1] ** 2, axis=-1))
    with np.errstate(all="ignore"):
        return num / den


def _as_array(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = a[None]
    if a.shape[0] == 0:
        raise ValueError(f"{name} is empty")
    return a


def _interval(boot: np.ndarray, level: float) -> tuple[float, float]:
    boot = np.asarray(boot, np.float64)
    boot = boot[np.isfinite(boot)]
    if boot.size == 0:
        return float("nan"), float("nan")
    q = (1 - level) / 2
    return float(np.quantile(boot, q)), float(np.quantile(boot, 1 - q))


def _sd(boot: np.ndarray) -> float:
    """Std (ddof 1) of the finite bootstrap values; NaN when fewer than two."""
    b = np.asarray(boot, np.float64)
    b = b[np.isfinite(b)]
    return float(np.std(b, ddof=1)) if b.size > 1 else float("nan")


def _default_effect(b: float, effect: float | None, rel_effect: float) -> float:
    if effect is not None:
        return abs(float(effect))
    return abs(b) * rel_effect if np.isfinite(b) else 0.0


def compare(a, b, statistic: Callable[..., np.ndarray], direction: str, *, claim: str = "",
            paired: bool = True, n_boot: int = 2000, seed: int = 0, level: float = 0.95,
            effect: float | None = None, rel_effect: float = DEFAULT_REL_EFFECT,
            a_label: str = "A", b_label: str = "B") -> Verdict:
    """Judge 'statistic(a) is `direction` ('greater' | 'less') than statistic(b)'.

    `a`, `b`: samples (first axis = episodes or runs; further axes are passed to the
    statistic, e.g. (runs, 3) joint solutions).  `statistic(x, axis)` reduces the first
    axis of x (for a bootstrap batch, x has shape (n_boot, n, ...) and `axis=1`).
    `paired`: a and b were measured on the same episodes (same length), so one set of
    resampled indices serves both.  `effect`: the claimed effect (default `rel_effect` times
    statistic(b))."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
    if not 0 < level < 1:
        raise ValueError("level must be in (0, 1)")
    xa, xb = _as_array(a, "a"), _as_array(b, "b")
    if paired and xa.shape[0] != xb.shape[0]:
        raise ValueError(f"paired samples must have the same length, got {xa.shape[0]} and "
                         f"{xb.shape[0]}")
    rng = np.random.default_rng(seed)
    with np.errstate(all="ignore"):
        sa, sb = float(statistic(xa, axis=0)), float(statistic(xb, axis=0))
    ia = stats.bootstrap_indices(xa.shape[0], n_boot, rng)
    ib = ia if paired else stats.bootstrap_indices(xb.shape[0], n_boot, rng)
    with np.errstate(all="ignore"):
        boot = np.asarray(statistic(xa[ia], axis=1), np.float64) - np.asarray(
            statistic(xb[ib], axis=1), np.float64)
    lo, hi = _interval(boot, level)
    return make_verdict(claim, direction, sa, sb, lo, hi, level=level, n_boot=n_boot,
                        effect=_default_effect(sb, effect, rel_effect), a_label=a_label,
                        b_label=b_label, boot_sd=_sd(boot))


def compare_to(a, reference: float, statistic: Callable[..., np.ndarray], direction: str, *,
               claim: str = "", n_boot: int = 2000, seed: int = 0, level: float = 0.95,
               effect: float | None = None, rel_effect: float = DEFAULT_REL_EFFECT,
               a_label: str = "A", b_label: str = "reference") -> Verdict:
    """Judge 'statistic(a) is `direction` than the fixed value `reference`'."""
    xa = _as_array(a, "a")
    rng = np.random.default_rng(seed)
    with np.errstate(all="ignore"):
        sa = float(statistic(xa, axis=0))
    idx = stats.bootstrap_indices(xa.shape[0], n_boot, rng)
    with np.errstate(all="ignore"):
        boot = np.asarray(statistic(xa[idx], axis=1), np.float64) - reference
    lo, hi = _interval(boot, level)
    return make_verdict(claim, direction, sa, float(reference), lo, hi, level=level,
                        n_boot=n_boot, effect=_default_effect(reference, effect, rel_effect),
                        a_label=a_label, b_label=b_label)


# --------------------------------------------------------------------------- Fig. 2 and Fig. 4


def forward_model_baselines(mse_model, mse_mean_image, mse_background, *, n_boot: int = 2000,
                            seed: int = 0, level: float = 0.95,
                            rel_effect: float = DEFAULT_REL_EFFECT) -> dict:
    """Fig. 2: is the model's validation MSE lower than that of the two images that need no
    model, the mean training image and the all-background image?  Inputs: per-sample MSE
    arrays over the same validation samples (paired bootstrap of the mean).  Returns
    {"parts": [Verdict vs mean image, Verdict vs background], "verdict": combined}."""
    parts = [compare(mse_model, other, nanmean, "less", claim=f"validation MSE: model < {name}",
                     paired=True, n_boot=n_boot, seed=seed, level=level, rel_effect=rel_effect,
                     a_label="model", b_label=name)
             for name, other in (("mean image", mse_mean_image),
                                 ("all-background image", mse_background))]
    return {"parts": parts, "verdict": combine(parts)}


def _between_start_distance(means: np.ndarray) -> np.ndarray:
    """Mean Euclidean distance (deg) between the per-start mean solutions: (..., S, 3) -> (...)."""
    diff = means[..., :, None, :] - means[..., None, :, :]
    d = np.sqrt(np.sum(diff ** 2, axis=-1))
    s = means.shape[-2]
    iu = np.triu_indices(s, 1)
    return d[..., iu[0], iu[1]].mean(axis=-1)


def solutions_change_test(solutions, *, effect_deg: float = 5.0, n_perm: int = 2000,
                          n_boot: int = 2000, seed: int = 0, level: float = 0.95,
                          claim: str = "BBO's solutions change with (I_t, J_t)") -> Verdict:
    """Fig. 4: do BBO's solutions J* for one I_target change with the start (I_t, J_t)?

    `solutions`: (starts, runs, 3) in degrees, runs of BBO from each start.  Statistic T: the
    mean distance between the starts' mean solutions.  Permutation test: T against the null of
    start labels shuffled across all runs (one-sided p).  holds when p < 1 - level; otherwise
    does not hold when the bootstrap upper bound of T (runs resampled within start; biased
    upwards, so conservative) is below `effect_deg` (the smallest change of the mean solution
    taken to be a change [choice: 5 deg, a small fraction of the +-80 deg search range]), and
    undecided when it is not.  In the Verdict, a = T, b = the null median, the interval is that
    of T minus the null median."""
    x = np.asarray(solutions, np.float64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"solutions must have shape (starts, runs, 3), got {x.shape}")
    if x.shape[0] < 2 or x.shape[1] < 2:
        raise ValueError(f"need at least 2 starts and 2 runs each, got {x.shape[:2]}")
    if not np.all(np.isfinite(x)):
        raise ValueError("solutions contain NaN or infinite values")
    if not 0 < level < 1:
        raise ValueError("level must be in (0, 1)")
    s, r, _ = x.shape
    rng = np.random.default_rng(seed)
    t_obs = float(_between_start_distance(x.mean(axis=1)))
    pooled = x.reshape(s * r, 3)
    t_null = np.empty(n_perm)
    for k in range(0, n_perm, 250):  # in batches, to bound the memory of many runs
        m = min(250, n_perm - k)
        perm = np.argsort(rng.random((m, s * r)), axis=1)
        t_null[k:k + m] = _between_start_distance(
            pooled[perm].reshape(m, s, r, 3).mean(axis=2))
    p = float((1 + np.sum(t_null >= t_obs)) / (1 + n_perm))
    idx = rng.integers(0, r, size=(n_boot, s, r))
    boot = _between_start_distance(
        np.take_along_axis(x[None], idx[..., None], axis=2).mean(axis=2))
    null_med = float(np.median(t_null))
    lo, hi = _interval(boot - null_med, level)
    upper = _interval(boot, level)[1]
    if p < 1 - level:
        verdict, reason = HOLDS, "claimed side"
    elif upper < effect_deg:
        verdict, reason = DOES_NOT, "no effect"
    else:
        verdict, reason = UNDECIDED, "no power"
    return Verdict(claim, "greater", t_obs, null_med, t_obs - null_med, lo, hi, level, n_boot,
                   verdict, float(effect_deg), reason, "observed distance", "null median",
                   p_value=p)


# --------------------------------------------------------------------------- Table I, ours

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


def _stat(stat: str, x: np.ndarray, w: np.ndarray, width_px: float, cost: str) -> np.ndarray:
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
            ms += [m for m in stats.FLOORS if m in present]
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
                boot = _stat(key, x, counts, width, cost)
                per_seed = [float(_stat(key, x, (seeds == s)[None].astype(float), width, cost)[0])
                            for s in useeds]
                row[f"{key}_mean"] = float(np.mean(boot))
                row[f"{key}_std"] = float(np.std(boot, ddof=1)) if n_boot > 1 else 0.0
                row[f"{key}_seed_sd"] = (float(np.std(per_seed, ddof=1)) if len(per_seed) > 1
                                         else float("nan"))
            rows.append(row)
    return rows


def table1_side_by_side(df, cost: str = "w2", width_px: float | None = None, n_boot: int = 1000,
                        seed: int = 0, model: str = "main", fit=None, floors: bool = True):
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

STAT_LABELS = {"emd_mean": "mean EMD", "median": "median EMD", "w125": "share w/n 125",
               "w175": "share w/n 175"}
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
                  a_label: str = "A", b_label: str = "B", episode_counts=None) -> Verdict:
    """Compare A and B measured on the same (model seed, episode) cells: `stat` 'emd_mean',
    'median' or 'w<t>' (share within paper threshold t at `width_px`, `cost`).  The interval is
    a two-level bootstrap (seeds, then episodes within seed; `counts` from
    `stats.hierarchical_counts(seeds, ...)` to share resamples between calls); the seed spread
    is the std over seeds of the per-seed difference, the episode spread that of an episode
    bootstrap on the seed with most cells.  `effect` default: 10 % of B's statistic."""
    xa, xb = np.asarray(xa, np.float64), np.asarray(xb, np.float64)
    seeds = np.asarray(seeds)
    if not (xa.shape == xb.shape == seeds.shape) or xa.ndim != 1:
        raise ValueError("xa, xb and seeds must be 1-D arrays of the same length")
    if counts is None:
        counts = stats.hierarchical_counts(seeds, n_boot, seed)
    ones = np.ones((1, xa.size))
    sa = float(_stat(stat, xa, ones, width_px, cost)[0])
    sb = float(_stat(stat, xb, ones, width_px, cost)[0])
    with np.errstate(invalid="ignore"):
        boot = _stat(stat, xa, counts, width_px, cost) - _stat(stat, xb, counts, width_px, cost)
    lo, hi = _interval(boot, level)
    useeds = np.unique(seeds)
    per_seed = []
    for s in useeds:
        w = (seeds == s)[None].astype(np.float64)
        per_seed.append(float(_stat(stat, xa, w, width_px, cost)[0]
                              - _stat(stat, xb, w, width_px, cost)[0]))
    if episode_counts is None:
        episode_counts = main_seed_counts(seeds, counts.shape[0], seed + 1)
    full = episode_counts
    with np.errstate(invalid="ignore"):
        eboot = _stat(stat, xa, full, width_px, cost) - _stat(stat, xb, full, width_px, cost)
    eff = _default_effect(sb, effect, DEFAULT_REL_EFFECT)
    return make_verdict(claim, direction, sa, sb, lo, hi, level=level, n_boot=counts.shape[0],
                        effect=eff, a_label=a_label, b_label=b_label,
                        seed_sd=float(np.std(per_seed, ddof=1)) if len(per_seed) > 1
                        else float("nan"),
                        boot_sd=_sd(eboot), n_seeds=int(useeds.size))


def _claim_parts(df, parts, cost: str, width_px: float, n_boot: int, seed: int, level: float,
                 model: str, cache: dict) -> list[Verdict]:
    out = []
    for pair, stat, a, b in parts:
        key = (pair, a, b)
        if key not in cache:
            vals, seeds, _ = stats.evaluation_cells(df, pair, cost, [a, b], model)
            cache[key] = (vals, seeds, stats.hierarchical_counts(seeds, n_boot, seed),
                          main_seed_counts(seeds, n_boot, seed + 1))
        vals, seeds, counts, ep_counts = cache[key]
        ones = np.ones((1, seeds.size))
        ours_b = float(_stat(stat, vals[b], ones, width_px, cost)[0])
        out.append(compare_cells(vals[a], vals[b], seeds, stat, stat_direction(stat),
                                 width_px=width_px, cost=cost, counts=counts, seed=seed,
                                 level=level, effect=paper_effect(pair, stat, a, b, ours_b),
                                 claim=part_label(pair, stat, a, b),
                                 a_label=METHOD_LABELS[a], b_label=METHOD_LABELS[b],
                                 episode_counts=ep_counts))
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
                   costs: Sequence[str] = units.COSTS, n_boot: int = 2000, seed: int = 0,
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


def claims_summary(claims: dict[str, ClaimVerdict]):
    """One row per claim: its verdict over the range, at the fitted unit per cost, and the
    sentence."""
    import pandas as pd

    return pd.DataFrame([{"claim": CLAIM_TITLES.get(k, k), "verdict": c.verdict,
                          **{f"at fitted {cost}": v for cost, v in c.at_fitted.items()},
                          "why": c.sentence} for k, c in claims.items()])


# --------------------------------------------------------------------------- unit-free score


def unit_free_scores(df, pair: str = "target_robot", cost: str = "w2", n_boot: int = 2000,
                     seed: int = 0, level: float = 0.95, model: str = "main",
                     methods: Sequence[str] = TABLE1_METHODS):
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
    ms = [m for m in (*methods, *stats.FLOORS) if m in present]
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
        lo, hi = _interval(boot[m], level)
        ps = [float(p[m][0]) for p in per_seed]
        rows.append({"method": METHOD_LABELS[m], "key": m, "median": float(med[m](ones)[0]),
                     "unit": units.COST_UNIT[cost], "score": float(point[m][0]), "lo": lo,
                     "hi": hi, "seed_sd": float(np.std(ps, ddof=1)) if len(ps) > 1
                     else float("nan"), "n_cells": int(seeds.size),
                     "n_seeds": int(useeds.size)})
    return pd.DataFrame(rows)


def model_comparison(df, other: str, base: str = "main", pair: str = "target_robot",
                     cost: str = "w2", n_boot: int = 2000, seed: int = 0, level: float = 0.95):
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


# --------------------------------------------------------------------------- the paper's numbers

#: The comparisons the paper draws from Table I: (better, worse), for every pair and statistic.
PAPER_COMPARISONS = (("ours", "bbo"), ("bbo", "gradient"), ("ours", "gradient"))


def _z(level: float) -> float:
    return _pystats.NormalDist().inv_cdf(1 - (1 - level) / 2)


def paper_own_tests(table: dict | None = None, n: int = TABLE1_EPISODES, level: float = 0.95,
                    comparisons: Sequence[tuple[str, str]] = PAPER_COMPARISONS):
    """Does Table I as printed support its orderings?  For every pair, statistic (EMD mean,
    w/n 125, w/n 175) and comparison (A better than B), from the printed numbers alone:

    - the difference A - B;
    - SE 'favourable', the smallest the printed figures allow: the two methods ran on the same
      episodes, with the largest positive correlation possible.  Means: correlation 1, SE =
      |sd_A - sd_B| / sqrt(n).  Shares: their printed bootstrap std are the SEs; two shares p_A,
      p_B of paired successes correlate at most sqrt(p_lo (1 - p_hi) / (p_hi (1 - p_lo))) (both
      succeed as often as possible), SE = sqrt(s_A^2 + s_B^2 - 2 rho_max s_A s_B)
      (`se_rho1` = |s_A - s_B| is shown, but correlation 1 is impossible for unequal shares);
    - SE 'independent': sqrt(SE_A^2 + SE_B^2), an upper bound when the pairing's correlation
      is >= 0 (the likely case for methods run on the same episodes);
    - the verdict under each, by the module's rule, with a normal `level` interval and the
      printed difference as the claimed effect (so: holds or undecided; does not hold only if
      the printed order goes against the claim).

    `table`: {(pair, method): 6 numbers} as `paper.PAPER_TABLE1` (the default).  The column
    `key` = (pair, stat, A, B) is for lookups; `paper_own_table` is the table to show."""
    import pandas as pd

    table = PAPER_TABLE1 if table is None else table
    z = _z(level)
    rows = []
    for a_, b_ in TABLE1_PAIRS:
        pair = f"{a_}_{b_}"
        for a, b in comparisons:
            for stat in STATS:
                va, vb = table[(pair, a)], table[(pair, b)]
                col = {"emd_mean": 0, "w125": 2, "w175": 4}[stat]
                ma, sa, mb, sb = va[col], va[col + 1], vb[col], vb[col + 1]
                if stat == "emd_mean":
                    se_a, se_b = sa / np.sqrt(n), sb / np.sqrt(n)
                    rho = 1.0
                else:
                    se_a, se_b = sa, sb
                    pa, pb = ma / 100.0, mb / 100.0
                    plo, phi = min(pa, pb), max(pa, pb)
                    rho = (float(np.sqrt(plo * (1 - phi) / (phi * (1 - plo))))
                           if 0 < plo and phi < 1 else 0.0)
                se_fav = float(np.sqrt(max(se_a ** 2 + se_b ** 2 - 2 * rho * se_a * se_b, 0.0)))
                se_ind = float(np.hypot(se_a, se_b))
                d = ma - mb
                direction = stat_direction(stat)
                row = {"pair": TABLE1_PAIR_LABELS[(a_, b_)], "statistic": STAT_LABELS[stat],
                       "A": TABLE1_METHOD_LABELS[a], "B": TABLE1_METHOD_LABELS[b],
                       "A value": ma, "B value": mb, "A − B": d,
                       "rho max": rho, "SE favourable": se_fav,
                       "SE rho=1": abs(se_a - se_b), "SE independent": se_ind}
                for key, se in (("favourable", se_fav), ("independent", se_ind)):
                    lo, hi = d - z * se, d + z * se
                    row[f"z {key}"] = d / se if se > 0 else float(np.sign(d) * np.inf)
                    row[f"verdict {key}"] = decide(d, lo, hi, direction, effect=abs(d))
                row["key"] = (pair, stat, a, b)
                rows.append(row)
    return pd.DataFrame(rows)


def paper_own_table(frame=None, digits: int = 2):
    """`paper_own_tests` for display: without the lookup key, rounded."""
    frame = paper_own_tests() if frame is None else frame
    return frame.drop(columns=["key"]).round(digits)


def _paper_parts(frame, parts) -> list:
    keys = list(frame["key"])
    out = []
    for pair, stat, a, b in parts:
        if (pair, stat, a, b) not in keys:
            raise KeyError(f"no row for {(pair, stat, a, b)} in the paper's-numbers table")
        out.append(frame.iloc[keys.index((pair, stat, a, b))])
    return out


def _said(res: dict, key: str, how: str) -> str:
    v = res[key]
    extra = f" (only the {', '.join(res[key + '_holding'])})" if v == PARTLY else ""
    return f"{v} {how}{extra}"


def paper_own_claims(frame=None) -> dict[str, dict]:
    """Each claim of `TABLE1_CLAIMS` judged on the printed numbers under each bound:
    name -> {"title", "favourable", "independent", "sentence"}."""
    frame = paper_own_tests() if frame is None else frame
    out = {}
    for name, _sentence, parts in TABLE1_CLAIMS:
        rows = _paper_parts(frame, parts)
        res = {}
        for key in ("favourable", "independent"):
            vs = [r[f"verdict {key}"] for r in rows]
            res[key] = combine(vs)
            res[f"{key}_holding"] = [STAT_LABELS[p[1]] for p, v in zip(parts, vs, strict=True)
                                     if v == HOLDS]
        title = CLAIM_TITLES[name]

        res["title"] = title
        res["sentence"] = (f"{title}: {_said(res, 'favourable', 'under the most favourable pairing')}"
                           f"; {_said(res, 'independent', 'if the methods were independent')}")
        out[name] = res
    return out


def paper_own_summary(frame=None) -> dict[str, str]:
    """One line per claim for the introduction's verdict summary: name -> sentence."""
    return {k: v["sentence"] for k, v in paper_own_claims(frame).items()}


# --------------------------------------------------------------------------- presentation


def verdict_frame(verdicts: Sequence[Verdict]):
    """The parts of one or several claims as a table."""
    import pandas as pd

    return pd.DataFrame([v.as_row() for v in verdicts]).round(3)


def format_duration(seconds: float) -> str:
    """A duration that is never rounded to zero: '850 ms', '36 s', '4.2 min', '1.5 h'."""
    s = float(seconds)
    if not np.isfinite(s) or s < 0:
        raise ValueError(f"a duration must be a finite number >= 0, got {seconds!r}")
    if s == 0:
        return "0 s"
    if s < 1e-3:
        return "< 1 ms"
    if s < 1:
        return f"{s * 1e3:.0f} ms"
    if s < 120:
        return f"{s:.0f} s" if s >= 10 else f"{s:.1f} s"
    if s < 2 * 3600:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.1f} h"


def scale_note(scale) -> str:
    """A sentence (Markdown) that says what the numbers of a page executed at `scale` mean."""
    if scale.name == "quick":
        return (f"**This page was executed at `quick` scale** ({scale.n_pairs} training pairs, "
                f"{scale.n_episodes} episodes, {scale.n_trials} TPE trials): its numbers only "
                "show that the code runs end to end; they say nothing about the paper's claims, "
                "and neither do the verdicts below.")
    return (f"This page was executed at `{scale.name}` scale: {scale.n_pairs:,} pairs, "
            f"{scale.n_episodes} episodes, {scale.n_trials} TPE trials and m = "
            f"{scale.m_samples} samples, the paper's sizes.")
