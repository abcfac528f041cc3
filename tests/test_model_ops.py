"""How the planners call the forward model (`optimisers.model_ops`): where the context's
tensors live, which decode path a model gets, what `predict` and `g1` refuse and their
defaults.  The CUDA path is pinned without a GPU by a model whose parameters live on the
``meta`` device: every tensor the planners hand it must be on that device too."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_optimisers import BlobModel, blob_image
from torch import nn

from cablerepro import optimisers as O
from cablerepro.imaging import GRID_H, GRID_W
from cablerepro.kinematics import normalise
from cablerepro.models import ARCHITECTURES, get
from cablerepro.optimisers import model_ops

I_T = np.zeros((GRID_H, GRID_W), np.float32)
TARGET = np.full((GRID_H, GRID_W), 0.5, np.float32)
J_T = np.array([10.0, -20.0, 30.0])


class Seen(Exception):
    """Raised by `DeviceModel.decode` once it has recorded what it was given."""


class DeviceModel(nn.Module):
    """A model on `device` that records the devices and shapes of its decode inputs."""

    def __init__(self, device: str, broadcasts: bool | None = None):
        super().__init__()
        self.p = nn.Parameter(torch.zeros(2, device=device))
        if broadcasts is not None:
            self.decode_broadcasts = broadcasts
        self.seen: list[dict] = []

    def encode(self, image):
        return image.flatten(1)[:, :4] + self.p.sum()

    def decode(self, code, joints_t, joints_next, **kwargs):
        self.seen.append({"devices": {t.device.type for t in (code, joints_t, joints_next)},
                          "shapes": (tuple(code.shape), tuple(joints_t.shape),
                                     tuple(joints_next.shape)),
                          "kwargs": kwargs, "joints_t": joints_t.detach().clone()})
        if self.p.device.type == "meta":
            raise Seen
        b = joints_next.shape[0]
        v = (code.sum(1) + joints_t.sum(1) + joints_next.sum(1)).reshape(b, 1, 1, 1)
        return torch.sigmoid(v).expand(b, 1, GRID_H, GRID_W)


def test_every_tensor_the_planners_make_lives_on_the_models_device():
    """What a CUDA model needs, checked on the meta device: the context's code, J_t and
    target, the candidates of `predict`, and the samples and mean of `g1`."""
    model = DeviceModel("meta")
    ctx = model_ops.make_context(model, I_T, J_T, TARGET)
    assert ctx.device.type == "meta"
    assert {ctx.code.device.type, ctx.jt.device.type, ctx.target.device.type} == {"meta"}
    assert ctx.target.shape == (1, 1, GRID_H, GRID_W)
    with pytest.raises(Seen):
        ctx.predict_deg(np.zeros((4, 3)))
    with pytest.raises(Seen):
        O.g1(model, I_T, J_T, TARGET, J_T, 0.05, m=8)
    assert model.seen and all(s["devices"] == {"meta"} for s in model.seen)


def test_a_model_without_parameters_plans_on_the_cpu():
    class NoParameters(nn.Module):
        def encode(self, image):
            return image.flatten(1)[:, :4]

    ctx = model_ops.Context(NoParameters(), I_T, J_T, TARGET)
    assert ctx.device == torch.device("cpu") and ctx.code.shape == (1, 4)


@pytest.mark.parametrize("arch", sorted(ARCHITECTURES))
def test_the_projects_models_decode_by_broadcast_without_the_per_call_check(arch):
    """The planning-speed path: a batch-1 code and J_t broadcast over the candidates, and
    the input check (done once by `make_context`) skipped on every decode."""
    cls, cfg = get(arch).model, get(arch).config
    model = cls(cfg())
    ctx = model_ops.make_context(model, I_T, J_T, TARGET)
    assert ctx.broadcast is True and ctx.decode_kwargs == {"check": False}
    calls = []
    real = model.decode
    model.decode = lambda *a, **kw: calls.append((a, kw)) or real(*a, **kw)
    ctx.predict_deg(np.zeros((3, 3)))
    (args, kwargs), = calls
    assert kwargs == {"check": False} and args[0] is ctx.code and args[1] is ctx.jt


@pytest.mark.parametrize("broadcasts", [None, False, True])
def test_another_model_gets_the_batch_it_declares(broadcasts):
    """A model that does not declare `decode_broadcasts = True` gets the code and J_t
    expanded to the batch, and no keyword it may not know."""
    model = DeviceModel("cpu", broadcasts)
    ctx = model_ops.make_context(model, I_T, J_T, TARGET)
    assert ctx.broadcast is bool(broadcasts) and ctx.decode_kwargs == {}
    ctx.predict_deg(np.zeros((5, 3)))
    seen = model.seen[-1]
    batch = 1 if broadcasts else 5
    assert seen["shapes"] == ((batch, 4), (batch, 3), (5, 3)) and seen["kwargs"] == {}
    want = torch.as_tensor(normalise(J_T), dtype=torch.float32).expand(batch, 3)
    torch.testing.assert_close(seen["joints_t"], want)


def test_predict_and_g1_name_what_they_refuse():
    model = DeviceModel("cpu")
    with pytest.raises(O.PlanInputError, match="^this planner needs a forward model"):
        model_ops.make_context(None, I_T, J_T, TARGET)
    with pytest.raises(O.PlanInputError, match="^image_t must have shape"):
        O.predict(model, np.zeros((3, 3), np.float32), J_T, J_T)
    with pytest.raises(O.PlanInputError, match="^joints_t: "):
        O.predict(model, I_T, [0.0, np.nan, 0.0], J_T)
    for bad in (np.zeros((2, 4)), np.zeros((1, 1, 3)), [0.0, np.inf, 0.0], np.zeros(4)):
        with pytest.raises(O.PlanInputError, match=r"^joints_next must be finite with shape"):
            O.predict(model, I_T, J_T, bad)
    with pytest.raises(O.PlanInputError, match="^mu: "):
        O.g1(model, I_T, J_T, TARGET, [0.0, 0.0], 0.05)
    assert O.predict(model, I_T, J_T, J_T).shape == (GRID_H, GRID_W)
    assert O.predict(model, I_T, J_T, [J_T, J_T]).shape == (2, GRID_H, GRID_W)


def test_g1_defaults_to_the_papers_m_and_seed_zero():
    """m = 200 samples (section V) drawn from seed 0 unless told otherwise."""
    model = BlobModel(width=1.5)
    args = (model, I_T, J_T, blob_image(model, J_T + 8.0), J_T, 0.05)
    default = O.g1(*args)
    assert default == O.g1(*args, m=200, seed=0)
    assert default != O.g1(*args, m=200, seed=1) and default != O.g1(*args, m=201, seed=0)


def test_samples_deg_takes_numpy_samples_as_it_takes_tensors():
    eps = O.draw_eps(6, 2)
    mu = np.array([5, -15, 25])  # integer degrees
    np.testing.assert_array_equal(O.samples_deg(mu, 0.1, eps.numpy()), O.samples_deg(mu, 0.1, eps))
    got = O.samples_deg(mu, 0.1, eps.numpy().tolist())
    assert got.dtype == np.float64 and got.shape == (6, 3)
