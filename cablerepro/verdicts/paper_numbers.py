"""What Table I as printed supports, before any reproduction: each comparison the paper
draws from it, tested on the printed numbers alone (`paper_own_tests`), and the claims
decided from those tests (`paper_own_claims`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..paper import (
    PAPER_TABLE1,
    TABLE1_EPISODES,
    TABLE1_METHOD_LABELS,
    TABLE1_PAIR_LABELS,
    TABLE1_PAIRS,
)
from . import HOLDS, PARTLY, combine, decide, z_value
from .table1 import CLAIM_TITLES, STAT_LABELS, STATS, TABLE1_CLAIMS, stat_direction

if TYPE_CHECKING:
    import pandas as pd

#: The comparisons the paper draws from Table I: (better, worse), for every pair and statistic.
PAPER_COMPARISONS = (("ours", "bbo"), ("bbo", "gradient"), ("ours", "gradient"))




def paper_own_tests(table: dict | None = None, n: int = TABLE1_EPISODES, level: float = 0.95,
                    comparisons: Sequence[tuple[str, str]] = PAPER_COMPARISONS) -> pd.DataFrame:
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
    z = z_value(level)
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


def paper_own_table(frame=None, digits: int = 2) -> pd.DataFrame:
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


