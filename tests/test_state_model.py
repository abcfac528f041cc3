"""The state-space model ("state"): its local drawing against the full one, the chain pinned
at the end-effector, the shared decode interface (shape, dtype, batch independence, device,
checkpoint), its two-stage training on a quick dataset (refusing pairs without the cable's
chain), the round trip from I_t to the chain and back to an image, and that the trained
tiny model beats the mean image."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cablerepro import models, train, train_state
from cablerepro.config import QUICK
from cablerepro.dataset import collect, load_dataset
from cablerepro.imaging import GRID_H, GRID_SHAPE, GRID_W
from cablerepro.models import StateConfig, StateForwardModel, build_model
from cablerepro.models.drawing import (
    draw_cable,
    draw_cable_local,
    draw_cable_spread,
    end_effector_frame,
    to_frame,
)
from cablerepro.models.registry import Recipe

SMALL = QUICK.replace(model_arch="state")  # the quick scale's data and the recipe it gives


def chains(n: int, seed: int = 0, seg: float = 0.815) -> torch.Tensor:
    """Random chains of 26 points and `seg`-cell segments, some reaching off the grid."""
    g = torch.Generator().manual_seed(seed)
    ang = torch.cumsum(torch.randn(n, 25, generator=g) * 0.4, dim=1)
    step = torch.stack([torch.cos(ang), torch.sin(ang)], dim=-1) * seg
    start = torch.rand(n, 1, 2, generator=g) * torch.tensor([GRID_W + 8.0, GRID_H + 8.0]) - 4
    return torch.cat([start, start + torch.cumsum(step, dim=1)], dim=1)


def test_the_local_drawing_equals_the_full_one_for_short_segments():
    pts = chains(64)
    np.testing.assert_allclose(draw_cable_local(pts, GRID_SHAPE).numpy(),
                               draw_cable(pts, GRID_SHAPE).numpy(), atol=1e-6)
    for reach, soft in ((0.5, 0.1), (1.0, 0.02)):
        np.testing.assert_allclose(
            draw_cable_local(pts, GRID_SHAPE, reach=reach, softness=soft).numpy(),
            draw_cable(pts, GRID_SHAPE, reach=reach, softness=soft).numpy(), atol=1e-4)
    # segments longer than the window leave gaps that the full drawing fills
    long = chains(8, seg=4.0)
    gap = (draw_cable(long, GRID_SHAPE) - draw_cable_local(long, GRID_SHAPE)).abs().max()
    assert gap > 0.5
    p = pts[:4].clone().requires_grad_(True)
    draw_cable_local(p, GRID_SHAPE).square().sum().backward()
    assert torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="shape"):
        draw_cable_local(pts[:, :1], GRID_SHAPE)
    with pytest.raises(ValueError, match="window"):
        draw_cable_local(pts, GRID_SHAPE, window=0)


def test_the_spread_drawing_is_the_expected_image_of_an_uncertain_line():
    """A straight chain whose line lies off by a normal error of spread s: the mean of many
    sharp drawings of shifted copies is what `draw_cable_spread` draws at once; a tiny
    spread draws the sharp band itself."""
    x = torch.linspace(10.0, 40.0, 26)
    line = torch.stack([x, torch.full_like(x, 20.3)], dim=-1).unsqueeze(0)
    g = torch.Generator().manual_seed(5)
    for spread in (0.4, 1.5):
        shifts = torch.randn(4000, generator=g) * spread
        copies = line.expand(4000, -1, -1) + torch.stack([torch.zeros(4000), shifts], -1)[:, None]
        sharp = draw_cable_local(copies, GRID_SHAPE, softness=0.005, window=9).mean(0)
        drawn = draw_cable_spread(line, GRID_SHAPE, torch.full((26,), spread), window=9)[0]
        inner = slice(12, 38)  # columns away from the chain's ends
        np.testing.assert_allclose(drawn[:, inner].numpy(), sharp[:, inner].numpy(), atol=0.03)
    tiny = draw_cable_spread(line, GRID_SHAPE, torch.full((26,), 1e-3))[0]
    band = draw_cable_local(line, GRID_SHAPE, softness=1e-3)[0]
    np.testing.assert_allclose(tiny.numpy(), band.numpy(), atol=1e-3)
    spread = torch.full((26,), 0.5, requires_grad=True)
    pts = line.clone().requires_grad_(True)
    draw_cable_spread(pts, GRID_SHAPE, spread).square().sum().backward()
    assert spread.grad.abs().sum() > 0 and pts.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="one value per point"):
        draw_cable_spread(line, GRID_SHAPE, torch.ones(5))


def dense_spread(points: torch.Tensor, spread: torch.Tensor, reach: float, gain: float):
    """`draw_cable_spread` the slow way: every cell against every segment, Phi written out."""
    a, e = points[:, :-1, None, :], points[:, 1:, None, :]  # (B, S, 1, 2)
    ys, xs = torch.meshgrid(torch.arange(GRID_H) + 0.5, torch.arange(GRID_W) + 0.5,
                            indexing="ij")
    q = torch.stack([xs, ys], dim=-1).view(1, 1, -1, 2)  # (1, 1, H * W, 2)
    v = e - a
    t = (((q - a) * v).sum(-1) / (v * v).sum(-1).clamp_min(1e-6)).clamp(0, 1)
    d = (q - a - t[..., None] * v).norm(dim=-1)
    s = spread[:, :-1, None] * (1 - t) + spread[:, 1:, None] * t
    phi = lambda x: 0.5 * (1 + torch.erf(x / 2 ** 0.5))  # noqa: E731
    value = gain * (phi((reach - d) / s) - phi((-reach - d) / s))
    return value.amax(dim=1).view(-1, GRID_H, GRID_W)


def test_the_spread_drawing_equals_the_dense_one_also_off_the_grid():
    """Each cell's value and its gradient as the dense drawing gives them, for chains on the
    grid, across its edges and wholly off it (where the local drawing clamps its windows)."""
    pts = chains(24, seed=3)
    pts[:4] += torch.tensor([GRID_W + 30.0, 0.0])  # wholly off, to the right
    pts[4:8] -= torch.tensor([0.0, GRID_H + 30.0])  # wholly off, above
    pts[8:12] -= torch.tensor([GRID_W + 40.0, 0.0])  # wholly off, to the left
    pts[12:16] -= torch.tensor([8.0, 0.0])  # across the left edge
    spread = torch.rand(24, 26, generator=torch.Generator().manual_seed(4)) * 0.2 + 0.02
    got, ref = [], []
    for draw, out in ((lambda p: draw_cable_spread(p, GRID_SHAPE, spread, reach=0.6, gain=0.9),
                       got),
                      (lambda p: dense_spread(p, spread, 0.6, 0.9), ref)):
        p = pts.clone().requires_grad_(True)
        image = draw(p)
        (image * torch.linspace(-1, 1, image.numel()).view_as(image)).sum().backward()
        out += [image.detach(), p.grad]
    np.testing.assert_allclose(got[0].numpy(), ref[0].numpy(), atol=1e-5)
    np.testing.assert_allclose(got[1].numpy(), ref[1].numpy(), atol=1e-4)
    assert got[0][:12].abs().max() < 1e-6 and (got[0][12:].amax(dim=(1, 2)) > 0.5).sum() >= 10


@pytest.fixture(scope="module", params=[{}, {"dyn_steps": 0},
                                        {"canonical": True, "mirror_estimate": True}],
                ids=["sub-steps", "one MLP", "mirror-symmetric"])
def fresh(request):
    """An untrained model of either dynamics: the sub-steps (the default) or one MLP of the
    whole move (`dyn_steps=0`, the earlier design, which its checkpoint still loads as); and
    the sub-steps made mirror-symmetric (moves to one side, the estimate averaged)."""
    torch.manual_seed(0)
    return build_model("state", StateConfig(**request.param)).eval()


def test_both_chains_are_pinned_at_the_end_effector(fresh):
    g = torch.Generator().manual_seed(1)
    img = (torch.rand(3, 1, GRID_H, GRID_W, generator=g) > 0.9).float()
    jt, jn = torch.rand(3, 3, generator=g), torch.rand(3, 3, generator=g)
    with torch.no_grad():
        ct = fresh.chain_t(fresh.encode(img), jt)
        cn = fresh.chain_next(ct, jt, jn)
    assert ct.shape == cn.shape == (3, 26, 2)
    np.testing.assert_allclose(ct[:, 0], end_effector_frame(jt)[0], atol=1e-5)
    np.testing.assert_allclose(cn[:, 0], end_effector_frame(jn)[0], atol=1e-5)


def test_the_dynamics_move_with_the_arm_away_from_the_walls(fresh):
    """The same move seen from another place on the table gives the same chain, carried
    rigidly: turning the base joint turns J_t, J_t+1 and the chain about the base alike."""
    g = torch.Generator().manual_seed(6)
    jt = torch.tensor([[0.5, 0.62, 0.55]])
    jn = jt + (torch.rand(4, 3, generator=g) - 0.5) * 0.2
    pos, axis = end_effector_frame(jt)
    ct = chains(1, seed=6)
    ct = ct - ct[:, :1] + pos.unsqueeze(1)  # a chain held at the end-effector
    turn = torch.tensor([[0.05, 0.0, 0.0]])
    pos2, axis2 = end_effector_frame(jt + turn)

    def moved(pts: torch.Tensor) -> torch.Tensor:  # the rigid motion taking frame t to frame t'
        u, v = to_frame(pos.expand(len(pts), -1), axis.expand(len(pts), -1), pts)
        normal = torch.stack([-axis2[:, 1], axis2[:, 0]], dim=-1)
        return (pos2.unsqueeze(1) + u.unsqueeze(-1) * axis2.unsqueeze(1)
                + v.unsqueeze(-1) * normal.unsqueeze(1))

    ct2 = moved(ct)
    for c in (ct, ct2):  # far from the walls: their inputs are all "no wall near"
        assert float(c[..., 0].min()) > 6 and float(c[..., 0].max()) < GRID_W - 6
        assert float(c[..., 1].min()) > 6
    with torch.no_grad():
        a = fresh.chain_next(ct, jt, jn)
        b = fresh.chain_next(ct2, jt + turn, jn + turn)
    np.testing.assert_allclose(b.numpy(), moved(a).numpy(), atol=1e-4)
    assert float((a - ct).abs().max()) > 0.1  # and it does move the chain


def test_the_image_stage_learns_the_drawing_alone(fresh):
    g = torch.Generator().manual_seed(7)
    jt = torch.rand(4, 3, generator=g)
    ct = chains(4, seed=7)
    ct[:, 0] = end_effector_frame(jt)[0]
    img = (torch.rand(4, 1, GRID_H, GRID_W, generator=g) > 0.9).float()
    batch = (img, jt, jt.flip(0), img.flip(0), ct, ct.flip(0))
    model = build_model("state")
    train_state.losses(model, batch, "image").backward()
    drawing = {id(p) for p in model.drawing_parameters()}
    for name, p in model.named_parameters():
        assert (p.grad is not None) == (id(p) in drawing), name
    model.zero_grad(set_to_none=True)
    train_state.losses(model, batch, "points").backward()
    assert all(p.grad is None for p in model.drawing_parameters())


def test_decode_shape_dtype_and_batch_independence(fresh):
    g = torch.Generator().manual_seed(2)
    img = (torch.rand(1, 1, GRID_H, GRID_W, generator=g) > 0.9).float()
    jt, jn = torch.rand(1, 3, generator=g), torch.rand(7, 3, generator=g)
    with torch.no_grad():
        code = fresh.encode(img)
        out = fresh.decode(code, jt, jn)
        singly = torch.cat([fresh.decode(code, jt, jn[i:i + 1]) for i in range(7)])
        expanded = fresh.decode(code.expand(7, -1), jt.expand(7, -1), jn)
    assert out.shape == (7, 1, GRID_H, GRID_W) and out.dtype == torch.float32
    assert float(out.min()) >= 0 and float(out.max()) <= 1
    np.testing.assert_allclose(out.numpy(), singly.numpy(), atol=1e-5)
    np.testing.assert_allclose(out.numpy(), expanded.numpy(), atol=1e-5)
    assert not torch.equal(out[0], out[1])  # the candidates differ
    with pytest.raises(models.ModelInputError, match="code must be"):
        fresh.decode(torch.zeros(1, 3), jt, jn)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_decode_on_cuda_matches_the_cpu(fresh):  # pragma: no cover - needs a GPU
    g = torch.Generator().manual_seed(3)
    img = (torch.rand(1, 1, GRID_H, GRID_W, generator=g) > 0.9).float()
    jt, jn = torch.rand(1, 3, generator=g), torch.rand(200, 3, generator=g)
    with torch.no_grad():
        cpu = fresh.decode(fresh.encode(img), jt, jn)
        gpu_model = build_model("state", fresh.config).cuda().eval()
        gpu_model.load_state_dict(fresh.state_dict())
        gpu = gpu_model.decode(gpu_model.encode(img.cuda()), jt.cuda(), jn.cuda())
    assert gpu.device.type == "cuda"
    np.testing.assert_allclose(gpu.cpu().numpy(), cpu.numpy(), atol=1e-4)


def test_the_config_and_recipe_refuse_bad_values():
    with pytest.raises(ValueError, match="n_points"):
        StateConfig(n_points=1)
    with pytest.raises(ValueError, match="blur must be odd"):
        StateConfig(blur=2)
    with pytest.raises(ValueError, match="enc_channels"):
        StateConfig(enc_channels=())
    with pytest.raises(ValueError, match="dyn_steps"):
        StateConfig(dyn_steps=-1)
    with pytest.raises(ValueError, match="latent"):
        StateConfig(latent=0)
    for f in ("canonical", "mirror_estimate"):
        with pytest.raises(ValueError, match=f"{f} must be True or False"):
            StateConfig(**{f: 1})
    with pytest.raises(ValueError, match="image_epochs"):
        Recipe(epochs=4, lr=1e-3, image_epochs=4)
    assert models.recipe(SMALL).image_epochs is not None  # the state model trains in stages


def _mirror_gap(model, seed: int = 7) -> tuple[float, float, float]:
    """How far `model` is from mirror-symmetric on random pairs: the largest difference
    between its prediction and the mirror of its prediction for the mirrored pair, of the
    chain at t, of the chain at t+1 from the same (mirrored) chain at t, and of I_t+1."""
    g = torch.Generator().manual_seed(seed)
    img = (torch.rand(6, 1, GRID_H, GRID_W, generator=g) > 0.9).float()
    jt, jn = torch.rand(6, 3, generator=g), torch.rand(6, 3, generator=g)
    with torch.no_grad():
        ct = model.chain_t(model.encode(img), jt)
        ct_m = model.mirror_chain(model.chain_t(model.encode(img.flip(-1)), 1 - jt))
        cn = model.chain_next(ct, jt, jn)
        cn_m = model.mirror_chain(model.chain_next(model.mirror_chain(ct), 1 - jt, 1 - jn))
        im, im_m = model(img, jt, jn), model(img.flip(-1), 1 - jt, 1 - jn).flip(-1)
    return (float((ct - ct_m).abs().max()), float((cn - cn_m).abs().max()),
            float((im - im_m).abs().max()))


def test_the_mirror_symmetric_configuration_is_exactly_symmetric():
    """`canonical` makes the dynamics mirror-symmetric, `mirror_estimate` the chain at t;
    both together the whole prediction.  A model without them is not (so the check can
    fail), and the mirror of a chain is its own inverse."""
    torch.manual_seed(0)
    plain = _mirror_gap(build_model("state").eval())
    assert min(plain) > 1e-3
    canon = _mirror_gap(build_model("state", StateConfig(canonical=True)).eval())
    assert canon[1] < 1e-4 and canon[0] > 1e-3
    est = _mirror_gap(build_model("state", StateConfig(mirror_estimate=True)).eval())
    assert est[0] < 1e-4 and est[1] > 1e-3
    both = _mirror_gap(build_model("state", StateConfig(canonical=True,
                                                        mirror_estimate=True)).eval())
    assert max(both) < 1e-4
    c = chains(3)
    m = build_model("state")
    np.testing.assert_allclose(m.mirror_chain(m.mirror_chain(c)), c, atol=1e-5)


def test_canonical_dynamics_mirror_only_the_moves_to_one_side():
    """The moves that end left of the link are the dynamics' own (as the default model
    moves them); only those to the right are mirrored, moved and mirrored back."""
    torch.manual_seed(0)
    base = build_model("state").eval()
    canon = build_model("state", StateConfig(canonical=True)).eval()
    canon.load_state_dict(base.state_dict())
    g = torch.Generator().manual_seed(8)
    jt, jn = torch.rand(40, 3, generator=g), torch.rand(40, 3, generator=g)
    ct = chains(40)
    ct[:, 0] = end_effector_frame(jt)[0]
    p_t, a_t = end_effector_frame(jt)
    _, side = to_frame(p_t, a_t, end_effector_frame(jn)[0].unsqueeze(1))
    left = side[:, 0] >= 0
    assert 5 < int(left.sum()) < 35  # both kinds of move are there
    with torch.no_grad():
        a, b = canon.chain_next(ct, jt, jn), base.chain_next(ct, jt, jn)
    np.testing.assert_allclose(a[left], b[left], atol=1e-5)
    assert float((a[~left] - b[~left]).abs().max()) > 1e-3


def test_mirrored_pairs_mirror_the_chains_with_the_arm():
    g = torch.Generator().manual_seed(4)
    jt = torch.rand(5, 3, generator=g)
    ct = chains(5)
    ct[:, 0] = end_effector_frame(jt)[0]
    batch = (torch.zeros(5, 1, GRID_H, GRID_W), jt, jt, torch.zeros(5, 1, GRID_H, GRID_W), ct, ct)
    _, mj, _, _, mc, _ = train_state.mirrored(batch)
    np.testing.assert_allclose(mc[:, 0], end_effector_frame(mj)[0], atol=1e-4)
    np.testing.assert_allclose(train_state.mirrored(train_state.mirrored(batch))[4], ct,
                               atol=1e-5)


@pytest.fixture(scope="module")
def small_data(tmp_path_factory):
    ds = load_dataset(collect(SMALL, 3, tmp_path_factory.mktemp("ds") / "ds", workers=1,
                              progress=False))
    return ds.split(SMALL.n_val_pairs)


@pytest.fixture(scope="module")
def trained(small_data):
    tr, va = small_data
    return train.fit(tr, va, SMALL, progress=False, threads=1, seed=0)


def test_training_refuses_pairs_without_the_cables_chain(small_data):
    tr, va = small_data
    bare = tr.__class__(**{**tr.__dict__, "state_t": None, "state_next": None})
    with pytest.raises(train_state.MissingStatesError, match="records no chain"):
        train.fit(bare, va, SMALL, progress=False, threads=1)


def test_two_stages_and_the_record(trained):
    model, rec = trained
    rc = models.recipe(SMALL)
    stages = [h["stage"] for h in rec["history"]]
    assert stages == ["points"] * (rc.epochs - rc.image_epochs) + ["image"] * rc.image_epochs
    assert rec["arch"] == "state" and rec["best_val_loss"] == min(h["val_loss"]
                                                                  for h in rec["history"])
    assert rec["history"][-1]["val_point_mm_next"] < rec["history"][0]["val_point_mm_next"]


def test_the_trained_tiny_model_beats_the_mean_image(trained, small_data):
    model, rec = trained
    tr, va = small_data
    mean_image = float(((va.image_next - tr.image_next.mean(0)) ** 2).mean())
    assert rec["best_val_loss"] < mean_image
    with torch.no_grad():  # and the record is what the model predicts
        pred = model(torch.from_numpy(va.image_t).unsqueeze(1), torch.from_numpy(va.joints_t),
                     torch.from_numpy(va.joints_next))
    mse = float(((pred.squeeze(1).numpy() - va.image_next) ** 2).mean())
    assert mse == pytest.approx(rec["best_val_loss"], rel=1e-4)


def test_state_estimation_round_trip(trained, small_data):
    """I_t -> the estimated chain -> drawn again: closer to I_t than the mean image, and the
    chain's points closer to the simulator's than the untrained model's."""
    model, _ = trained
    tr, va = small_data
    img = torch.from_numpy(va.image_t).unsqueeze(1)
    jt = torch.from_numpy(va.joints_t)
    true = models.drawing.mm_to_cells(torch.from_numpy(va.state_t))
    torch.manual_seed(0)
    untrained = build_model("state").eval()
    with torch.no_grad():
        est = model.chain_t(model.encode(img), jt)
        redrawn = model.draw(est).squeeze(1).numpy()
        before = untrained.chain_t(untrained.encode(img), jt)
    mean_image = float(((va.image_t - tr.image_t.mean(0)) ** 2).mean())
    assert float(((redrawn - va.image_t) ** 2).mean()) < mean_image
    err = (est - true).norm(dim=-1).mean()
    assert err < 0.7 * (before - true).norm(dim=-1).mean()


def test_a_checkpoint_gives_the_same_decode(trained, tmp_path, small_data):
    model, rec = trained
    _, va = small_data
    path = models.save_checkpoint(model, tmp_path / "state.pt", scale=SMALL.to_dict(),
                                  history=rec["history"])
    loaded, meta = models.load_checkpoint(path)
    assert meta["arch"] == "state" and isinstance(loaded, StateForwardModel)
    img = torch.from_numpy(va.image_t[:1]).unsqueeze(1)
    jt, jn = torch.from_numpy(va.joints_t[:1]), torch.rand(20, 3)
    with torch.no_grad():
        np.testing.assert_array_equal(model.decode(model.encode(img), jt, jn).numpy(),
                                      loaded.decode(loaded.encode(img), jt, jn).numpy())


def test_a_configuration_saved_before_the_sub_steps_is_the_one_mlp_design():
    saved = StateConfig(dyn_steps=0, dyn_hidden=512).to_dict()
    del saved["dyn_steps"], saved["latent"]  # what such a checkpoint's header holds
    cfg = StateConfig.from_dict(saved)
    assert cfg == StateConfig(dyn_steps=0, dyn_hidden=512)
    model = build_model("state", cfg)
    assert hasattr(model, "dyn") and not hasattr(model, "step")
    assert StateConfig.from_dict(StateConfig().to_dict()) == StateConfig()  # a new one as saved
    sub = build_model("state")
    assert hasattr(sub, "step") and hasattr(sub, "settle") and not hasattr(sub, "dyn")
