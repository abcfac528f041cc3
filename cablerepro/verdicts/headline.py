"""The summary page's table of the paper's Table I claims: per part of each claim, the
paper's printed numbers, this study's with the 95 % interval of the difference, the verdict
at the fitted unit and over the declared range of W2² units, as a Markdown table whose claims
link to the page that explains them.  W2² is the headline cost because the paper's unit
under W1 would need an image wider than the paper's camera gives (the Table I page has both
costs)."""

from __future__ import annotations

from collections.abc import Mapping

from ..paper import table1_value
from . import DOES_NOT, HOLDS, PARTLY, UNDECIDED, combine
from .figure_claims import SHORT as FIGURE_SHORT
from .table1 import CLAIM_TITLES, STAT_LABELS, TABLE1_CLAIMS, ClaimVerdict

#: The cost of the headline verdicts.
HEADLINE_COST = "w2"
#: The page that explains the Table I claims.
TABLE1_PAGE = "fig6_table1_robot_experiment"
#: The paper's Table I column of each statistic.
PAPER_COLUMN = {"emd_mean": "emd_mean", "w125": "w125_mean", "w175": "w175_mean"}


def range_verdict(claim: ClaimVerdict, cost: str = HEADLINE_COST) -> str:
    """The claim's verdict over the fitted unit and the declared range of units of one cost
    (each unit's verdict combines the claim's parts; the units' verdicts are combined by the
    same rule, `combine`)."""
    grid = claim.grid[claim.grid["cost"] == cost]
    if not len(grid):
        raise ValueError(f"claim {claim.name!r} was not judged at any {cost} unit")
    return combine([combine(list(g["verdict"])) for _, g in grid.groupby("width_px")])


def _number(stat: str, x: float, signed: bool = False, unit: bool = True) -> str:
    if x != x:  # NaN
        return "–"
    if stat == "emd_mean":
        text = f"{x:+,.0f}" if signed else f"{x:,.0f}"
    else:
        text = (f"{x:+.1f}" if signed else f"{x:.1f}") + (
            "" if not unit else " points" if signed else " %")
    return text.replace("-", "−")


def headline_rows(claims: Mapping[str, ClaimVerdict], fit) -> list[dict[str, str]]:
    """One row per part of every Table I claim that `claims` decided (the parts at the fitted
    unit of the headline cost), in words and formatted numbers; a mean EMD in the paper's unit
    as `fit` (the headline cost's `units.UnitFit`) converts it."""
    if fit.cost != HEADLINE_COST:
        raise ValueError(f"the headline is at the {HEADLINE_COST} unit; got a {fit.cost} fit")
    rows = []
    for name, _sentence, parts in TABLE1_CLAIMS:
        if name not in claims:
            continue
        c = claims[name]
        if len(c.parts) != len(parts):
            raise ValueError(f"claim {name!r} has {len(c.parts)} judged parts, Table I {len(parts)}")
        whole_fitted, whole_range = c.at_fitted.get(HEADLINE_COST, "–"), range_verdict(c)
        for i, ((pair, stat, a, b), v) in enumerate(zip(parts, c.parts, strict=True)):
            pa, pb = (table1_value(pair, m, PAPER_COLUMN[stat]) for m in (a, b))
            # ours in the paper's unit: a mean EMD converts, a share does not
            a_, b_, d, lo, hi = ((float(fit.to_paper(x)) for x in (v.a, v.b, v.difference, v.lo, v.hi))
                                 if stat == "emd_mean" else (v.a, v.b, v.difference, v.lo, v.hi))
            rows.append({
                "claim": CLAIM_TITLES[name] if i == 0 else "",
                "statistic": f"{STAT_LABELS[stat]}, {v.a_label} vs {v.b_label}",
                "paper": f"{_number(stat, pa)} vs {_number(stat, pb)}",
                "here": f"{_number(stat, a_)} vs {_number(stat, b_)}",
                "difference (95 % interval)": (f"{_number(stat, d, True)} "
                                               f"({_number(stat, lo, True, False)} to "
                                               f"{_number(stat, hi, True, False)})"),
                "this part": v.verdict,
                "claim, at the fitted unit": whole_fitted if i == 0 else "",
                "claim, over the range of units": whole_range if i == 0 else "",
            })
    return rows


def headline_markdown(claims: Mapping[str, ClaimVerdict], fit, page: str = TABLE1_PAGE) -> str:
    """`headline_rows` as Markdown: per claim a line with its name (a link to `page`) and its
    verdicts, then a table of its parts."""
    rows = headline_rows(claims, fit)
    if not rows:
        raise ValueError("no Table I claim was decided")
    cols = ("statistic", "paper", "here", "difference (95 % interval)", "this part")
    heads = ("part", "the paper", "this study", "difference (95 % interval)", "verdict")
    out: list[str] = []
    for r in rows:
        if r["claim"]:
            out += ["" if not out else "", f"{{doc}}`{r['claim']} <{page}>`: "
                    f"**{r['claim, at the fitted unit']}** at the fitted unit, "
                    f"**{r['claim, over the range of units']}** over the range of units.", "",
                    "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
        cells = [r[c] for c in cols]
        cells[-1] = f"**{cells[-1]}**"
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out).strip("\n")


#: Short names of the Table I claims (the answer's names of them).
TABLE1_SHORT = {"gradient_local_minima": "gradient descent's predictions miss the target most",
                "ours_predicts_better": "Ours predicts the robot's image better than BBO",
                "ours_best_on_robot": "Ours lands the cable nearer the target than BBO"}
#: How the answer words each verdict, for one claim and for several.
_TALLY_WORDS = {HOLDS: ("holds", "hold"), PARTLY: ("holds partly", "hold partly"),
                DOES_NOT: ("does not hold", "do not hold"), UNDECIDED: ("is undecided", "are undecided")}


def tally_markdown(table1: Mapping[str, ClaimVerdict], figures: Mapping, prefix: str = "") -> str:
    """The answer to "do the paper's claims hold?" in one paragraph: how many of its claims
    (Table I's at the fitted W2² unit, `claim_verdicts`; the figures', `figure_claims`; the
    book's own checks left out) come out each way, each named with a link to its page
    (`prefix`: the path from the page that shows it to the pages' folder)."""
    named: list[tuple[str, str]] = []
    for name, _sentence, _parts in TABLE1_CLAIMS:
        if name in table1:
            named.append((table1[name].at_fitted.get(HEADLINE_COST, UNDECIDED),
                          f"{{doc}}`{TABLE1_SHORT[name]} <{prefix}{TABLE1_PAGE}>` (Table I)"))
    for c in sorted(figures.values(), key=lambda c: c.figure):
        if c.of_paper:
            named.append((c.verdict, f"{{doc}}`{FIGURE_SHORT[c.name]} <{prefix}{c.page}>` (Fig. {c.figure})"))
    if not named:
        raise ValueError("no claim was decided")
    groups = []
    for verdict in (HOLDS, PARTLY, DOES_NOT, UNDECIDED):
        these = [text for v, text in named if v == verdict]
        if these:
            word = _TALLY_WORDS[verdict][len(these) > 1]
            groups.append(f"**{len(these)} {word}**: " + ", ".join(these))
    claims = "claim" if len(named) == 1 else "claims"
    return (f"Of the paper's {len(named)} {claims} judged here (Table I's at the fitted unit), "
            + "; ".join(groups[:-1])
            + ("; and " if len(groups) > 1 else "") + groups[-1] + ".")
