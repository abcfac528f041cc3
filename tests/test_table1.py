"""Our Table I (section V-D), recomputed from the committed episode files by a separate,
plain implementation (json rows, no pandas, no bootstrap code of the package) and compared
with `verdicts.table1_ours`; and its NaN handling on constructed data."""

from __future__ import annotations

import glob
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cablerepro import experiment, verdicts

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = sorted(glob.glob(str(ROOT / "data/results/evaluation-full-*")))


def _rows(folder: str) -> list[dict]:
    rows = []
    for f in sorted(glob.glob(f"{folder}/episode-*.npz")):
        with np.load(f) as z:
            rows += json.loads(z["rows"].tobytes().decode())
    return rows


def emd_column(pair: str, keys) -> str:
    """The column of Table I's EMD for `pair`: `emd_<pair>` (W2^2), or `emd_<pair>_w2` where
    the files carry W2^2 and W1 side by side."""
    for name in (f"emd_{pair}", f"emd_{pair}_w2"):
        if name in keys:
            return name
    raise KeyError(f"no EMD column for {pair} among {sorted(k for k in keys if k.startswith('emd_'))}")


def plain_table(rows: list[dict]) -> dict[tuple[str, str], dict]:
    """Per (pair, method): n, NaN count, mean and sample std of the finite EMDs, and the share
    (%) within each threshold with a missing EMD counted as a miss."""
    out = {}
    keys = set().union(*(r.keys() for r in rows))
    for a, b in verdicts.TABLE1_PAIRS:
        col = emd_column(f"{a}_{b}", keys)
        for m in verdicts.TABLE1_METHODS:
            vals = [r[col] for r in sorted(rows, key=lambda r: r["episode"]) if r["method"] == m]
            finite = [float(v) for v in vals if v is not None and math.isfinite(v)]
            n, k = len(vals), len(finite)
            mean = sum(finite) / k if k else float("nan")
            std = math.sqrt(sum((v - mean) ** 2 for v in finite) / (k - 1)) if k > 1 else float("nan")
            out[(f"{a}_{b}", m)] = {
                "n": n, "n_missing": n - k, "emd_mean": mean, "emd_std": std,
                **{f"w{t:g}": 100.0 * sum(v <= t for v in finite) / n
                   for t in verdicts.TABLE1_THRESHOLDS}}
    return out


def _compare(ours: list[dict], plain: dict, n_episodes: int) -> None:
    labels = {v: k for k, v in verdicts.TABLE1_PAIR_LABELS.items()}
    methods = {v: k for k, v in verdicts.TABLE1_METHOD_LABELS.items()}
    assert len(ours) == len(plain)
    for row in ours:
        a, b = labels[row["pair"]]
        p = plain[(f"{a}_{b}", methods[row["method"]])]
        assert row["n"] == p["n"] == n_episodes
        assert row["n_missing"] == p["n_missing"]
        assert row["emd_mean"] == pytest.approx(p["emd_mean"], rel=1e-12, nan_ok=True)
        assert row["emd_std"] == pytest.approx(p["emd_std"], rel=1e-12, nan_ok=True)
        for t in verdicts.TABLE1_THRESHOLDS:
            rate = p[f"w{t:g}"]
            # the bootstrap mean sits on the point share; its std is the binomial one
            assert row[f"w{t:g}_mean"] == pytest.approx(rate, abs=1.0)
            se = 100 * math.sqrt(rate / 100 * (1 - rate / 100) / n_episodes)
            assert row[f"w{t:g}_std"] == pytest.approx(se, rel=0.15, abs=0.3)


@pytest.mark.skipif(not FOLDERS, reason="no committed full-scale evaluation")
@pytest.mark.parametrize("folder", FOLDERS, ids=lambda f: Path(f).name)
def test_committed_table1_matches_a_plain_recomputation(folder):
    rows = _rows(folder)
    n = len({r["episode"] for r in rows})
    df, _, _ = experiment.load_evaluation(folder)
    try:
        ours = verdicts.table1_ours(df, n_boot=1000, seed=0)
    except ValueError as e:  # committed files older than the evaluation format
        if "lacks column" not in str(e):
            raise
        pytest.skip(f"{Path(folder).name} is of an older evaluation format: {e}")
    _compare(ours, plain_table(rows), n)


def test_table1_counts_nan_as_a_miss_and_leaves_it_out_of_the_mean():
    rng = np.random.default_rng(0)
    rows = []
    for ep in range(40):
        for m in verdicts.TABLE1_METHODS:
            row = {"episode": ep, "method": m}
            for a, b in verdicts.TABLE1_PAIRS:
                v = float(rng.lognormal(5, 1))
                row[f"emd_{a}_{b}"] = float("nan") if (ep % 5 == 0 and m == "ours") else v
            rows.append(row)
    ours = verdicts.table1_ours(pd.DataFrame(rows), n_boot=1000, seed=0)
    plain = plain_table(rows)
    _compare(ours, plain, 40)
    o = [r for r in ours if r["method"] == "Ours"]
    assert all(r["n_missing"] == 8 for r in o)
    # 8 of 40 missing: the share within any threshold is at most 80 %
    assert all(r["w175_mean"] <= 80.0 + 1.0 for r in o)
    assert all(r["n_missing"] == 0 for r in ours if r["method"] != "Ours")
