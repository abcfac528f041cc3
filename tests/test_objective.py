"""BBO with the W2^2 objective beside the MSE (`studies.objective`): the comparisons it
makes, each verdict on constructed rows, and the runs it finds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cablerepro import verdicts
from cablerepro.studies import objective as O


def rows(values, method="bbo", seed=0, episodes=None, plan_s=1.0):
    values = np.asarray(values, np.float64)
    episodes = range(len(values)) if episodes is None else episodes
    return pd.DataFrame({"method": method, "model_seed": seed, "episode": list(episodes),
                         "emd_target_robot_w2": values, "plan_s": plan_s})


def base_values(n=30, seed=0):
    return np.random.default_rng(seed).uniform(2000, 6000, n)


@pytest.mark.parametrize("factor, verdict", [(0.5, verdicts.HOLDS), (2.0, verdicts.DOES_NOT)])
def test_a_run_that_lands_closer_holds_and_one_that_lands_further_does_not(factor, verdict):
    base = base_values()
    noise = np.random.default_rng(1).normal(1, 0.05, len(base))
    run = O.Run("state, mirror-averaged as points", "W2²", rows(base * factor * noise, plan_s=9.0))
    against = O.Run("paper, mirror-averaged", "MSE", rows(base))
    ans = O.compare([(run, against)], n_boot=500)
    (r,) = ans.table.to_dict("records")
    assert r["verdict"] == verdict and r["cells"] == len(base)
    assert r["run"] == "BBO, state, mirror-averaged as points, W2²"
    assert r["against"] == "BBO, paper, mirror-averaged, MSE"
    assert np.isclose(r["base"], np.median(base)) and "this" not in ans.shown()
    assert ans.plan_s == {run.name: 9.0} and ans.found
    assert verdict in ans.note() and "On 30 paired (seed, episode) cells" in ans.note()


def test_few_scattered_cells_are_undecided_and_only_shared_cells_count():
    base = np.array([3000.0, 5000.0, 4000.0, 2000.0])
    run = O.Run("state, as trained", "W2²", rows([9000.0, 1500.0, 12000.0, 700.0, 10.0],
                                                  episodes=[0, 1, 2, 3, 7]))
    ans = O.compare([(run, O.Run("paper, as trained", "MSE", rows(base)))], n_boot=500)
    (r,) = ans.table.to_dict("records")
    assert r["verdict"] == verdicts.UNDECIDED and r["cells"] == 4  # episode 7 is not shared


def test_no_cable_in_view_counts_as_a_miss_and_is_counted():
    base = base_values(24)
    run_values = base * 0.5
    run_values[:12] = np.nan  # half the run's outcomes show no cable: its median is a miss
    run = O.Run("state, as trained", "W2²", rows(run_values))
    ans = O.compare([(run, O.Run("state, as trained", "MSE", rows(base)))], n_boot=500)
    (r,) = ans.table.to_dict("records")
    assert r["no cable in view, this / against"] == "12 / 0"
    assert r["verdict"] != verdicts.HOLDS


def test_the_pairs_are_per_planner_then_ours_against_bbo_under_w2():
    book, other = "paper, mirror-averaged", "state, mirror-averaged as points"
    found = [O.Run(book, "MSE", rows([1.0])), O.Run(book, "W2²", rows([1.0])),
             O.Run(other, "W2²", rows([1.0])), O.Run(other, "MSE", rows([1.0])),
             O.Run(book, "MSE", rows([1.0], method="ours"), "ours"),
             O.Run(other, "W2²", rows([1.0], method="ours_w2"), "ours"),
             O.Run(other, "MSE", rows([1.0], method="ours"), "ours")]
    names = [(a.name, b.name) for a, b in O.pairs(found, book)]
    bb, ob, bo, oo = (f"BBO, {book}", f"BBO, {other}", f"Ours, {book}", f"Ours, {other}")
    assert names == [
        (f"{ob}, MSE", f"{bb}, MSE"), (f"{bb}, W2²", f"{bb}, MSE"), (f"{ob}, W2²", f"{ob}, MSE"),
        (f"{ob}, W2²", f"{bb}, W2²"), (f"{ob}, W2²", f"{bb}, MSE"),
        (f"{oo}, MSE", f"{bo}, MSE"), (f"{oo}, W2²", f"{oo}, MSE"), (f"{oo}, W2²", f"{bo}, MSE"),
        (f"{oo}, W2²", f"{ob}, W2²")]
    assert O.pairs(found[:1], book) == []  # nothing planned with W2² yet
    empty = O.compare([], n_boot=10)
    assert not empty.found and "No planner has been run" in empty.note()
    assert empty.headline() == empty.note()


def test_ours_against_bbo_is_compared_on_one_method_name():
    base = base_values()
    ours = O.Run("state, as trained", "W2²", rows(base * 0.5, method="ours_w2"), "ours")
    bbo = O.Run("state, as trained", "W2²", rows(base, method="bbo_w2"))
    (r,) = O.compare([(ours, bbo)], n_boot=500).table.to_dict("records")
    assert r["verdict"] == verdicts.HOLDS and r["cells"] == len(base)
    assert r["run"].startswith("Ours, ") and r["against"].startswith("BBO, ")


def test_the_book_finds_the_committed_runs_and_adds_the_oracle(monkeypatch, tmp_path):
    from cablerepro import experiment, pipeline
    from cablerepro import notebook as nb
    from cablerepro.config import FULL

    def folder(name, mirror):
        path = tmp_path / name
        path.mkdir()
        (path / "config.json").write_text(json.dumps({"scale": {"mirror_average": mirror}}))
        return path

    book_w2, state_w2, state_ours = folder("ob", True), folder("os", "points"), folder("oo", "points")
    state_mse, state_images = folder("es", "points"), folder("ei", True)
    frames = {book_w2: rows([3000.0] * 4, method="bbo_w2"),
              state_w2: rows([1000.0] * 4, method="bbo_w2"),
              state_ours: rows([900.0] * 4, method="ours_w2"),
              state_mse: pd.concat([rows([4000.0] * 4), rows([9.0] * 4, method="ours")]),
              state_images: rows([7.0] * 4)}
    objective_runs = {("paper", "bbo"): book_w2, ("state", "bbo"): state_w2,
                      ("state", "ours"): state_ours}
    def existing(scale, arch, kind="evaluation", suffix=""):
        if kind == "evaluation":
            return [state_images, state_mse] if arch == "state" else []
        planner = {"": "bbo", "-ours": "ours"}[suffix]
        return [objective_runs[(arch, planner)]] if (arch, planner) in objective_runs else []

    monkeypatch.setattr(pipeline, "existing_arch_evaluations", existing)
    monkeypatch.setattr(experiment, "load_evaluation", lambda path: (frames[path], {}, {}))
    df = pd.concat([rows([2000.0] * 6).assign(model="main"),
                    rows([1500.0] * 6, method="oracle").assign(model="none"),
                    rows([5.0] * 6, method="ours").assign(model="main")], ignore_index=True)
    found = nb.objective_runs(FULL, df)
    assert [(r.name, len(r.rows)) for r in found] == [
        ("BBO, paper, mirror-averaged, MSE", 6), ("BBO, paper, mirror-averaged, W2²", 4),
        ("BBO, state, mirror-averaged as points, W2²", 4),
        ("BBO, state, mirror-averaged as points, MSE", 4),
        ("Ours, paper, mirror-averaged, MSE", 6),
        ("Ours, state, mirror-averaged as points, W2²", 4),
        ("Ours, state, mirror-averaged as points, MSE", 4)]
    assert [set(r.rows["method"]) for r in found] == [
        {"bbo"}, {"bbo_w2"}, {"bbo_w2"}, {"bbo"}, {"ours"}, {"ours_w2"}, {"ours"}]
    assert float(found[3].rows["emd_target_robot_w2"].iloc[0]) == 4000.0  # planned the same way
    ans = nb.objective_answer(FULL, df, n_boot=200)
    assert len(ans.table) == 9 and ans.episodes == [0, 1, 2, 3]
    assert ans.table["run"].iloc[-1].startswith("Ours") and ans.table["against"].iloc[-1].startswith("BBO")
    assert ans.oracle_median == 1500.0 and "1,500 mm²" in ans.note()
    assert ans.note().count("\n- “") == 9
    head = ans.headline()  # other model with W2² against the book's with the MSE; Ours v BBO
    assert head.count("” against “") == 3 and head.count("\n- “") == 3
    state, paper = "state, mirror-averaged as points", "paper, mirror-averaged"
    for run, against in ((f"BBO, {state}, W2²", f"BBO, {paper}, MSE"),
                         (f"Ours, {state}, W2²", f"Ours, {paper}, MSE"),
                         (f"Ours, {state}, W2²", f"BBO, {state}, W2²")):
        assert f"“{run}” against “{against}”" in head


def test_a_run_with_w2_plans_on_the_seed_episodes_with_the_main_seeds(monkeypatch, tmp_path):
    """`objective.entries` through `pipeline.arch_evaluation`: BBO (or Ours) alone, its
    objective W2^2, the main run's stream, the scale's budget, the first `seed_episodes`
    episodes, rows labelled by the architecture (the scale's own allowed), in a folder of its
    own kind and suffix (found again, and kept by a reproduce); a model of images averaged as
    points is refused before anything is trained."""
    from cablerepro import episodes, experiment, paths, pipeline
    from cablerepro.config import QUICK
    from cablerepro.optimisers.planners import BBOPlanner, OursPlanner

    monkeypatch.setattr(paths, "cache_dir", lambda: tmp_path)
    monkeypatch.setattr(paths, "RESULTS", tmp_path / "results")
    asked = []

    def model(scale, into=None, **kw):
        return tmp_path / f"{scale.model_arch}.pt"

    def evaluate(scale, ckpt, work, **kw):
        asked.append(dict(kw, ckpt=ckpt, arch=scale.model_arch, mirror=scale.mirror_average))
        Path(work).mkdir()

    def run(scale, arch, planner="bbo"):
        return pipeline.arch_evaluation(scale, arch, workers=1, progress=False,
                                        methods=O.entries(scale, planner), kind=O.KIND,
                                        suffix=O.suffix(planner))

    def existing(scale, arch, planner="bbo"):
        return pipeline.existing_arch_evaluations(scale, arch, O.KIND, O.suffix(planner))

    monkeypatch.setattr(pipeline, "model", model)
    monkeypatch.setattr(experiment, "evaluate", evaluate)
    scale = QUICK.replace(seed_episodes=2, n_episodes=5)
    assert existing(scale, "paper") == []
    own = run(scale, "paper")
    (entry,) = asked[-1]["methods"]
    assert entry.method == O.METHODS["bbo"] == "bbo_w2"
    assert isinstance(entry.planner, BBOPlanner) and entry.planner.objective == "w2"
    assert entry.planner.n_trials == scale.n_trials and entry.stream == episodes.PLAN_STREAMS["bbo"]
    assert asked[-1]["arch"] == asked[-1]["model_label"] == "paper"
    assert asked[-1]["n_episodes"] == 2
    assert asked[-1]["references"] is False and asked[-1]["ablation"] is False
    assert own.name.startswith("objective-quick-") and existing(scale, "paper") == [own]
    points = scale.replace(mirror_average="points")
    state = run(points, "state")
    assert asked[-1]["arch"] == "state" and asked[-1]["mirror"] == "points"
    assert asked[-1]["ckpt"] == tmp_path / "state.pt"
    assert existing(scale, "state") == [state]  # averaged as points, found after the scale's own
    n = len(asked)
    with pytest.raises(ValueError, match="'paper' predicts images"):
        run(points, "paper")
    assert len(asked) == n
    ours = run(points, "state", "ours")
    (entry,) = asked[-1]["methods"]
    assert isinstance(entry.planner, OursPlanner) and entry.method == "ours_w2"
    assert entry.stream == episodes.PLAN_STREAMS["ours"] and entry.planner.objective == "w2"
    assert entry.planner.m_samples == scale.m_samples
    assert entry.planner.sigma2_range == tuple(scale.sigma2_robot)
    assert ours.name == state.name + "-ours" and existing(scale, "state", "ours") == [ours]
    assert existing(scale, "paper", "ours") == []
    with pytest.raises(ValueError, match="unknown planner 'gradient'"):
        O.entries(scale, "gradient")
    with pytest.raises(ValueError, match="own architecture"):  # Table I's planners, no methods
        pipeline.arch_evaluation(scale, "paper")
    manifest = {own.name: {"kind": "objective", "scale": "quick",
                           "config": {"model_arch": "paper", "mirror_average": True}}}
    assert own.name in pipeline.kept_results(manifest, set(), scale)


def test_evaluate_objective_routes_to_its_run_and_refuses_what_it_does_not_take(monkeypatch):
    from cablerepro import pipeline
    from cablerepro.cli import main

    seen = []
    monkeypatch.setattr(pipeline, "arch_evaluation", lambda scale, arch, **k: seen.append(
        (arch, scale.mirror_average, k["kind"], k["suffix"], k["methods"][0].method)) or "out")
    assert main(["evaluate", "--scale", "quick", "--objective", "w2"]) == 0
    assert seen[-1] == ("paper", True, "objective", "", "bbo_w2")
    assert main(["evaluate", "--scale", "quick", "--objective", "w2", "--compare-arch", "state",
                 "--mirror-average", "points", "--planner", "ours"]) == 0
    assert seen[-1] == ("state", "points", "objective", "-ours", "ours_w2")
    for extra in (["--out", "x"], ["--method-or-model"], ["--protocol", "paper"]):
        with pytest.raises(SystemExit, match="--objective takes neither"):
            main(["evaluate", "--scale", "quick", "--objective", "w2", *extra])
    with pytest.raises(SystemExit, match="--planner goes with --objective"):
        main(["evaluate", "--scale", "quick", "--planner", "ours"])
