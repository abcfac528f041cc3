"""Checks that pin down what the paper's numbers rest on, through the code the results use:

- MOBBO's objective (eq. 3): `plan("ours")` records the value of the public `g1`, and g1 on a
  model whose output depends on J grows with sigma^2 (so sigma^2 is really in the objective);
- the bootstrap intervals of the verdicts and of the CDF bands hold the truth at their level;
- I_target is the image after step `scale.target_step` of the episode (section V-D).
"""

from __future__ import annotations

import glob
import json
from pathlib import Path

import numpy as np
import optuna
import pytest
import torch
from torch import nn

from cablerepro import episodes, imaging, stats, verdicts
from cablerepro import kinematics as K
from cablerepro import optimisers as O
from cablerepro.config import FULL, QUICK
from cablerepro.imaging import GRID_H, GRID_SHAPE, GRID_W
from cablerepro.rig import Observation, Rig

SCALE = QUICK.replace(n_trials=25, m_samples=64)
ROOT = Path(__file__).resolve().parents[1]


class SpotModel(nn.Module):
    """f(I_t, J_t, J) = a Gaussian spot (std 1.5 cells) whose centre moves linearly with J:
    column from J_1 and J_3, row from J_2 (normalised joints), so the output depends strongly
    on J and sigma^2 eps visibly blurs it."""

    def __init__(self):
        super().__init__()
        self.gain = nn.Parameter(torch.ones(()))
        ys, xs = torch.meshgrid(torch.arange(GRID_H, dtype=torch.float32),
                                torch.arange(GRID_W, dtype=torch.float32), indexing="ij")
        self.register_buffer("xs", xs)
        self.register_buffer("ys", ys)

    def encode(self, image):
        return image.flatten(1)[:, :1] * 0

    def decode(self, code, joints_t, joints_next):
        u = 4 + (GRID_W - 8) * (0.7 * joints_next[:, 0] + 0.3 * joints_next[:, 2])
        v = 4 + (GRID_H - 8) * joints_next[:, 1]
        d2 = (self.xs - u[:, None, None]) ** 2 + (self.ys - v[:, None, None]) ** 2
        return (torch.exp(-d2 / 4.5) * self.gain + code[:, :1, None])[:, None]


def spot(model, joints_deg) -> np.ndarray:
    j = torch.tensor(K.normalise(joints_deg), dtype=torch.float32)[None]
    with torch.no_grad():
        return model.decode(torch.zeros(1, 1), j, j)[0, 0].numpy()


I_T = np.zeros(GRID_SHAPE, np.float32)
J_T = np.zeros(3)


# ------------------------------------------------------------------ MOBBO's objective (eq. 3)


def test_plan_ours_records_the_public_g1_of_its_trials():
    model = SpotModel()
    target = spot(model, [20.0, -10.0, 30.0])
    p = O.plan("ours", model, I_T, J_T, target, SCALE, seed=3)
    trials = p.study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    # the selected trial: plan's recorded g1 is g1() recomputed at (J*, sigma^2) with the same eps
    again = O.g1(model, I_T, J_T, target, p.joints_deg, p.sigma2, m=SCALE.m_samples, seed=3)
    assert p.meta["g1"] == pytest.approx(again, rel=1e-5, abs=1e-9)
    # and the test can tell: without the sigma^2 term the value is far off
    at0 = O.g1(model, I_T, J_T, target, p.joints_deg, 0.0, m=SCALE.m_samples, seed=3)
    assert abs(again - at0) > 0.05 * abs(again)
    for t in trials[::5]:  # every trial's first objective is g1 at its (mu, sigma^2)
        mu = [t.params[f"mu{i}"] for i in (1, 2, 3)]
        v = O.g1(model, I_T, J_T, target, mu, t.params["sigma2"], m=SCALE.m_samples, seed=3)
        assert t.values[0] == pytest.approx(v, rel=1e-5, abs=1e-9)
        assert t.values[1] == t.params["sigma2"]


def test_g1_on_a_spot_model_grows_with_sigma2_far_beyond_rounding():
    model = SpotModel()
    mu = [20.0, -10.0, 30.0]
    target = spot(model, mu)
    vals = np.array([O.g1(model, I_T, J_T, target, mu, s2, m=200, seed=0)
                     for s2 in (0.0, 0.01, 0.03, 0.05)])
    assert vals[0] < 1e-10  # mu reproduces the target exactly
    assert np.all(np.diff(vals) > 1e-4)
    assert vals[3] > 1e-3


def _committed_episodes(n: int):
    """The first n episodes of the main full-scale evaluation (the book's model's plans;
    another architecture's evaluation sits beside it)."""
    from cablerepro import pipeline

    folder = pipeline.existing_evaluation(FULL)
    files = sorted(glob.glob(str(folder / "episode-*.npz")))[:n]
    out = []
    for f in files:
        with np.load(f) as z:
            rows = json.loads(z["rows"].tobytes())
            bbo = [r for r in rows if r["method"] == "bbo"][0]
            out.append((z["img_start"].astype(np.float32) / 255, z["joints_t"],
                        (z["img_target"] > 127).astype(np.float32),
                        np.array([bbo[f"j{k}"] for k in (1, 2, 3)])))
    return out


@pytest.fixture(scope="module")
def trained():
    from cablerepro import pipeline
    from cablerepro.models import for_planning, load_checkpoint

    path = pipeline.existing_model(FULL)
    if not path.exists():
        pytest.skip(f"no trained full-scale model at {path}")
    net, _ = load_checkpoint(path, device="cpu")
    eps = _committed_episodes(6)
    if not eps:
        pytest.skip("no committed full-scale episode files")
    return for_planning(net, mirror_average=FULL.mirror_average), eps  # as BBO planned with it


def test_g1_on_the_trained_model_depends_on_sigma2(trained):
    """At BBO's minimiser of the MSE (g1 at sigma^2 = 0), the noise of eq. 3 costs: g1 grows
    with sigma^2, by far more than float rounding (~1e-7 relative)."""
    net, eps = trained
    rel = []
    for image_t, joints_t, target, mu in eps:
        vals = np.array([O.g1(net, image_t, joints_t, target, mu, s2, m=200, seed=0)
                         for s2 in (0.0, 0.02, 0.05)])
        assert vals[2] > vals[1] > vals[0], vals
        rel.append((vals[2] - vals[0]) / vals[0])
    assert np.median(rel) > 0.01, rel


def test_mse_gradient_far_and_near_on_the_trained_model(trained):
    """Section V-A on the trained model (figure_data.gradient_far_near): where the predicted cable
    lies far from the target, the part of the MSE gradient that knows where the target is (the
    overlap term) is orders of magnitude below its value at overlapping starts.  The whole MSE
    gradient does not vanish there: mean(P^2) still moves with J (measured ratio near / far
    about 1.3-2.3), but it does not point at the target."""
    from cablerepro.figure_data import gradient_far_near

    net, eps = trained
    r = gradient_far_near(net, eps, n_starts=6, seed=0)
    print({k: v for k, v in r.items() if not k.endswith("norms")})
    assert r["n_near"] >= 24 and r["n_far"] >= 24
    assert r["ratio_overlap"] > 20
    assert np.all(r["far_norms"][:, 0] > 0)


# ------------------------------------------------------------------ bootstrap intervals


def test_verdict_interval_covers_the_truth_at_its_level():
    """1,000 simulated experiments (n = 100, normal, known mean): the 95 % interval of
    `verdicts.compare_to` around mean - truth holds 0 in 93-97 % of them."""
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, size=(1000, 100))
    hits = 0
    for k, row in enumerate(x):
        v = verdicts.compare_to(row, 3.0, np.mean, "greater", n_boot=400, seed=k)
        hits += v.lo <= 0 <= v.hi
    cover = hits / len(x)
    print(f"coverage of the 95 % interval: {cover:.3f}")
    assert 0.93 <= cover <= 0.97


def test_paired_compare_interval_covers_the_true_difference():
    rng = np.random.default_rng(1)
    hits = 0
    for k in range(400):
        a = rng.normal(0.0, 1.0, 80)
        b = a * 0.5 + rng.normal(0.5, 1.0, 80)  # E[a - b] = -0.5, correlated pairs
        v = verdicts.compare(a, b, np.mean, "less", n_boot=500, seed=k, level=0.9)
        hits += v.lo <= -0.5 <= v.hi
    assert 0.86 <= hits / 400 <= 0.94


def test_cdf_band_covers_the_true_cdf():
    """stats.cdf's central 95 % band at the true median holds F = 50 % in 92-98 % of 400 runs."""
    rng = np.random.default_rng(2)
    t = np.array([np.exp(5.0)])  # median of lognormal(5, 1)
    hits = 0
    for k in range(400):
        c = stats.cdf(rng.lognormal(5.0, 1.0, 120), t, n_boot=300, seed=k)
        hits += c["lo"][0] <= 50.0 <= c["hi"][0]
    print(f"coverage of the 95 % CDF band: {hits / 400:.3f}")
    assert 0.92 <= hits / 400 <= 0.98


# ------------------------------------------------------------------ the episode (section V-D)


def step_mask(step: int) -> np.ndarray:
    """A camera mask whose cable band is as wide as the step number says."""
    mask = np.zeros((420, 640), np.uint8)
    mask[:, : 60 * step] = 255
    return mask


class StepRig(Rig):
    """A rig whose image after step k is filled with k / 10 (joints = k), so which step an
    image came from can be read off it."""

    def __init__(self):
        self.step = 0
        self.seen: list[int] = []

    def _obs(self) -> Observation:
        img = np.full(GRID_SHAPE, self.step / 10, np.float32)
        mask = step_mask(self.step)
        return Observation(rgb=np.zeros((420, 640, 3), np.uint8), image=img,
                           joints=np.full(3, float(self.step)), mask=mask)

    def reset(self, seed=None):
        self.step = 0
        return self._obs()

    def observe(self):
        return self._obs()

    def _move(self, target_deg):  # validated by Rig.move
        self.step += 1
        self.seen.append(self.step)
        return self._obs()

    def close(self):
        pass


@pytest.mark.parametrize("target_step", [3, 2, 5])
def test_target_is_the_image_after_target_step(target_step):
    rig = StepRig()
    scale = QUICK.replace(target_step=target_step)
    ep = episodes.make_episode(rig, scale, index=0)
    assert rig.seen == list(range(1, scale.episode_steps + 1))
    assert np.all(ep.image_target == np.float32(target_step / 10))
    assert np.all(ep.joints_target == target_step)
    assert np.array_equal(ep.target_mask, imaging.to_grid(step_mask(target_step)))
    assert np.all(ep.image_t == np.float32(scale.episode_steps / 10))  # I_t after the last step
    assert np.all(ep.joints_t == scale.episode_steps)


def test_the_experiment_takes_target_after_step_3():
    assert QUICK.target_step == FULL.target_step == 3
    assert QUICK.episode_steps == FULL.episode_steps == 6
