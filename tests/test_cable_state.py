"""The cable's state in the data (the simulator's chain as a polyline in mm, recorded per
frame; none on the real rig or in datasets collected before it was kept) and its soft
drawing on the model grid, checked against the simulator's own grid images."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cablerepro import kinematics
from cablerepro.config import QUICK
from cablerepro.dataset import collect, load_dataset
from cablerepro.dataset import collection as collection_mod
from cablerepro.imaging import GRID_SHAPE
from cablerepro.models.drawing import draw_cable, mm_to_cells

SMALL = QUICK.replace(n_chains=2, frames_per_chain=60)


@pytest.fixture(scope="module")
def sim_data(tmp_path_factory):
    return load_dataset(collect(SMALL, 5, tmp_path_factory.mktemp("ds") / "ds", workers=1,
                                progress=False))


def test_the_simulator_records_the_cables_polyline_at_every_frame(sim_data):
    ds = sim_data
    assert ds.states is not None and ds.states.dtype == np.float32
    assert ds.states.shape == (len(ds), 26, 2)  # 25 segments, both ends
    ends = np.stack([kinematics.joint_positions(j)[-1] for j in ds.joints])
    np.testing.assert_allclose(ds.states[:, 0], ends, atol=1.0)  # pinned at the end-effector
    lengths = np.linalg.norm(np.diff(ds.states, axis=1), axis=-1).sum(axis=1)
    assert np.all((lengths > 240) & (lengths < 262))  # a 250 mm cable, segments may part a little
    assert np.abs(np.diff(ds.states, axis=0)).max() > 10  # it moves from frame to frame
    train, val = ds.split(10)
    for part in (train, val):  # the pairs carry the states of both frames
        np.testing.assert_array_equal(part.state_t, ds.states[part.index[:, 0]])
        np.testing.assert_array_equal(part.state_next, ds.states[part.index[:, 1]])


def test_a_dataset_without_states_still_loads(tmp_path, monkeypatch):
    """Shards written before the state was kept (or by a rig that does not know it) load
    with `states` None; so does a collection of such shards continued with new ones."""
    real = collection_mod._ShardBuffer.arrays

    def without_states(self, task):
        out = real(self, task)
        out.pop("states", None)
        return out

    monkeypatch.setattr(collection_mod._ShardBuffer, "arrays", without_states)
    # one chain in this process, where the patch applies (not a worker's, as with AVX-512)
    monkeypatch.setattr(collection_mod, "move_to_a_worker", lambda: False)
    ds = load_dataset(collect(SMALL.replace(n_chains=1, frames_per_chain=20), 5, tmp_path / "old",
                              workers=1, progress=False))
    assert ds.states is None and len(ds) == 20
    assert ds.take(ds.pairs()[:3]).state_t is None


def test_the_soft_drawing_of_a_known_state_matches_the_simulators_grid_image(sim_data):
    """Each frame's recorded polyline drawn with the default reach and softness: per-cell MSE
    against the simulator's own grid image at most 0.001 (measured 0.00053 on 300 frames),
    a tenth of the mean image's; the same drawing one cell off misses by far more."""
    ds = sim_data
    pts = mm_to_cells(torch.as_tensor(ds.states, dtype=torch.float64))
    images = torch.as_tensor(ds.images, dtype=torch.float64)
    drawn = draw_cable(pts, GRID_SHAPE)
    assert drawn.shape == (len(ds), *GRID_SHAPE)
    assert 0 <= float(drawn.min()) and float(drawn.max()) <= 1
    mse = float(((drawn - images) ** 2).mean())
    mean_image = float(((images - images.mean(0)) ** 2).mean())
    assert mse <= 0.001 and mse <= 0.1 * mean_image, (mse, mean_image)
    shifted = draw_cable(pts + torch.tensor([1.0, 0.0], dtype=torch.float64), GRID_SHAPE)
    assert float(((shifted - images) ** 2).mean()) > 5 * mse


def test_the_soft_drawing_is_differentiable_and_checks_its_input():
    pts = torch.tensor([[[10.0, 10.0], [20.0, 12.0], [30.0, 20.0]]], requires_grad=True)
    reach = torch.tensor(0.75, requires_grad=True)
    img = draw_cable(pts, GRID_SHAPE, reach=reach)
    (img * torch.rand_like(img)).sum().backward()
    assert pts.grad is not None and torch.isfinite(pts.grad).all() and pts.grad.abs().sum() > 0
    assert reach.grad is not None and float(reach.grad) != 0
    with pytest.raises(ValueError, match="points must have shape"):
        draw_cable(torch.zeros(3, 2), GRID_SHAPE)
    with pytest.raises(ValueError, match="points must have shape"):
        draw_cable(torch.zeros(1, 1, 2), GRID_SHAPE)
