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
    # the resumed chain continues from where the arm is, with no pair across the gap
    assert ds.link.tolist() == [False] + [True] * 9 + [False] + [True] * 9
    assert len(ds.pairs()) == N_FRAMES - 2
    moved = ds.link
    np.testing.assert_allclose(ds.joints[moved], ds.targets[moved], atol=1.0)
    assert len({tuple(np.round(j)) for j in ds.joints}) > N_FRAMES - 2  # it really moved
    for image, joints in zip(ds.images, ds.joints, strict=True):
        # the frame was rendered from the positions the servos reported: they agree
        assert int((image != expected_grid(joints)).sum()) <= 3
