"""The paper's side, as data: Table I as printed, the captions, and its six figures.

Everything here is typed from the paper (section V and Table I) and nothing is computed: the
book places our numbers beside these, and `cablerepro.verdicts` judges the paper's claims.

The paper's figures are numbered as in its source, in order of appearance:
1 setup, 2 method, 3 image_distance, 4 multiple_plots, 5 Pareto front, 6 EMD example.
`FIGURES` is the one table that maps each to the book's notebook that shows it (Table I shares
the page of Fig. 6).
"""

from __future__ import annotations

from dataclasses import dataclass

#: Methods and EMD pairs of Table I, in the paper's order.
TABLE1_METHODS = ("gradient", "bbo", "ours")
TABLE1_METHOD_LABELS = {"gradient": "Gradient", "bbo": "BBO", "ours": "Ours"}
TABLE1_PAIRS = (("target", "inferred"), ("target", "robot"), ("robot", "inferred"))
TABLE1_PAIR_LABELS = {("target", "inferred"): "Target-Inferred",
                      ("target", "robot"): "Target-Robot",
                      ("robot", "inferred"): "Robot-Inferred"}
TABLE1_THRESHOLDS = (125.0, 175.0)
#: "For each method, 150 trials of motion were performed" (section V-D).
TABLE1_EPISODES = 150

#: Table I of the paper as printed: (pair, method) -> (EMD mean, EMD std, w/n 125 mean,
#: w/n 125 std, w/n 175 mean, w/n 175 std).  EMD in the paper's (unstated) unit; the shares in %
#: as bootstrap mean +- std.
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

#: Column names of a `PAPER_TABLE1` value, in order.
TABLE1_COLUMNS = ("emd_mean", "emd_std", "w125_mean", "w125_std", "w175_mean", "w175_std")


@dataclass(frozen=True)
class Figure:
    """One figure of the paper: its number, LaTeX label, subject, caption and book page."""

    number: int
    label: str  # the paper's \\label{fig:...}
    subject: str
    caption: str
    notebook: str  # the book page (book/notebooks/<notebook>.md) that shows it


#: The paper's six figures, in source order (= their numbers).
FIGURES: tuple[Figure, ...] = (
    Figure(1, "setup", "robot setup, images and the graphical model",
           "(a) Robot setup used for the experiment of cable manipulation and examples of RGB "
           "images and binarized images by setting a threshold so that only the cable is "
           "extracted, and binarized images with strings thickened by image processing at step t "
           "and step t+1, respectively. (b) Probabilistic graphical model representing the "
           "dependency between the joint angle J_t and the image I_t.",
           "fig1_rig_and_images"),
    Figure(2, "method", "the proposed method and the network model",
           "Proposed method and details of the network model", "fig2_forward_model"),
    Figure(3, "image_distance", "gradient descent, distance transform and BBO",
           "Comparison of inferred image I_inferred with optimized joint angle J*_{t+1} using "
           "gradient-based methods, distance transform, and BBO. Note that because of the "
           "uncertainty in the cable's behavior, inferred image I_inferred of the cable will be "
           "blurry.",
           "fig3_gradient_vs_bbo"),
    Figure(4, "multiple_plots", "IK solutions and the BBO and gradient solutions",
           "Plots of approximate solution of IK and optimized joint angles J*_{t+1} using "
           "gradient method and BBO when the target images I_target are the same, but image I_t "
           "and joint J_t are different.",
           "fig4_ik_and_solutions"),
    Figure(5, "paretp-front", "the Pareto front of MOBBO",
           "Plots of Pareto solution with multi-objective black-box optimization",
           "fig5_pareto_front"),
    Figure(6, "emd", "an example of EMD values", "Example of cost value by EMD",
           "fig6_table1_robot_experiment"),
)

#: The book page of Table I.
TABLE1_NOTEBOOK = "fig6_table1_robot_experiment"

TABLE1_CAPTION = ("The cost is calculated using EMD among the target image I_target, the inferred "
                  "image I_inferred, and the images obtained by the robot's motion I_robot. And the "
                  "percentage of the EMD cost below the thresholds.")

#: The paper's captions, quoted: "fig1" .. "fig6" and "table1".
PAPER_CAPTIONS: dict[str, str] = {f"fig{f.number}": f.caption for f in FIGURES}
PAPER_CAPTIONS["table1"] = TABLE1_CAPTION


def figure(number: int) -> Figure:
    """The paper's Fig. `number` (1-6)."""
    for f in FIGURES:
        if f.number == number:
            return f
    raise ValueError(f"the paper has Figs. 1-{len(FIGURES)}, not Fig. {number}")


def figure_of_notebook(notebook: str) -> Figure | None:
    """The figure a book notebook (stem, e.g. 'fig3_gradient_vs_bbo') shows, or None."""
    for f in FIGURES:
        if f.notebook == notebook:
            return f
    return None


def table1_value(pair: str, method: str, column: str) -> float:
    """One printed number of Table I: `pair` ('target_robot', ...), `method` ('ours', ...),
    `column` one of `TABLE1_COLUMNS`."""
    if (pair, method) not in PAPER_TABLE1:
        raise KeyError(f"Table I has no row ({pair!r}, {method!r})")
    if column not in TABLE1_COLUMNS:
        raise KeyError(f"Table I has no column {column!r} (have {TABLE1_COLUMNS})")
    return PAPER_TABLE1[(pair, method)][TABLE1_COLUMNS.index(column)]


def paper_table1_rows() -> list[dict]:
    """Table I of the paper as rows (pair, method, EMD mean/std, w/n 125 and 175 mean/std)."""
    rows = []
    for a, b in TABLE1_PAIRS:
        for m in TABLE1_METHODS:
            v = PAPER_TABLE1[(f"{a}_{b}", m)]
            rows.append({"pair": TABLE1_PAIR_LABELS[(a, b)], "method": TABLE1_METHOD_LABELS[m],
                         **dict(zip(TABLE1_COLUMNS, v, strict=True))})
    return rows


def paper_direction(pair: str, stat: str, a: str, b: str) -> str:
    """Which way Table I orders methods `a` and `b` on `stat` ('emd_mean', 'w125', 'w175') of
    `pair` ('target_robot', ...): 'greater' when a's printed value is larger."""
    col = {"emd_mean": "emd_mean", "w125": "w125_mean", "w175": "w175_mean"}[stat]
    return "greater" if table1_value(pair, a, col) > table1_value(pair, b, col) else "less"
