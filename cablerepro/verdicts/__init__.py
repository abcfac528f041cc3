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
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .. import stats
from ..paper import TABLE1_METHOD_LABELS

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
#: (`studies.method_or_model`).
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


def signed(x: float) -> str:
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
        iv = f"{self.level * 100:.0f} % interval [{signed(self.lo)}, {signed(self.hi)}]"
        d = f"{self.a_label} − {self.b_label} = {signed(self.difference)}"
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




# --------------------------------------------------------------------------- comparisons


def _as_array(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = a[None]
    if a.shape[0] == 0:
        raise ValueError(f"{name} is empty")
    return a


def default_effect(b: float, effect: float | None, rel_effect: float) -> float:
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
    lo, hi = stats.interval(boot, level)
    return make_verdict(claim, direction, sa, sb, lo, hi, level=level, n_boot=n_boot,
                        effect=default_effect(sb, effect, rel_effect), a_label=a_label,
                        b_label=b_label, boot_sd=stats.boot_sd(boot))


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
    lo, hi = stats.interval(boot, level)
    return make_verdict(claim, direction, sa, float(reference), lo, hi, level=level,
                        n_boot=n_boot, effect=default_effect(reference, effect, rel_effect),
                        a_label=a_label, b_label=b_label)



def z_value(level: float) -> float:
    """The standard normal quantile of a two-sided `level` interval (1.96 at 0.95)."""
    return _pystats.NormalDist().inv_cdf(1 - (1 - level) / 2)


# The verdicts on the paper's claims, each kind in its module: Table I's (`table1`), the
# figures' (`figures`), and those the paper's own printed numbers support (`paper_numbers`).
from .figures import (  # noqa: E402
    forward_model_baselines,
    solutions_change_test,
    solutions_region_test,
)
from .paper_numbers import (  # noqa: E402
    PAPER_COMPARISONS,
    paper_own_claims,
    paper_own_summary,
    paper_own_table,
    paper_own_tests,
)
from .table1 import (  # noqa: E402
    CLAIM_TITLES,
    MISS,
    STAT_LABELS,
    STATS,
    TABLE1_CLAIMS,
    ClaimVerdict,
    as_misses,
    claim_verdicts,
    claims_summary,
    compare_cells,
    is_paired,
    main_seed_counts,
    model_comparison,
    paper_effect,
    part_label,
    stat_direction,
    stat_of,
    table1_ours,
    table1_side_by_side,
    table1_verdicts,
    unit_free_scores,
)

__all__ = [
    "CLAIM_TITLES", "ClaimVerdict", "DEFAULT_REL_EFFECT", "DIRECTIONS", "FLOOR_LABELS",
    "METHOD_LABELS", "MISS", "PAPER_COMPARISONS", "REASONS", "SIM_LABELS", "STATS",
    "STAT_LABELS", "TABLE1_CLAIMS", "VERDICTS", "Verdict", "as_misses", "claim_verdicts",
    "claims_summary", "combine", "compare", "compare_cells", "compare_to", "decide",
    "decide_reason", "default_effect", "forward_model_baselines", "is_paired", "main_seed_counts",
    "make_verdict", "model_comparison", "paper_effect", "paper_own_claims", "paper_own_summary",
    "paper_own_table", "paper_own_tests", "part_label", "shown", "signed",
    "solutions_change_test", "solutions_region_test", "stat_direction", "stat_of", "table1_ours",
    "table1_side_by_side", "table1_verdicts", "unit_free_scores", "z_value",
]
