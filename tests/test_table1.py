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

from cablerepro import experiment, paper, verdicts

ROOT = Path(__file__).resolve().parents[1]
#: The committed evaluations of the book's model (another architecture's are labelled apart).
FOLDERS = sorted(f for f in glob.glob(str(ROOT / "data/results/evaluation-full-*"))
                 if json.loads((Path(f) / "config.json").read_text()).get("model_label") == "main")
#: The width (mm) of the table area the camera sees, over which a paper pixel is measured,
#: written out here apart from `cablerepro.kinematics`: 1 px of a W px wide image is 785 / W mm.
TABLE_MM = 785.0
WIDTH = 202.0  # a paper-image width (px) inside the fitted interval
FLOORS = ("nothing", "random", "target_joints", "oracle")


def _rows(folder: str) -> list[dict]:
    rows = []
    for f in sorted(glob.glob(f"{folder}/episode-*.npz")):
        with np.load(f) as z:
            rows += json.loads(z["rows"].tobytes().decode())
    return rows


def plain_table(rows: list[dict], width: float = WIDTH) -> dict[tuple[str, str], dict]:
    """Per (pair, method): n, NaN count, mean and sample std of the finite W2^2 EMDs (mm^2),
    and the share (%) within each paper threshold at `width` px, a missing EMD counted as a
    miss.  The planners' rows are those of the main model; the floors enter Target-Robot."""
    out = {}
    mm2 = (TABLE_MM / width) ** 2
    present = {r["method"] for r in rows}
    for a, b in paper.TABLE1_PAIRS:
        col = f"emd_{a}_{b}_w2"
        methods = list(paper.TABLE1_METHODS)
        if (a, b) == ("target", "robot"):
            methods += [m for m in FLOORS if m in present]
        for m in methods:
            model = "none" if m in FLOORS else "main"
            vals = [r[col] for r in sorted(rows, key=lambda r: r["episode"])
                    if r["method"] == m and r["model"] == model]
            finite = [float(v) for v in vals if v is not None and math.isfinite(v)]
            n, k = len(vals), len(finite)
            mean = sum(finite) / k if k else float("nan")
            std = math.sqrt(sum((v - mean) ** 2 for v in finite) / (k - 1)) if k > 1 else float("nan")
            out[(f"{a}_{b}", m)] = {
                "n": n, "n_missing": n - k, "emd_mean": mean, "emd_std": std,
                **{f"w{t:g}": 100.0 * sum(v <= t * mm2 for v in finite) / n
                   for t in paper.TABLE1_THRESHOLDS}}
    return out


def _compare(ours: list[dict], plain: dict, n_episodes: int) -> None:
    labels = {v: k for k, v in paper.TABLE1_PAIR_LABELS.items()}
    methods = {v: k for k, v in verdicts.METHOD_LABELS.items()}
    assert len(ours) == len(plain)
    for row in ours:
        a, b = labels[row["pair"]]
        p = plain[(f"{a}_{b}", methods[row["method"]])]
        assert row["width_px"] == WIDTH and row["unit"] == "mm²"
        assert row["n"] == p["n"] == n_episodes
        assert row["n_missing"] == p["n_missing"]
        assert row["emd_mean"] == pytest.approx(p["emd_mean"], rel=1e-12, nan_ok=True)
        assert row["emd_std"] == pytest.approx(p["emd_std"], rel=1e-12, nan_ok=True)
        assert row["emd_mean_paper_unit"] == pytest.approx(
            p["emd_mean"] / (TABLE_MM / WIDTH) ** 2, rel=1e-12, nan_ok=True)
        for t in paper.TABLE1_THRESHOLDS:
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
    ours = verdicts.table1_ours(df, width_px=WIDTH, n_boot=1000, seed=0)
    _compare(ours, plain_table(rows), n)


def _frame(n: int, nan_every: int = 0, nan_method: str = "ours", seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    mm2 = (TABLE_MM / WIDTH) ** 2
    for ep in range(n):
        for m in paper.TABLE1_METHODS:
            row = {"episode": ep, "method": m, "model": "main", "model_seed": 0}
            for a, b in paper.TABLE1_PAIRS:
                v = float(rng.lognormal(np.log(150 * mm2), 1))  # around the thresholds
                missing = nan_every and ep % nan_every == 0 and m == nan_method
                row[f"emd_{a}_{b}_w2"] = float("nan") if missing else v
            rows.append(row)
    return pd.DataFrame(rows)


def test_table1_counts_nan_as_a_miss_and_leaves_it_out_of_the_mean():
    df = _frame(40, nan_every=5)
    ours = verdicts.table1_ours(df, width_px=WIDTH, n_boot=1000, seed=0)
    _compare(ours, plain_table(df.to_dict("records")), 40)
    o = [r for r in ours if r["method"] == "Ours"]
    assert all(r["n_missing"] == 8 for r in o)
    # 8 of 40 missing: the share within any threshold is at most 80 %
    assert all(r["w175_mean"] <= 80.0 + 1.0 for r in o)
    assert all(r["n_missing"] == 0 for r in ours if r["method"] != "Ours")


def test_table1_seed_changes_the_bootstrap_and_an_empty_column_is_named():
    df = _frame(80)
    a = verdicts.table1_ours(df, width_px=WIDTH, n_boot=500, seed=0)
    b = verdicts.table1_ours(df, width_px=WIDTH, n_boot=500, seed=5)
    assert any(x["w125_mean"] != y["w125_mean"] for x, y in zip(a, b, strict=True))
    assert [x["emd_mean"] for x in a] == [y["emd_mean"] for y in b]  # no resampling in the mean
    rows = verdicts.table1_ours(_frame(10, nan_every=1, nan_method="bbo"), width_px=WIDTH,
                                n_boot=100)
    bbo = [r for r in rows if r["method"] == "BBO"]
    assert all(np.isnan(r["emd_mean"]) and np.isnan(r["emd_std"]) and r["n_missing"] == 10
               and r["w175_mean"] == 0.0 for r in bbo)
    with pytest.raises(ValueError, match="lacks column"):
        verdicts.table1_ours(df.drop(columns=["emd_target_robot_w2"]), width_px=WIDTH)
