"""The robot-experiment protocol (section V-D) and the keyed result cache."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from cablerepro import paths, store
from cablerepro.config import QUICK
from cablerepro.emd import emd_table
from cablerepro.episodes import EMD_FLOOR, make_episode
from cablerepro.experiment import ABLATION_LEVELS, evaluate, load_evaluation, run_episode
from cablerepro.models import ForwardModel, ModelConfig, save_checkpoint
from cablerepro.optimisers import REFERENCE_METHODS
from cablerepro.paper import TABLE1_METHODS
from cablerepro.rigfactory import make_rig

TINY = QUICK.replace(n_trials=8, grad_steps=5, n_episodes=2, m_samples=16, oracle_trials=6)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("model") / "model.pt"
    save_checkpoint(ForwardModel(ModelConfig()), path, scale=TINY.to_dict())
    return path


def test_an_episode_needs_its_target_within_its_steps():
    rig = make_rig("sim:zero")
    with pytest.raises(ValueError, match="^target_step 7 is not within 6 steps$"):
        make_episode(rig, QUICK.replace(target_step=7), 0)


def test_episode_is_reproducible_and_target_precedes_start():
    a = make_episode(make_rig("sim:default"), TINY, 3)
    b = make_episode(make_rig("sim:default"), TINY, 3)
    assert np.array_equal(a.image_target, b.image_target) and np.array_equal(a.image_t, b.image_t)
    assert not np.array_equal(a.image_target, a.image_t)  # three more steps moved the cable
    c = make_episode(make_rig("sim:default"), TINY, 4)
    assert not np.array_equal(a.image_t, c.image_t)


def test_every_method_executes_from_the_identical_state(checkpoint):
    from cablerepro.models import load_checkpoint

    net, _ = load_checkpoint(checkpoint)
    res = run_episode(net, TINY, 0)
    rows = {r["method"]: r for r in res["rows"]}
    assert set(rows) == set(TABLE1_METHODS) | set(REFERENCE_METHODS)
    # the same command executed from the restored snapshot gives the same robot image, for
    # the planners, the random floor, the target's joints and the oracle alike
    rig = make_rig("sim:default")
    ep = make_episode(rig, TINY, 0)
    for m in (*TABLE1_METHODS, "random", "target_joints", "oracle"):
        rig.restore(ep.snapshot)
        j = [rows[m][f"j{k}"] for k in (1, 2, 3)]
        robot = rig.move(j).image
        assert np.array_equal(robot, res["images"][f"{m}_robot"])
        w2 = emd_table(ep.image_target, robot)["w2"]
        assert w2 == pytest.approx(rows[m]["emd_target_robot_w2"])
    assert np.array_equal(res["images"]["nothing_robot"], ep.image_t)
    assert np.allclose(ep.joints_target, [rows["target_joints"][f"j{k}"] for k in (1, 2, 3)])
    for r in res["rows"]:
        assert all(abs(r[f"j{k}"]) <= 90 for k in (1, 2, 3))
        assert (r["model"], r["model_seed"]) == (("main", TINY.seed) if r["method"] in TABLE1_METHODS
                                                 else ("none", -1))
        for c in ("w2", "w1"):
            assert np.isfinite(r[f"emd_target_robot_{c}"])
            # the model-free rows have no inferred image; a planner's has one, and its EMD is
            # NaN only when no cell of it is above the floor (an untrained model's haze)
            inferred = res["images"].get(f"{r['method']}_inferred")
            has_cable = inferred is not None and bool((inferred > EMD_FLOOR).any())
            assert np.isfinite(r[f"emd_target_inferred_{c}"]) == has_cable
        if r["method"] != "nothing":
            for lvl in ABLATION_LEVELS:
                assert f"emd_target_robot_{lvl}_w2" in r
            assert r["emd_target_robot_default_w2"] == r["emd_target_robot_w2"]
    # the oracle's trials are stored, one cost each, and its pick is the best of them
    costs = res["arrays"]["oracle_costs"]
    assert costs.shape == (TINY.oracle_trials,) and np.all(costs > 0)


def test_oracle_refuses_a_rig_without_snapshots_and_an_empty_budget():
    from cablerepro.optimisers import PlanInputError, PlanProblem, get_planner

    rig = make_rig("sim:zero")
    ep = make_episode(rig, TINY, 0)
    oracle = get_planner("oracle", TINY)
    with pytest.raises(PlanInputError, match="restores snapshots"):
        oracle.plan(PlanProblem(ep.image_t, ep.joints_t, ep.image_target, rig=object(),
                                snapshot=ep.snapshot), seed=0)
    with pytest.raises(PlanInputError, match="snapshot"):
        oracle.plan(PlanProblem(ep.image_t, ep.joints_t, ep.image_target, rig=rig), seed=0)
    with pytest.raises(ValueError, match="at least one trial"):
        get_planner("oracle", TINY, n_trials=0)


def test_oracle_search_finds_a_known_command_on_the_noiseless_simulator():
    """Without noise, the target made by a known command from the episode's own state is
    reachable exactly: the oracle gets close to it, far below the random floor."""
    from cablerepro.optimisers import PlanProblem, get_planner, target_cost

    rig = make_rig("sim:zero")
    scale = TINY.replace(oracle_trials=40)
    ep = make_episode(rig, scale, 1)
    rig.restore(ep.snapshot)
    goal = rig.move([30.0, -40.0, 20.0]).image
    o = get_planner("oracle", scale).plan(
        PlanProblem(ep.image_t, ep.joints_t, goal, rig=rig, snapshot=ep.snapshot), seed=0)
    rng = np.random.default_rng(0)
    floor = []
    for _ in range(8):
        rig.restore(ep.snapshot)
        floor.append(target_cost(goal, rig.move(rng.uniform(-80, 80, 3)).image))
    assert o.meta["best_cost"] == o.trace.min() and o.trace.size == 40
    assert o.meta["best_cost"] < 0.25 * np.median(floor)


def test_evaluate_resumes_at_the_next_episode_with_identical_results(checkpoint, tmp_path):
    full = evaluate(TINY, checkpoint, tmp_path / "a", workers=1, progress=False)
    df_a, img_a, _ = load_evaluation(full, TINY.n_episodes)
    assert len(df_a) == TINY.n_episodes * (len(TABLE1_METHODS) + len(REFERENCE_METHODS))
    out = tmp_path / "b"
    evaluate(TINY.replace(n_episodes=1), checkpoint, out / "x", workers=1, progress=False)
    # an interrupted run: episode 0 written, episode 1 missing; a leftover temp file
    (out / "x" / "config.json").unlink()
    (out / "x").rename(out / "y")
    (out / "y" / ".episode-0001.tmp.npz").write_bytes(b"partial")
    evaluate(TINY, checkpoint, out / "y", workers=1, progress=False)
    df_b, img_b, _ = load_evaluation(out / "y", TINY.n_episodes)
    cols = [c for c in df_a.columns if not c.endswith("_s")]  # timings differ
    assert df_a[cols].equals(df_b[cols])
    assert all(np.array_equal(img_a[k], img_b[k]) for k in img_a)
    assert df_a.episode.tolist() == sorted(df_a.episode.tolist()) and set(df_a.episode) == {0, 1}
    oracle = df_a[df_a.method == "oracle"]
    assert len(oracle) == 2 and np.isfinite(oracle.emd_target_robot_w2).all()
    methods = (*TABLE1_METHODS, *REFERENCE_METHODS)
    assert set(img_a) == {"target", "start", "target_mask", *(f"{m}_robot" for m in methods),
                          *(f"{m}_inferred" for m in TABLE1_METHODS)}
    # by default every plan is also executed at the other uncertainty levels (the ablation)
    assert {f"emd_target_robot_{lvl}_w2" for lvl in ABLATION_LEVELS} <= set(df_a.columns)
    assert json.loads((full / "config.json").read_text())["rig"] == "sim"
    # episodes in parallel processes give the same rows and images
    par = evaluate(TINY, checkpoint, tmp_path / "c", workers=2, progress=False)
    df_c, img_c, _ = load_evaluation(par, TINY.n_episodes)
    assert df_a[cols].equals(df_c[cols])
    assert all(np.array_equal(img_a[k], img_c[k]) for k in img_a)


def test_evaluate_refuses_a_folder_of_another_configuration(checkpoint, tmp_path):
    evaluate(TINY.replace(n_episodes=1), checkpoint, tmp_path, workers=1, progress=False)
    with pytest.raises(ValueError, match=r"another configuration \(scale differs\); use "
                                         r"another folder or remove it$"):
        evaluate(TINY.replace(n_episodes=1, n_trials=9), checkpoint, tmp_path, workers=1,
                 progress=False)
    with pytest.raises(ValueError, match="another configuration"):  # another model seed
        evaluate(TINY.replace(n_episodes=1), checkpoint, tmp_path, workers=1, progress=False,
                 model_seed=5)


def test_a_further_seed_runs_the_first_episodes_without_references(checkpoint, tmp_path):
    evaluate(TINY, checkpoint, tmp_path, workers=1, progress=False, model_seed=7,
             references=False, ablation=False, n_episodes=1)
    df, _, _ = load_evaluation(tmp_path, 1)
    assert set(df.method) == set(TABLE1_METHODS) and set(df.model_seed) == {7}
    assert not any(c.startswith("emd_target_robot_zero") for c in df.columns)
    with pytest.raises(ValueError, match="n_episodes"):
        evaluate(TINY, checkpoint, tmp_path / "x", n_episodes=TINY.n_episodes + 1)


def test_damaged_episode_file_is_named(checkpoint, tmp_path):
    evaluate(TINY.replace(n_episodes=1), checkpoint, tmp_path, workers=1, progress=False)
    f = tmp_path / "episode-0000.npz"
    f.write_bytes(f.read_bytes()[:100])
    with pytest.raises(ValueError, match="episode-0000.npz is damaged"):
        load_evaluation(tmp_path)


def test_artifact_computes_once_and_checks_committed_hashes(tmp_path, monkeypatch):
    monkeypatch.setenv("CABLEREPRO_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(paths, "RESULTS", tmp_path / "results")
    calls = []

    def compute(work):
        calls.append(work)
        work.write_text("42")

    p1 = store.artifact("thing", TINY, "k1", compute, suffix=".txt")
    p2 = store.artifact("thing", TINY, "k1", compute, suffix=".txt")
    assert p1 == p2 and len(calls) == 1 and p1.read_text() == "42"
    # computing into the results folder records it in the manifest with its hash
    p3 = store.artifact("thing", TINY, "k2", compute, suffix=".txt", into=paths.RESULTS)
    entry = store.read_manifest()[p3.name]
    assert entry["sha256"] == store.sha256(p3) and entry["config"]["n_trials"] == TINY.n_trials
    assert store.artifact("thing", TINY, "k2", compute, suffix=".txt") == p3
    p3.write_text("43")  # a corrupted committed result is refused, never silently used
    with pytest.raises(store.ResultError, match="SHA-256"):
        store.artifact("thing", TINY, "k2", compute, suffix=".txt")
    m = json.loads((paths.RESULTS / "manifest.json").read_text())
    assert set(m) == {p3.name}


def test_noise_floor_is_zero_without_noise_and_positive_with_it():
    from cablerepro.studies.floors import noise_floor_mse

    assert noise_floor_mse("zero", n_states=2, repeats=3) == 0.0
    assert noise_floor_mse("default", n_states=3, repeats=4) > 0.0


def test_noise_floor_is_the_unbiased_variance_of_the_repeats():
    """Outcomes drawn per pixel from Bernoulli(q): the best prediction (their mean) misses a
    further outcome by q(1 - q) on average, which the floor must recover already from 2
    repeats (the biased variance would give half of it)."""
    from cablerepro.studies.floors import noise_floor_mse, outcome_variance

    rng = np.random.default_rng(3)
    q = rng.uniform(0, 1, (100, 200))
    truth = float(np.mean(q * (1 - q)))
    for repeats in (2, 3, 8):
        outcomes = rng.uniform(size=(repeats, *q.shape)) < q
        assert outcome_variance(outcomes) == pytest.approx(truth, rel=0.03)
    assert outcome_variance(np.ones((2, 4, 4))) == 0.0
    with pytest.raises(ValueError, match="at least 2 repeats"):
        outcome_variance(np.ones((1, 4, 4)))
    for bad in ({"n_states": 0}, {"repeats": 1}):
        with pytest.raises(ValueError, match=r"^noise_floor_mse needs n_states >= 1 and repeats >= 2$"):
            noise_floor_mse("zero", **{"n_states": 1, "repeats": 2, **bad})
    assert noise_floor_mse("zero", n_states=1, repeats=2) == 0.0


def test_bending_the_cable_keeps_it_clamped_closed_and_as_long():
    """`bend_cable`: the first segment stays where it is clamped, every joint stays closed
    (the cable keeps its length), a bend changes the shape by about its size, 0 changes
    nothing but closing the chain, and velocities are untouched."""
    from cablerepro.sim import SimRig
    from cablerepro.simconfig import sim_config
    from cablerepro.studies.floors import bend_cable

    rig = SimRig(sim_config("zero"), seed=3)
    rig.move(np.array([30.0, -40.0, 20.0]))
    snap = rig.snapshot()
    ends0 = rig.cable_points()
    for sigma in (0.0, 1.0, 3.0):
        bent = bend_cable(snap, np.random.default_rng(1), sigma, rig.config.segment_mm)
        assert set(bent) == set(snap) and bent is not snap
        np.testing.assert_array_equal(bent["seg_vel"], snap["seg_vel"])
        np.testing.assert_array_equal(bent["joints"], snap["joints"])
        rig.restore(bent)
        pts = rig.cable_points()
        np.testing.assert_allclose(pts[0], ends0[0], atol=1e-9)  # clamped end in place
        np.testing.assert_allclose(bent["seg_angle"][0], snap["seg_angle"][0])
        d = np.stack([np.cos(bent["seg_angle"]), np.sin(bent["seg_angle"])], -1) * (
            rig.config.segment_mm / 2)
        heads, tails = bent["seg_pos"] - d, bent["seg_pos"] + d
        np.testing.assert_allclose(tails[:-1], heads[1:], atol=1e-9)  # every joint closed
        tip = np.linalg.norm(pts[-1] - ends0[-1])
        if sigma == 0.0:
            assert tip < 1.0
        else:  # 24 bent joints: the free end moves by about L sqrt(24/3) sigma (rad) on average
            assert 0.3 < tip / (250.0 * np.sqrt(8) * np.radians(sigma)) < 3.0
    with pytest.raises(ValueError, match="sigma_deg"):
        bend_cable(snap, np.random.default_rng(0), -1.0, rig.config.segment_mm)


def test_unseen_state_floor_is_zero_unbent_and_grows_with_the_bend():
    """Without noise and without bending every copy of a state gives the same outcome; bent
    copies spread, and a larger bend changes I_t and the outcomes more."""
    from cablerepro.studies.floors import unseen_state_floor

    rows = unseen_state_floor(sigmas_deg=(0.0, 0.5, 3.0), n_states=3, repeats=3)
    assert [r["sigma_deg"] for r in rows] == [0.0, 0.5, 3.0]
    assert rows[0]["floor_mse"] == 0.0
    assert 0.0 < rows[1]["floor_mse"] < rows[2]["floor_mse"]
    assert rows[1]["image_change"] < rows[2]["image_change"]
    with pytest.raises(ValueError, match="n_states >= 1 and repeats >= 2"):
        unseen_state_floor(n_states=1, repeats=1)


def test_episode_files_give_back_what_was_written(tmp_path):
    """Images (stored as 8-bit), rows, joints and arrays of every episode, under their
    names, in episode order; a folder with too few or no episodes is named."""
    from cablerepro.experiment import _write_episode

    rng = np.random.default_rng(0)
    written = []
    for i in range(2):
        res = {"images": {"target": rng.integers(0, 256, (42, 64)) / 255.0,
                          "bbo_robot": rng.integers(0, 256, (42, 64)) / 255.0},
               "rows": [{"episode": i, "method": "bbo", "emd_target_robot_w2": 1.5 + i}],
               "joints_t": [i, 2.0, 3.0], "joints_target": [4.0, i, 6.0],
               "arrays": {"oracle_costs": [3.0 - i, 2.0, 1.0]}}
        _write_episode(tmp_path, i, res)
        written.append(res)
    df, images, arrays = load_evaluation(tmp_path, 2)
    assert df.to_dict("records") == [r for res in written for r in res["rows"]]
    assert sorted(images) == ["bbo_robot", "target"] and sorted(arrays) == [
        "joints_t", "joints_target", "oracle_costs"]
    for k in images:
        want = np.stack([res["images"][k] for res in written])
        np.testing.assert_allclose(images[k], want, atol=1e-6)
        assert images[k].dtype == np.float32
    np.testing.assert_array_equal(arrays["joints_t"], [[0, 2, 3], [1, 2, 3]])
    np.testing.assert_array_equal(arrays["oracle_costs"], [[3, 2, 1], [2, 2, 1]])
    with pytest.raises(ValueError, match=r"holds 2 episodes, expected 3 \(incomplete run\? run "
                                         r"the same command again to continue\)"):
        load_evaluation(tmp_path, 3)
    with pytest.raises(ValueError, match="x holds no episodes$"):
        load_evaluation(tmp_path / "x")


def test_a_saved_journal_is_the_study_under_its_own_name(tmp_path):
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    from cablerepro.optimisers.study import save_journal

    study = optuna.create_study(study_name="bbo-abc", directions=["minimize", "maximize"])
    study.set_user_attr("method", "ours")
    study.optimize(lambda t: (t.suggest_float("x", 0, 1), t.suggest_float("y", 0, 1)), n_trials=4)
    path = save_journal(study, tmp_path / "j.log")
    back = optuna.load_study(study_name="bbo-abc",
                             storage=JournalStorage(JournalFileBackend(str(path))))
    assert back.user_attrs == {"method": "ours"} and back.directions == study.directions
    assert [t.params for t in back.trials] == [t.params for t in study.trials]
    assert [t.values for t in back.trials] == [t.values for t in study.trials]


def _journal_study(path):
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    return optuna.load_study(study_name=None, storage=JournalStorage(JournalFileBackend(str(path))))


def test_journals_keep_the_studies_without_changing_the_results(checkpoint, tmp_path):
    """`evaluate(journals=True)` keeps the studies of BBO and Ours as journal files under the
    results folder: the same rows and configuration as without; a journal an interrupted run
    left for an episode not yet written is replaced by the complete one."""
    from cablerepro.optimisers.study import journal_file

    one = TINY.replace(n_episodes=1)
    opts = {"workers": 1, "progress": False, "references": False, "ablation": False}
    a = evaluate(one, checkpoint, tmp_path / "a", **opts)
    b = evaluate(one, checkpoint, tmp_path / "b", journals=True, **opts)
    df_a, df_b = load_evaluation(a)[0], load_evaluation(b)[0]
    cols = [c for c in df_a.columns if not c.endswith("_s")]  # timings differ
    assert df_a[cols].equals(df_b[cols])
    assert (a / "config.json").read_bytes() == (b / "config.json").read_bytes()
    assert sorted(p.name for p in (b / "journals").iterdir()) == [
        "episode-0000-bbo.log", "episode-0000-ours.log"]
    for method in ("bbo", "ours"):
        study = _journal_study(journal_file(b / "journals", 0, method))
        assert len(study.trials) == one.n_trials
        assert study.user_attrs["method"] == method and len(study.directions) == (
            1 if method == "bbo" else 2)
        row = df_b[df_b.method == method].iloc[0]
        planned = [row.j1_planned, row.j2_planned, row.j3_planned]
        if method == "bbo":
            assert planned == [study.best_params[f"j{k}"] for k in (1, 2, 3)]
        else:
            assert [planned, row.sigma2] in [[[t.params[f"mu{k}"] for k in (1, 2, 3)],
                                              t.params["sigma2"]] for t in study.trials]
    # an earlier run left a partial BBO journal, and no episode file
    c = tmp_path / "c"
    lines = journal_file(b / "journals", 0, "bbo").read_text().splitlines(keepends=True)
    journal_file(c / "journals", 0, "bbo").parent.mkdir(parents=True)
    journal_file(c / "journals", 0, "bbo").write_text("".join(lines[:-2]))  # 2 trials short
    assert 0 < len(_journal_study(journal_file(c / "journals", 0, "bbo")).trials) < one.n_trials
    evaluate(one, checkpoint, c, journals=True, **opts)
    assert load_evaluation(c)[0][cols].equals(df_a[cols])
    assert len(_journal_study(journal_file(c / "journals", 0, "bbo")).trials) == one.n_trials


def test_reproduce_keeps_other_scales_and_the_comparison_models_and_drops_the_rest():
    """Kept: other scales, the models and Table I runs of another architecture, and the
    Table I runs planned without the scale's mirror averaging (or with it, where it has none);
    not the figures of either."""
    from cablerepro import pipeline
    from cablerepro.config import FULL

    manifest = {
        "model-full-a.pt": {"kind": "model", "scale": "full", "config": {"model_arch": "paper"}},
        "model-full-b.pt": {"kind": "model", "scale": "full", "config": {"model_arch": "paper"}},
        "model-full-k.pt": {"kind": "model", "scale": "full", "config": {"model_arch": "kin"}},
        "model-full-u.pt": {"kind": "model", "scale": "full", "config": {"model_arch": "unet"}},
        "fig4-full-old.npz": {"kind": "fig4", "scale": "full", "config": {"model_arch": "kin"}},
        "evaluation-full-k": {"kind": "evaluation", "scale": "full", "config": {"model_arch": "kin"}},
        "evaluation-full-old": {"kind": "evaluation", "scale": "full",
                                "config": {"model_arch": "paper", "mirror_average": True}},
        "evaluation-full-plain": {"kind": "evaluation", "scale": "full",
                                  "config": {"model_arch": "paper"}},
        "evaluation-full-points": {"kind": "evaluation", "scale": "full",
                                   "config": {"model_arch": "paper", "mirror_average": "points"}},
        "fig3-full-plain.npz": {"kind": "fig3", "scale": "full", "config": {"model_arch": "paper"}},
        "model-quick-q.pt": {"kind": "model", "scale": "quick", "config": {"model_arch": "paper"}},
    }
    kept = pipeline.kept_results(manifest, {"model-full-a.pt"}, FULL)
    assert kept == {"model-full-a.pt", "model-full-k.pt", "model-full-u.pt", "model-quick-q.pt",
                    "evaluation-full-k", "evaluation-full-plain", "evaluation-full-points"}
    # planning averaged as points, the run averaged as images is a comparison, and kept
    kept = pipeline.kept_results(manifest, {"model-full-a.pt"}, FULL.replace(mirror_average="points"))
    assert {"evaluation-full-old", "evaluation-full-plain"} <= kept
    assert "evaluation-full-points" not in kept
    # planning with the model as trained, the mirror-averaged run is the comparison kept
    kept = pipeline.kept_results(manifest, {"model-full-a.pt"}, FULL.replace(mirror_average=None))
    assert "evaluation-full-old" in kept and "evaluation-full-plain" not in kept
    # a reproduce with the kinematic model keeps the paper's models and drops an old kin one
    kept = pipeline.kept_results(manifest, {"model-full-a.pt"}, FULL.replace(model_arch="kin"))
    assert "model-full-b.pt" in kept and "model-full-k.pt" not in kept


def test_reproduce_times_every_step_in_the_order_made(monkeypatch, tmp_path):
    """`reproduce(timings=...)` names each result once, in the order made, with the seconds
    its own step took: the models (one per training seed), the evaluations, the studies,
    Figs. 3-5."""
    import time

    from cablerepro import pipeline
    from cablerepro.config import QUICK

    calls = []

    def step(name, seconds=0.0):
        def run(scale, *args, **kw):
            label = f"{name}-{kw.get('train_seed', args[0] if args else '')}"
            calls.append(label)
            time.sleep(seconds)
            return tmp_path / label
        return run

    monkeypatch.setattr(pipeline, "model", step("model"))
    monkeypatch.setattr(pipeline, "evaluation", step("evaluation", 0.05))
    monkeypatch.setattr(pipeline, "seed_evaluation", step("seed"))
    for fig in ("fig3", "fig4", "fig5", "method_or_model", "paper_protocol"):
        monkeypatch.setattr(pipeline, fig, step(fig))
    scale = QUICK.replace(model_seeds=(0, 1, 2))
    timings = {}
    produced = pipeline.reproduce(scale, into=None, timings=timings)
    assert [p.name for p in produced] == calls == list(timings)
    assert calls == ["model-", "model-1", "model-2", "evaluation-", "seed-1", "seed-2",
                     "method_or_model-", "paper_protocol-", "fig3-", "fig4-", "fig5-"]
    assert timings["evaluation-"] >= 0.05 > max(v for k, v in timings.items() if k != "evaluation-")
    # without `timings` the same results are made
    calls.clear()
    assert [p.name for p in pipeline.reproduce(scale, into=None)] == list(timings)


def test_arch_evaluation_runs_the_planners_with_the_other_model_on_the_seed_episodes(
        monkeypatch, tmp_path):
    """`arch_evaluation(scale, "kin")`: the kin model of the same data, the planners only,
    rows labelled "kin", the first `seed_episodes` episodes, into its own keyed folder; the
    scale's own or an unknown architecture is refused."""
    from cablerepro import experiment, paths, pipeline
    from cablerepro.config import QUICK

    monkeypatch.setattr(paths, "cache_dir", lambda: tmp_path)
    asked = {}

    def model(scale, into=None, **kw):
        asked["model_arch"] = scale.model_arch
        return tmp_path / "kin.pt"

    def evaluate(scale, ckpt, work, **kw):
        asked.update(kw, ckpt=ckpt, arch=scale.model_arch)
        Path(work).mkdir()

    monkeypatch.setattr(pipeline, "model", model)
    monkeypatch.setattr(experiment, "evaluate", evaluate)
    scale = QUICK.replace(seed_episodes=2, n_episodes=5)
    out = pipeline.arch_evaluation(scale, "kin", workers=1, progress=False)
    assert out.exists() and out.parent == tmp_path
    assert asked["model_arch"] == asked["arch"] == "kin" and asked["ckpt"] == tmp_path / "kin.pt"
    assert asked["model_label"] == "kin" and asked["n_episodes"] == 2
    assert asked["references"] is False and asked["ablation"] is False
    names = {out.name, pipeline.existing_evaluation(scale).name}
    assert len(names) == 2  # not the main evaluation's folder
    assert pipeline.existing_arch_evaluations(scale, "kin")[0] == out
    assert pipeline.existing_arch_evaluations(scale, "unet") == []
    with pytest.raises(ValueError, match="own architecture"):
        pipeline.arch_evaluation(scale, "paper")
    with pytest.raises(ValueError, match="unknown forward-model architecture"):
        pipeline.arch_evaluation(scale, "nope")


def test_extra_data_comes_from_the_next_seed_and_its_own_key(monkeypatch):
    from cablerepro import pipeline
    from cablerepro.config import FULL

    asked = []
    monkeypatch.setattr(pipeline, "dataset", lambda scale, **kw: asked.append(scale) or scale)
    got = pipeline.extra_dataset(FULL, 4, progress=False)
    assert got.seed == FULL.seed + 1 and got.n_chains == 4
    assert got.frames_per_chain == FULL.frames_per_chain and got.sim_noise == FULL.sim_noise
    assert pipeline.key(got, pipeline.DATA_FIELDS) != pipeline.key(FULL, pipeline.DATA_FIELDS)
    for bad in (0, 2.5):
        with pytest.raises(ValueError, match="n_chains"):
            pipeline.extra_dataset(FULL, bad)


def test_unseen_floor_is_written_beside_the_other_sections(monkeypatch, tmp_path):
    from cablerepro.studies import ablation as T

    out = tmp_path / "a.json"
    out.write_text(json.dumps({"rows": [1], "full": {"rows": [2]}}))
    monkeypatch.setattr(T, "unseen_state_floor",
                        lambda sigmas, **kw: [{"sigma_deg": s, **kw} for s in sigmas])
    T.record_unseen_floor(out, sigmas_deg=(0.0, 1.0), n_states=3, repeats=2)
    whole = json.loads(out.read_text())
    assert whole["rows"] == [1] and whole["full"] == {"rows": [2]}
    assert [r["sigma_deg"] for r in whole["unseen-state"]["rows"]] == [0.0, 1.0]
    assert whole["unseen-state"]["settings"]["n_states"] == 3
