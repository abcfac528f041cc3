"""The figures' verdicts: Fig. 2's "the model predicts better than the images that need no
model" (`forward_model_baselines`) and Fig. 4's "the solutions change with I_t and J_t"
(`solutions_change_test`), and its "a region" against "narrow range at several locations"
(`solutions_region_test`)."""

from __future__ import annotations

import numpy as np

from .. import stats
from . import DEFAULT_REL_EFFECT, DOES_NOT, HOLDS, UNDECIDED, Verdict, combine, compare


def forward_model_baselines(mse_model, mse_mean_image, mse_background, *, n_boot: int = 2000,
                            seed: int = 0, level: float = 0.95,
                            rel_effect: float = DEFAULT_REL_EFFECT,
                            measure: str = "validation MSE") -> dict:
    """Fig. 2: is the model's MSE (`measure` names it) lower than that of the two images that
    need no model, the mean image and the all-background image?  Inputs: per-sample MSE
    arrays over the same samples (paired bootstrap of the mean).  Returns
    {"parts": [Verdict vs mean image, Verdict vs background], "verdict": combined}."""
    parts = [compare(mse_model, other, stats.nanmean, "less", claim=f"{measure}: model < {name}",
                     paired=True, n_boot=n_boot, seed=seed, level=level, rel_effect=rel_effect,
                     a_label="model", b_label=name)
             for name, other in (("mean image", mse_mean_image),
                                 ("all-background image", mse_background))]
    return {"parts": parts, "verdict": combine(parts)}


def _between_start_distance(means: np.ndarray) -> np.ndarray:
    """Mean Euclidean distance (deg) between the per-start mean solutions: (..., S, 3) -> (...)."""
    diff = means[..., :, None, :] - means[..., None, :, :]
    d = np.sqrt(np.sum(diff ** 2, axis=-1))
    s = means.shape[-2]
    iu = np.triu_indices(s, 1)
    return d[..., iu[0], iu[1]].mean(axis=-1)


def solutions_change_test(solutions, *, effect_deg: float = 5.0, n_perm: int = 2000,
                          n_boot: int = 2000, seed: int = 0, level: float = 0.95,
                          claim: str = "BBO's solutions change with (I_t, J_t)") -> Verdict:
    """Fig. 4: do BBO's solutions J* for one I_target change with the start (I_t, J_t)?

    `solutions`: (starts, runs, 3) in degrees, runs of BBO from each start.  Statistic T: the
    mean distance between the starts' mean solutions.  Permutation test: T against the null of
    start labels shuffled across all runs (one-sided p).  holds when p < 1 - level; otherwise
    does not hold when the bootstrap upper bound of T (runs resampled within start; biased
    upwards, so conservative) is below `effect_deg` (the smallest change of the mean solution
    taken to be a change [choice: 5 deg, a small fraction of the +-80 deg search range]), and
    undecided when it is not.  In the Verdict, a = T, b = the null median, the interval is that
    of T minus the null median."""
    x = np.asarray(solutions, np.float64)
    if x.ndim != 3 or x.shape[2] != 3:
        raise ValueError(f"solutions must have shape (starts, runs, 3), got {x.shape}")
    if x.shape[0] < 2 or x.shape[1] < 2:
        raise ValueError(f"need at least 2 starts and 2 runs each, got {x.shape[:2]}")
    if not np.all(np.isfinite(x)):
        raise ValueError("solutions contain NaN or infinite values")
    if not 0 < level < 1:
        raise ValueError("level must be in (0, 1)")
    s, r, _ = x.shape
    rng = np.random.default_rng(seed)
    t_obs = float(_between_start_distance(x.mean(axis=1)))
    pooled = x.reshape(s * r, 3)
    t_null = np.empty(n_perm)
    for k in range(0, n_perm, 250):  # in batches, to bound the memory of many runs
        m = min(250, n_perm - k)
        perm = np.argsort(rng.random((m, s * r)), axis=1)
        t_null[k:k + m] = _between_start_distance(
            pooled[perm].reshape(m, s, r, 3).mean(axis=2))
    p = float((1 + np.sum(t_null >= t_obs)) / (1 + n_perm))
    idx = rng.integers(0, r, size=(n_boot, s, r))
    boot = _between_start_distance(
        np.take_along_axis(x[None], idx[..., None], axis=2).mean(axis=2))
    null_med = float(np.median(t_null))
    lo, hi = stats.interval(boot - null_med, level)
    upper = stats.interval(boot, level)[1]
    if p < 1 - level:
        verdict, reason = HOLDS, "claimed side"
    elif upper < effect_deg:
        verdict, reason = DOES_NOT, "no effect"
    else:
        verdict, reason = UNDECIDED, "no power"
    return Verdict(claim, "greater", t_obs, null_med, t_obs - null_med, lo, hi, level, n_boot,
                   verdict, float(effect_deg), reason, "observed distance", "null median",
                   p_value=p)




#: The claimed effect of "a narrow range" against "a region": a gradient run has at least 10 %
#: more of the other runs in its own or a touching cube than a BBO run has.
CROWDING_EFFECT = 0.10


def solutions_region_test(bbo, gradient, *, n_boot: int = 2000, seed: int = 0,
                          level: float = 0.95, start: str = "") -> list[Verdict]:
    """Fig. 4, one start: are BBO's solutions "distributed as a region" while the gradient's
    "converge within a narrow range at several locations"?  `bbo`, `gradient`: (runs, 3) deg,
    the gradient's as executed (clipped to the range of motion), each resampled over its runs.

    Two parts (`joint_regions`): the gradient's solutions crowd closer together than BBO's
    (`crowding`; the claimed effect: `CROWDING_EFFECT`), and they lie at more than one
    location (`locations`; the claimed effect: one more)."""
    from .. import joint_regions as jr
    from . import compare_to

    where = f"{start}: " if start else ""
    region = compare(gradient, bbo, jr.crowding, "greater", paired=False, n_boot=n_boot,
                     seed=seed, level=level, effect=CROWDING_EFFECT, a_label="gradient",
                     b_label="BBO",
                     claim=f"{where}the gradient's solutions crowd closer together than BBO's")
    several = compare_to(gradient, 1.0, jr.locations, "greater", n_boot=n_boot, seed=seed + 1,
                         level=level, effect=1.0, a_label="gradient", b_label="one location",
                         claim=f"{where}the gradient's solutions lie at more than one location")
    return [region, several]
