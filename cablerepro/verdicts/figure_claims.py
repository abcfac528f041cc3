"""The paper's claims about its Figs. 2-5, each decided by one function that the figure's page
and the summary page both call, so the two show one set of numbers.

A `FigureClaim` holds the claim in plain words, what the paper reports for it (its words, or
its printed numbers where it has some), the `Verdict` of every part and how each part's
numbers read.  The claim's verdict combines its parts by the book's rule (`combine`).
`figure_claims_markdown` is the summary page's table of them."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .. import joint_regions as jr
from .. import stats
from ..kinematics import JOINT_LIMIT_DEG
from ..paper import TABLE1_METHODS, figure, table1_value
from . import Verdict, combine, compare, compare_to, is_paired
from .figures import forward_model_baselines, solutions_change_test, solutions_region_test

#: How a part's statistics read: the number format, the unit of A and B, and the unit of
#: their difference.
NUMBER_FORMATS = {"mse": ("{:.4f}", "", ""), "share": ("{:.1f}", " %", " points"),
                  "crowding": ("{:.2f}", "", ""), "count": ("{:.0f}", "", ""),
                  "deg": ("{:.1f}", " deg", " deg"), "rho": ("{:.2f}", "", "")}
#: The smallest change of the mean BBO solution taken to be a change (Fig. 4) [choice].
CHANGE_DEG = 5.0
#: The level of the figures' intervals and of Fig. 4's permutation test.
LEVEL = 0.95

#: Each figure claim in a few words (the answer's names of them).
SHORT = {
    "fig2_dynamics": "the network learns how the cable moves",
    "fig2_baselines": "its predictions beat images that need no model",
    "fig3_bbo": "BBO beats gradient descent",
    "fig3_dt": "the distance transform helps in some cases",
    "fig4_region": "BBO's solutions form a region, the gradient's a few narrow spots",
    "fig4_change": "BBO's solutions change with the start",
    "fig5_loss": "the expected loss grows with σ²",
}
#: Each figure claim in plain words (the summary's names of them).
TITLES = {
    "fig2_dynamics": "The network learns how the cable moves: its prediction is closer to what "
                     "the robot did than the cable left where it was",
    "fig2_baselines": "The prediction beats images that need no model (a check of this book's, "
                      "which the paper takes for granted)",
    "fig3_bbo": "BBO finds joints whose predicted image is closer to the target than gradient descent's",
    "fig3_dt": "The distance transform helps gradient descent in some cases and not in others",
    "fig4_region": "BBO's solutions spread over a region; gradient descent's crowd into a few narrow spots",
    "fig4_change": "BBO's solutions change when the start (image and joints) changes",
    "fig5_loss": "The larger the planned spread σ², the larger the expected loss",
}


@dataclass(frozen=True)
class FigureClaim:
    """One claim of the paper about a figure, judged in parts."""

    name: str
    figure: int
    title: str  # the claim, in plain words
    paper: str  # what the paper reports for it, completing "The paper ..."
    parts: tuple[Verdict, ...]
    kinds: tuple[str, ...]  # per part, a key of NUMBER_FORMATS
    labels: tuple[str, ...]  # per part, what it compares, in words
    of_paper: bool = True  # False: a check of this book's that the paper does not make

    def __post_init__(self):
        if not self.parts:
            raise ValueError(f"claim {self.name!r} has no judged part")
        for what, xs in (("kinds", self.kinds), ("labels", self.labels)):
            if len(xs) != len(self.parts):
                raise ValueError(f"claim {self.name!r}: {len(self.parts)} parts, {len(xs)} {what}")
        unknown = set(self.kinds) - set(NUMBER_FORMATS)
        if unknown:
            raise ValueError(f"claim {self.name!r}: unknown number kinds {sorted(unknown)}")

    @property
    def verdict(self) -> str:
        return combine(self.parts)

    @property
    def page(self) -> str:
        """The book page of the claim's figure."""
        return figure(self.figure).notebook


# ------------------------------------------------------------------------------ Fig. 2


def prediction_errors(images: Mapping[str, np.ndarray], methods: Sequence[str] = TABLE1_METHODS
                      ) -> dict[str, np.ndarray]:
    """Per execution of the robot experiment, the MSE per pixel to I_robot of the model's
    I_inferred ("model") and of three predictions that need no model: the mean of the
    experiment's start and target images ("mean"), the all-background image ("background") and
    I_t itself ("still").  Under the paper's protocol each method has its own start and target
    images (`<method>_start`, `<method>_target`)."""
    start = {m: images.get(f"{m}_start", images["start"]) for m in methods}
    target = {m: images.get(f"{m}_target", images["target"]) for m in methods}
    mean_image = np.concatenate([*start.values(), *target.values()]).mean(axis=0)
    out: dict[str, list] = {"model": [], "mean": [], "background": [], "still": []}
    for m in methods:
        robot, inferred = images[f"{m}_robot"], images[f"{m}_inferred"]
        out["model"].append(((inferred - robot) ** 2).mean(axis=(1, 2)))
        out["mean"].append(((mean_image[None] - robot) ** 2).mean(axis=(1, 2)))
        out["background"].append((robot ** 2).mean(axis=(1, 2)))
        out["still"].append(((start[m] - robot) ** 2).mean(axis=(1, 2)))
    return {k: np.concatenate(v) for k, v in out.items()}


def fig2_claims(mse: Mapping[str, np.ndarray], *, seed: int = 0) -> dict[str, FigureClaim]:
    """Fig. 2 (section V-B): "the network acquires a forward model of the dynamics", judged as
    the model's prediction beating the still cable, and the book's precondition that it beats
    the images that need no model.  `mse`: `prediction_errors`; paired bootstrap of the mean."""
    still = compare(mse["model"], mse["still"], stats.nanmean, "less", paired=True,
                    claim="MSE(I_inferred, I_robot) < MSE(I_t, I_robot)", a_label="model",
                    b_label="still cable", seed=seed)
    base = forward_model_baselines(mse["model"], mse["mean"], mse["background"], seed=seed,
                                   measure="MSE to I_robot")["parts"]
    return {
        "fig2_dynamics": FigureClaim(
            "fig2_dynamics", 2, TITLES["fig2_dynamics"],
            'gives no number; it says the network "acquires a forward model ... that considers '
            'the dynamics"',
            (still,), ("mse",), ("MSE to the robot's image: the prediction vs the cable left "
                                 "where it was",)),
        "fig2_baselines": FigureClaim(
            "fig2_baselines", 2, TITLES["fig2_baselines"], "does not test this",
            tuple(base), ("mse", "mse"),
            tuple(f"MSE to the robot's image: the prediction vs the {name}"
                  for name in ("mean image", "all-background image")), of_paper=False),
    }


# ------------------------------------------------------------------------------ Fig. 3


def fig3_claims(arrays: Mapping[str, np.ndarray], rows, threshold: float, *, seed: int = 0
                ) -> dict[str, FigureClaim]:
    """Fig. 3: "BBO succeeds where gradient-based methods fail" (on the figure's cases, the
    MSE to I_target of BBO's result against the gradient method's; on the robot experiment
    `rows`, the share of Target-Inferred W2² within `threshold`, the paper's "175" at the
    fitted unit, against the paper's own difference), and "the distance transform works in
    some cases and fails in others" (its mean MSE against the plain gradient's).  The robot
    experiment's share is paired within episode where its methods shared episodes."""
    mse = {m: np.asarray(arrays[f"{m}_mse"], np.float64) for m in ("bbo", "gradient", "gradient_dt")}
    v_bbo = compare(mse["bbo"], mse["gradient"], stats.nanmean, "less",
                    claim="MSE to target: BBO < Gradient", seed=seed, a_label="BBO",
                    b_label="Gradient")
    v_dt = compare(mse["gradient_dt"], mse["gradient"], stats.nanmean, "less",
                   claim="MSE to target: distance transform < Gradient", seed=seed,
                   a_label="Dist. transform", b_label="Gradient")
    paper_diff = (table1_value("target_inferred", "bbo", "w175_mean")
                  - table1_value("target_inferred", "gradient", "w175_mean"))
    share = {m: inferred_emd(rows, m) for m in ("bbo", "gradient")}
    v_emd = compare(share["bbo"], share["gradient"], stats.within(threshold), "greater",
                    claim='robot experiment: Target-Inferred share within "175" (fitted unit), '
                          "BBO > Gradient", seed=seed, a_label="BBO", b_label="Gradient",
                    effect=paper_diff, paired=is_paired(rows))
    paper_shares = ", ".join(f"{label} {table1_value('target_inferred', m, 'w175_mean'):.1f} %"
                             for m, label in (("bbo", "BBO"), ("gradient", "Gradient")))
    return {
        "fig3_bbo": FigureClaim(
            "fig3_bbo", 3, TITLES["fig3_bbo"], 'gives no number for its cases ("BBO successfully '
            'inferred an image ... close to the target image"); its Table I has the share of '
            f'predicted images within "175" of the target: {paper_shares}', (v_bbo, v_emd), ("mse", "share"),
            ("MSE to the target on the figure's cases: BBO vs Gradient",
             'robot experiment, share of predicted images within "175" of the target: BBO vs '
             "Gradient")),
        "fig3_dt": FigureClaim(
            "fig3_dt", 3, TITLES["fig3_dt"],
            'gives no number; it says "there are cases where it works and fails"',
            (v_dt,), ("mse",),
            ("MSE to the target on the figure's cases: with the distance transform vs without",)),
    }


def inferred_emd(rows, method: str) -> np.ndarray:
    """Target-Inferred W2² of `method` in `rows` (one model seed), in episode order."""
    part = rows[rows.method == method].sort_values("episode")
    return part["emd_target_inferred_w2"].to_numpy(np.float64)


# ------------------------------------------------------------------------------ Fig. 4


def fig4_executed(arrays: Mapping[str, np.ndarray], limit_deg: float = JOINT_LIMIT_DEG
                  ) -> np.ndarray:
    """The gradient's Fig. 4 solutions as executed: clipped to the range of motion."""
    if "gradient_executed" in arrays:
        return np.asarray(arrays["gradient_executed"], np.float64)
    return np.clip(np.asarray(arrays["gradient"], np.float64), -limit_deg, limit_deg)


def fig4_claims(arrays: Mapping[str, np.ndarray], limit_deg: float = JOINT_LIMIT_DEG, *,
                seed: int = 0, level: float = LEVEL) -> dict[str, FigureClaim]:
    """Fig. 4: "BBO's solutions are distributed as a region, the gradient's converge within a
    narrow range at several locations" (per start, `solutions_region_test`), and "when I_t and
    J_t differ, BBO's solutions change" (`solutions_change_test`, where there are at least two
    starts of two runs)."""
    bbo = np.asarray(arrays["bbo"], np.float64)
    executed = fig4_executed(arrays, limit_deg)
    parts: list[Verdict] = []
    for s in range(bbo.shape[0]):
        parts += solutions_region_test(bbo[s], executed[s], seed=seed + s, start=f"start {s + 1}")
    out = {"fig4_region": FigureClaim(
        "fig4_region", 4, TITLES["fig4_region"], 'gives no number; it says BBO\'s are "distributed as a '
        'region", the '
        'gradient\'s "converge within a narrow range at several locations"', tuple(parts),
        ("crowding", "count") * bbo.shape[0],
        tuple(label for s in range(bbo.shape[0])
              for label in (f"start {s + 1}, crowding: gradient vs BBO",
                            f"start {s + 1}, locations: gradient vs one")))}
    if bbo.shape[0] >= 2 and bbo.shape[1] >= 2:
        change = solutions_change_test(bbo, seed=seed, level=level, effect_deg=CHANGE_DEG)
        out["fig4_change"] = FigureClaim(
            "fig4_change", 4, TITLES["fig4_change"],
            'gives no number; it says the "optimized joint angles ... are changed when BBO is used"',
            (change,), ("deg",),
            ("distance between the starts' mean solutions: observed vs with the starts shuffled",))
    return out


def fig4_solution_table(arrays: Mapping[str, np.ndarray], limit_deg: float = JOINT_LIMIT_DEG
                        ) -> list[dict]:
    """Per start and method, the solution set in joint space: crowding, the cubes it
    occupies, its locations and the share of the IK solutions' cubes it reaches."""
    bbo, executed, ik = arrays["bbo"], fig4_executed(arrays, limit_deg), arrays["ik"]
    return [{"start": s + 1, "method": name, "crowding": float(jr.crowding(x)),
             "cubes occupied": int(jr.occupied_cells(x)), "locations": int(jr.locations(x)),
             "share of the IK cubes reached (%)": 100 * float(jr.ik_share(x, ik))}
            for s in range(len(bbo))
            for name, x in (("BBO", bbo[s]), ("gradient, as executed", executed[s]))]


# ------------------------------------------------------------------------------ Fig. 5


def fig5_claims(arrays: Mapping[str, np.ndarray], *, seed: int = 0) -> dict[str, FigureClaim]:
    """Fig. 5: "as sigma^2 increases, the reconstruction loss increases", judged on every trial
    of the study (along the front it holds by construction): the Spearman rank correlation of
    sigma^2 and g1 against 0, bootstrap over trials."""
    x = np.stack([np.asarray(arrays["sigma2"], np.float64), np.asarray(arrays["g1"], np.float64)],
                 axis=1)
    v = compare_to(x, 0.0, stats.spearman, "greater", claim="Spearman(σ², g1) over all trials > 0",
                   seed=seed, a_label="Spearman(σ², g1)", b_label="0")
    return {"fig5_loss": FigureClaim(
        "fig5_loss", 5, TITLES["fig5_loss"],
        'gives no number; it says "as the variance σ² increases, the reconstruction loss ... '
        'increases"',
        (v,), ("rho",), ("rank correlation of σ² and the expected loss over all trials: "
                         "measured vs none",))}


# ------------------------------------------------------------------------------ the summary


def judge_figures(images: Mapping[str, np.ndarray], rows, threshold: float,
                  arrays: Mapping[int, Mapping[str, np.ndarray]], *, seed: int = 0
                  ) -> dict[str, FigureClaim]:
    """Every figure claim, as the figures' pages judge them: `images` and `rows` (one model
    seed) of the robot experiment, `threshold` the paper's "175" at the fitted W2² unit, and
    `arrays` the Fig. 3, 4 and 5 arrays by figure number."""
    missing = sorted({3, 4, 5} - set(arrays))
    if missing:
        raise ValueError(f"judge_figures needs the arrays of Figs. 3, 4 and 5; missing {missing}")
    return {**fig2_claims(prediction_errors(images), seed=seed),
            **fig3_claims(arrays[3], rows, threshold, seed=seed),
            **fig4_claims(arrays[4], seed=seed), **fig5_claims(arrays[5], seed=seed)}


def _reading(kind: str, x: float, signed: bool = False, unit: bool = True) -> str:
    if not np.isfinite(x):
        return "–"
    fmt, value_unit, difference_unit = NUMBER_FORMATS[kind]
    text = fmt.format(abs(x) if signed else x)
    if signed:
        text = ("+" if x >= 0 else "−") + text
    return text.replace("-", "−") + ((difference_unit if signed else value_unit) if unit else "")


def figure_claim_rows(claims: Mapping[str, FigureClaim]) -> list[dict[str, str]]:
    """One row per part of every claim, in figure order: the claim (on its first part), what
    the paper reports, this study's A vs B, the difference with its interval, the part's and
    the claim's verdict."""
    rows = []
    for c in sorted(claims.values(), key=lambda c: c.figure):
        for i, (v, kind, label) in enumerate(zip(c.parts, c.kinds, c.labels, strict=True)):
            rows.append({
                "claim": f"Fig. {c.figure}: {c.title}" if i == 0 else "",
                "page": c.page, "paper": c.paper if i == 0 else "",
                "part": label,
                "here": f"{_reading(kind, v.a)} vs {_reading(kind, v.b)}",
                "difference (95 % interval)": (
                    f"{_reading(kind, v.difference, True)} ({_reading(kind, v.lo, True, False)} "
                    f"to {_reading(kind, v.hi, True, False)})"),
                "verdict": v.verdict, "claim verdict": c.verdict if i == 0 else ""})
    return rows


def figure_claims_markdown(claims: Mapping[str, FigureClaim]) -> str:
    """`figure_claim_rows` as Markdown: per claim a line with its name (a link to its figure's
    page), what the paper reports and its verdict, then a table of its parts."""
    rows = figure_claim_rows(claims)
    if not rows:
        raise ValueError("no figure claim was decided")
    heads = ("part", "this study", "difference (95 % interval)", "verdict")
    out: list[str] = []
    for r in rows:
        if r["claim"]:
            out += ["", f"{{doc}}`{r['claim']} <{r['page']}>`: **{r['claim verdict']}**.  "
                    f"The paper {r['paper']}.", "", "| " + " | ".join(heads) + " |",
                    "|" + "---|" * len(heads)]
        cells = [r["part"], r["here"], r["difference (95 % interval)"], f"**{r['verdict']}**"]
        out.append("| " + " | ".join(cell.replace("|", "\\|") for cell in cells) + " |")
    return "\n".join(out).strip("\n")
