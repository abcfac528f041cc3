"""Method or model (`cablerepro.optimisers.simulated`, `studies.method_or_model`): BBO and
Ours with the simulator as their forward model are BBO and Ours themselves, spend the same
rollouts, and beat each other only where the spread term should make a difference; the
study's verdicts come out every way the rule allows; its noise-in-degrees and its bands."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_optimisers import SCALE, BlobModel, blob_image

from cablerepro import optimisers as O
from cablerepro import stats
from cablerepro import verdicts as V
from cablerepro.imaging import GRID_H, GRID_W
from cablerepro.optimisers import planners as P
from cablerepro.rig import Observation, SnapshotRig
from cablerepro.studies import floors
from cablerepro.studies import method_or_model as M
from cablerepro.units import UnitFit

SIM = SCALE.replace(sim_trials=10, m_sim=3)


class PlantedRig(SnapshotRig):
    """A rig whose outcome is drawn by `draw(executed joints)` (a model's image), with
    Gaussian execution noise of `noise_deg` on joint 1 drawn from a counter-based stream, as
    the simulator's: move k of stream `seed` draws from default_rng([seed, k])."""

    def __init__(self, draw, noise_deg: float = 0.0):
        self.draw, self.noise_deg, self.moves = draw, float(noise_deg), 0
        self.reset(0)

    def reset(self, seed=None):
        self.seed, self.n, self.j = int(seed or 0), 0, np.zeros(3)
        return self.observe()

    def observe(self):
        return Observation(rgb=np.zeros((1, 1, 3), np.uint8), image=self.draw(self.j),
                           joints=self.j.copy())

    def _move(self, target_deg):
        rng = np.random.default_rng([self.seed, self.n])
        self.n += 1
        self.moves += 1
        self.j = np.asarray(target_deg, np.float64) + [rng.normal(0, self.noise_deg), 0, 0]
        return self.observe()

    def snapshot(self):
        return {"j": self.j.copy(), "stream": np.array([self.seed, self.n])}

    def restore(self, snap, *, stream=True):
        self.j = np.array(snap["j"], np.float64)
        if stream:
            self.seed, self.n = (int(v) for v in snap["stream"])

    def close(self):
        pass


def _problem(rig, target):
    return O.PlanProblem(np.zeros((GRID_H, GRID_W), np.float32), np.zeros(3), target, rig=rig,
                         snapshot=rig.snapshot())


# ------------------------------------------------------------------ the planners


def test_the_planners_on_the_simulator_are_bbo_and_ours_with_the_scales_settings():
    bbo, ours = O.get_planner("bbo_sim", SIM), O.get_planner("ours_sim", SIM)
    assert isinstance(bbo.base, O.BBOPlanner) and isinstance(ours.base, O.OursPlanner)
    assert (bbo.name, ours.name) == ("bbo_sim", "ours_sim")
    assert bbo.base.bbo_range == O.get_planner("bbo", SIM).bbo_range == SIM.bbo_range
    assert ours.base.sigma2_range == O.get_planner("ours", SIM).sigma2_range == SIM.sigma2_robot
    assert bbo.base.n_trials == ours.base.n_trials == SIM.sim_trials
    assert bbo.base.repeats == ours.base.m_samples == SIM.m_sim
    # a change of a search setting shows in both
    other = SIM.replace(bbo_range=(-30, 40), sigma2_robot=(0.01, 0.02))
    assert O.get_planner("bbo_sim", other).base.bbo_range == (-30, 40)
    assert O.get_planner("ours_sim", other).base.bbo_range == (-30, 40)
    assert O.get_planner("ours_sim", other).base.sigma2_range == (0.01, 0.02)
    assert O.get_planner("ours_sim", SIM, sigma2_range=(0.0, 0.1)).base.sigma2_range == (0.0, 0.1)


def test_the_settings_come_from_the_model_planners_own(monkeypatch):
    """sim_options reads BBO's and Ours' options where they do: changing those changes it."""
    real = P.scale_options

    def changed(name, scale):
        out = real(name, scale)
        return {**out, "bbo_range": (-5, 5)} if name in ("bbo", "ours") else out

    monkeypatch.setattr("cablerepro.optimisers.simulated.scale_options", changed)
    assert O.get_planner("bbo_sim", SIM).base.bbo_range == (-5, 5)
    assert O.get_planner("ours_sim", SIM).base.bbo_range == (-5, 5)


def test_the_simulator_as_model_gives_the_model_planners_plan():
    """On a noiseless rig whose outcome is the blob model's image, bbo_sim and ours_sim find
    the very J* (and sigma^2) BBO and Ours find with the blob model: the same planners."""
    blob = BlobModel(width=1.5)
    rig = PlantedRig(lambda j: blob_image(blob, j))
    target = blob_image(blob, [10.0, -5.0, 8.0])
    narrow = SIM.replace(bbo_range=(-20, 20))  # mu + sigma^2 eps stays inside the range
    problem = _problem(rig, target)
    for sim_name, name in O.SIM_METHODS.items():
        sim = O.get_planner(sim_name, narrow).plan(problem, seed=5)
        options = {"n_trials": narrow.sim_trials}
        if name == "ours":
            options["m_samples"] = narrow.m_sim
        model = O.get_planner(name, narrow, **options).plan(
            O.PlanProblem(problem.image_t, problem.joints_t_deg, target, model=blob), seed=5)
        assert sim.method == sim_name and sim.joints_deg.tolist() == model.joints_deg.tolist()
        np.testing.assert_allclose(sim.trace, model.trace, rtol=1e-5, atol=1e-7)
        assert sim.sigma2 == model.sigma2
        assert sim.meta["model"] == "simulator"


def test_both_spend_the_same_rollouts():
    rig = PlantedRig(lambda j: blob_image(BlobModel(), j), noise_deg=1.0)
    target = blob_image(BlobModel(), [0.0, 0.0, 0.0])
    spent = {}
    for name in O.SIM_METHODS:
        p = O.get_planner(name, SIM).plan(_problem(rig, target), seed=1)
        spent[name] = p.meta["rollouts"]
    # sim_trials x m_sim rollouts, and one more for J* (its "inferred" outcome)
    assert spent["bbo_sim"] == spent["ours_sim"] == SIM.sim_trials * SIM.m_sim + 1
    assert rig.moves == 0  # the episode's own rig is left alone: the planners use a copy


def test_rollouts_draw_fresh_noise_from_the_plans_own_stream():
    rig = PlantedRig(lambda j: blob_image(BlobModel(width=3.0), j), noise_deg=2.0)
    model = O.SimulatorModel(rig, rig.snapshot(), seed=3)
    j = torch_joints([[0.0, 0.0, 0.0]] * 4)
    a = model.decode(None, None, j)
    assert len({a[i].numpy().tobytes() for i in range(4)}) == 4  # fresh noise each rollout
    again = O.SimulatorModel(rig, rig.snapshot(), seed=3).decode(None, None, j)
    assert np.array_equal(a.numpy(), again.numpy())  # the plan's seed fixes the stream
    other = O.SimulatorModel(rig, rig.snapshot(), seed=4).decode(None, None, j)
    assert not np.array_equal(a.numpy(), other.numpy())


def torch_joints(deg):
    import torch

    from cablerepro.kinematics import normalise

    return torch.as_tensor(normalise(np.asarray(deg)), dtype=torch.float32)


def test_a_sample_outside_the_range_is_executed_clipped():
    seen = []
    rig = PlantedRig(lambda j: (seen.append(j.copy()), np.zeros((GRID_H, GRID_W), np.float32))[1])
    O.SimulatorModel(rig, rig.snapshot(), seed=0).decode(None, None,
                                                         torch_joints([[120.0, -95.0, 10.0]]))
    assert seen[-1].tolist() == [90.0, -90.0, 10.0]


def test_the_planners_on_the_simulator_refuse_a_rig_without_snapshots():
    target = np.zeros((GRID_H, GRID_W), np.float32)
    for name in O.SIM_METHODS:
        planner = O.get_planner(name, SIM)
        with pytest.raises(O.PlanInputError, match="restores snapshots"):
            planner.plan(O.PlanProblem(target, np.zeros(3), target, rig=object(), snapshot={}),
                         seed=0)
        with pytest.raises(O.PlanInputError, match="snapshot"):
            planner.plan(O.PlanProblem(target, np.zeros(3), target,
                                       rig=PlantedRig(lambda j: target), snapshot=None), seed=0)
    with pytest.raises(O.PlanInputError, match="sim_trials"):
        O.get_planner("bbo_sim", SIM.replace(sim_trials=0))
    with pytest.raises(O.PlanInputError, match="m_sim"):
        O.get_planner("ours_sim", SIM.replace(m_sim=0))


# ------------------------------------------------------------------ where spread helps


def _stripe(cliff: bool):
    """An outcome that depends on joint 1 only: a vertical stripe at column 32 + j1; with a
    cliff, past j1 = 0.5 deg the cable is swept to column 60."""
    x = np.arange(GRID_W)

    def draw(j):
        c = 60.0 if cliff and j[0] > 0.5 else 32.0 + j[0]
        row = np.exp(-(x - c) ** 2 / (2 * 6.0**2))
        return np.broadcast_to(row, (GRID_H, GRID_W)).astype(np.float32)

    return draw


def _expected_loss(rig, snap, target, joints, n: int = 200) -> float:
    rig.reset(987)
    out = []
    for _ in range(n):
        rig.restore(snap, stream=False)
        out.append(float(np.mean((rig.move(joints).image - target) ** 2)))
    return float(np.mean(out))


@pytest.mark.parametrize("cliff", [True, False])
def test_spread_helps_where_a_cliff_lies_next_to_the_optimum_and_only_there(cliff):
    """The target is the outcome at j1 = 0; execution adds N(0, 0.5 deg) to j1.  With a cliff
    just past the optimum, the mean's optimum is a gamble that the few rollouts at mu often
    do not reveal, and a mu one or two degrees away wins in expectation: ours_sim (a spread
    of 1 deg) beats bbo_sim.  Without the cliff the landscape is a symmetric bowl and the
    spread buys nothing."""
    rig = PlantedRig(_stripe(cliff), noise_deg=0.5)
    snap, target = rig.snapshot(), _stripe(cliff)(np.zeros(3))
    s2 = 1.0 / 180
    scale = SCALE.replace(sim_trials=30, m_sim=4, bbo_range=(-6, 6),
                          sigma2_robot=(0.75 * s2, 1.25 * s2))
    loss = {name: [] for name in O.SIM_METHODS}
    for episode in range(20):
        for name in loss:
            p = O.get_planner(name, scale).plan(_problem(rig, target), seed=episode)
            loss[name].append(_expected_loss(rig, snap, target, p.executed_deg))
    v = V.compare(loss["ours_sim"], loss["bbo_sim"], stats.nanmean, "less", paired=True, seed=0)
    assert (v.verdict == V.HOLDS) == cliff, v.sentence
    if not cliff:
        assert v.verdict == V.DOES_NOT  # the spread costs a little in a bowl


# ------------------------------------------------------------------ the noise and the bands


def test_a_band_in_degrees_and_a_band_matched_to_a_spread():
    assert M.band_deg((0.03, 0.05)) == pytest.approx((5.4, 9.0))
    lo, hi = M.matched_band(2.0, (0.03, 0.05))
    assert M.band_deg((lo, hi)) == pytest.approx((1.5, 2.5))  # the paper's relative width
    assert hi / lo == pytest.approx(0.05 / 0.03)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="positive spread"):
            M.matched_band(bad, (0.03, 0.05))
    with pytest.raises(ValueError, match="band"):
        M.matched_band(1.0, (0.05, 0.03))


def test_the_equivalent_spread_grows_with_the_noise():
    """Measured on the simulator (tiny sizes): more noise, a larger equivalent spread; no
    noise, none worth the name."""
    kw = {"n_states": 2, "repeats": 3, "spreads_deg": (0.5, 2.0, 8.0), "seed": 1}
    default, high = (floors.equivalent_joint_spread(level, **kw) for level in ("default", "high"))
    assert 0 < default["noise_mse"] < high["noise_mse"]
    assert default["equivalent_deg"] < high["equivalent_deg"]
    assert np.all(np.diff(default["spread_mse"]) > 0)
    zero = floors.equivalent_joint_spread("zero", **kw)
    assert zero["noise_mse"] == 0 and not zero["bracketed"]
    assert zero["equivalent_deg"] == pytest.approx(0.5)  # the smallest spread tried
    with pytest.raises(ValueError, match="repeats"):
        floors.equivalent_joint_spread(repeats=1)


# ------------------------------------------------------------------ the 2 x 2 and its verdicts

FIT = UnitFit(cost="w2", width_px=640.0, lo=600.0, hi=700.0, level=0.95, n_boot=0, n_seeds=1,
              n_cells=60)


def _frame(values: dict[str, np.ndarray]) -> pd.DataFrame:
    """A paired frame: one row per (method, episode) under model "main" (planners) or
    "none" (the floors), the Target-Robot W2^2 given."""
    rows = []
    n = len(next(iter(values.values())))
    for m, x in values.items():
        ref = m in ("random", "oracle", "target_joints", "nothing")
        for e in range(n):
            rows.append({"episode": e, "method": m, "model": "none" if ref else "main",
                         "model_seed": -1 if ref else 0, "emd_target_robot_w2": float(x[e])})
    return pd.DataFrame(rows)


def _base(n=60, seed=0):
    rng = np.random.default_rng(seed)
    thr = FIT.thresholds()[125.0]
    return rng, thr, {"random": np.full(n, 50 * thr), "oracle": rng.uniform(0.2, 1.5, n) * thr}


@pytest.mark.parametrize("outcome", [V.HOLDS, V.DOES_NOT, V.UNDECIDED, V.PARTLY])
def test_each_verdict_can_come_out(outcome):
    """'With a perfect model, Ours beats BBO' on constructed episodes: Ours far closer
    (holds), far worse (does not hold), the same up to wide noise on few episodes
    (undecided), better on the mean only (partly: the shares tie)."""
    n = {V.UNDECIDED: 8}.get(outcome, 60)
    rng, thr, values = _base(n)
    bbo = rng.uniform(0.5, 3.0, n) * thr
    if outcome == V.HOLDS:
        ours = bbo * 0.2
    elif outcome == V.DOES_NOT:
        ours = bbo * 5.0
    elif outcome == V.UNDECIDED:
        bbo = rng.uniform(0.3, 3.0, n) * thr
        ours = rng.permutation(bbo)
    else:  # every share the same, the mean lower: within/outside the thresholds kept
        bbo = np.where(np.arange(n) % 2, 0.5 * thr, 10 * thr)
        ours = np.where(np.arange(n) % 2, 0.5 * thr, 3 * thr)
    values.update(bbo_sim=bbo, ours_sim=ours, bbo=bbo, ours=bbo)
    out = M.method_or_model_verdicts(_frame(values), FIT, n_boot=500)
    assert out["perfect"].verdict == outcome, out["perfect"].sentence
    assert set(out) == {"perfect", "learned", "cost_bbo", "cost_ours"}
    assert out["learned"].verdict != V.HOLDS  # identical planners
    # the mean EMD varies between resamples; a share that ties in every episode does not
    assert out["perfect"].detectable[0] > 0 and all(d >= 0 for d in out["perfect"].detectable)


def test_the_models_cost_is_a_paired_difference_with_its_interval():
    rng, thr, values = _base()
    bbo_sim = rng.uniform(0.2, 1.0, 60) * thr
    values.update(bbo_sim=bbo_sim, bbo=bbo_sim * 4, ours_sim=bbo_sim, ours=bbo_sim * 1.001)
    out = M.method_or_model_verdicts(_frame(values), FIT, n_boot=500)
    assert out["cost_bbo"].verdict == V.HOLDS
    share = out["cost_bbo"].parts[1]  # share within 125
    assert share.difference == pytest.approx(100.0 - np.mean(bbo_sim * 4 <= thr) * 100)
    assert share.lo <= share.difference <= share.hi
    assert out["cost_ours"].verdict != V.HOLDS


def test_the_detectable_difference_is_what_the_episodes_resolve():
    """Paired normal differences of sd 1 on n episodes: the smallest detectable difference
    of their mean is about 2.8 / sqrt(n) (80 % power, 5 % two-sided), halved by 4x the data."""
    got = []
    for n in (100, 400):
        d = np.random.default_rng(n).standard_normal(n)
        v = V.compare(d, np.zeros(n), stats.nanmean, "less", paired=True, n_boot=4000, seed=1)
        got.append(M.detectable(v))
        assert M.detectable(v) == pytest.approx(2.80 / np.sqrt(n), rel=0.12)
    assert got[1] == pytest.approx(got[0] / 2, rel=0.15)


def test_the_cells_of_the_table():
    rng, thr, values = _base()
    values.update(bbo=np.full(60, 2 * thr), ours=np.where(np.arange(60) < 30, 0.5 * thr, 2 * thr),
                  bbo_sim=np.full(60, 0.5 * thr), ours_sim=np.full(60, np.nan))
    table = M.cells(_frame(values), FIT, n_boot=300).set_index("key")
    assert table.loc["bbo", "w125"] == 0 and table.loc["bbo_sim", "w125"] == 100
    assert table.loc["ours", "w125"] == 50 and table.loc["ours", "w125_lo"] < 50
    assert np.isinf(table.loc["ours_sim", "median_w2"])  # no cable in view counts as a miss
    assert table.loc["ours_sim", "w175"] == 0
    assert table.loc["bbo", "median_w2"] == pytest.approx(2 * thr)
    assert table.loc["bbo_sim", "score"] > table.loc["bbo", "score"]
    assert table.loc["oracle", "model"] == "simulator" and table.loc["bbo", "model"] == "learned"


def test_the_paired_frame_takes_the_main_runs_rows_of_the_same_episodes():
    main = pd.DataFrame(
        [{"episode": e, "method": m, "model": "main", "model_seed": s, "v": 1}
         for e in range(4) for m in ("gradient", "bbo", "ours") for s in (0, 1)]
        + [{"episode": e, "method": m, "model": "none", "model_seed": -1, "v": 2}
           for e in range(4) for m in ("random", "oracle")])
    run = pd.DataFrame([{"episode": e, "method": m, "model": mod, "model_seed": ms, "v": 3}
                        for e in range(2) for m, mod, ms in (("bbo_sim", "simulator", -1),
                                                              ("bbo_short", "main", 0))])
    f = M.paired_frame(main, run, seed=0)
    assert sorted(f.episode.unique()) == [0, 1]
    assert set(f.method) == {"bbo", "ours", "bbo_sim", "bbo_short", "random", "oracle"}
    assert set(f[f.model == "main"].model_seed) == {0}
    with pytest.raises(ValueError, match="no BBO and Ours rows of training seed 0"):
        M.paired_frame(main[main.episode != 1], run, seed=0)


# ------------------------------------------------------------------ the answer, in words


def _comparison(name, verdict, effect=2.0, detectable=15.0):
    part = V.make_verdict("x: share w/n 125", "greater", 30.0, 25.0, -1.0, 11.0, effect=effect)
    part = V.Verdict(**{**part.__dict__, "verdict": verdict})
    return M.Comparison(name, name, [part, part, part], verdict, [detectable] * 3)


@pytest.mark.parametrize("perfect", V.VERDICTS)
@pytest.mark.parametrize("cost", [V.HOLDS, V.DOES_NOT, V.UNDECIDED, V.PARTLY])
@pytest.mark.parametrize("w2", [False, True])
def test_the_answer_reads_every_outcome(perfect, cost, w2):
    """The reading follows the verdicts: the idea from the planners on the simulator with
    the W2^2 objective where they ran (else with the MSE), the model's cost likewise."""
    idea, other = ("perfect_w2", "perfect") if w2 else ("perfect", None)
    comps = {idea: _comparison(idea, perfect), "learned": _comparison("learned", V.UNDECIDED)}
    suffix = "_w2" if w2 else ""
    for k in (f"cost_bbo{suffix}", f"cost_ours{suffix}"):
        comps[k] = _comparison(k, cost)
    if other:  # the MSE verdicts, the other way round: they must not drive the reading
        comps[other] = _comparison(other, V.HOLDS if perfect != V.HOLDS else V.DOES_NOT)
        for k in ("cost_bbo", "cost_ours"):
            comps[k] = _comparison(k, V.HOLDS if cost != V.HOLDS else V.DOES_NOT)
    keys = ["bbo", "ours", "bbo_sim", "ours_sim", "bbo_sim_w2", "ours_sim_w2", "oracle",
            "target_joints"]
    cells = pd.DataFrame({"key": keys, "w125": [24.0, 25.0, 3.0, 5.0, 40.0, 41.0, 47.0, 17.0],
                          "no_cable": [0.0, 0.0, 88.0, 72.0, 0.0, 0.0, 0.0, 0.0]}).set_index("key")
    a = M.Answer(cells, comps, 40)
    text = a.markdown()
    assert "25 %" in text and "47 %" in text and "17 %" in text
    assert "of the study's 40 episodes" in text and "not Table I's numbers" in text
    assert "88 % of BBO's and 72 % of Ours' outcomes leave no cable in view" in text
    assert ("W2² as the objective" in text) == w2 and ("41 %" in text) == w2
    assert text.count("\n- ") == (3 if w2 else 2) and text.startswith("- **With the learned")
    reading = a.reading()
    expect = {V.HOLDS: "the paper's idea works here", V.DOES_NOT: "does not help",
              V.PARTLY: "not clear-cut", V.UNDECIDED: "cannot tell"}[perfect]
    assert expect in reading
    assert ("a cost that sees where the cable lies" in reading) == w2
    if perfect == V.UNDECIDED:
        assert "about 15 points" in reading
    model = {V.HOLDS: "each planner lands measurably closer", V.DOES_NOT: "neither planner",
             V.UNDECIDED: "not decided", V.PARTLY: "on some of Table I's statistics"}[cost]
    assert model in reading
    if cost in (V.UNDECIDED, V.PARTLY):
        assert f"(BBO {cost}; Ours {cost})" in reading
        assert f"(BBO {cost}, +5 points (95 % interval -1 to +11) within 125; Ours" in a.reading(True)
    assert a.values()[f"{idea}_detectable"] == 15.0 and a.values()["bbo_sim_no_cable"] == 88.0


def test_the_answer_says_nothing_of_lost_cables_where_none_were_lost():
    comps = {k: _comparison(k, V.UNDECIDED) for k in ("perfect", "learned", "cost_bbo",
                                                      "cost_ours")}
    cells = pd.DataFrame({"key": ["bbo", "ours", "bbo_sim", "ours_sim"], "w125": [1.0] * 4,
                          "no_cable": [0.0, 0.0, 10.0, 5.0]}).set_index("key")
    assert "leave no cable" not in M.Answer(cells, comps, 40).markdown()


def test_the_w2_objective_scores_each_outcome_by_its_emd():
    blob = BlobModel(width=1.5)
    rig = PlantedRig(lambda j: (blob_image(blob, j) > 0.3).astype(np.float32))
    target = (blob_image(blob, [10.0, -5.0, 8.0]) > 0.3).astype(np.float32)
    p = O.get_planner("bbo_sim", SIM, objective="w2").plan(_problem(rig, target), seed=2)
    assert p.meta["objective"] == "w2"
    for t, v in zip(O.complete_trials(p.study), p.trace, strict=True):
        j = [t.params[f"j{i + 1}"] for i in range(3)]
        assert v == pytest.approx(O.target_cost(target, rig.draw(np.asarray(j, float))))
    ours = O.get_planner("ours_sim", SIM, objective="w2").plan(_problem(rig, target), seed=2)
    assert ours.meta["objective"] == "w2" and np.all(ours.trace >= 0)
    with pytest.raises(O.PlanInputError, match="unknown objective 'l1'"):
        O.get_planner("bbo", SIM, objective="l1")
    with pytest.raises(O.PlanInputError, match="unknown objective"):
        O.get_planner("ours_sim", SIM, objective="")


def test_each_row_states_its_budget():
    from cablerepro.config import FULL

    got = {k: M.budget(k, FULL) for k in M.TABLE_ROWS}
    assert got["bbo"] == "1000 trials" and got["ours"] == "1000 trials x 200 samples"
    assert got["bbo_sim"] == got["ours_sim_w2"] == "50 trials x 4 rollouts"
    assert got["bbo_short"] == "50 trials" and got["ours_short"] == "50 trials x 4 samples"
    assert got["oracle"] == "100 rollouts" and got["target_joints"] == ""
