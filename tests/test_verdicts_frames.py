"""Constructed evaluation frames (one row per episode, method, model, model seed) for tests."""

from __future__ import annotations

import numpy as np

from cablerepro import paper, units

PAIRS = [f"{a}_{b}" for a, b in paper.TABLE1_PAIRS]
FLOORS = ("nothing", "random", "target_joints", "oracle")


def frame(levels: dict, episodes: dict | None = None, noise: float = 0.3, rng_seed: int = 0,
          floors: dict | None = None, w1_factor: float = 1.0, nan: dict | None = None):
    """levels: {(pair, method): RMS cable shift (mm)} (a missing pair gets 100 mm), or
    {method: mm} for every pair.  W2^2 = r^2 mm^2 and W1 = w1_factor * r mm, r = level *
    lognormal(noise).  episodes: {model_seed: n_episodes} (default {0: 60}).  floors:
    {method: mm} for the rows of model 'none' (Target-Robot only; NaN elsewhere).
    nan: {(method, pair): k}: the first k episodes of that method get NaN (no cable)."""
    import pandas as pd

    episodes = {0: 60} if episodes is None else episodes
    rng = np.random.default_rng(rng_seed)
    rows = []

    def level(pair, m, table):
        if (pair, m) in table:
            return table[(pair, m)]
        return table.get(m, 100.0)

    def values(pair, m, e, table):
        r = level(pair, m, table) * float(np.exp(rng.normal(0.0, noise)))
        if nan and nan.get((m, pair), 0) > e:
            return float("nan"), float("nan")
        return r * r, w1_factor * r

    for s, n in episodes.items():
        for e in range(n):
            for m in paper.TABLE1_METHODS:
                row = {"episode": e, "method": m, "model": "main", "model_seed": s}
                for pair in PAIRS:
                    row[f"emd_{pair}_w2"], row[f"emd_{pair}_w1"] = values(pair, m, e, levels)
                rows.append(row)
    if floors:
        for e in range(max(episodes.values())):
            for m, r0 in floors.items():
                row = {"episode": e, "method": m, "model": "none", "model_seed": -1}
                for pair in PAIRS:
                    if pair == "target_robot":
                        row[f"emd_{pair}_w2"], row[f"emd_{pair}_w1"] = values(pair, m, e,
                                                                              {m: r0})
                    else:
                        row[f"emd_{pair}_w2"] = row[f"emd_{pair}_w1"] = float("nan")
                rows.append(row)
    return pd.DataFrame(rows)


def gradient_levels_for_width(width_px: float) -> dict:
    """RMS shifts (mm) of Gradient's fitted rows such that W2^2 means match the paper at
    `width_px` (with noise 0): r^2 = paper * s^2."""
    s = units.mm_per_px(width_px)
    return {(p, "gradient"): float(np.sqrt(paper.table1_value(p, "gradient", "emd_mean"))) * s
            for p in ("target_inferred", "target_robot")}


def test_constructed_frame_follows_the_evaluation_contract():
    df = frame({"ours": 10.0}, episodes={0: 5, 1: 3}, floors={"random": 50.0}, noise=0.0)
    assert set(df.columns) >= {"episode", "method", "model", "model_seed",
                               "emd_target_robot_w2", "emd_robot_inferred_w1"}
    ours = df[(df.method == "ours")]
    assert len(ours) == 8 and np.allclose(ours["emd_target_robot_w2"], 100.0)
    rnd = df[df.method == "random"]
    assert (rnd.model == "none").all() and (rnd.model_seed == -1).all() and len(rnd) == 5
    assert rnd["emd_target_inferred_w2"].isna().all()
