"""The four planners of section II-B / V-A..V-C on an analytic, differentiable stand-in
model: a soft blob drawn at the forward-kinematics end-effector of J_{t+1}."""

from __future__ import annotations

import math

import numpy as np
import optuna
import pytest
import torch
from torch import nn

from cablerepro import kinematics as K
from cablerepro import optimisers as O
from cablerepro.config import QUICK
from cablerepro.imaging import GRID_H, GRID_W, PX_PER_MM

SCALE = QUICK.replace(n_trials=20, m_samples=50, grad_steps=40)


class BlobModel(nn.Module):
    """f(I_t, J_t, J) = a Gaussian blob (std `width` cells) at the end-effector of J."""

    decode_broadcasts = True  # a batch-1 code broadcasts over the joints

    def __init__(self, width: float = 1.0):
        super().__init__()
        self.gain = nn.Parameter(torch.ones(()))
        self.width = width
        self.calls: list[torch.Tensor] = []
        ys, xs = torch.meshgrid(torch.arange(GRID_H, dtype=torch.float32),
                                torch.arange(GRID_W, dtype=torch.float32), indexing="ij")
        self.register_buffer("xs", xs)
        self.register_buffer("ys", ys)

    def encode(self, image: torch.Tensor) -> torch.Tensor:
        return image.flatten(1).mean(1, keepdim=True) * self.gain

    def decode(self, code, joints_t, joints_next):
        self.calls.append(joints_next.detach().clone())
        rad = torch.deg2rad(joints_next * 180.0 - 90.0)
        heading = math.pi / 2 + torch.cumsum(rad, dim=1)
        lengths = torch.tensor(K.LINK_LENGTHS_MM)
        x = K.BASE_MM[0] + (torch.cos(heading) * lengths).sum(1)
        y = K.BASE_MM[1] + (torch.sin(heading) * lengths).sum(1)
        u = x * PX_PER_MM / 10 - 0.5  # grid cell coordinates
        v = (K.WORKSPACE_MM[1] - y) * PX_PER_MM / 10 - 0.5
        d2 = (self.xs - u[:, None, None]) ** 2 + (self.ys - v[:, None, None]) ** 2
        img = torch.exp(-d2 / (2 * self.width**2)) * self.gain
        return (img + 0 * code.sum(1)[:, None, None])[:, None]

    def forward(self, image_t, joints_t, joints_next):
        return self.decode(self.encode(image_t), joints_t, joints_next)


class LinearModel(nn.Module):
    """Uniform image sigmoid(sum J): MSE against an all-ones target pushes J to +inf."""

    def encode(self, image):
        return image.flatten(1)[:, :2]

    def decode(self, code, joints_t, joints_next):
        v = torch.sigmoid(4 * joints_next.sum(1))
        return v[:, None, None, None].expand(-1, 1, GRID_H, GRID_W) + 0 * code[:, :1, None, None]


def blob_image(model: BlobModel, joints_deg) -> np.ndarray:
    j = torch.tensor(K.normalise(joints_deg), dtype=torch.float32)[None]
    with torch.no_grad():
        return model.decode(torch.zeros(1, 1), j, j)[0, 0].numpy()


@pytest.fixture
def blob():
    return BlobModel(width=1.5)


I_T = np.zeros((GRID_H, GRID_W), np.float32)
J_T = np.array([0.0, 0.0, 0.0])


def test_mse_gradient_vanishes_without_overlap_but_dt_does_not(blob):
    target = (blob_image(blob, [60.0, -30.0, -20.0]) > 0.3).astype(np.float32)
    far = [-60.0, 40.0, 30.0]  # end-effector ~20 cells away from the target's
    g_mse = O.joint_gradient(blob, I_T, J_T, target, far, "mse")
    g_dt = O.joint_gradient(blob, I_T, J_T, target, far, "dt")
    assert np.linalg.norm(g_mse) < 1e-8
    assert np.linalg.norm(g_dt) > 1e-3
    # and where they do overlap, the MSE gradient is not zero (the test can tell)
    near = [55.0, -30.0, -20.0]
    assert np.linalg.norm(O.joint_gradient(blob, I_T, J_T, target, near, "mse")) > 1e-4


def test_gradient_dt_moves_towards_target_where_mse_stays(blob):
    goal = [60.0, -30.0, -20.0]
    target = (blob_image(blob, goal) > 0.3).astype(np.float32)
    start = [-60.0, 40.0, 30.0]
    p0 = O.plan("gradient", blob, I_T, J_T, target, SCALE, 0, init_deg=start)
    p1 = O.plan("gradient_dt", blob, I_T, J_T, target, SCALE.replace(grad_steps=150), 0,
                init_deg=start)
    ee = K.end_effector(goal)
    d0 = np.linalg.norm(K.end_effector(p0.executed_deg) - ee)
    d1 = np.linalg.norm(K.end_effector(p1.executed_deg) - ee)
    d_start = np.linalg.norm(K.end_effector(start) - ee)
    # flat loss: plain MSE makes no progress (its loss stays where it started; Adam rescales
    # the vanishing gradient's float noise, so the joints may wander, but not downhill)
    assert p0.trace[-1] > p0.trace[0] - 1e-4 and d0 > d1
    assert d1 < 0.3 * d_start
    assert p1.trace[-1] < p1.trace[0]
    assert len(p0.trace) == SCALE.grad_steps + 1


def test_gradient_random_start_is_seeded(blob):
    target = blob_image(blob, [10.0, 10.0, 10.0])
    a = O.plan("gradient", blob, I_T, J_T, target, SCALE, 3)
    b = O.plan("gradient", blob, I_T, J_T, target, SCALE, 3)
    c = O.plan("gradient", blob, I_T, J_T, target, SCALE, 4)
    assert np.array_equal(a.init_deg, b.init_deg) and np.array_equal(a.joints_deg, b.joints_deg)
    assert not np.array_equal(a.init_deg, c.init_deg)
    assert np.all(np.abs(a.init_deg) <= 90)


def test_gradient_results_are_clipped_and_recorded():
    model = LinearModel()
    target = np.ones((GRID_H, GRID_W), np.float32)
    p = O.plan("gradient", model, I_T, J_T, target, SCALE.replace(grad_lr=0.1), 0,
               init_deg=[80.0, 80.0, 80.0])
    assert np.any(np.abs(p.joints_deg) > 90)
    assert p.clipped
    assert np.all(np.abs(p.executed_deg) <= 90)
    assert np.array_equal(p.executed_deg, np.clip(p.joints_deg, -90, 90))
    ok = O.plan("gradient", model, I_T, J_T, np.zeros_like(target), SCALE.replace(grad_steps=2),
                0, init_deg=[0.0, 0.0, 0.0])
    assert not ok.clipped


def test_inferred_is_the_prediction_at_the_executed_joints(blob):
    target = blob_image(blob, [20.0, 20.0, -10.0])
    for method in O.METHODS:
        p = O.plan(method, blob, I_T, J_T, target, SCALE, 1)
        assert p.inferred.shape == (GRID_H, GRID_W) and p.inferred.dtype == np.float32
        np.testing.assert_allclose(p.inferred, O.predict(blob, I_T, J_T, p.executed_deg),
                                   atol=1e-6)
        assert p.meta["optuna_version"] == optuna.__version__
        assert p.seconds > 0


def test_bbo_and_ours_stay_in_the_searched_range(blob):
    target = blob_image(blob, [85.0, -5.0, 0.0])  # an optimum just outside [-80, 80]
    lo, hi = K.normalise(-80.0), K.normalise(80.0)
    blob.calls.clear()
    p = O.plan("bbo", blob, I_T, J_T, target, SCALE, 0)
    seen = torch.cat(blob.calls[:-1]).numpy()  # the last call is I_inferred
    assert len(seen) == SCALE.n_trials
    assert np.all((seen >= lo - 1e-6) & (seen <= hi + 1e-6))
    for t in p.study.trials:
        assert all(-80 <= v <= 80 and float(v).is_integer() for v in t.params.values())
    q = O.plan("ours", blob, I_T, J_T, target, SCALE, 0)
    assert len(q.study.trials) == SCALE.n_trials
    for t in q.study.trials:
        assert all(-80 <= t.params[f"mu{i}"] <= 80 for i in (1, 2, 3))
        assert 0.03 <= t.params["sigma2"] <= 0.05
    assert not p.clipped and not q.clipped
    assert np.all(np.abs(q.joints_deg) <= 80)


def test_ours_selects_lowest_g1_in_band_and_front_is_non_dominated(blob):
    target = blob_image(blob, [30.0, -20.0, 10.0])
    p = O.plan("ours", blob, I_T, J_T, target, SCALE.replace(n_trials=40), 2,
               sigma2_range=(0.0, 0.5))
    trials = p.study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    best = min(trials, key=lambda t: t.values[0])
    assert p.sigma2 == best.params["sigma2"]
    assert np.array_equal(p.joints_deg, [best.params[f"mu{i}"] for i in (1, 2, 3)])
    front = O.pareto_front(p.study)
    assert front
    for f in front:  # nobody dominates a front member (min g1, max sigma^2)
        for t in trials:
            assert not (t.values[0] <= f.values[0] and t.values[1] >= f.values[1]
                        and (t.values[0] < f.values[0] or t.values[1] > f.values[1]))
    ids = {f.number for f in front}
    for t in trials:  # and every other trial is dominated by one
        if t.number not in ids:
            assert any(f.values[0] <= t.values[0] and f.values[1] >= t.values[1] for f in front)
    assert ids == {t.number for t in p.study.best_trials}


def test_g1_grows_with_sigma2_for_fixed_mu():
    model = BlobModel(width=1.5)
    mu = [30.0, -20.0, 10.0]
    target = blob_image(model, mu)
    vals = [O.g1(model, I_T, J_T, target, mu, s2, m=200, seed=0)
            for s2 in (0.0, 0.01, 0.03, 0.05, 0.1, 0.2)]
    assert vals[0] < 1e-10
    assert all(b > a for a, b in zip(vals, vals[1:], strict=False))


def test_study_is_reproducible(blob):
    target = blob_image(blob, [30.0, -20.0, 10.0])
    a = O.plan("ours", blob, I_T, J_T, target, SCALE, 5)
    b = O.plan("ours", blob, I_T, J_T, target, SCALE, 5)
    assert [t.params for t in a.study.trials] == [t.params for t in b.study.trials]
    assert [t.values for t in a.study.trials] == [t.values for t in b.study.trials]


def test_journal_storage_resumes_with_only_the_missing_trials(blob, tmp_path):
    target = blob_image(blob, [30.0, -20.0, 10.0])
    path = tmp_path / "studies.log"
    p = O.plan("bbo", blob, I_T, J_T, target, SCALE, 0, storage=path, n_trials=8)
    assert p.meta["trials_run"] == 8 and path.exists()
    # an interruption leaves a RUNNING trial behind
    study = optuna.load_study(study_name=p.meta["study_name"],
                              storage=optuna.storages.JournalStorage(
                                  optuna.storages.journal.JournalFileBackend(str(path))))
    study.ask()
    blob.calls.clear()
    q = O.plan("bbo", blob, I_T, J_T, target, SCALE, 0, storage=path, n_trials=12)
    assert q.meta["trials_before"] == 8 and q.meta["trials_run"] == 4
    assert len(blob.calls) == 4 + 1  # 4 trials + I_inferred
    states = [t.state for t in q.study.trials]
    assert states.count(optuna.trial.TrialState.COMPLETE) == 12
    assert states.count(optuna.trial.TrialState.FAIL) == 1
    r = O.plan("bbo", blob, I_T, J_T, target, SCALE, 0, storage=path, n_trials=12)
    assert r.meta["trials_run"] == 0
    assert np.array_equal(r.joints_deg, q.joints_deg)
    s = O.plan("ours", blob, I_T, J_T, target, SCALE, 0, storage=path, n_trials=5)
    assert s.meta["study_name"] != q.meta["study_name"]


def test_a_study_is_named_by_every_input_of_its_plan(blob, tmp_path):
    """A journal resumes only the plan of the same (I_t, J_t, I_target, seed): another input
    gets a study of its own, not the trials of another problem."""
    target = blob_image(blob, [30.0, -20.0, 10.0])
    path = tmp_path / "studies.log"

    def name(*args, seed=0):
        return O.plan("bbo", blob, *args, SCALE, seed, storage=path, n_trials=2).meta["study_name"]

    first = name(I_T, J_T, target)
    assert name(I_T, J_T, target) == first
    others = [name(blob_image(blob, [0.0, 10.0, 0.0]), J_T, target),
              name(I_T, [5.0, 0.0, 0.0], target), name(I_T, J_T, blob_image(blob, [0.0, 0.0, 40.0])),
              name(I_T, J_T, target, seed=1)]
    assert len({first, *others}) == 5


def test_bad_inputs_get_clear_errors(blob):
    good = np.zeros((GRID_H, GRID_W), np.float32)
    with pytest.raises(O.PlanInputError, match="shape"):
        O.plan("bbo", blob, np.zeros((40, 64), np.float32), J_T, good, SCALE, 0)
    with pytest.raises(O.PlanInputError, match="dtype"):
        O.plan("bbo", blob, good, J_T, np.zeros((GRID_H, GRID_W), np.uint8), SCALE, 0)
    with pytest.raises(O.PlanInputError, match="NaN"):
        bad = good.copy()
        bad[0, 0] = np.nan
        O.plan("bbo", blob, good, J_T, bad, SCALE, 0)
    with pytest.raises(O.PlanInputError, match="not finite"):
        O.plan("gradient", blob, good, [0.0, np.nan, 0.0], good, SCALE, 0)
    with pytest.raises(O.PlanInputError, match="not finite"):
        O.plan("ours", blob, good, [0.0, np.inf, 0.0], good, SCALE, 0)
    with pytest.raises(O.PlanInputError, match="shape"):
        O.plan("ours", blob, good, [0.0, 0.0], good, SCALE, 0)
    with pytest.raises(O.PlanInputError, match="unknown method"):
        O.plan("adam", blob, good, J_T, good, SCALE, 0)
    with pytest.raises(O.PlanInputError, match="no cable"):
        O.plan("gradient_dt", blob, good, J_T, good, SCALE, 0)
    with pytest.raises(O.PlanInputError, match="sigma2_range"):
        O.plan("ours", blob, good, J_T, good, SCALE, 0, sigma2_range=(0.05, 0.03))
    with pytest.raises(O.PlanInputError, match="init_deg"):
        O.plan("gradient", blob, good, J_T, good, SCALE, 0, init_deg=[0.0, 0.0, np.nan])
    with pytest.raises(O.PlanInputError, match=r"\[0, 1\]"):
        O.plan("bbo", blob, good + 2, J_T, good, SCALE, 0)


def test_pareto_front_on_a_known_set():
    study = optuna.create_study(directions=["minimize", "maximize"])
    pts = [(1.0, 0.1), (2.0, 0.3), (1.5, 0.1), (3.0, 0.3), (0.5, 0.0), (2.5, 0.5)]
    dist = optuna.distributions.FloatDistribution(0, 1)
    for v in pts:
        study.add_trial(optuna.trial.create_trial(values=list(v), params={"sigma2": v[1]},
                                                  distributions={"sigma2": dist}))
    front = O.pareto_front(study)
    assert [tuple(t.values) for t in front] == [(0.5, 0.0), (1.0, 0.1), (2.0, 0.3), (2.5, 0.5)]


# ----------------------------------------------------------------------------- figures


def test_figure_data(blob):
    from cablerepro import figure_data as F

    goal = [30.0, -20.0, 10.0]
    target = blob_image(blob, goal)
    rows = F.fig3_rows(blob, [(I_T, J_T, target), {"image_t": I_T, "joints_t": J_T,
                                                    "image_target": target}], SCALE, seed=0)
    assert len(rows) == 2
    for r in rows:
        for m in ("gradient", "gradient_dt"):
            assert r[m]["init_image"].shape == (GRID_H, GRID_W)
            assert len(r[m]["loss_history"]) == SCALE.grad_steps + 1
        assert r["bbo"]["mse"] == pytest.approx(float(np.min(r["bbo"]["best_value_history"])))
    d5 = F.fig4_data(blob, target, goal, [(I_T, J_T), (I_T, [10.0, 10.0, 10.0])], SCALE,
                     runs=3, bbo_trials=10)
    assert len(d5["ik"]) > 0
    assert np.all(np.abs(K.end_effector(d5["ik"]) - K.end_effector(goal)) <= 5.0 + 1e-9)
    assert len(d5["starts"]) == 2
    for st in d5["starts"]:
        assert st["bbo"].shape == (3, 3) and st["gradient"].shape == (3, 3)
        assert np.all(np.abs(st["bbo"]) <= 80)
        # the batched gradient runs equal single runs from the same start
        one = O.plan("gradient", blob, I_T, st["joints_t"], target, SCALE, 0,
                     init_deg=st["gradient_init"][1])
        np.testing.assert_allclose(one.joints_deg, st["gradient"][1], atol=1e-3)
    d6 = F.fig5_data(blob, I_T, J_T, target, SCALE.replace(n_trials=30), n_images=4)
    assert len(d6["g1"]) == 30 and d6["sigma2"].max() <= 0.5
    assert np.all(np.diff(d6["front_sigma2"]) >= 0)
    assert np.all(np.diff(d6["front_g1"]) >= 0)  # more sigma^2 costs g1 along the front
    assert d6["images"].shape[1:] == (GRID_H, GRID_W) and len(d6["images"]) <= 4


def test_with_the_forward_model():
    M = pytest.importorskip("cablerepro.models")
    torch.manual_seed(0)
    model = M.ForwardModel()
    rng = np.random.default_rng(0)
    it = (rng.random((GRID_H, GRID_W)) > 0.9).astype(np.float32)
    tg = (rng.random((GRID_H, GRID_W)) > 0.9).astype(np.float32)
    for method in O.METHODS:
        p = O.plan(method, model, it, J_T, tg, SCALE.replace(n_trials=12, grad_steps=5), 0)
        assert p.inferred.shape == (GRID_H, GRID_W)
        assert 0 <= p.inferred.min() and p.inferred.max() <= 1
    # the broadcast fast path equals the plain forward pass, and g1 matches a manual batch
    q = O.plan("ours", model, it, J_T, tg, SCALE.replace(n_trials=3), 7)
    t = q.study.trials[-1]
    mu = np.array([t.params[f"mu{i}"] for i in (1, 2, 3)], dtype=np.float64)
    eps = O.draw_eps(SCALE.m_samples, 7)
    jn = torch.as_tensor(K.normalise(mu), dtype=torch.float32) + t.params["sigma2"] * eps
    b = len(jn)
    with torch.no_grad():
        ref = model(torch.as_tensor(it)[None, None].expand(b, -1, -1, -1),
                    torch.as_tensor(K.normalise(J_T), dtype=torch.float32)[None].expand(b, -1),
                    jn)
    manual = float(((ref - torch.as_tensor(tg)) ** 2).mean())
    assert t.values[0] == pytest.approx(manual, rel=1e-4)


def test_the_samples_of_eq3_are_one_function_for_planner_pages_and_g1():
    """mu + sigma^2 eps on normalised joints, in degrees for the pages; g1 decodes the same."""
    from cablerepro.kinematics import denormalise, normalise

    eps = O.draw_eps(5, 3)
    mu = np.array([10.0, -20.0, 30.0])
    got = O.samples_deg(mu, 0.2, eps)
    want = denormalise(normalise(mu) + 0.2 * eps.numpy().astype(np.float64))
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert got.shape == (5, 3) and not np.allclose(got, mu)
    np.testing.assert_allclose(O.samples_deg(mu, 0.0, eps), np.tile(mu, (5, 1)), atol=1e-9)
