"""What every page of the book does first, in one place (the notebooks' shared preamble).

    from cablerepro import notebook as nb

    SCALE = nb.setup(scale)                      # the scale, plot style, the "scale_note" glue
    arrays, meta = nb.figure_arrays(3, SCALE)    # the data behind the paper's Fig. 3, 4 or 5
    df, images, joints = nb.evaluation(SCALE)    # the robot experiment (section V-D)
    x = nb.column(df, "emd_target_robot", "ours")

`scale` is the notebook's papermill parameter ("quick" or "full").  The figures are numbered
as in the paper's source (book/specification.md, section Figures).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import legible, readable
from .config import Scale, get_scale

if TYPE_CHECKING:
    import pandas as pd

#: Plot style of every page.
RC_PARAMS = {"figure.dpi": 110, "font.size": 11}
#: One colour per method of Table I, the same on every page.
METHOD_COLOURS = {"gradient": "tab:red", "gradient_dt": "tab:orange", "bbo": "tab:blue",
                  "ours": "tab:green"}


def _figure_artifacts() -> dict[int, Callable[[Scale], Path]]:
    from . import pipeline

    return {3: pipeline.fig3, 4: pipeline.fig4, 5: pipeline.fig5}


def rig_note(rig: str, scale: Scale | None = None) -> str:
    """What a page built from a rig run says of it first: which run and, for `scale`'s
    finished steps, with which calibration (`rigrun.RigRun.calibrations`); empty for the
    simulator."""
    from .rigrun import SIMULATOR, RigRun

    if rig == SIMULATOR:
        return ""
    run = RigRun(rig)
    note = f"**Built from the rig run `{run.name}`** ({rig!r}, folder `{run.folder}`), not from the simulator"
    if scale is not None:
        sha = {k: v for k, v in run.calibrations(scale).items() if v}
        if len(set(sha.values())) == 1:
            note += f"; calibration SHA-256 {next(iter(sha.values()))[:12]}"
        elif sha:
            note += ("; the steps were taken with different calibrations: "
                     + ", ".join(f"{k} {v[:12]}" for k, v in sha.items()))
    return note + "."


def setup(scale: str | Scale, seed: int | None = None, *, rig: str = "sim",
          glue: bool = True) -> Scale:
    """The page's Scale (from its papermill parameter), the book's plot style and tables
    (`readable`), and the "scale_note" and "rig_note" (`rig_note`: the page's `rig` parameter)
    glued for the page's prose (`glue=False` outside a book build)."""
    import matplotlib.pyplot as plt


    if isinstance(scale, Scale):
        scale_obj = scale if seed is None else scale.replace(seed=seed)
    else:
        scale_obj = get_scale(scale, seed)
    plt.rcParams.update(RC_PARAMS)
    import pandas as pd

    pd.set_option("display.max_colwidth", None)  # claims and captions are never cut off
    from IPython import get_ipython

    shell = get_ipython()  # None outside a kernel: tables and figures stay as they are
    readable.install(shell)  # every table a page displays, in words and readable numbers
    legible.install(shell)  # every figure checked at the size the page shows it
    if glue:
        from IPython.display import Markdown
        from myst_nb import glue as _glue

        _glue("scale_note", Markdown(scale_note(scale_obj)), display=False)
        _glue("rig_note", Markdown(rig_note(rig, scale_obj)), display=False)
    return scale_obj


class FigureArrays(dict):
    """The arrays of a figure's artifact; a missing name is a KeyError that says which figure
    and which names there are (instead of per-notebook fallbacks)."""

    def __init__(self, arrays: Mapping[str, np.ndarray], figure: str):
        super().__init__(arrays)
        self.figure = figure

    def __missing__(self, name: str) -> np.ndarray:
        raise KeyError(f"{name!r} is not in the {self.figure} results (they hold {sorted(self)})")


def figure_arrays(number: int, scale: Scale, run: Any = None) -> tuple[FigureArrays, dict]:
    """(arrays, meta) of the paper's Fig. `number` (3, 4 or 5), computed if missing; from
    the rig run `run` (`rigrun.RigRun`) when given, else from the simulator."""
    from . import store

    artifacts = _figure_artifacts()
    if number not in artifacts:
        raise ValueError(f"no figure artifact for Fig. {number}; there are Figs. {sorted(artifacts)}")
    make = artifacts[number] if run is None else getattr(run, f"fig{number}")
    arrays, meta = store.load_npz(make(scale))
    return FigureArrays(arrays, f"Fig. {number}"), meta


@dataclass(frozen=True)
class Judged:
    """Every claim of the paper judged on one robot experiment (`judged_claims`)."""

    rows: Any  # the robot experiment's rows (Table I's)
    fits: dict  # the paper's unit fitted, per cost (`units.fit_both`)
    table1: dict  # Table I's claims (`verdicts.claim_verdicts`)
    figures: dict  # the figures' claims (`verdicts.figure_claims.judge_figures`)
    seed_rows: Any  # the rows of the scale's training seed, which the figure pages plan with

    def tally(self, prefix: str = "") -> str:
        """The answer to "do the paper's claims hold?" (`verdicts.headline.tally_markdown`)."""
        from .verdicts import headline

        return headline.tally_markdown(self.table1, self.figures, prefix)


def judged_claims(scale: Scale, run: Any = None, *, n_boot: int = 2000) -> Judged:
    """Table I's and the figures' claims, judged as their pages judge them, on the robot
    experiment of the simulator or of the rig run `run` (`rigrun.RigRun`)."""
    from . import pipeline, units, verdicts
    from .verdicts import figure_claims

    df, images, _ = pipeline.evaluation_frame(scale) if run is None else run.evaluation_frame(scale)
    fits = units.fit_both(df, n_boot=n_boot, seed=scale.seed)
    table1 = verdicts.claim_verdicts(df, fits=fits, n_boot=n_boot, seed=scale.seed)
    own = df[(df.model == "main") & (df.model_seed == scale.seed)]
    figures = figure_claims.judge_figures(
        images, own, fits["w2"].thresholds()[175.0],
        {n: figure_arrays(n, scale, run=run)[0] for n in (3, 4, 5)}, seed=scale.seed)
    return Judged(df, fits, table1, figures, own)


def evaluation(scale: Scale) -> tuple[Any, dict, dict]:
    """(rows, images, joints) of the robot experiment of section V-D for `scale`, computed if
    missing (`experiment.load_evaluation`)."""
    from . import pipeline
    from .experiment import load_evaluation

    return load_evaluation(pipeline.evaluation(scale))


def robot_experiment(scale: Scale, run: Any = None, *, glue: bool = True) -> tuple[Any, ...]:
    """What the Table I pages start from: (rows, images, arrays, the main run's rows at the
    scale's training seed with the floors, episodes) of the robot experiment, from the rig
    run `run` (`rigrun.RigRun`) when given, else from the simulator; and their notes glued
    for the prose (episodes, training seeds, pairing, the oracle's trials, the grid cell,
    the EMD floor)."""
    from . import episodes, imaging, pipeline, verdicts

    df, images, arrays = (pipeline.evaluation_frame(scale) if run is None
                          else run.evaluation_frame(scale))
    main = df[df.model.isin(["main", "none"]) & df.model_seed.isin([scale.seed, -1])]
    n_episodes = int(main["episode"].nunique())
    if glue:
        from IPython.display import Markdown
        from myst_nb import glue as _glue

        seeds = sorted(int(s) for s in df.loc[df.model == "main", "model_seed"].unique())
        n_more = int(df.loc[(df.model == "main") & (df.model_seed != scale.seed), "episode"].nunique())
        one = f"one forward model, training seed {seeds[0] if seeds else scale.seed}"
        paired = verdicts.is_paired(df)
        notes = {
            "n_episodes": n_episodes, "n_seeds": len(seeds), "n_seed_episodes": n_more,
            "seeds_note": Markdown(
                f"the std accounts for the {len(seeds)} training seeds of the forward model, the "
                f"further seeds on the first {n_more} episodes" if n_more else
                one + ("" if paired else "; each method's episodes resampled on their own")),
            "pairing_note": Markdown(
                "paired within an episode" if paired else
                "unpaired: each method resampled on its own episodes, as the paper's protocol "
                "gives no two methods the same episode"),
            "oracle_trials": scale.oracle_trials,
            "cell_mm": float(785.0 / imaging.GRID_W), "emd_floor": episodes.EMD_FLOOR}
        for name, value in notes.items():
            _glue(name, value, display=False)
    return df, images, arrays, main, n_episodes


def _listed(values: Sequence) -> str:
    v = [str(x) for x in values]
    return v[0] if len(v) == 1 else ", ".join(v[:-1]) + " and " + v[-1]


def subset_label(rows: Any, df: Any) -> str:
    """How the robot experiment's rows `rows` differ from Table I's, which are all planner
    rows of `df` (every training seed of the forward model, each on its episodes): "" when
    they are those, else a label for a page to print beside the numbers it takes from them."""
    planners, sub = df[df.model != "none"], rows[rows.model != "none"]
    if sub.empty:
        raise ValueError("the rows hold no planner's plans (only floors)")

    def cells(x: Any) -> set:
        return set(zip(x.model, x.model_seed, x.episode, strict=True))

    if cells(sub) == cells(planners):
        return ""
    parts = []
    if set(sub.model) != set(planners.model):
        parts.append(f"planned with the {_listed(sorted(set(sub.model)))} model")
    seeds, all_seeds = sorted(set(sub.model_seed)), sorted(set(planners.model_seed))
    if seeds != all_seeds:
        parts.append(f"training seed {_listed(seeds)} only (Table I pools seeds {_listed(all_seeds)})")
    n, n_all = sub.episode.nunique(), planners.episode.nunique()
    parts.append(f"{n} episodes" if n == n_all else f"{n} of the {n_all} episodes")
    return "not Table I's numbers: " + ", ".join(parts)


def method_or_model(scale: Scale, df: Any = None, fit: Any = None, *,
                    n_boot: int = 2000) -> tuple[Any, pd.DataFrame, dict]:
    """The answer to "does Ours beat BBO, and why?" (`method_or_model.answer`) for `scale`:
    the planners on the simulator paired with the robot experiment's rows `df` (default: the
    headline's, `pipeline.evaluation_frame`) at the fitted W2^2 unit `fit` (default: fitted
    to them), with the study's noise measurement: (answer, paired frame, spread)."""
    from . import pipeline, units
    from .studies import method_or_model as study

    if df is None:
        df = pipeline.evaluation_frame(scale)[0]
    if fit is None:
        fit = units.fit_paper_unit(df, "w2", n_boot=n_boot, seed=scale.seed)
    rows, spread = study.load(pipeline.method_or_model(scale))
    frame = study.paired_frame(df, rows, scale.seed)
    return study.answer(frame, fit, n_boot=n_boot, seed=scale.seed), frame, spread


def planned_as(folder: Path) -> bool | str | None:
    """How the planners of a results folder used their model: its config.json's
    `Scale.mirror_average` (None, True or "points")."""
    return json.loads((Path(folder) / "config.json").read_text())["scale"].get(
        "mirror_average") or None


def objective_runs(scale: Scale, df: Any) -> list:
    """The runs `studies.objective` compares that there are for `scale` (nothing is
    computed), per planner: the book's under the MSE (the model "main" rows of the robot
    experiment's frame `df`), the book's and the state-space model's under W2^2, and the
    latter's under the MSE planned the same way (`pipeline.existing_arch_evaluations`).
    Each folder is read once."""
    from functools import cache

    from . import experiment, pipeline
    from .studies import objective as O

    @cache
    def rows_of(folder: Path):
        return experiment.load_evaluation(folder)[0]

    book = O.label(scale.model_arch, scale.mirror_average)
    mse_runs = {arch: pipeline.existing_arch_evaluations(scale, arch) for arch in
                dict.fromkeys((scale.model_arch, O.OTHER_ARCH)) if arch != scale.model_arch}
    found = []
    for planner in O.PLANNERS:
        found.append(O.Run(book, "MSE", O.planner_rows(df[df["model"] == "main"], planner),
                           planner))
        for arch in dict.fromkeys((scale.model_arch, O.OTHER_ARCH)):
            runs = pipeline.existing_arch_evaluations(scale, arch, O.KIND, O.suffix(planner))
            if not runs:
                continue
            how = planned_as(runs[0])
            found.append(O.Run(O.label(arch, how), "W2²",
                               O.planner_rows(rows_of(runs[0]), planner), planner))
            found += [O.Run(O.label(arch, how), "MSE", O.planner_rows(rows_of(mse), planner),
                            planner)
                      for mse in mse_runs.get(arch, []) if planned_as(mse) == how]
    return found


def objective_answer(scale: Scale, df: Any, *, n_boot: int = 2000) -> Any:
    """`studies.objective.compare` on the runs there are for `scale` (`objective_runs`),
    with the oracle's median Target-Robot W2^2 (model "none" rows of `df`) on the episodes
    the W2^2 runs planned."""
    from . import verdicts
    from .studies import objective as O

    found = objective_runs(scale, df)
    out = O.compare(O.pairs(found, O.label(scale.model_arch, scale.mirror_average)),
                    n_boot=n_boot, seed=scale.seed)
    episodes = sorted(set().union(*(set(r.rows["episode"]) for r in found
                                    if r.objective == "W2²")))
    out.episodes = [int(e) for e in episodes]
    oracle = df[(df["method"] == "oracle") & df["episode"].isin(episodes)][O.COST]
    if len(oracle):
        out.oracle_median = float(np.median(verdicts.as_misses(oracle)))
    return out


def column(df: Any, name: str, method: str) -> np.ndarray:
    """Column `name` of method `method`'s rows, in episode order, as float64."""
    if name not in df.columns:
        raise KeyError(f"no column {name!r} in the evaluation (it has {sorted(df.columns)})")
    rows = df[df["method"] == method]
    if rows.empty:
        raise KeyError(f"no rows of method {method!r} (there are {sorted(set(df['method']))})")
    return rows.sort_values("episode")[name].to_numpy(np.float64)


# --------------------------------------------------------------------------- display helpers


def verdict_table(verdicts_: Sequence, digits: int = 3) -> pd.DataFrame:
    """The parts of one or several claims as a table for a page: numbers to `digits`
    significant digits (an MSE of 0.0112 stays readable), columns with no value dropped
    (e.g. the seed spread where there is one model seed)."""
    import pandas as pd

    frame = pd.DataFrame([v.as_row() for v in verdicts_])
    frame = frame.dropna(axis=1, how="all")
    for c in frame.columns:
        if frame[c].dtype.kind == "f":
            frame[c] = frame[c].map(lambda x: "n/a" if not np.isfinite(x) else f"{x:.{digits}g}")
    return frame


def plain_log_axis(ax, axis: str = "y") -> None:
    """A log axis labelled in plain numbers ('0.012', not '1.2 x 10^-2'), minor labels off;
    where the data span less than a decade a log axis would carry no labelled tick, so the
    axis is made linear instead (still in plain numbers)."""
    from matplotlib import ticker

    target = ax.yaxis if axis == "y" else ax.xaxis
    lo, hi = ax.get_ylim() if axis == "y" else ax.get_xlim()
    if lo > 0 and hi / lo < 10:
        (ax.set_yscale if axis == "y" else ax.set_xscale)("linear")
        target.set_major_locator(ticker.MaxNLocator(5))
        target.set_major_formatter(ticker.ScalarFormatter(useOffset=False))
        return
    target.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:.3g}"))
    target.set_minor_formatter(ticker.NullFormatter())


def glue_name(variant: str) -> str:
    """A glue name for an ablation row's variant: "unet" -> "unet", "unet, mirror-averaged"
    -> "unet_mirror", "unet, ensemble of 2" -> "unet_ensemble_of_2" (letters, digits and
    underscores only, so a page's {glue:text} role can name it)."""
    import re

    name = re.sub(r"\W+", "_", variant.replace(", mirror-averaged", "_mirror")).strip("_")
    if not name:
        raise ValueError(f"variant {variant!r} gives no glue name")
    return name


#: An image "has almost no cable in view" below this share of a reference image's cable
#: cells [choice: a quarter; the cable has slid mostly off the open edge of the table].
LITTLE_CABLE_SHARE = 0.25


def little_cable(images, reference, share: float = LITTLE_CABLE_SHARE) -> np.ndarray:
    """For grid images (N, H, W) or one (H, W): whether each holds fewer cable cells (> 0.5)
    than `share` times those of `reference` (e.g. I_target), i.e. almost no cable in view."""
    a = np.asarray(images, np.float64)
    one = a.ndim == 2
    a = a[None] if one else a
    ref = float(np.sum(np.asarray(reference) > 0.5))
    out = np.sum(a > 0.5, axis=(1, 2)) < share * max(ref, 1.0)
    return out[0] if one else out


def spread_members(values, k: int) -> np.ndarray:
    """Indices of up to `k` distinct members whose `values` (e.g. the sigma^2 of the Pareto
    front) lie nearest to `k` evenly spaced points over their range, sorted by value: the
    members shown along a front differ in sigma^2 rather than crowd where the front is dense."""
    v = np.asarray(values, np.float64)
    if v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v)):
        raise ValueError("values must be a non-empty 1-D array of finite numbers")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    picks: list[int] = []
    for t in np.linspace(v.min(), v.max(), min(k, v.size)):
        free = [i for i in np.argsort(np.abs(v - t), kind="stable") if i not in picks]
        if free:
            picks.append(int(free[0]))
    return np.array(sorted(picks, key=lambda i: (v[i], i)), dtype=int)


#: Fewer successes (both methods together within the threshold) than this leave a comparison
#: of shares without power [choice: about 5 a method].
MIN_SUCCESSES = 10


def share_power_note(successes_a: int, successes_b: int, n: int, verdict: str,
                     labels: tuple[str, str] = ("A", "B"), threshold: str = "the threshold") -> str:
    """A sentence for a page where a comparison of two shares rests on too few successes
    (`MIN_SUCCESSES`): its interval then only says that few episodes came within the threshold,
    so its verdict is no evidence either way.  An empty string where the successes suffice."""
    if successes_a + successes_b >= MIN_SUCCESSES:
        return ""
    return (f"With {successes_a} ({labels[0]}) and {successes_b} ({labels[1]}) of {n} episodes "
            f"within {threshold}, the share comparison has no power: its interval only says that "
            f"few episodes came within the threshold, not that {labels[0]} and {labels[1]} would "
            f"not differ with more, so its verdict ({verdict}) is no evidence either way.")


# --------------------------------------------------------------------------- text


def verdict_frame(verdicts_: Sequence) -> pd.DataFrame:
    """The parts of one or several claims as a table."""
    import pandas as pd

    return pd.DataFrame([v.as_row() for v in verdicts_]).round(3)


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
        return (f"**This page was executed at the *quick* scale** ({scale.n_pairs} training pairs, "
                f"{scale.n_episodes} episodes, {scale.n_trials} TPE trials): its numbers only "
                "show that the code runs end to end; they say nothing about the paper's claims, "
                "and neither do the verdicts below.")
    return (f"This page was executed at the *{scale.name}* scale: {scale.n_pairs:,} pairs, "
            f"{scale.n_episodes} episodes, {scale.n_trials} TPE trials and m = "
            f"{scale.m_samples} samples, the paper's sizes.")

