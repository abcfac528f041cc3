"""The paper's EMD unit, fitted once, and the curves that need no unit (paper section V-D).

The paper does not say on which image, nor with which cost, its EMD was computed.  We take
its unit to be the pixel of an image `width_px` wide spanning the table's 785 mm, so one paper
pixel is s = 785 / width_px mm, and a paper value v is v s^2 mm^2 under W2^2 (squared
Euclidean cost) and v s mm under W1 (Euclidean cost).  Our EMDs are in mm^2 (W2^2) and mm (W1).

- `fit_paper_unit`: the one unknown, width_px, fitted to the paper's Gradient rows (Target-
  Inferred and Target-Robot EMD means: the method least shaped by the model), per cost, by
  least squares on the logs of the two means; with a bootstrap interval over episodes (and over
  model seeds where there are several).  The other seven rows of Table I are then predictions.
- `paper_unit_predictions`: per Table I row, the paper's value beside ours in the fitted unit.
- `share_curves`: each method's share within a threshold, for every threshold in mm (the RMS
  cable shift, sqrt of W2^2, on the W2 axis), with bootstrap bands; `paper_points` places the
  paper's shares on that axis at the fitted unit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from . import paper, stats
from .emd import COSTS
from .kinematics import WORKSPACE_MM
from .optimisers.references import REFERENCE_METHODS

if TYPE_CHECKING:
    import pandas as pd

TABLE_WIDTH_MM = float(WORKSPACE_MM[0])
COST_POWER = {"w2": 2, "w1": 1}
COST_UNIT = {"w2": "mm²", "w1": "mm"}
COST_LABEL = {"w2": "W2² (squared Euclidean cost)", "w1": "W1 (Euclidean cost)"}
#: The x-axis of `share_curves`: RMS cable shift sqrt(W2^2) for W2, W1 itself for W1; both mm.
AXIS_LABEL = {"w2": "RMS cable shift √(W2²) (mm)", "w1": "W1 (mm)"}
#: The declared range of widths of the paper's EMD image [choice]: 64 px (a tenth of the
#: camera's 640) to 640 px (the full camera image).
PAPER_WIDTHS = (64, 96, 128, 192, 256, 384, 512, 640)
FIT_ROWS = (("target_inferred", "gradient"), ("target_robot", "gradient"))


def _check_cost(cost: str) -> None:
    if cost not in COSTS:
        raise ValueError(f"cost must be one of {COSTS}, got {cost!r}")


def mm_per_px(width_px: float) -> float:
    """The size (mm) of one pixel of an image `width_px` wide over the table's width."""
    if not np.isfinite(width_px) or width_px <= 0:
        raise ValueError(f"width_px must be a positive number, got {width_px!r}")
    return TABLE_WIDTH_MM / float(width_px)


def paper_to_mm(value, width_px: float, cost: str) -> Any:
    """A paper EMD value (paper pixels) in our unit: mm^2 under 'w2', mm under 'w1'."""
    _check_cost(cost)
    return np.asarray(value, np.float64) * mm_per_px(width_px) ** COST_POWER[cost]


def mm_to_paper(value, width_px: float, cost: str) -> Any:
    """Our EMD (mm^2 under 'w2', mm under 'w1') in paper pixels of an image `width_px` wide."""
    _check_cost(cost)
    return np.asarray(value, np.float64) / mm_per_px(width_px) ** COST_POWER[cost]


def to_axis(value, cost: str) -> Any:
    """An EMD in the x-axis unit of `share_curves` (mm): sqrt under 'w2', itself under 'w1'."""
    _check_cost(cost)
    v = np.asarray(value, np.float64)
    return np.sqrt(v) if cost == "w2" else v


def threshold_mm(threshold: float, width_px: float, cost: str) -> float:
    """A paper threshold (125, 175) in our unit (mm^2 or mm) at width `width_px`."""
    return float(paper_to_mm(threshold, width_px, cost))


# --------------------------------------------------------------------------- the fit


@dataclass(frozen=True)
class UnitFit:
    """The fitted width of the paper's EMD image for one cost."""

    cost: str
    width_px: float
    lo: float  # central bootstrap interval of the width
    hi: float
    level: float
    n_boot: int
    n_seeds: int
    n_cells: int
    #: width implied by each fitted row alone: 'target_inferred', 'target_robot'
    row_widths: dict = field(default_factory=dict)
    #: our Gradient means (mm^2 or mm) the fit used
    ours: dict = field(default_factory=dict)
    method: str = ("least squares on log values: log(ours) = log(paper) + k log(785 mm / width), "
                   "k = 2 for W2^2, 1 for W1, over the two Gradient means")

    @property
    def unit(self) -> str:
        return COST_UNIT[self.cost]

    @property
    def mm_per_px(self) -> float:
        return mm_per_px(self.width_px)

    def thresholds(self, which: str = "point") -> dict[float, float]:
        """The paper's thresholds (125, 175) in mm^2 (W2) or mm (W1): at the fitted width
        ('point') or at the ends of its interval ('lo' / 'hi' give the smaller / larger)."""
        w = {"point": self.width_px, "lo": self.hi, "hi": self.lo}[which]
        return {t: threshold_mm(t, w, self.cost) for t in paper.TABLE1_THRESHOLDS}

    def thresholds_axis(self, which: str = "point") -> dict[float, float]:
        """The thresholds on the x-axis of `share_curves` (mm)."""
        return {t: float(to_axis(v, self.cost)) for t, v in self.thresholds(which).items()}

    def to_paper(self, value) -> Any:
        return mm_to_paper(value, self.width_px, self.cost)

    @property
    def sentence(self) -> str:
        t = self.thresholds()
        tl = ", ".join(f"{k:g} → {v:.3g} {self.unit}" for k, v in t.items())
        return (f"{COST_LABEL[self.cost]}: the paper's EMD image is {self.width_px:.0f} px wide "
                f"({self.level * 100:.0f} % interval {self.lo:.0f}–{self.hi:.0f} px; "
                f"{self.mm_per_px:.2f} mm per paper pixel), so its thresholds are {tl}")


def _fit_width(means: np.ndarray, paper_means: np.ndarray, cost: str) -> np.ndarray:
    """Least squares on logs: k log s = mean(log(ours / paper)); width = 785 / s.  means
    (..., 2) -> width (...)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        log_s = np.mean(np.log(means / paper_means), axis=-1) / COST_POWER[cost]
        return TABLE_WIDTH_MM / np.exp(log_s)


def fit_paper_unit(df, cost: str = "w2", n_boot: int = 2000, seed: int = 0, level: float = 0.95,
                   model: str = "main") -> UnitFit:
    """Fit the width (px) of the paper's EMD image to its Gradient rows for `cost` ('w2'|'w1').

    The bootstrap resamples model seeds, then episodes within seed (`stats.hierarchical_counts`),
    the two rows jointly (they come from the same episodes)."""
    _check_cost(cost)
    if not 0 < level < 1:
        raise ValueError("level must be in (0, 1)")
    pairs = [p for p, _ in FIT_ROWS]
    cols, seeds = [], None
    for pair in pairs:
        v, s, e = stats.evaluation_cells(df, pair, cost, ["gradient"], model)
        cols.append((v["gradient"], s, e))
    if not (np.array_equal(cols[0][1], cols[1][1]) and np.array_equal(cols[0][2], cols[1][2])):
        raise ValueError("Gradient's Target-Inferred and Target-Robot rows are not the same cells")
    x = np.stack([c[0] for c in cols], axis=1)
    seeds = cols[0][1]
    paper_means = np.array([paper.table1_value(p, m, "emd_mean") for p, m in FIT_ROWS])
    w1 = np.ones((1, x.shape[0]))
    means = np.stack([stats.weighted_mean(x[:, j], w1)[0] for j in range(2)])
    # A row whose every EMD is undefined (e.g. a barely trained model whose predictions never
    # rise above the EMD floor) cannot take part; the fit then rests on the other row alone.
    used = np.isfinite(means) & (means > 0)
    if not used.any():
        raise ValueError(f"Gradient's {cost} EMD means must be positive and finite to fit the "
                         f"paper's unit, got {dict(zip(pairs, means, strict=True))}")
    width = float(_fit_width(means[used], paper_means[used], cost))
    counts = stats.hierarchical_counts(seeds, n_boot, seed)
    boot_means = np.stack([stats.weighted_mean(x[:, j], counts) for j in range(2)], axis=1)
    boot = _fit_width(boot_means[:, used], paper_means[used], cost)
    boot = boot[np.isfinite(boot)]
    q = (1 - level) / 2
    lo, hi = (float(np.quantile(boot, q)), float(np.quantile(boot, 1 - q))) if boot.size else (
        float("nan"), float("nan"))
    row_widths = {p: float(_fit_width(means[j:j + 1], paper_means[j:j + 1], cost)) if used[j]
                  else float("nan") for j, p in enumerate(pairs)}
    return UnitFit(cost, width, lo, hi, level, n_boot, int(np.unique(seeds).size), int(x.shape[0]),
                   row_widths, dict(zip(pairs, map(float, means), strict=True)))


def fit_both(df, n_boot: int = 2000, seed: int = 0, level: float = 0.95,
             model: str = "main") -> dict[str, UnitFit]:
    """`fit_paper_unit` for each cost: {'w2': UnitFit, 'w1': UnitFit}."""
    return {c: fit_paper_unit(df, c, n_boot, seed, level, model) for c in COSTS}


# --------------------------------------------------------------------------- predictions


def paper_unit_predictions(df, fit: UnitFit, n_boot: int = 1000, seed: int = 0,
                           model: str = "main") -> pd.DataFrame:
    """Table I's nine rows: the paper's value beside ours converted to the fitted paper unit.

    Columns: pair, method, role ('fitted' for the two Gradient rows the unit was fitted to,
    'predicted' for the other seven), paper_mean, ours_mean (mm^2 or mm), ours_mean_paper_unit,
    ratio (ours in paper unit / paper), and per threshold t (125, 175): paper_w{t}, ours_w{t}
    (our share within t at the fitted unit, %), ours_w{t}_std (two-level bootstrap std) and
    diff_w{t} (ours - paper, points)."""
    import pandas as pd

    rows = []
    for a, b in paper.TABLE1_PAIRS:
        pair = f"{a}_{b}"
        vals, seeds, _ = stats.evaluation_cells(df, pair, fit.cost, paper.TABLE1_METHODS, model)
        counts = stats.hierarchical_counts(seeds, n_boot, seed)
        for m in paper.TABLE1_METHODS:
            x = vals[m]
            mean = float(stats.weighted_mean(x, np.ones((1, x.size)))[0])
            p_mean = paper.table1_value(pair, m, "emd_mean")
            row = {"pair": paper.TABLE1_PAIR_LABELS[(a, b)],
                   "method": paper.TABLE1_METHOD_LABELS[m],
                   "role": "fitted" if (pair, m) in FIT_ROWS else "predicted",
                   "paper_mean": p_mean, "ours_mean": mean,
                   "ours_mean_paper_unit": float(fit.to_paper(mean)),
                   "ratio": float(fit.to_paper(mean)) / p_mean}
            for t, t_mm in fit.thresholds().items():
                share = float(stats.weighted_share(x, np.ones((1, x.size)), [t_mm])[0, 0])
                boot = stats.weighted_share(x, counts, [t_mm])[:, 0]
                p_share = paper.table1_value(pair, m, f"w{t:g}_mean")
                row |= {f"paper_w{t:g}": p_share, f"ours_w{t:g}": share,
                        f"ours_w{t:g}_std": float(np.std(boot, ddof=1)) if n_boot > 1 else 0.0,
                        f"diff_w{t:g}": share - p_share}
            rows.append(row)
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- curves


def _methods_for(pair: str, methods) -> list[str]:
    if methods is not None:
        return list(methods)
    # the floors and the oracle have no inferred image: they are shown for Target-Robot only
    return list(paper.TABLE1_METHODS) + (list(REFERENCE_METHODS) if pair == "target_robot" else [])


def share_curves(df, cost: str = "w2", thresholds_mm=None, n_boot: int = 1000, seed: int = 0,
                 level: float = 0.95, model: str = "main", pairs=None, methods=None) -> dict:
    """Each method's share (%) within every threshold, on the x-axis in mm (the RMS cable
    shift sqrt(W2^2) for 'w2', W1 for 'w1'), with a central `level` two-level bootstrap band.

    Returns {"cost", "axis_label", "thresholds_mm" (T,), "curves": {(pair, method): {"share",
    "lo", "hi" (T,), "n", "n_missing", "n_seeds"}}}.  `pairs`: EMD pairs ('target_robot', ...;
    default all three); `methods`: default the planners, plus the floors and the oracle on
    Target-Robot (which has no inferred image); a method absent from `df` is skipped."""
    _check_cost(cost)
    if not 0 < level < 1:
        raise ValueError("level must be in (0, 1)")
    pairs = [f"{a}_{b}" for a, b in paper.TABLE1_PAIRS] if pairs is None else list(pairs)
    present = set(df["method"].unique())
    data = {}
    for pair in pairs:
        ms = [m for m in _methods_for(pair, methods) if m in present]
        if not ms:
            continue
        vals, seeds, _ = stats.evaluation_cells(df, pair, cost, ms, model)
        data[pair] = (vals, seeds)
    if not data:
        raise ValueError("no method of the evaluation frame has values for these pairs")
    if thresholds_mm is None:
        allv = np.concatenate([to_axis(v, cost) for vals, _ in data.values()
                               for v in vals.values()])
        allv = allv[np.isfinite(allv) & (allv > 0)]
        lo = float(allv.min()) if allv.size else 1.0
        hi = float(allv.max()) if allv.size else 10.0
        thresholds_mm = np.geomspace(max(lo, 1e-3), max(hi, lo * 10), 200)
    t = np.asarray(thresholds_mm, np.float64).ravel()
    if t.size == 0 or not np.all(np.isfinite(t)) or np.any(t < 0):
        raise ValueError("thresholds_mm must be a non-empty grid of finite values >= 0")
    t_cost = t ** 2 if cost == "w2" else t  # compare in the EMD's own unit
    q = (1 - level) / 2
    curves = {}
    for pair, (vals, seeds) in data.items():
        counts = stats.hierarchical_counts(seeds, n_boot, seed)
        for m, x in vals.items():
            point = stats.weighted_share(x, np.ones((1, x.size)), t_cost)[0]
            boot = stats.weighted_share(x, counts, t_cost)
            curves[(pair, m)] = {"share": point, "lo": np.quantile(boot, q, axis=0),
                                 "hi": np.quantile(boot, 1 - q, axis=0), "n": int(x.size),
                                 "n_missing": int(np.sum(~np.isfinite(x))),
                                 "n_seeds": int(np.unique(seeds).size)}
    return {"cost": cost, "axis_label": AXIS_LABEL[cost], "thresholds_mm": t, "level": level,
            "curves": curves}


def paper_points(fit: UnitFit) -> list[dict]:
    """The paper's shares placed on the x-axis of `share_curves` at the fitted unit: per
    (pair, method, threshold) the share +- its printed std, at x_mm (and x_lo_mm..x_hi_mm, the
    threshold at the ends of the fitted width's interval)."""
    out = []
    t_pt, t_lo, t_hi = fit.thresholds_axis("point"), fit.thresholds_axis("lo"), \
        fit.thresholds_axis("hi")
    for a, b in paper.TABLE1_PAIRS:
        pair = f"{a}_{b}"
        for m in paper.TABLE1_METHODS:
            for t in paper.TABLE1_THRESHOLDS:
                out.append({"pair": pair, "method": m, "threshold": t, "x_mm": t_pt[t],
                            "x_lo_mm": t_lo[t], "x_hi_mm": t_hi[t],
                            "share": paper.table1_value(pair, m, f"w{t:g}_mean"),
                            "share_std": paper.table1_value(pair, m, f"w{t:g}_std")})
    return out
