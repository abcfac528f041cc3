"""End to end: `dataset.collect(rig="real")` on the emulated arm and the software camera,
interrupted by Ctrl-C and resumed, 20 frames in all."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cablerepro.config import QUICK
from cablerepro.dataset import collect, load_dataset
from cablerepro.real.synthetic import EmulatedSetup, expected_grid

N_FRAMES, SHARD = 20, 5


def test_collect_resume_on_emulated_rig(tmp_path):
    scale = QUICK.replace(n_chains=1, frames_per_chain=N_FRAMES)
    out = tmp_path / "data"
    with EmulatedSetup(tmp_path) as setup:
        source = setup.camera.source
        options = dict(setup.rig_options(), calibration=str(setup.calibration_path))
        real_read, reads = source.read, []

        def read_then_interrupt(timeout_ms):
            reads.append(1)
            if len(reads) == 2 + 13:  # warm-up frames, then the 13th observation
                raise KeyboardInterrupt
            return real_read(timeout_ms)

        source.read = read_then_interrupt
        with pytest.raises(KeyboardInterrupt):
            collect(scale, 3, out, rig="real", rig_options=options, progress=False,
                    shard_frames=SHARD)
        assert setup.emulator.torque() == {1: 0, 2: 0, 3: 0}  # Ctrl-C switched torque off
        manifest = json.loads((out / "manifest.json").read_text())
        assert not manifest["complete"]
        assert [s["n_frames"] for s in manifest["chains"][0]["shards"]] == [SHARD, SHARD]

        source.read = real_read
        collect(scale, 3, out, rig="real", rig_options=options, progress=False,
                shard_frames=SHARD)
        assert setup.emulator.violations == []
        assert len(setup.emulator.goal_log) > 3 * N_FRAMES

    ds = load_dataset(out)
    assert len(ds) == N_FRAMES
    assert ds.states is None  # the real rig sees the cable only through the camera
    # the resumed chain continues from where the arm is, with no pair across the gap
    assert ds.link.tolist() == [False] + [True] * 9 + [False] + [True] * 9
    assert len(ds.pairs()) == N_FRAMES - 2
    moved = ds.link
    np.testing.assert_allclose(ds.joints[moved], ds.targets[moved], atol=1.0)
    assert len({tuple(np.round(j)) for j in ds.joints}) > N_FRAMES - 2  # it really moved
    for image, joints in zip(ds.images, ds.joints, strict=True):
        # the frame was rendered from the positions the servos reported: they agree up to
        # the resampling of a few boundary cells (a frame of another pose differs by dozens)
        assert int((image != expected_grid(joints)).sum()) <= 10


def test_evaluate_on_emulated_rig_follows_the_paper_protocol(tmp_path):
    """`evaluate` with a rig that has no snapshot follows the paper's protocol: every method
    gets its own six random steps before its plan is executed; nothing outside the range of
    motion reaches a servo."""
    import torch

    from cablerepro.experiment import evaluate, load_evaluation
    from cablerepro.models import ForwardModel, ModelConfig, save_checkpoint
    from cablerepro.optimisers.references import FLOOR_METHODS
    from cablerepro.paper import TABLE1_METHODS
    from cablerepro.real import open_rig

    torch.manual_seed(0)
    ckpt = save_checkpoint(ForwardModel(ModelConfig()), tmp_path / "model.pt")
    scale = QUICK.replace(n_episodes=1, n_trials=4, grad_steps=3, m_samples=8)
    with EmulatedSetup(tmp_path) as setup:
        options = setup.rig_options()
        with open_rig(setup.calibration_path, **options) as rig:
            evaluate(scale, ckpt, tmp_path / "eval", rig=rig, progress=False)
        assert setup.emulator.violations == []
        n_goals = len(setup.emulator.goal_log)
    df, images, arrays = load_evaluation(tmp_path / "eval", 1)
    # the planners, then the floors; the oracle needs a rig that restores its state
    methods = [*TABLE1_METHODS, *FLOOR_METHODS]
    assert df.method.tolist() == methods and df.draw.tolist() == list(range(len(methods)))
    # each method made its own 6 steps, then all but `nothing` executed theirs
    assert n_goals >= len(methods) * scale.episode_steps + len(methods) - 1
    assert len({tuple(np.round(j)) for j in arrays["draw_joints_t"][0]}) == len(methods)
    for m in methods:
        assert images[f"{m}_target"].shape == (1, 42, 64)
    assert np.isfinite(df["emd_target_robot_w2"]).all() and np.isfinite(df["emd_target_robot_w1"]).all()
    assert df["into_workspace"].notna().sum() == len(TABLE1_METHODS)
    config = json.loads((tmp_path / "eval" / "config.json").read_text())
    assert config["rig"] == type(rig).__name__ != "sim" and config["protocol"] == "paper"
