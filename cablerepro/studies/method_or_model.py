"""Method or model: BBO and Ours planned with the simulator as their forward model, beside
the same planners with the learned model, on the same episodes (book/specification.md,
section Method or model).

Table I's planners with the learned model cannot say whether the paper's idea (plan a mean
and a spread of J and score the expected loss, eqs. 3-4) helps, because the learned model
may not predict the cable well enough to tell.  Planned on the simulator itself
(`cablerepro.optimisers.simulated`), the same two planners have a perfect model of the
outcome's distribution, so the difference between them is the method's alone, and each
planner's difference between the simulator and the learned model is the model's cost.

The run (`run`, one file per episode, resumable) plans on the first ``scale.sim_episodes``
episodes of the robot experiment, each executed from the episode's snapshot with its own
random stream like every method of Table I, with the planners' seeds of the main run
(`episodes.PLAN_STREAMS`), so every row pairs with the main run's BBO and Ours:

- ``bbo_sim``, ``ours_sim``: the planners on the simulator with the paper's objective, the
  MSE to I_target (``scale.sim_trials`` trials of ``scale.m_sim`` rollouts; Ours with the
  paper's sigma^2 band ``scale.sigma2_robot``);
- ``bbo_sim_w2``, ``ours_sim_w2``: the same with the EMD the book evaluates with (W2^2) as
  the objective, the oracle's cost.  On sharp outcomes the pixel MSE is lowest for an image
  with no cable at all (an outcome beside I_target counts its cable twice), which the
  planners on the simulator find; W2^2 measures where the cable lies instead;
- ``ours_sim_w2_matched``: ``ours_sim_w2`` with a sigma^2 band matched to the simulator's own
  noise (`matched_band`, from `equivalent_joint_spread`);
- ``bbo_short``, ``ours_short``: BBO and Ours with the learned model at the planners on the
  simulator's budget, which says what the smaller budget costs on the learned model.

`paired_frame` joins them with the main run's BBO, Ours, floors and oracle on the same
episodes; `cells` gives the 2 x 2 table and `method_or_model_verdicts` the verdicts.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import episodes, experiment, paper, stats, store, verdicts
from ..config import Scale
from ..kinematics import JOINT_LIMIT_DEG
from ..optimisers.planners import get_planner
from ..optimisers.references import REFERENCE_METHODS
from ..optimisers.simulated import sim_options
from .floors import equivalent_joint_spread

if TYPE_CHECKING:
    import pandas as pd

#: The methods of the run.
RUN_METHODS = ("bbo_sim", "ours_sim", "bbo_sim_w2", "ours_sim_w2", "ours_sim_w2_matched",
               "bbo_short", "ours_short")
#: The rows of the 2 x 2 table, then those beside it: (planner, its model, its objective,
#: its budget: "paper" (``n_trials`` x ``m_samples``), "sim" (``sim_trials`` x ``m_sim``) or
#: "" for the references).
TABLE_ROWS = {
    "bbo": ("BBO", "learned", "MSE", "paper"),
    "ours": ("Ours", "learned", "MSE", "paper"),
    "bbo_sim": ("BBO", "simulator", "MSE", "sim"),
    "ours_sim": ("Ours", "simulator", "MSE", "sim"),
    "bbo_sim_w2": ("BBO", "simulator", "W2²", "sim"),
    "ours_sim_w2": ("Ours", "simulator", "W2²", "sim"),
    "ours_sim_w2_matched": ("Ours, band matched to the noise", "simulator", "W2²", "sim"),
    "bbo_short": ("BBO", "learned", "MSE", "sim"),
    "ours_short": ("Ours", "learned", "MSE", "sim"),
    "target_joints": ("the target's joints", "none", "", ""),
    "oracle": ("oracle", "simulator", "W2²", ""),
}
def budget(key: str, scale: Scale) -> str:
    """What the row `key` of `TABLE_ROWS` spends on a plan, in words."""
    planner, model, _, which = TABLE_ROWS[key]
    ours = planner.startswith("Ours")
    if key == "oracle":
        return f"{scale.oracle_trials} rollouts"
    if which == "paper":
        return f"{scale.n_trials} trials" + (f" x {scale.m_samples} samples" if ours else "")
    if which == "sim":
        each = "rollouts" if model == "simulator" else "samples"
        return f"{scale.sim_trials} trials" + (
            f" x {scale.m_sim} {each}" if model == "simulator" or ours else "")
    return ""


SPREAD_FILE = "spread.json"
#: The power at which the smallest detectable difference is given.
POWER = 0.8


# ------------------------------------------------------------------ the noise in joint degrees


def band_deg(band) -> tuple[float, float]:
    """A sigma^2 band in degrees of joint spread: J = mu + sigma^2 eps on joints normalised
    by 180 deg, so each joint's standard deviation is 180 sigma^2 deg."""
    lo, hi = (float(v) for v in band)
    return 2 * JOINT_LIMIT_DEG * lo, 2 * JOINT_LIMIT_DEG * hi


def matched_band(equivalent_deg: float, band) -> tuple[float, float]:
    """The sigma^2 band of the same relative width as `band` (the paper's [0.03, 0.05] is
    0.04 -25 % / +25 %) centred where 180 sigma^2 deg is `equivalent_deg`."""
    lo, hi = (float(v) for v in band)
    if not (np.isfinite(equivalent_deg) and equivalent_deg > 0) or not 0 < lo <= hi:
        raise ValueError(f"matched_band needs a positive spread and a band 0 < lo <= hi, got "
                         f"{equivalent_deg!r} and {band!r}")
    centre = float(equivalent_deg) / (2 * JOINT_LIMIT_DEG)
    mid = (lo + hi) / 2
    return centre * lo / mid, centre * hi / mid


# ------------------------------------------------------------------ the run


def run_entries(scale: Scale, band: tuple[float, float]) -> list[episodes.Entry]:
    """The planners of the run (`RUN_METHODS`), each seeded like the main run's planner it
    is (`episodes.PLAN_STREAMS`).  The budgets are passed here, where the run's cache key
    can see them (tests/test_keys.py follows calls, not the registry)."""
    streams = episodes.PLAN_STREAMS
    sim = {"model_label": "simulator", "model_seed": -1}

    def on_sim(name: str, base: str, **options) -> episodes.Entry:
        planner = f"{base}_sim"
        return episodes.Entry(name, get_planner(planner, scale, **{
            **sim_options(planner, scale), **options}), streams[base], **sim)

    return [
        on_sim("bbo_sim", "bbo"), on_sim("ours_sim", "ours"),
        on_sim("bbo_sim_w2", "bbo", objective="w2"), on_sim("ours_sim_w2", "ours", objective="w2"),
        on_sim("ours_sim_w2_matched", "ours", objective="w2", sigma2_range=band),
        episodes.Entry("bbo_short", get_planner("bbo", scale, n_trials=scale.sim_trials),
                         streams["bbo"]),
        episodes.Entry("ours_short", get_planner("ours", scale, n_trials=scale.sim_trials,
                                                   m_samples=scale.m_sim), streams["ours"]),
    ]


def n_run_episodes(scale: Scale) -> int:
    """The episodes the run plans on: the first `scale.sim_episodes` of the experiment's."""
    return min(scale.sim_episodes, scale.n_episodes)


def run(scale: Scale, model_path: str | Path, out: str | Path, *, workers: int | None = None,
        progress: bool = True) -> Path:
    """The run into folder `out` (resumable): the noise in joint degrees first (`SPREAD_FILE`,
    written once), then the planners of `run_entries` on each episode (one file each)."""
    out = Path(out)
    spread_file = out / SPREAD_FILE
    if spread_file.exists():
        spread = json.loads(spread_file.read_text())
    else:
        spread = equivalent_joint_spread(scale.sim_noise, n_states=scale.spread_states,
                                         seed=scale.seed)
        store.atomic_write_json(spread_file, spread)
    band = matched_band(spread["equivalent_deg"], scale.sigma2_robot)
    experiment.evaluate(scale, model_path, out, workers=workers,
                        methods=run_entries(scale, band), progress=progress,
                        references=False, ablation=False, n_episodes=n_run_episodes(scale))
    return out


def load(folder: str | Path) -> tuple[pd.DataFrame, dict]:
    """(the run's rows as a DataFrame, its noise measurement `SPREAD_FILE`)."""
    df, _, _ = experiment.load_evaluation(folder)
    return df, json.loads((Path(folder) / SPREAD_FILE).read_text())


# ------------------------------------------------------------------ the 2 x 2 and its verdicts


def paired_frame(main, run_rows, seed: int) -> pd.DataFrame:
    """The run's rows beside the main run's BBO, Ours, floors and oracle on the run's
    episodes, every planner under model "main" and training seed `seed` (the main run's),
    so `stats.evaluation_cells` pairs them episode by episode.  `main`: the rows of the
    robot experiment (`pipeline.evaluation_frame`), `run_rows`: those of `run`."""
    import pandas as pd

    episodes = set(run_rows["episode"])
    learned = main[(main["model"] == "main") & (main["model_seed"] == seed)
                   & main["method"].isin(["bbo", "ours"]) & main["episode"].isin(episodes)]
    refs = main[(main["model"] == "none") & main["episode"].isin(episodes)]
    missing = episodes - set(learned["episode"])
    if missing:
        raise ValueError(f"the robot experiment has no BBO and Ours rows of training seed {seed} "
                         f"for episode(s) {sorted(missing)[:5]} of the run")
    mine = run_rows.assign(model="main", model_seed=seed)
    return pd.concat([learned, mine, refs], ignore_index=True)


def _score_methods(frame) -> list[str]:
    present = set(frame["method"])
    return [m for m in TABLE_ROWS if m in present and m not in REFERENCE_METHODS]


def cells(frame, fit, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> pd.DataFrame:
    """One row per method of `TABLE_ROWS` on Target-Robot (W2^2): the share within 125 and
    175 paper units at the fitted unit `fit` (with its `level` interval, a bootstrap over the
    paired episodes), the median and mean W2^2 (mm^2) and the unit-free score (random
    command 0, oracle 1; `verdicts.unit_free_scores`)."""
    import pandas as pd

    methods = [m for m in TABLE_ROWS if m in set(frame["method"])]
    vals, eps_seeds, _ = stats.evaluation_cells(frame, "target_robot", "w2",
                                                [*methods, "random"], "main")
    counts = stats.hierarchical_counts(eps_seeds, n_boot, seed)
    ones = np.ones((1, eps_seeds.size))
    scores = verdicts.unit_free_scores(frame, n_boot=n_boot, seed=seed, level=level,
                                       methods=_score_methods(frame)).set_index("key")
    rows = []
    for m in methods:
        x = vals[m]
        planner, model, objective, budget = TABLE_ROWS[m]
        row = {"key": m, "method": verdicts.METHOD_LABELS[m], "planner": planner,
               "model": model, "objective": objective, "budget": budget, "n": int(x.size),
               "no_cable": float(100 * np.mean(~np.isfinite(x)))}
        for t in paper.TABLE1_THRESHOLDS:
            key = f"w{t:g}"
            lo, hi = stats.interval(verdicts.stat_of(key, x, counts, fit.width_px, "w2"), level)
            row.update({key: float(verdicts.stat_of(key, x, ones, fit.width_px, "w2")[0]),
                        f"{key}_lo": lo, f"{key}_hi": hi})
        fin = x[np.isfinite(x)]
        row["median_w2"] = float(stats.weighted_median(x, ones)[0])  # a miss counts as +inf
        row["mean_w2"] = float(np.mean(fin)) if fin.size else float("nan")
        if m in scores.index:
            row.update(score=float(scores.loc[m, "score"]), score_lo=float(scores.loc[m, "lo"]),
                       score_hi=float(scores.loc[m, "hi"]))
        rows.append(row)
    return pd.DataFrame(rows)


def detectable(v: verdicts.Verdict, power: float = POWER) -> float:
    """The smallest difference this comparison detects with probability `power` at its
    level (two-sided): (z_{1-alpha/2} + z_power) times the bootstrap spread of the paired
    difference."""
    return float((verdicts.z_value(v.level) + verdicts.z_value(2 * power - 1)) * v.boot_sd)


@dataclass(frozen=True)
class Comparison:
    """One verdict of the study: its claim, the parts (Table I's three statistics on
    Target-Robot), their combined verdict and each part's smallest detectable difference."""

    name: str
    claim: str
    parts: list
    verdict: str
    detectable: list

    @property
    def sentence(self) -> str:
        return f"{self.verdict}: " + "; ".join(
            f"{p.claim.split(': ', 1)[-1]}, {p.sentence}" for p in self.parts)


#: The study's claims: (name, sentence, A, B, claimed effect: "paper" for the paper's own
#: Ours - BBO difference on Target-Robot, None for 10 % of B's statistic).
CLAIMS = (
    ("perfect", "With a perfect model (the simulator), Ours beats BBO", "ours_sim", "bbo_sim",
     "paper"),
    ("perfect_w2", "With a perfect model and the W2² objective, Ours beats BBO", "ours_sim_w2",
     "bbo_sim_w2", "paper"),
    ("learned", "With the learned model, Ours beats BBO", "ours", "bbo", "paper"),
    ("cost_bbo", "The learned model costs BBO: BBO lands closer with the simulator as its model",
     "bbo_sim", "bbo", None),
    ("cost_ours", "The learned model costs Ours: Ours lands closer with the simulator as its "
     "model", "ours_sim", "ours", None),
    ("cost_bbo_w2", "BBO lands closer with the simulator as its model and W2² as its objective "
     "than with the learned model", "bbo_sim_w2", "bbo", None),
    ("cost_ours_w2", "Ours lands closer with the simulator as its model and W2² as its "
     "objective than with the learned model", "ours_sim_w2", "ours", None),
    ("matched", "With a perfect model, the W2² objective and a sigma² band matched to the "
     "simulator's noise, Ours beats BBO", "ours_sim_w2_matched", "bbo_sim_w2", "paper"),
    ("budget_bbo", "The short budget costs BBO: with the learned model, BBO lands closer with "
     "its full budget", "bbo", "bbo_short", None),
    ("budget_ours", "The short budget costs Ours: with the learned model, Ours lands closer "
     "with its full budget", "ours", "ours_short", None),
)


def method_or_model_verdicts(frame, fit, n_boot: int = 2000, seed: int = 0,
                             level: float = 0.95) -> dict[str, Comparison]:
    """Every claim of `CLAIMS` whose methods `frame` holds, decided by the rule
    (`verdicts.decide`) on Table I's three statistics on Target-Robot (mean W2^2, shares
    within 125 and 175 at `fit`'s unit), paired within episode, and combined
    (`verdicts.combine`)."""
    present = set(frame["method"])
    out = {}
    for name, claim, a, b, effect in CLAIMS:
        if a not in present or b not in present:
            continue
        vals, eps_seeds, _ = stats.evaluation_cells(frame, "target_robot", "w2", [a, b], "main")
        counts = stats.hierarchical_counts(eps_seeds, n_boot, seed)
        ep_counts = verdicts.main_seed_counts(eps_seeds, n_boot, seed + 1)
        ones = np.ones((1, eps_seeds.size))
        parts = []
        for stat in verdicts.STATS:
            sb = float(verdicts.stat_of(stat, vals[b], ones, fit.width_px, "w2")[0])
            eff = (verdicts.paper_effect("target_robot", stat, "ours", "bbo", sb)
                   if effect == "paper" else None)
            parts.append(verdicts.compare_cells(
                vals[a], vals[b], eps_seeds, stat, verdicts.stat_direction(stat),
                width_px=fit.width_px, cost="w2", counts=counts, seed=seed, level=level,
                effect=eff, claim=f"{claim}: {verdicts.STAT_LABELS[stat]}",
                a_label=verdicts.METHOD_LABELS[a], b_label=verdicts.METHOD_LABELS[b],
                episode_counts=ep_counts))
        out[name] = Comparison(name, claim, parts, verdicts.combine(parts),
                               [detectable(p) for p in parts])
    return out


#: Each claim of `CLAIMS` in a few words, for a table.
CLAIM_LABELS = {"perfect": "Ours vs BBO, simulator, MSE",
                "perfect_w2": "Ours vs BBO, simulator, W2²",
                "learned": "Ours vs BBO, learned model",
                "cost_bbo": "BBO: simulator (MSE) vs learned",
                "cost_ours": "Ours: simulator (MSE) vs learned",
                "cost_bbo_w2": "BBO: simulator (W2²) vs learned",
                "cost_ours_w2": "Ours: simulator (W2²) vs learned",
                "matched": "Ours (matched band) vs BBO, simulator, W2²",
                "budget_bbo": "BBO: full vs short budget", "budget_ours": "Ours: full vs short budget"}


def _signed(x: float, fmt: str) -> str:
    x = verdicts.shown(x)
    if np.isnan(x):
        return "n/a"
    if np.isinf(x):
        return "+∞" if x > 0 else "−∞"
    return "0" if x == 0 else format(x, "+" + fmt).replace("-", "−")


def verdict_rows(comparisons: dict[str, Comparison]) -> pd.DataFrame:
    """One row per comparison, for reading: what is compared, the verdict, and per statistic
    A - B with its 95 % interval; beside the share within 125, the smallest difference these
    episodes detect (`detectable`)."""
    import pandas as pd

    rows = []
    for c in comparisons.values():
        mean, w125, w175 = c.parts

        def diff(p, fmt):
            return f"{_signed(p.difference, fmt)} [{_signed(p.lo, fmt)}, {_signed(p.hi, fmt)}]"

        rows.append({"comparison (A vs B)": CLAIM_LABELS.get(c.name, c.claim),
                     "verdict": c.verdict,
                     "w/n 125, A − B (points)": diff(w125, ".3g"),
                     "detectable (points)": f"{c.detectable[1]:.0f}",
                     "w/n 175, A − B (points)": diff(w175, ".3g"),
                     "mean W2², A − B (mm²)": diff(mean, ",.0f")})
    return pd.DataFrame(rows)


# ------------------------------------------------------------------ the answer, in words


def _pct(x: float) -> str:
    return "n/a" if not np.isfinite(x) else f"{x:.3g} %"


def _points(v: verdicts.Verdict) -> str:
    return (f"{verdicts.signed(v.difference)} points (95 % interval {verdicts.signed(v.lo)} to "
            f"{verdicts.signed(v.hi)})")


@dataclass(frozen=True)
class Answer:
    """Does Ours beat BBO, and why: the study's numbers (`cells`, by key) and verdicts
    (`method_or_model_verdicts`) said in a few sentences (`sentences`), each number also a
    value to glue (`values`)."""

    cells: object  # DataFrame indexed by method key
    comparisons: dict
    n_episodes: int

    def share(self, key: str, t: str = "w125") -> float:
        return float(self.cells.loc[key, t]) if key in self.cells.index else float("nan")

    def values(self) -> dict[str, float]:
        """Numbers the pages glue: shares within 125 and 175 (%), their intervals, the
        medians (mm^2) and the scores of every row; each comparison's share-within-125
        difference (points) with its interval and smallest detectable difference."""
        out: dict[str, float] = {"n_episodes": float(self.n_episodes)}
        for key, row in self.cells.iterrows():
            for col in ("w125", "w125_lo", "w125_hi", "w175", "median_w2", "score", "no_cable"):
                if col in row and np.isfinite(row[col]):
                    out[f"{key}_{col}"] = float(row[col])
        for name, c in self.comparisons.items():
            share = c.parts[1]
            out.update({f"{name}_diff": share.difference, f"{name}_lo": share.lo,
                        f"{name}_hi": share.hi, f"{name}_detectable": c.detectable[1]})
        return out

    def no_cable(self, key: str) -> float:
        """The share (%) of `key`'s outcomes with no cable in view."""
        return float(self.cells.loc[key, "no_cable"]) if key in self.cells.index else float("nan")

    def reading(self, numbers: bool = False) -> str:
        """What the verdicts say about the paper's idea and about the model: the idea from
        the planners on the simulator with the W2^2 objective where they ran (the paper's
        MSE cannot rank sharp outcomes, `markdown`), else with the MSE; with `numbers`, the
        model's verdicts come with the change in the share within 125 and its interval."""
        c = self.comparisons
        key = "perfect_w2" if "perfect_w2" in c else "perfect"
        perfect, learned = c[key], c["learned"]
        how = "with a perfect model" + (" and a cost that sees where the cable lies"
                                        if key == "perfect_w2" else "")
        if perfect.verdict == verdicts.HOLDS:
            idea = (f"{how}, the spread term does make Ours better than BBO, so the paper's idea "
                    "works here" + (", and the learned model is what keeps it from showing in "
                                    "Table I" if learned.verdict != verdicts.HOLDS
                                    else ", with the learned model too"))
        elif perfect.verdict == verdicts.DOES_NOT:
            idea = (f"even {how}, Ours does not beat BBO, so in this simulator the paper's "
                    "spread term does not help, whatever the model")
        elif perfect.verdict == verdicts.PARTLY:
            idea = (f"{how}, Ours beats BBO on some of Table I's statistics but not on all, so "
                    "the spread term's help is not clear-cut")
        else:
            idea = (f"{how}, these {self.n_episodes} episodes cannot tell whether the spread term "
                    "helps: they resolve a difference in the share within 125 of about "
                    f"{perfect.detectable[1]:.0f} points, and the paper claims "
                    f"{perfect.parts[1].effect:.0f}")
        ckeys = [k for k in (("cost_bbo_w2", "cost_ours_w2") if key == "perfect_w2"
                             else ("cost_bbo", "cost_ours")) if k in c]
        costs = [c[k].verdict for k in ckeys]
        said = "; ".join(f"{'BBO' if 'bbo' in k else 'Ours'} {c[k].verdict}"
                         + (f", {_points(c[k].parts[1])} within 125" if numbers else "")
                         for k in ckeys)
        all_hold = bool(costs) and all(v == verdicts.HOLDS for v in costs)
        none_hold = bool(costs) and all(v == verdicts.DOES_NOT for v in costs)
        if all_hold:
            model = "each planner lands measurably closer with the simulator as its model"
        elif none_hold:
            model = "neither planner lands closer with the simulator as its model"
        elif any(v in (verdicts.HOLDS, verdicts.PARTLY) for v in costs):
            model = ("with the simulator as their model the planners land closer on some of "
                     "Table I's statistics, not on all")
        else:
            model = ("whether the planners land closer with the simulator as their model is "
                     "not decided by these episodes")
        if costs and (numbers or not (all_hold or none_hold)):
            model += f" ({said})"
        return f"{idea[0].upper()}{idea[1:]}; {model}."

    def markdown(self) -> str:
        """The answer as a short MyST list (glue it with ``{glue:md}`` and ``:format: myst``):
        with the learned model; with the simulator as the model, under the paper's objective
        and under W2^2; what that says."""
        c = self.comparisons
        learned, perfect = c["learned"], c["perfect"]
        lines = [
            f"- **With the learned forward model**, Ours lands within 125 paper units of "
            f"$I_{{target}}$ in {_pct(self.share('ours'))} of the study's {self.n_episodes} "
            f"episodes (the robot experiment's first, at one training seed: not Table I's "
            f"numbers) and BBO in {_pct(self.share('bbo'))}: *Ours beats BBO* "
            f"**{learned.verdict}** (going "
            f"back to the target's joints: {_pct(self.share('target_joints'))}; the oracle, "
            f"which searches the simulator: {_pct(self.share('oracle'))}).",
            f"- **With the simulator itself as their model** and the paper's objective (the "
            f"pixel MSE), Ours lands there in {_pct(self.share('ours_sim'))} and BBO in "
            f"{_pct(self.share('bbo_sim'))}: **{perfect.verdict}**.",
        ]
        gone = max(self.no_cable("bbo_sim"), self.no_cable("ours_sim"))
        if np.isfinite(gone) and gone >= 25:
            lines[-1] += (f"  {_pct(self.no_cable('bbo_sim'))} of BBO's and "
                          f"{_pct(self.no_cable('ours_sim'))} of Ours' outcomes leave no cable "
                          "in view: on a sharp image the MSE is lowest with the cable gone, as a "
                          "cable beside $I_{target}$ is counted twice, where it is and where it "
                          "is missing.")
        if "perfect_w2" in c:
            lines.append(f"- **With the simulator as their model and W2² as the objective** "
                         f"(where the cable lies), Ours lands there in "
                         f"{_pct(self.share('ours_sim_w2'))} and BBO in "
                         f"{_pct(self.share('bbo_sim_w2'))}: **{c['perfect_w2'].verdict}**.")
        lines.append(f"- **What that says**: {self.reading(numbers=True)}")
        return "\n".join(lines)


def answer(frame, fit, n_boot: int = 2000, seed: int = 0, level: float = 0.95) -> Answer:
    """The `Answer` of a paired frame (`paired_frame`) at the fitted unit `fit`."""
    return Answer(cells(frame, fit, n_boot, seed, level).set_index("key"),
                  method_or_model_verdicts(frame, fit, n_boot, seed, level),
                  int(frame["episode"].nunique()))
