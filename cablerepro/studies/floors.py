"""What no forward model can beat, measured on the simulator: the noise floor (the outcomes
of one command repeated from one state differ), the floor of what the camera cannot see
(`unseen_state_floor`), how far apart repeats land at each noise level (`repeat_spread`,
Fig. 1), and the noise expressed as a spread of the command in joint degrees
(`equivalent_joint_spread`, the method-or-model study).  The floors share one loop over
(state, command) pairs (`random_states`), so each sees the same pairs for a seed.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .. import emd as emd_mod
from .. import kinematics
from ..episodes import emd_mask, episode_seed, sim_rig
from ..experiment import ABLATION_LEVELS
from ..kinematics import JOINT_LIMIT_DEG

#: Joint spreads (deg) at which the command noise is matched against the simulator's noise.
SPREADS_DEG = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
SPREAD_REPEATS = 6


def noise_floor_mse(noise: str = "default", n_states: int = 40, repeats: int = 8,
                    seed: int = 0) -> float:
    """The MSE no forward model can beat on the simulator at uncertainty level `noise`: for
    `n_states` random (state, command) pairs the command is executed `repeats` times from the
    same state with fresh noise, and the best prediction, the per-pixel mean of the outcomes,
    misses them by the per-pixel variance (unbiased over the repeats), averaged."""
    if n_states < 1 or repeats < 2:
        raise ValueError("noise_floor_mse needs n_states >= 1 and repeats >= 2")
    rig = sim_rig(noise)
    floors = []
    for snap, _image, command in random_states(rig, n_states, seed):
        outcomes = []
        for _ in range(repeats):
            rig.restore(snap, stream=False)  # the same state, the rig's noise runs on
            outcomes.append(rig.move(command).image)
        floors.append(outcome_variance(outcomes))
    return float(np.mean(floors))


def random_states(rig, n_states: int, seed: int = 0) -> Iterator[tuple[dict, np.ndarray, np.ndarray]]:
    """The (state, command) pairs the floors are measured on: for each of `n_states`, a
    seeded reset of `rig` and two random moves give the state (yielded as its snapshot and
    its model-grid image), then one random command (deg).  Every floor of the same `seed`
    sees the same pairs."""
    rng = np.random.default_rng(episode_seed(seed, 0, 7))
    for k in range(n_states):
        rig.reset(seed=episode_seed(seed, k, 8))
        for _ in range(2):
            rig.move(kinematics.random_target(rng))
        yield (rig.snapshot(), rig.observe().image.astype(np.float64),
               kinematics.random_target(rng))


def outcome_variance(outcomes) -> float:
    """The MSE by which the best prediction of repeated outcomes, their per-pixel mean,
    misses a further outcome: the per-pixel variance over the repeats (unbiased, ddof = 1),
    averaged over the pixels.  `outcomes`: (repeats >= 2, H, W)."""
    a = np.asarray(outcomes, np.float64)
    if a.ndim < 2 or a.shape[0] < 2:
        raise ValueError(f"outcome_variance needs at least 2 repeats, got shape {a.shape}")
    return float(np.var(a, axis=0, ddof=1).mean())


def bend_cable(snap: dict, rng: np.random.Generator, sigma_deg: float, segment_mm: float) -> dict:
    """A copy of a SimRig snapshot whose cable is bent a little: every joint between
    neighbouring segments turned by an independent N(0, sigma_deg) angle, the first segment
    kept where it is clamped to the end-effector and the chain rebuilt from there, so it stays
    closed and the cable keeps its length (segments of `segment_mm`).  Velocities and
    everything else are unchanged."""
    if not sigma_deg >= 0:
        raise ValueError(f"sigma_deg must be >= 0, got {sigma_deg!r}")
    out = {k: np.array(v, copy=True) for k, v in snap.items()}
    angle = np.asarray(snap["seg_angle"], np.float64)
    pos = np.asarray(snap["seg_pos"], np.float64)
    n, half = angle.size, segment_mm / 2
    turns = np.concatenate([[0.0], rng.normal(0.0, np.radians(sigma_deg), n - 1)])
    new_angle = angle + np.cumsum(turns)
    d = np.stack([np.cos(new_angle), np.sin(new_angle)], axis=-1) * half
    head = pos[0] - np.array([np.cos(angle[0]), np.sin(angle[0])]) * half
    heads = head + np.concatenate([np.zeros((1, 2)), np.cumsum(2 * d, axis=0)[:-1]])
    out["seg_angle"], out["seg_pos"] = new_angle, heads + d
    return out


def unseen_state_floor(sigmas_deg=(0.25, 0.5, 1.0), noise: str = "zero", n_states: int = 40,
                       repeats: int = 8, seed: int = 0) -> list[dict]:
    """The MSE that what the camera cannot see costs a model of I_t: for `n_states` random
    (state, command) pairs, as `noise_floor_mse`, the command is executed from `repeats`
    copies of the state whose cable was bent by `bend_cable(sigma_deg)` (changes too small
    to show well on the 42 x 64 grid) at uncertainty level `noise` (default: none, so the
    spread comes from the bending alone).  Per sigma: sigma_deg, image_change (the MSE
    between I_t and the bent cable's image, averaged: how visible the bending is),
    floor_mse (the outcomes' per-pixel variance, as `outcome_variance`), n_states, repeats."""
    if n_states < 1 or repeats < 2:
        raise ValueError("unseen_state_floor needs n_states >= 1 and repeats >= 2")
    rig = sim_rig(noise)
    cases = list(random_states(rig, n_states, seed))
    rows = []
    for sigma in sigmas_deg:
        bend = np.random.default_rng(episode_seed(seed, int(round(sigma * 1000)), 9))
        change, floors = [], []
        for snap, image, command in cases:
            outcomes = []
            for _ in range(repeats):
                rig.restore(bend_cable(snap, bend, sigma, rig.config.segment_mm), stream=False)
                change.append(float(np.mean((rig.observe().image - image) ** 2)))
                outcomes.append(rig.move(command).image)
            floors.append(outcome_variance(outcomes))
        rows.append({"sigma_deg": float(sigma), "image_change": float(np.mean(change)),
                     "floor_mse": float(np.mean(floors)), "n_states": n_states,
                     "repeats": repeats, "noise": noise})
    return rows


@dataclass(frozen=True)
class RepeatSpread:
    """One command executed `repeats` times from one restored state (Fig. 1, section I: the
    aleatory uncertainty of the cable).  `images`: (repeats, H, W) on the common grid; `w2`
    (mm^2) and `w1` (mm): the EMD (`emd.emd_table`) of every pair of repeats; `identical`:
    whether all repeats gave the very same image."""

    noise: str
    joints_start: np.ndarray  # deg
    command: np.ndarray  # deg
    images: np.ndarray
    w2: np.ndarray
    w1: np.ndarray
    identical: bool

    @property
    def mean_w2(self) -> float:
        """Mean W2^2 between repeats (mm^2); NaN where no pair has cable in both images."""
        return float(np.nanmean(self.w2)) if np.isfinite(self.w2).any() else float("nan")

    @property
    def rms_mm(self) -> float:
        """The RMS cable shift between repeats, sqrt(mean W2^2) (mm)."""
        return float(np.sqrt(self.mean_w2))


def repeat_spread(levels=ABLATION_LEVELS, repeats: int = 8, seed: int = 0,
                  warmup_moves: int = 2) -> dict[str, RepeatSpread]:
    """How far apart the same command lands from the same state, at each uncertainty level of
    the simulator: one state (a seeded reset and `warmup_moves` random moves, at the default
    level) is snapshotted, one random command is drawn, and for each level in `levels` the state
    is restored `repeats` times and the command executed with fresh noise (the level's random
    stream restored once, then running on).  Every level sees the same state and command."""
    from ..simconfig import NOISE_LEVELS

    if repeats < 2:
        raise ValueError(f"repeat_spread needs repeats >= 2, got {repeats}")
    if warmup_moves < 0:
        raise ValueError(f"warmup_moves must be >= 0, got {warmup_moves}")
    levels = tuple(levels)
    bad = [lv for lv in levels if lv not in NOISE_LEVELS]
    if not levels or bad:
        raise ValueError(f"unknown noise level(s) {bad}; choose from {list(NOISE_LEVELS)}")
    rng = np.random.default_rng(episode_seed(seed, 0, 11))
    rig0 = sim_rig("default")
    obs = rig0.reset(seed=episode_seed(seed, 0, 12))
    for _ in range(warmup_moves):
        obs = rig0.move(kinematics.random_target(rng))
    snap, start = rig0.snapshot(), np.array(obs.joints, np.float64)
    command = np.asarray(kinematics.random_target(rng), np.float64)
    out = {}
    for level in levels:
        rig = sim_rig(level)
        imgs = []
        for k in range(repeats):
            rig.restore(snap, stream=(k == 0))
            imgs.append(np.asarray(emd_mask(rig.move(command)), np.float64))
        pairs = [emd_mod.emd_table(imgs[i], imgs[j]) for i in range(repeats)
                 for j in range(i + 1, repeats)]
        out[level] = RepeatSpread(level, start, command, np.stack(imgs),
                                  np.array([p["w2"] for p in pairs]), np.array([p["w1"] for p in pairs]),
                                  all(np.array_equal(imgs[0], im) for im in imgs[1:]))
    return out


def equivalent_joint_spread(noise: str = "default", n_states: int = 24,
                            repeats: int = SPREAD_REPEATS, spreads_deg=SPREADS_DEG,
                            seed: int = 0) -> dict:
    """The simulator's noise at level `noise` expressed as a spread of the command in joint
    degrees.  On the floors' (state, command) pairs (`random_states`), the
    command is executed `repeats` times with the level's fresh noise, and the outcomes'
    per-pixel variance (`outcome_variance`, the noise floor) is noted; then the
    noiseless simulator executes the command plus N(0, s^2) per joint (the same standard
    normal draws scaled by each s of `spreads_deg`, clipped to the range of motion) `repeats`
    times.  The equivalent spread is the s at which the two variances agree (interpolated on
    log-log axes; `bracketed` False when the noise lies outside the spreads tried, and the
    nearest end is given).  Returns the noise's variance, the variance at each spread and
    the equivalent spread (deg), with the sizes."""
    spreads = np.asarray(sorted(float(s) for s in spreads_deg), np.float64)
    if n_states < 1 or repeats < 2 or spreads.size < 2 or spreads[0] <= 0:
        raise ValueError("equivalent_joint_spread needs n_states >= 1, repeats >= 2 and at "
                         "least two positive spreads")
    rig, still = sim_rig(noise), sim_rig("zero")
    z = np.random.default_rng(episode_seed(seed, 0, 13)).standard_normal(
        (n_states, repeats, 3))
    noisy, spread = [], np.zeros((n_states, spreads.size))
    for k, (snap, _image, command) in enumerate(random_states(rig, n_states, seed)):
        outcomes = []
        for _ in range(repeats):
            rig.restore(snap, stream=False)
            outcomes.append(rig.move(command).image)
        noisy.append(outcome_variance(outcomes))
        for i, s in enumerate(spreads):
            outcomes = []
            for r in range(repeats):
                still.restore(snap)
                j = np.clip(command + s * z[k, r], -JOINT_LIMIT_DEG, JOINT_LIMIT_DEG)
                outcomes.append(still.move(j).image)
            spread[k, i] = outcome_variance(outcomes)
    v_noise, v = float(np.mean(noisy)), spread.mean(axis=0)
    lv = np.log(np.maximum(v, 1e-12))
    order = np.argsort(lv)
    eq = float(np.exp(np.interp(np.log(max(v_noise, 1e-12)), lv[order], np.log(spreads)[order])))
    return {"noise": noise, "noise_mse": v_noise, "spreads_deg": spreads.tolist(),
            "spread_mse": v.tolist(), "equivalent_deg": eq,
            "bracketed": bool(v.min() <= v_noise <= v.max()), "n_states": int(n_states),
            "repeats": int(repeats), "seed": int(seed)}
