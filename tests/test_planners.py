"""The one planner contract (`cablerepro.optimisers`): every registered planner is a `Planner`,
turns a `PlanProblem` into a `Plan` of the documented form, is seeded, refuses bad input by
name, and gives the very plan of the functions it wraps; the model planners give the values
the planners gave before they shared one contract (pinned where they are integers)."""

from __future__ import annotations

import numpy as np
import optuna
import pytest
import torch
from test_optimisers import SCALE, BlobModel, blob_image

from cablerepro import kinematics as K
from cablerepro import optimisers as O
from cablerepro.config import QUICK
from cablerepro.episodes import make_episode
from cablerepro.imaging import GRID_H, GRID_W
from cablerepro.sim import SimRig
from cablerepro.simconfig import sim_config

SMALL = SCALE.replace(n_trials=12, grad_steps=10, oracle_trials=4)
MODEL_FREE = ("nothing", "random", "target_joints", "oracle")


@pytest.fixture(scope="module")
def sim():
    """A noiseless simulator and one episode on it (the oracle repeats its trials exactly)."""
    rig = SimRig(config=sim_config("zero"))
    return rig, make_episode(rig, QUICK, 0)


@pytest.fixture
def problem(sim):
    rig, ep = sim
    return O.PlanProblem(ep.image_t, ep.joints_t, ep.target_mask, model=BlobModel(width=1.5),
                         rig=rig, snapshot=ep.snapshot, joints_target_deg=ep.joints_target)


def test_the_registry_holds_the_planners_and_the_references():
    assert set(O.PLANNERS) == set(O.METHODS) | set(O.REFERENCE_METHODS) | set(O.SIM_METHODS)
    with pytest.raises(ValueError, match="unknown method 'adam'.*'gradient'.*'oracle'"):
        O.get_planner("adam", SMALL)
    with pytest.raises(O.PlanInputError, match="no option"):
        O.get_planner("bbo", SMALL, init_deg=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="registered already"):
        O.register("bbo")(O.BBOPlanner)


@pytest.mark.parametrize("name", sorted(O.PLANNERS))
def test_every_planner_keeps_the_contract(name, problem):
    planner = O.get_planner(name, SMALL)
    assert isinstance(planner, O.Planner) and planner.name == name
    p = planner.plan(problem, seed=3)
    assert isinstance(p, O.Plan) and p.method == name
    assert p.joints_deg.shape == (3,) and np.all(np.isfinite(p.joints_deg))
    assert np.all(np.abs(p.executed_deg) <= K.JOINT_LIMIT_DEG)
    assert np.array_equal(p.executed_deg, np.clip(p.joints_deg, -90, 90))
    assert p.clipped == bool(np.any(p.executed_deg != p.joints_deg))
    # the trace: one loss per step (and one at J*), one objective per trial, or none
    n = {"gradient": SMALL.grad_steps + 1, "gradient_dt": SMALL.grad_steps + 1,
         "bbo": SMALL.n_trials, "ours": SMALL.n_trials, "oracle": SMALL.oracle_trials,
         "bbo_sim": SMALL.sim_trials, "ours_sim": SMALL.sim_trials}.get(name, 0)
    assert p.trace.dtype == np.float64 and p.trace.shape == (n,)
    assert np.all(np.isfinite(p.trace))
    assert (p.study is not None) == (name in ("bbo", "ours", "oracle", *O.SIM_METHODS))
    if p.study is not None:
        assert p.trace.tolist() == [t.values[0] for t in O.complete_trials(p.study)]
    if name in MODEL_FREE:
        assert p.inferred is None and np.isnan(p.mse)
    else:
        assert p.inferred.shape == (GRID_H, GRID_W) and p.inferred.dtype == np.float32
        assert p.mse == pytest.approx(float(np.mean((p.inferred - problem.image_target) ** 2)))
    assert p.execute == (name != "nothing")
    again = planner.plan(problem, seed=3)
    assert np.array_equal(again.joints_deg, p.joints_deg) and np.array_equal(again.trace, p.trace)
    other = planner.plan(problem, seed=4)
    assert planner.stochastic == (name not in ("nothing", "target_joints"))
    if planner.stochastic:
        assert not np.array_equal(other.joints_deg, p.joints_deg) or \
            not np.array_equal(other.trace, p.trace)
    else:
        assert np.array_equal(other.joints_deg, p.joints_deg)


def test_a_given_start_makes_the_gradient_planner_deterministic(problem):
    planner = O.get_planner("gradient", SMALL, init_deg=[10.0, -20.0, 30.0])
    assert not planner.stochastic
    a, b = planner.plan(problem, seed=0), planner.plan(problem, seed=1)
    assert np.array_equal(a.joints_deg, b.joints_deg)
    assert np.array_equal(a.init_deg, [10.0, -20.0, 30.0])


@pytest.mark.parametrize("name", sorted(O.PLANNERS))
def test_bad_input_is_refused_by_name(name, problem):
    planner = O.get_planner(name, SMALL)

    def refused(match, **change):
        fields = {k: getattr(problem, k) for k in ("image_t", "joints_t_deg", "image_target",
                                                   "model", "rig", "snapshot", "joints_target_deg")}
        with pytest.raises(O.PlanInputError, match=match):
            planner.plan(O.PlanProblem(**{**fields, **change}), seed=0)

    if name in O.METHODS:
        refused("needs a forward model", model=None)
        refused("image_t must have shape", image_t=np.zeros((40, 64), np.float32))
        refused("image_target .*dtype", image_target=np.zeros((GRID_H, GRID_W), np.uint8))
        refused("joints_t: .*not finite", joints_t_deg=[0.0, np.nan, 0.0])
    elif name == "nothing":
        refused("joints_t: .*shape", joints_t_deg=[0.0, 0.0])
    elif name == "target_joints":
        refused("needs joints_target_deg", joints_target_deg=None)
        refused("joints_target: .*range of motion", joints_target_deg=[0.0, 120.0, 0.0])
    elif name in O.SIM_METHODS:
        refused("restores snapshots", rig=object())
        refused("needs the snapshot", snapshot=None)
        refused("image_t must have shape", image_t=np.zeros((40, 64), np.float32))
        refused("joints_t: .*not finite", joints_t_deg=[0.0, np.nan, 0.0])
    elif name == "oracle":
        refused("restores snapshots", rig=object())
        refused("snapshot", snapshot=None)
        refused("image_target contains NaN", image_target=np.full((GRID_H, GRID_W), np.nan))
    else:
        assert name == "random"  # needs nothing from the problem
        planner.plan(O.PlanProblem(None, None, None), seed=0)


def test_options_are_checked_when_a_planner_is_built():
    with pytest.raises(O.PlanInputError, match="n_trials"):
        O.get_planner("bbo", SMALL, n_trials=0)
    with pytest.raises(O.PlanInputError, match="sigma2_range"):
        O.get_planner("ours", SMALL, sigma2_range=(0.05, 0.03))
    with pytest.raises(O.PlanInputError, match="init_deg"):
        O.get_planner("gradient_dt", SMALL, init_deg=[0.0, 0.0, np.nan])
    with pytest.raises(ValueError, match="at least one trial"):
        O.get_planner("oracle", SMALL, n_trials=0)
    # the options come from the scale unless given
    assert O.get_planner("ours", SMALL).sigma2_range == SMALL.sigma2_robot
    assert O.get_planner("ours", SMALL, n_trials=None).n_trials == SMALL.n_trials
    assert O.get_planner("oracle", SMALL).n_trials == SMALL.oracle_trials
    assert O.get_planner("gradient_dt", SMALL).loss == "dt"


# ------------------------------------------------------------ the functions the planners wrap


def test_the_gradient_planners_are_adam_from_the_seeded_start(problem):
    ctx = O.make_context(problem.model, problem.image_t, problem.joints_t_deg,
                         problem.image_target)
    init01 = np.random.default_rng(5).uniform(0.0, 1.0, 3)
    for name, loss in (("gradient", ctx.mse), ("gradient_dt", O.dt_loss_fn(ctx))):
        p = O.get_planner(name, SMALL).plan(problem, seed=5)
        final, hist = O.gradient_descent(ctx, init01[None], SMALL.grad_steps, SMALL.grad_lr, loss)
        np.testing.assert_array_equal(p.init_deg, K.denormalise(init01))
        np.testing.assert_allclose(p.joints_deg, K.denormalise(final[0]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(p.trace, hist[:, 0], rtol=1e-6)
    # a batch of starts (Fig. 5) is the same descent, and its MSEs are at the executed joints
    starts = np.random.default_rng(0).uniform(0.0, 1.0, (3, 3))
    runs = O.get_planner("gradient", SMALL).plan_batch(problem, starts)
    final, hist = O.gradient_descent(ctx, starts, SMALL.grad_steps, SMALL.grad_lr)
    np.testing.assert_allclose(runs.joints_deg, K.denormalise(final), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(runs.executed_deg, np.clip(runs.joints_deg, -90, 90))
    imgs = ctx.predict_deg(runs.executed_deg)
    np.testing.assert_allclose(runs.mse, np.mean((imgs - ctx.target_np) ** 2, axis=(1, 2)))
    np.testing.assert_allclose(runs.final_loss, hist[-1])


def test_bbo_is_seeded_tpe_on_the_mse(problem):
    p = O.get_planner("bbo", SMALL).plan(problem, seed=2)
    ctx = O.make_context(problem.model, problem.image_t, problem.joints_t_deg,
                         problem.image_target)
    lo, hi = SMALL.bbo_range

    def objective(trial):
        j = [trial.suggest_int(f"j{i}", lo, hi) for i in (1, 2, 3)]
        x = torch.as_tensor(K.normalise(j), dtype=torch.float32).reshape(1, 3)
        with torch.inference_mode():
            return float(ctx.mse(ctx.decode(x))[0])

    study = optuna.create_study(sampler=O.make_sampler(2))
    with O.torch_threads(O.PLAN_TORCH_THREADS):  # as the planner runs (the same reductions)
        study.optimize(objective, n_trials=SMALL.n_trials)
    assert [t.params for t in study.trials] == [t.params for t in p.study.trials]
    assert [t.value for t in study.trials] == p.trace.tolist()
    assert p.joints_deg.tolist() == [study.best_params[f"j{i}"] for i in (1, 2, 3)]


def test_ours_is_seeded_tpe_on_g1_and_sigma2(problem):
    band = (0.0, 0.3)
    p = O.get_planner("ours", SMALL, sigma2_range=band).plan(problem, seed=2)
    ctx = O.make_context(problem.model, problem.image_t, problem.joints_t_deg,
                         problem.image_target)
    eps = O.draw_eps(SMALL.m_samples, 2)
    lo, hi = SMALL.bbo_range

    def objective(trial):
        mu = [trial.suggest_int(f"mu{i}", lo, hi) for i in (1, 2, 3)]
        s2 = trial.suggest_float("sigma2", *band)
        return O.g1_values(ctx, mu, s2, eps), s2

    study = optuna.create_study(directions=["minimize", "maximize"], sampler=O.make_sampler(2))
    with O.torch_threads(O.PLAN_TORCH_THREADS):  # as the planner runs (the same reductions)
        study.optimize(objective, n_trials=SMALL.n_trials)
    assert [t.params for t in study.trials] == [t.params for t in p.study.trials]
    assert [t.values[0] for t in study.trials] == p.trace.tolist()
    best = O.select_ours(study, band)
    assert p.joints_deg.tolist() == [best.params[f"mu{i}"] for i in (1, 2, 3)]
    assert p.sigma2 == best.params["sigma2"]


def test_the_references_are_the_draws_and_the_search_they_name(problem, sim):
    rig, ep = sim
    seed = 11
    p = O.get_planner("random", SMALL).plan(problem, seed=seed)
    assert np.array_equal(p.joints_deg, K.random_target(np.random.default_rng(seed)))
    assert np.array_equal(O.get_planner("target_joints", SMALL).plan(problem, seed=0).joints_deg,
                          ep.joints_target)
    stay = O.get_planner("nothing", SMALL).plan(problem, seed=0)
    assert np.array_equal(stay.joints_deg, ep.joints_t) and not stay.execute
    o = O.get_planner("oracle", SMALL).plan(problem, seed=seed)
    study = O.oracle_search(rig, ep.snapshot, ep.target_mask, n_trials=SMALL.oracle_trials,
                            bbo_range=SMALL.bbo_range, seed=seed)
    assert o.trace.tolist() == [t.value for t in study.trials]
    assert o.joints_deg.tolist() == [study.best_params[f"j{i}"] for i in (1, 2, 3)]
    assert o.meta["best_cost"] == study.best_value == o.trace.min()
    with pytest.raises(TypeError, match="restores snapshots"):
        O.oracle_search(object(), ep.snapshot, ep.target_mask, n_trials=1, bbo_range=(-80, 80),
                        seed=0)


def test_plan_is_the_registry_planner(problem):
    for name in O.METHODS:
        a = O.plan(name, problem.model, problem.image_t, problem.joints_t_deg,
                   problem.image_target, SMALL, 6)
        b = O.get_planner(name, SMALL).plan(problem, seed=6)
        assert a.method == b.method == name
        np.testing.assert_allclose(a.joints_deg, b.joints_deg, rtol=0, atol=1e-9)
        assert a.sigma2 == b.sigma2


# ------------------------------------------------------------ the values before the contract

# J* as the planners gave it before they shared one contract (each method a function of
# `optimisers.plan`), on the analytic model of tests/test_optimisers.py; the search planners'
# J* are integers, and the gradient's float32 descent is pinned to within 1e-3 deg.
PINNED = {
    ("gradient", 3): [-104.40470561385155, -77.16939434409142, 24.280707836151123],
    ("gradient", 4): [101.10887289047241, 23.381717205047607, 106.91418170928955],
    ("bbo", 3): [8.0, 34.0, -34.0],
    ("bbo", 4): [72.0, 46.0, 59.0],
    ("ours", 3): [25.0, 9.0, -22.0],
    ("ours", 4): [4.0, 22.0, -16.0],
}
PINNED_SIGMA2 = {3: 0.03450109009679664, 4: 0.042996102180386846}
# The oracle's J* and trial costs (W2^2, mm^2) then, on the noiseless simulator, episode 0.
PINNED_ORACLE = {0: ([7.0, -12.0, 23.0], [65224.061326571304, 23549.009014904444,
                                           75949.76296953988, 36593.45219137551,
                                           59100.59291121642, 1e7]),
                 1: ([-13.0, 35.0, -80.0], [8400.719770660742, 102948.53495383752,
                                            123859.32540740517, 27478.58503066963,
                                            10498.349448421943, 41445.10608119489])}


@pytest.mark.parametrize("name, seed", sorted(PINNED))
def test_the_model_planners_give_the_values_they_gave_before(name, seed):
    blob = BlobModel(width=1.5)
    target = blob_image(blob, [30.0, -20.0, 10.0])
    problem = O.PlanProblem(np.zeros((GRID_H, GRID_W), np.float32), np.zeros(3), target,
                            model=blob)
    p = O.get_planner(name, SCALE).plan(problem, seed=seed)
    if name == "gradient":
        np.testing.assert_allclose(p.joints_deg, PINNED[name, seed], rtol=0, atol=1e-3)
    else:
        assert p.joints_deg.tolist() == PINNED[name, seed]
    if name == "ours":
        assert p.sigma2 == pytest.approx(PINNED_SIGMA2[seed], rel=1e-12)


@pytest.mark.parametrize("seed", sorted(PINNED_ORACLE))
def test_the_oracle_gives_the_values_it_gave_before(seed):
    rig = SimRig(config=sim_config("zero"))
    scale = QUICK.replace(oracle_trials=6)
    ep = make_episode(rig, scale, 0)
    problem = O.PlanProblem(ep.image_t, ep.joints_t, ep.target_mask, rig=rig,
                            snapshot=ep.snapshot)
    p = O.get_planner("oracle", scale).plan(problem, seed=seed)
    joints, costs = PINNED_ORACLE[seed]
    assert p.joints_deg.tolist() == joints
    np.testing.assert_allclose(p.trace, costs, rtol=1e-9)


def test_a_plan_records_the_settings_it_ran_under(problem, tmp_path):
    """meta: the trial budget, the TPE settings, where the study is stored, the loss and steps
    of gradient descent, and the study's timing split (the model's share and the sampler's
    are the study's whole, wall and CPU); the study carries the plan's identity."""
    log = tmp_path / "s.log"
    for name in ("bbo", "ours"):
        for storage in (None, log):
            p = O.get_planner(name, SMALL, n_trials=3, storage=storage).plan(problem, seed=1)
            m = p.meta
            assert m["n_trials"] == 3 and m["tpe"] == O.TPE_SETTINGS
            assert m["tpe_fixed"] == O.TPE_FIXED_DEFAULTS
            assert m["storage"] == (None if storage is None else str(log))
            assert m["sampler_seconds"] == pytest.approx(m["study_seconds"] - m["model_seconds"])
            assert m["sampler_cpu_seconds"] == pytest.approx(
                m["study_cpu_seconds"] - m["model_cpu_seconds"])
            assert m["torch_threads"] == O.PLAN_TORCH_THREADS
            attrs = p.study.user_attrs
            assert attrs["method"] == name and attrs["seed"] == 1 and len(attrs["inputs"]) > 8
            assert attrs["bbo_range"] == list(SMALL.bbo_range)
    assert "J = mu + sigma^2 * eps (as written in the paper)" == p.meta["reparameterisation"]
    for name, loss in (("gradient", "MSE"), ("gradient_dt", O.DT_LOSS)):
        g = O.get_planner(name, SMALL).plan(problem, seed=0)
        assert g.meta["loss"] == loss and g.meta["steps"] == SMALL.grad_steps


def test_a_study_is_named_by_its_search_range_band_and_samples(problem, tmp_path):
    log = tmp_path / "s.log"

    def name(method, **options):
        return O.get_planner(method, SMALL, n_trials=1, storage=log, **options).plan(
            problem, seed=0).meta["study_name"]

    bbo = {name("bbo"), name("bbo", bbo_range=(-79, 80)), name("bbo", bbo_range=(-80, 79))}
    ours = {name("ours"), name("ours", bbo_range=(-79, 80)), name("ours", bbo_range=(-80, 79)),
            name("ours", sigma2_range=(0.01, 0.05)), name("ours", sigma2_range=(0.0, 0.04)),
            name("ours", m_samples=SMALL.m_samples + 1)}
    assert len(bbo) == 3 and len(ours) == 6 and not bbo & ours
    assert all(n.startswith("bbo-") for n in bbo) and all(n.startswith("ours-") for n in ours)


def test_a_named_study_refuses_the_trials_of_other_inputs(problem, tmp_path):
    log = tmp_path / "s.log"
    opts = {"n_trials": 2, "storage": log, "study_name": "mine"}
    O.get_planner("bbo", SMALL, **opts).plan(problem, seed=0)
    other = O.PlanProblem(problem.image_t, problem.joints_t_deg, problem.image_t,
                          model=problem.model)
    with pytest.raises(O.PlanInputError, match="^study 'mine' was made for other inputs$"):
        O.get_planner("bbo", SMALL, **opts).plan(other, seed=0)


def test_planner_options_are_stored_as_checked(problem):
    ours = O.get_planner("ours", SMALL, n_trials="7", m_samples=5.0)
    assert ours.n_trials == 7 and type(ours.n_trials) is int
    assert ours.m_samples == 5 and type(ours.m_samples) is int
    assert O.get_planner("oracle", SMALL, n_trials=1).n_trials == 1
    assert O.get_planner("gradient", SMALL, loss="dt").loss == "dt"
    with pytest.raises(O.PlanInputError, match="^the gradient_dt planner's loss is fixed \\(dt\\)$"):
        O.get_planner("gradient_dt", SMALL, loss="mse")
    with pytest.raises(O.PlanInputError, match="convert camera masks with cablerepro.imaging.to_grid"):
        O.check_image(np.zeros((GRID_H, GRID_W), np.uint8))
    with pytest.raises(O.PlanInputError, match="^joints: "):
        O.joint_gradient(problem.model, problem.image_t, problem.joints_t_deg,
                         problem.image_target, [0.0, np.nan, 0.0])


def test_the_oracle_draws_fresh_noise_for_every_trial():
    """Every trial is executed from the same state with the rig's noise running on (as a
    real rig would repeat it): one command, repeated, scores differently under noise and
    identically without it."""
    for noise, differ in (("default", True), ("zero", False)):
        rig = SimRig(config=sim_config(noise))
        ep = make_episode(rig, QUICK, 1)
        study = O.oracle_search(rig, ep.snapshot, ep.target_mask, n_trials=3, bbo_range=(0, 0),
                                seed=0)
        costs = [t.value for t in study.trials]
        assert {tuple(t.params.values()) for t in study.trials} == {(0, 0, 0)}
        assert (len(set(costs)) > 1) is differ


def test_best_so_far_is_the_running_minimum():
    np.testing.assert_array_equal(O.best_so_far([3.0, 1.0, 2.0, 0.5]), [3.0, 1.0, 1.0, 0.5])
    assert O.best_so_far([]).shape == (0,)
