"""The two protocols of the robot experiment: which rig follows which, the paper's protocol
(each method its own six random steps, the methods taking turns) on the simulator and on the
emulated arm, a run stopped mid-episode and continued, what the results folder records, the
estimate of the time left, and the unpaired verdicts such a run gets."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pandas as pd
import pytest

from cablerepro import verdicts
from cablerepro.config import QUICK
from cablerepro.episodes import draw_streams, make_episode, sim_rig
from cablerepro.experiment import evaluate, load_evaluation, run_episode, time_left
from cablerepro.optimisers.references import FLOOR_METHODS
from cablerepro.paper import TABLE1_METHODS
from cablerepro.protocols import PROTOCOLS, protocol_for
from cablerepro.studies import protocol_check

TINY = QUICK.replace(n_episodes=3, n_trials=4, grad_steps=3, m_samples=8, oracle_trials=3)
#: columns that measure time, the only ones two runs of the same episodes may differ in
TIMES = ("plan_s", "exec_s")


@pytest.fixture(scope="module")
def net():
    import torch

    from cablerepro.models import ForwardModel, ModelConfig

    torch.manual_seed(0)
    return ForwardModel(ModelConfig()).eval()


@pytest.fixture(scope="module")
def ckpt(net, tmp_path_factory):
    from cablerepro.models import save_checkpoint

    return save_checkpoint(net, tmp_path_factory.mktemp("model") / "model.pt")


class _NoSnapshots:
    supports_snapshot = False


def test_each_rig_follows_the_protocol_it_can():
    assert PROTOCOLS == ("paired", "paper")
    assert protocol_for(None) == "paired" and protocol_for(sim_rig("zero")) == "paired"
    assert protocol_for(None, "paper") == "paper"
    assert protocol_for(_NoSnapshots()) == "paper"
    with pytest.raises(ValueError, match="_NoSnapshots cannot restore its state"):
        protocol_for(_NoSnapshots(), "paired")
    with pytest.raises(ValueError, match="protocol must be one of"):
        protocol_for(None, "interleaved")


def test_draws_are_the_paired_episode_first_then_new_ones():
    assert draw_streams(0) == (0, 1)
    assert len({draw_streams(k) for k in range(8)}) == 8
    with pytest.raises(ValueError, match="draw must be a non-negative integer"):
        draw_streams(-1)
    rig = sim_rig("default")
    a, b = make_episode(rig, TINY, 2), make_episode(rig, TINY, 2, draw=1)
    assert not np.allclose(a.joints_t, b.joints_t)
    np.testing.assert_array_equal(make_episode(rig, TINY, 2).joints_t, a.joints_t)


def test_the_paper_protocol_gives_each_method_its_own_episode(net):
    res = run_episode(net, TINY, 1, protocol="paper")
    df = pd.DataFrame(res["rows"])
    methods = [*TABLE1_METHODS, *FLOOR_METHODS]
    assert df.method.tolist() == methods  # no oracle: it needs a restored state
    assert df.draw.tolist() == list(range(len(methods)))
    # the methods take turns in an order rotated by the episode: episode 1 starts with draw 1
    assert df.order.tolist() == [(k - 1) % len(methods) for k in range(len(methods))]
    starts = res["arrays"]["draw_joints_t"]
    assert len({tuple(np.round(j, 6)) for j in starts}) == len(methods)
    for m in methods:
        assert res["images"][f"{m}_start"].shape == (42, 64)
    # draw 0 is the episode the paired protocol gives every method
    paired = run_episode(net, TINY, 1, references=False, ablation=False)
    np.testing.assert_array_equal(starts[0], paired["joints_t"])
    assert not any(c.startswith("emd_target_robot_zero") for c in df.columns)  # no ablation
    assert np.isfinite(df.emd_target_robot_w2).all()


def _rows(folder, n):
    df, _, _ = load_evaluation(folder, n)
    return df.drop(columns=list(TIMES)).sort_values(["episode", "method"]).reset_index(drop=True)


def test_evaluate_records_the_protocol_and_refuses_another_in_the_same_folder(ckpt, tmp_path):
    out = evaluate(TINY, ckpt, tmp_path / "paper", workers=1, progress=False, protocol="paper",
                   n_episodes=1)
    config = json.loads((out / "config.json").read_text())
    assert config["protocol"] == "paper" and config["ablation"] is False
    with pytest.raises(ValueError, match=r"another configuration \(.*protocol"):
        evaluate(TINY, ckpt, out, workers=1, progress=False, protocol="paired", n_episodes=1)
    # a folder written before protocols were recorded is a paired one, and continues
    old = evaluate(TINY, ckpt, tmp_path / "old", workers=1, progress=False, n_episodes=1,
                   references=False, ablation=False)
    cfg = json.loads((old / "config.json").read_text())
    del cfg["protocol"]
    (old / "config.json").write_text(json.dumps(cfg))
    evaluate(TINY, ckpt, old, workers=1, progress=False, n_episodes=1, references=False,
             ablation=False)


def test_time_left_from_the_measured_episodes():
    assert time_left([], [], 5) == "no episode measured yet"
    assert time_left([10.0], [4.0], 0) == "done"
    s = time_left([100.0, 140.0], [50.0, 30.0], 150)
    assert s.startswith("120 s an episode (40 s planning, 80 s moving and observing)")
    assert s.endswith("150 episodes left, about 5.0 h")
    assert time_left([60.0], [0.0], 3).endswith("about 3 min")


# ------------------------------------------------------------ end to end on the emulated rig


def _emulated_run(setup, ckpt, folder, stop_at_read=None) -> None:
    """The paper's protocol on the emulated arm and software camera of `setup` into `folder`
    (two episodes); with `stop_at_read`, Ctrl-C at that camera read."""
    from cablerepro.real import open_rig

    source, reads = setup.camera.source, []
    real_read = source.read

    def read(timeout_ms):
        reads.append(1)
        if stop_at_read is not None and len(reads) == stop_at_read:
            raise KeyboardInterrupt
        return real_read(timeout_ms)

    source.read = read
    try:
        # the arm at the goal to the tick before each frame: the same commands give the same
        # frames, run after run (the emulated servos reach their goal exactly)
        options = setup.rig_options(settle_s=0.05, tolerance_deg=0.1)
        with open_rig(setup.calibration_path, **options) as rig:
            evaluate(TINY.replace(n_episodes=2), ckpt, folder, rig=rig, progress=False)
    finally:
        source.read = real_read
    assert setup.emulator.violations == []


def test_a_run_on_the_emulated_rig_resumes_to_the_rows_of_an_uninterrupted_one(ckpt, tmp_path,
                                                                            capsys):
    from cablerepro.real.synthetic import EmulatedSetup

    whole, part = tmp_path / "whole", tmp_path / "part"
    for d in (whole, part):
        d.mkdir()
    with EmulatedSetup(whole) as setup:
        _emulated_run(setup, ckpt, whole / "eval")
        sha = hashlib.sha256(setup.calibration_path.read_bytes()).hexdigest()
    config = json.loads((whole / "eval" / "config.json").read_text())
    assert config["protocol"] == "paper"
    described = config["rig_description"]
    assert described["class"] == "RealRig" and described["calibration_sha256"] == sha
    assert described["options"]["cadence_s"] == 0.0
    assert described["options"]["tolerance_deg"] == 0.1
    printed = "".join(capsys.readouterr())
    assert "episode 0:" in printed and "1 episode left," in printed

    with EmulatedSetup(part) as setup:
        # about 8 camera reads a method: Ctrl-C in the middle of episode 1
        with pytest.raises(KeyboardInterrupt) as stopped:
            _emulated_run(setup, ckpt, part / "eval", stop_at_read=70)
        assert any("episode 1 was discarded whole" in n for n in stopped.value.__notes__)
        assert [p.name for p in (part / "eval").glob("episode-*.npz")] == ["episode-0000.npz"]
        assert setup.emulator.torque() == {1: 0, 2: 0, 3: 0}  # Ctrl-C switched torque off
        _emulated_run(setup, ckpt, part / "eval")
    pd.testing.assert_frame_equal(_rows(part / "eval", 2), _rows(whole / "eval", 2))


# ------------------------------------------------------------------------- unpaired verdicts


def _frame(values: dict[str, np.ndarray], draws: bool) -> pd.DataFrame:
    rows = []
    for k, (m, x) in enumerate(values.items()):
        for i, v in enumerate(x):
            rows.append({"episode": i, "method": m, "model": "main", "model_seed": 0,
                         "emd_target_robot_w2": v, **({"draw": k} if draws else {})})
    return pd.DataFrame(rows)


def test_an_unpaired_comparison_resamples_each_method_on_its_own():
    rng = np.random.default_rng(0)
    episode = rng.gamma(2.0, 30000.0, 200)  # the spread of the targets, shared when paired
    a, b = episode * 0.9 + rng.normal(0, 500, 200), episode + rng.normal(0, 500, 200)
    seeds = np.zeros(200, int)
    paired = verdicts.compare_cells(a, b, seeds, "emd_mean", "less", n_boot=500)
    unpaired = verdicts.compare_cells(a, b, seeds, "emd_mean", "less", n_boot=500, paired=False)
    assert paired.difference == unpaired.difference
    assert (unpaired.hi - unpaired.lo) > 4 * (paired.hi - paired.lo)
    assert paired.verdict == verdicts.HOLDS and unpaired.verdict != verdicts.HOLDS
    # unpaired, each outcome can still come out: a large effect holds, its reverse does not,
    # a small one stays undecided
    for scale_a, n, expected in ((0.3, 200, verdicts.HOLDS), (3.0, 200, verdicts.DOES_NOT),
                                 (0.9, 20, verdicts.UNDECIDED)):
        own = rng.permutation(episode[:n])  # B's values in another order, scaled
        v = verdicts.compare_cells(own * scale_a, episode[:n], seeds[:n], "emd_mean", "less",
                                   n_boot=500, paired=False, effect=0.3 * float(episode.mean()))
        assert v.verdict == expected, (scale_a, v)
    # a run's rows say which form it gets
    assert verdicts.is_paired(_frame({"ours": a, "bbo": b}, draws=False))
    assert not verdicts.is_paired(_frame({"ours": a, "bbo": b}, draws=True))


def test_the_protocol_check_sets_both_designs_side_by_side():
    rng = np.random.default_rng(1)
    n = 60

    def run(draws: bool):
        shared = rng.gamma(2.0, 30000.0, n)
        own = {m: rng.gamma(2.0, 30000.0, n) for m in ("ours", "bbo", "target_joints")}
        vals = {m: (own[m] if draws else shared) * f + rng.normal(0, 300, n)
                for m, f in (("ours", 0.8), ("bbo", 1.0), ("target_joints", 1.1))}
        df = _frame(vals, draws)
        df.loc[df.method == "target_joints", ["model", "model_seed"]] = ["none", -1]
        return df

    table = protocol_check.comparison(run(False), run(True), 640.0, n_boot=300)
    assert len(table) == len(protocol_check.COMPARISONS) * len(verdicts.STATS) * 2
    ratios = protocol_check.width_ratios(table)
    mean_rows = ratios[ratios.statistic == "mean EMD"]
    assert (mean_rows["width ratio"] > 2).all()
    assert (mean_rows["episodes for the paired width"] > 4 * n).all()
    with pytest.raises(ValueError, match="holds a paired run"):
        protocol_check.comparison(run(False), run(False), 640.0)


def test_evaluate_refuses_a_missing_checkpoint_before_any_worker_starts(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint at"):
        evaluate(TINY, tmp_path / "absent.pt", tmp_path / "eval", workers=2, progress=False)
    assert not (tmp_path / "eval").exists()


def test_a_target_outside_the_workspace_is_brought_back_along_the_way_from_the_start():
    from cablerepro import kinematics

    start = np.array([0.0, 0.0, 0.0])
    inside = np.array([10.0, -20.0, 15.0])
    assert kinematics.in_workspace(start) and kinematics.in_workspace(inside)
    np.testing.assert_array_equal(kinematics.toward_workspace(inside, start), inside)
    outside = np.array([63.0, 48.0, 66.0])  # a plan the real rig refused
    assert not kinematics.in_workspace(outside)
    moved = kinematics.toward_workspace(outside, start)
    assert kinematics.in_workspace(moved)
    t = (moved - start) / (outside - start)
    assert np.allclose(t, t[0]) and 0 < t[0] < 1  # on the straight way, short of the target
    np.testing.assert_array_equal(kinematics.toward_workspace(inside, outside), inside)
    with pytest.raises(ValueError, match="itself outside the workspace"):
        kinematics.toward_workspace(outside, outside)
