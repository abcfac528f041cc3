"""The paper's own numbers and claims, and verdicts on them decided from our numbers.

Each figure and table of the book stands beside the paper.  This module holds the paper's side
as data (Table I typed from the paper, the captions of Figs. 1-6 (numbered as in the paper's
source), the claims of section V) and the rule that turns our measurements into a verdict on a
claim:

- a claim says that a statistic (a mean EMD, a success rate, a spread, ...) of A is larger or
  smaller than that of B (or than a fixed value);
- the statistic of the difference A - B is bootstrapped over episodes (resampling the episodes
  jointly for A and B when they were measured on the same episodes, `paired=True`);
- **holds** when the point difference is in the claimed direction and the central bootstrap
  interval (95 % by default) excludes 0; **partly** when the point difference is in the claimed
  direction but the interval includes 0; **does not** otherwise (no difference at all, or one
  in the opposite direction).

Nothing here is written by hand in a notebook: the notebooks call `compare` / `compare_to`
and glue `Verdict.verdict` into their prose.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

HOLDS, PARTLY, DOES_NOT = "holds", "partly", "does not"
VERDICTS = (HOLDS, PARTLY, DOES_NOT)
DIRECTIONS = ("greater", "less")

# --------------------------------------------------------------------------- the paper's side

#: Methods and EMD pairs of Table I, in the paper's order.
TABLE1_METHODS = ("gradient", "bbo", "ours")
TABLE1_METHOD_LABELS = {"gradient": "Gradient", "bbo": "BBO", "ours": "Ours"}
TABLE1_PAIRS = (("target", "inferred"), ("target", "robot"), ("robot", "inferred"))
TABLE1_PAIR_LABELS = {("target", "inferred"): "Target-Inferred",
                      ("target", "robot"): "Target-Robot",
                      ("robot", "inferred"): "Robot-Inferred"}
TABLE1_THRESHOLDS = (125.0, 175.0)
TABLE1_EPISODES = 150

#: Table I of the paper, typed from it: (pair, method) -> (EMD mean, EMD std, w/n 125 mean,
#: w/n 125 std, w/n 175 mean, w/n 175 std).  EMD in camera px^2, rates in % (bootstrap
#: mean +- std).
PAPER_TABLE1: dict[tuple[str, str], tuple[float, float, float, float, float, float]] = {
    ("target_inferred", "gradient"): (2103.1, 2842.9, 20.0, 4.6, 30.0, 5.3),
    ("target_inferred", "bbo"): (528.8, 1557.5, 38.1, 5.6, 52.7, 5.7),
    ("target_inferred", "ours"): (452.5, 1533.9, 46.7, 5.8, 58.7, 5.7),
    ("target_robot", "gradient"): (2590.7, 3216.4, 17.3, 4.3, 20.6, 4.6),
    ("target_robot", "bbo"): (722.3, 1786.7, 28.0, 5.2, 36.7, 5.5),
    ("target_robot", "ours"): (569.5, 1531.6, 30.0, 5.3, 42.0, 5.7),
    ("robot_inferred", "gradient"): (429.7, 445.1, 26.0, 5.1, 40.7, 5.7),
    ("robot_inferred", "bbo"): (334.8, 402.3, 43.4, 5.7, 54.0, 5.8),
    ("robot_inferred", "ours"): (241.1, 343.1, 53.3, 5.8, 64.7, 5.5),
}

#: The paper's captions, quoted.
PAPER_CAPTIONS = {
    "fig1": ("(a) Robot setup used for the experiment of cable manipulation and examples of RGB "
             "images and binarized images by setting a threshold so that only the cable is "
             "extracted, and binarized images with strings thickened by image processing at "
             "step t and step t+1, respectively. (b) Probabilistic graphical model representing "
             "the dependency between the joint angle J_t and the image I_t."),
    "fig2": "Proposed method and details of the network model",
    "fig3": ("Comparison of inferred image I_inferred with optimized joint angle J*_{t+1} using "
             "gradient-based methods, distance transform, and BBO. Note that because of the "
             "uncertainty in the cable's behavior, inferred image I_inferred of the cable will "
             "be blurry."),
    "fig4": ("Plots of approximate solution of IK and optimized joint angles J*_{t+1} using "
             "gradient method and BBO when the target images I_target are the same, but image "
             "I_t and joint J_t are different."),
    "fig5": "Plots of Pareto solution with multi-objective black-box optimization",
    "fig6": "Example of cost value by EMD",
    "table1": ("The cost is calculated using EMD among the target image I_target, the inferred "
               "image I_inferred, and the images obtained by the robot's motion I_robot. And the "
               "percentage of the EMD cost below the thresholds."),
}


def paper_table1_rows() -> list[dict]:
    """Table I of the paper as rows (pair, method, EMD mean/std, w/n 125 and 175 mean/std)."""
    rows = []
    for a, b in TABLE1_PAIRS:
        for m in TABLE1_METHODS:
            v = PAPER_TABLE1[(f"{a}_{b}", m)]
            rows.append({"pair": TABLE1_PAIR_LABELS[(a, b)], "method": TABLE1_METHOD_LABELS[m],
                         "emd_mean": v[0], "emd_std": v[1], "w125_mean": v[2], "w125_std": v[3],
                         "w175_mean": v[4], "w175_std": v[5]})
    return rows


def paper_direction(pair: str, stat: str, a: str, b: str) -> str:
    """Which way Table I of the paper orders methods `a` and `b` on `stat` ('emd_mean',
    'w125', 'w175') of `pair` ('target_robot', ...): 'greater' when a's value is larger."""
    col = {"emd_mean": 0, "w125": 2, "w175": 4}[stat]
    va, vb = PAPER_TABLE1[(pair, a)][col], PAPER_TABLE1[(pair, b)][col]
    return "greater" if va > vb else "less"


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


# --------------------------------------------------------------------------- verdicts


@dataclass(frozen=True)
class Verdict:
    """A claim 'statistic(A) is `direction` than statistic(B)' judged from the numbers."""

    claim: str
    direction: str
    a: float  # statistic of A
    b: float  # statistic of B (or the fixed reference)
    difference: float  # a - b
    lo: float  # central bootstrap interval of the difference
    hi: float
    level: float
    n_boot: int
    verdict: str

    @property
    def sentence(self) -> str:
        """'holds (difference -120.3, 95 % interval [-200.1, -40.2])'."""
        return (f"{self.verdict} (difference {self.difference:.3g}, "
                f"{self.level * 100:.0f} % bootstrap interval [{self.lo:.3g}, {self.hi:.3g}])")

    def as_row(self) -> dict:
        return {"claim": self.claim, "ours A": self.a, "ours B": self.b,
                "A - B": self.difference, "interval lo": self.lo, "interval hi": self.hi,
                "verdict": self.verdict}


def decide(difference: float, lo: float, hi: float, direction: str) -> str:
    """The rule of the module docstring, from a point difference and its interval."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
    if not np.all(np.isfinite([difference, lo, hi])):
        return DOES_NOT
    sign = 1.0 if direction == "greater" else -1.0
    if sign * difference <= 0:
        return DOES_NOT
    return HOLDS if min(sign * lo, sign * hi) > 0 else PARTLY


def _as_array(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = a[None]
    if a.shape[0] == 0:
        raise ValueError(f"{name} is empty")
    return a


def _interval(boot: np.ndarray, level: float) -> tuple[float, float]:
    boot = boot[np.isfinite(boot)]
    if boot.size == 0:
        return float("nan"), float("nan")
    q = (1 - level) / 2
    return float(np.quantile(boot, q)), float(np.quantile(boot, 1 - q))


def compare(a, b, statistic: Callable[..., np.ndarray], direction: str, *, claim: str = "",
            paired: bool = True, n_boot: int = 2000, seed: int = 0,
            level: float = 0.95) -> Verdict:
    """Judge 'statistic(a) is `direction` ('greater' | 'less') than statistic(b)'.

    `a`, `b`: samples (first axis = episodes or runs; further axes are passed to the
    statistic, e.g. (runs, 3) joint solutions).  `statistic(x, axis)` reduces the first
    axis of x (for a bootstrap batch, x has shape (n_boot, n, ...) and `axis=1`).
    `paired`: a and b were measured on the same episodes (same length), so one set of
    resampled indices serves both."""
    if direction not in DIRECTIONS:
        raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")
    if not 0 < level < 1:
        raise ValueError("level must be in (0, 1)")
    xa, xb = _as_array(a, "a"), _as_array(b, "b")
    if paired and xa.shape[0] != xb.shape[0]:
        raise ValueError(f"paired samples must have the same length, got {xa.shape[0]} and "
                         f"{xb.shape[0]}")
    rng = np.random.default_rng(seed)
    sa, sb = float(statistic(xa, axis=0)), float(statistic(xb, axis=0))
    ia = rng.integers(0, xa.shape[0], size=(n_boot, xa.shape[0]))
    ib = ia if paired else rng.integers(0, xb.shape[0], size=(n_boot, xb.shape[0]))
    with np.errstate(all="ignore"):
        boot = np.asarray(statistic(xa[ia], axis=1), np.float64) - np.asarray(
            statistic(xb[ib], axis=1), np.float64)
    lo, hi = _interval(boot, level)
    diff = sa - sb
    return Verdict(claim, direction, sa, sb, diff, lo, hi, level, n_boot,
                   decide(diff, lo, hi, direction))


def compare_to(a, reference: float, statistic: Callable[..., np.ndarray], direction: str, *,
               claim: str = "", n_boot: int = 2000, seed: int = 0,
               level: float = 0.95) -> Verdict:
    """Judge 'statistic(a) is `direction` than the fixed value `reference`'."""
    xa = _as_array(a, "a")
    rng = np.random.default_rng(seed)
    sa = float(statistic(xa, axis=0))
    idx = rng.integers(0, xa.shape[0], size=(n_boot, xa.shape[0]))
    with np.errstate(all="ignore"):
        boot = np.asarray(statistic(xa[idx], axis=1), np.float64) - reference
    lo, hi = _interval(boot, level)
    diff = sa - reference
    return Verdict(claim, direction, sa, float(reference), diff, lo, hi, level, n_boot,
                   decide(diff, lo, hi, direction))


def combine(verdicts: Sequence[Verdict]) -> str:
    """One verdict for a claim made of several parts: holds when every part holds, does not
    when no part is even in the claimed direction, partly otherwise."""
    vs = [v.verdict for v in verdicts]
    if not vs:
        raise ValueError("no verdicts to combine")
    if all(v == HOLDS for v in vs):
        return HOLDS
    if all(v == DOES_NOT for v in vs):
        return DOES_NOT
    return PARTLY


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


# --------------------------------------------------------------------------- Table I

#: An EMD that could not be computed (an image without cable) counts as a miss at every
#: threshold; it is left out of the mean, and the count is reported.
MISS = 1e300


def as_misses(x) -> np.ndarray:
    """EMD values with NaN replaced by `MISS` (for success rates and CDFs)."""
    a = np.asarray(x, np.float64)
    return np.where(np.isfinite(a), a, MISS)


def _column(df, pair: str, method: str) -> np.ndarray:
    return df.loc[df["method"] == method].sort_values("episode")[f"emd_{pair}"].to_numpy(
        np.float64)


def table1_ours(df, n_boot: int = 1000, seed: int = 0,
                resample_size: int | None = None) -> list[dict]:
    """Our Table I from an evaluation DataFrame (`experiment.load_evaluation`): per pair and
    method the EMD mean +- std (over finite values) and the bootstrap success rates."""
    from . import stats

    rows = []
    for a, b in TABLE1_PAIRS:
        for m in TABLE1_METHODS:
            x = _column(df, f"{a}_{b}", m)
            fin = x[np.isfinite(x)]
            mean, std = stats.mean_std(fin) if fin.size else (float("nan"), float("nan"))
            row = {"pair": TABLE1_PAIR_LABELS[(a, b)], "method": TABLE1_METHOD_LABELS[m],
                   "emd_mean": mean, "emd_std": std, "n": int(x.size),
                   "n_missing": int(x.size - fin.size)}
            for t in TABLE1_THRESHOLDS:
                r = stats.success_rate(as_misses(x), t, n_boot, seed, resample_size)
                row[f"w{t:g}_mean"], row[f"w{t:g}_std"] = r["mean"], r["std"]
            rows.append(row)
    return rows


def table1_side_by_side(df, n_boot: int = 1000, seed: int = 0):
    """Table I in full, the paper's numbers beside ours, as a pandas DataFrame of strings."""
    import pandas as pd

    paper = paper_table1_rows()
    ours = table1_ours(df, n_boot, seed)
    out = []
    for p, o in zip(paper, ours, strict=True):
        out.append({
            ("", "EMD b/w"): p["pair"], ("", "method"): p["method"],
            ("EMD mean ± std", "paper"): f"{p['emd_mean']:.1f} ± {p['emd_std']:.1f}",
            ("EMD mean ± std", "ours"): f"{o['emd_mean']:.1f} ± {o['emd_std']:.1f}",
            ("w/n 125 (%)", "paper"): f"{p['w125_mean']:.1f} ± {p['w125_std']:.1f}",
            ("w/n 125 (%)", "ours"): f"{o['w125_mean']:.1f} ± {o['w125_std']:.1f}",
            ("w/n 175 (%)", "paper"): f"{p['w175_mean']:.1f} ± {p['w175_std']:.1f}",
            ("w/n 175 (%)", "ours"): f"{o['w175_mean']:.1f} ± {o['w175_std']:.1f}",
        })
    frame = pd.DataFrame(out)
    frame.columns = pd.MultiIndex.from_tuples(frame.columns)
    return frame


STAT_FUNCS = {"emd_mean": nanmean, "w125": within(125.0), "w175": within(175.0)}
STAT_LABELS = {"emd_mean": "mean EMD", "w125": "share w/n 125", "w175": "share w/n 175"}

#: The claims of section V-D about Table I: (name, sentence, [(pair, stat, A, B), ...]);
#: each part's claimed direction is the order of A and B in the paper's Table I.
TABLE1_CLAIMS = (
    ("gradient_local_minima",
     "With gradient-based methods the Target-Inferred EMD is much larger than with the other "
     "two (gradient descent falls into local minima)",
     [("target_inferred", "emd_mean", "gradient", "bbo"),
      ("target_inferred", "emd_mean", "gradient", "ours")]),
    ("ours_predicts_better",
     "Between Robot-Inferred, Ours has a smaller mean EMD and larger shares within 125 and "
     "175 than BBO",
     [("robot_inferred", "emd_mean", "ours", "bbo"), ("robot_inferred", "w125", "ours", "bbo"),
      ("robot_inferred", "w175", "ours", "bbo")]),
    ("ours_best_on_robot",
     "When the robot performs the motion (Target-Robot), Ours performs better than the other "
     "methods",
     [("target_robot", stat, "ours", other) for other in ("bbo", "gradient")
      for stat in ("emd_mean", "w125", "w175")]),
)


def table1_verdicts(df, n_boot: int = 2000, seed: int = 0) -> dict[str, dict]:
    """Every claim of `TABLE1_CLAIMS` judged on an evaluation DataFrame: name ->
    {"claim", "parts": [Verdict], "verdict"} (paired bootstrap over episodes)."""
    out = {}
    for name, sentence, parts in TABLE1_CLAIMS:
        vs = []
        for pair, stat, a, b in parts:
            d = paper_direction(pair, stat, a, b)
            label = (f"{pair.replace('_', '-')}: {STAT_LABELS[stat]} of "
                     f"{TABLE1_METHOD_LABELS[a]} {'>' if d == 'greater' else '<'} "
                     f"{TABLE1_METHOD_LABELS[b]}")
            vs.append(compare(_column(df, pair, a), _column(df, pair, b), STAT_FUNCS[stat], d,
                              claim=label, paired=True, n_boot=n_boot, seed=seed))
        out[name] = {"claim": sentence, "parts": vs, "verdict": combine(vs)}
    return out


def verdict_frame(verdicts: Sequence[Verdict]):
    """The parts of one or several claims as a table."""
    import pandas as pd

    return pd.DataFrame([v.as_row() for v in verdicts]).round(3)


# --------------------------------------------------------------------------- scale note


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
