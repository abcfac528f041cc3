"""Averaged forward models: `model.MirrorAveraged` (a model made to obey the rig's
left-right symmetry exactly) and `model.Ensemble` (the mean of several trained models), and
their rows in the Fig. 2 page's ablation (`train.ablation`, `cablerepro ablation
--mirror-average`, `--checkpoint ARCH=A,B`)."""

from __future__ import annotations

import json

import pytest
import torch
from test_model import batch, frame_model, kin_model, unet_model
from test_train_kin import KIN_QUICK, fake_pairs

from cablerepro import train as T
from cablerepro.models import (
    Ensemble,
    ForwardModel,
    KinConfig,
    MirrorAveraged,
    ModelConfig,
    ModelInputError,
    build_model,
    is_forward_model,
    load_checkpoint,
    save_checkpoint,
    time_decoder,
)
from cablerepro.optimisers.model_ops import Context
from cablerepro.studies import ablation as A


def state_model(seed: int = 0):
    torch.manual_seed(seed)
    return build_model("state")


MAKERS = {"paper": lambda: ForwardModel(ModelConfig()), "kin": kin_model, "unet": unet_model,
          "frame": frame_model, "state": state_model}


@pytest.mark.parametrize("arch", sorted(MAKERS))
def test_mirroring_the_pair_mirrors_the_prediction_exactly(arch):
    inner = MAKERS[arch]()
    m = MirrorAveraged(inner).eval()
    img, jt, jn = batch(5)
    with torch.inference_mode():
        out = m(img, jt, jn)
        mirrored = m(img.flip(-1), 1 - jt, 1 - jn)
        plain = inner(img, jt, jn)
        plain_mirrored = inner(img.flip(-1), 1 - jt, 1 - jn)
    # exact but for float32 rounding, which differs with the CPU's kernels (up to 1.1e-6 seen)
    torch.testing.assert_close(mirrored, out.flip(-1), rtol=0, atol=1e-5)
    assert not torch.allclose(plain_mirrored, plain.flip(-1), atol=1e-4)  # f alone is not so
    torch.testing.assert_close(out, 0.5 * (plain + plain_mirrored.flip(-1)), rtol=0, atol=1e-5)
    assert float(out.min()) >= 0 and float(out.max()) <= 1
    assert m.arch == inner.arch and m.config is inner.config and is_forward_model(m)


@pytest.mark.parametrize("arch", sorted(MAKERS))
def test_one_code_broadcasts_over_the_candidates_and_the_joints_get_a_gradient(arch):
    m = MirrorAveraged(MAKERS[arch]()).eval()
    img, jt, jn = batch(6)
    with torch.no_grad():
        code = m.encode(img[:1])
        one = m.decode(code, jt[:1], jn)
        full = m(img[:1].expand(6, -1, -1, -1), jt[:1].expand(6, -1), jn)
    torch.testing.assert_close(one, full, rtol=0, atol=1e-5)
    j = jn.clone().requires_grad_(True)
    m.decode(code, jt[:1], j).square().mean().backward()
    assert j.grad is not None and bool(torch.isfinite(j.grad).all()) and float(j.grad.abs().sum()) > 0


def test_the_state_model_decodes_both_halves_in_one_batch_with_the_same_numbers(monkeypatch):
    """The state model's mirror-averaged decode runs both halves as one batch
    (`_decode_mirror_pair`), never its plain decode twice, and gives what two decodes give;
    an architecture without that path decodes twice; a bad mirrored code is named."""
    inner = state_model(3).eval()
    m = MirrorAveraged(inner)
    img, jt, jn = batch(7)
    with torch.inference_mode():
        code = m.encode(img[:1])
        two = 0.5 * (inner.decode(code[0], jt[:1], jn)
                     + inner.decode(code[1], 1 - jt[:1], 1 - jn).flip(-1))
        monkeypatch.setattr(inner, "_decode", lambda *a, **k: pytest.fail("decoded singly"))
        one = m.decode(code, jt[:1], jn)
    torch.testing.assert_close(one, two, rtol=0, atol=1e-5)
    with pytest.raises(ModelInputError, match="code must be"):
        m.decode((code[0], torch.zeros(1, 3)), jt[:1], jn)
    with pytest.raises(ModelInputError, match="mirrored_code has batch size 2"):
        m.decode((code[0], code[1].expand(2, -1)), jt[:1], jn)
    paper = ForwardModel(ModelConfig())
    assert paper._decode_mirror_pair(paper.encode(img[:1]), paper.encode(img[:1]), jt[:1],
                                     jn) is None


def test_the_state_model_averaged_as_points_is_symmetric_and_draws_the_mixture_once(
        monkeypatch):
    """combine='points': the midpoint chain of the pair's prediction and the mirrored pair's
    mirrored back, drawn once with the spread sqrt(s^2 + d^2 / 4); exactly mirror-equivariant,
    broadcast, differentiable in J_t+1, and not the mean of the two images."""
    inner = state_model(5).eval()
    m = MirrorAveraged(inner, combine="points")
    img, jt, jn = batch(6)
    with torch.inference_mode():
        out = m(img, jt, jn)
        mirrored = m(img.flip(-1), 1 - jt, 1 - jn)
        images = MirrorAveraged(inner)(img, jt, jn)
        a = inner.chain_next(inner.chain_t(inner.encode(img), jt), jt, jn)
        b = inner.mirror_chain(inner.chain_next(inner.chain_t(inner.encode(img.flip(-1)), 1 - jt),
                                                1 - jt, 1 - jn))
        spread = (inner.log_spread.exp() ** 2 + ((a - b) ** 2).sum(-1) / 4).sqrt()
        by_hand = inner.draw(0.5 * (a + b), spread)
    assert out.shape == (6, 1, *img.shape[2:]) and out.dtype == torch.float32
    torch.testing.assert_close(out, by_hand, rtol=0, atol=1e-5)
    torch.testing.assert_close(mirrored, out.flip(-1), rtol=0, atol=1e-5)
    assert float((out - images).abs().max()) > 1e-3  # another image than the mean of two
    assert float((spread - inner.log_spread.detach().exp()).min()) >= 0
    with torch.no_grad():
        code = m.encode(img[:1])
        one = m.decode(code, jt[:1], jn)
        full = m(img[:1].expand(6, -1, -1, -1), jt[:1].expand(6, -1), jn)
        monkeypatch.setattr(inner, "_decode", lambda *a, **k: pytest.fail("decoded singly"))
        m.decode(code, jt[:1], jn)
    torch.testing.assert_close(one, full, rtol=0, atol=1e-5)
    j = jn.clone().requires_grad_(True)
    m.decode(code, jt[:1], j).square().mean().backward()
    assert j.grad is not None and bool(torch.isfinite(j.grad).all()) and float(j.grad.abs().sum()) > 0


@pytest.mark.parametrize("arch", ["paper", "unet"])
def test_only_a_model_of_points_is_averaged_as_points(arch):
    with pytest.raises(ValueError, match="predicts images"):
        MirrorAveraged(MAKERS[arch](), combine="points")
    with pytest.raises(ValueError, match="predicts images"):
        MirrorAveraged(Ensemble([state_model(0), state_model(1)]), combine="points")
    with pytest.raises(ValueError, match="combine must be one of"):
        MirrorAveraged(state_model(), combine="chains")
    inner = MAKERS[arch]()
    img, jt, jn = batch(1)
    with pytest.raises(ValueError, match="predicts images, not points"):
        inner.decode_mirror_averaged(inner.encode(img), inner.encode(img), jt, jn, points=True)


def test_over_a_mirror_symmetric_set_averaging_never_raises_the_error():
    """Convexity of the squared error: over pairs closed under mirroring, the averaged
    model's MSE is at most the mean of f's and its mirror's, which is f's own."""
    inner = unet_model(seed=2)
    m = MirrorAveraged(inner).eval()
    img, jt, jn = batch(8, seed=3)
    target = (torch.rand(8, 1, img.shape[2], img.shape[3], generator=torch.Generator().manual_seed(4))
              > 0.8).float()
    img2, jt2, jn2 = torch.cat([img, img.flip(-1)]), torch.cat([jt, 1 - jt]), torch.cat([jn, 1 - jn])
    tgt2 = torch.cat([target, target.flip(-1)])
    with torch.inference_mode():
        e_plain = float(((inner(img2, jt2, jn2) - tgt2) ** 2).mean())
        e_avg = float(((m(img2, jt2, jn2) - tgt2) ** 2).mean())
    assert e_avg <= e_plain + 1e-9 and e_avg < e_plain  # f is not symmetric: a strict gain


def test_planners_and_the_decode_timer_take_it():
    m = MirrorAveraged(kin_model()).eval()
    img, _, _ = batch(1)
    ctx = Context(m, img[0, 0].numpy(), [10.0, -20.0, 30.0], img[0, 0].numpy())
    assert ctx.broadcast and ctx.decode_kwargs == {"check": False}
    assert ctx.predict_deg([[0.0, 0.0, 0.0], [5.0, 5.0, 5.0]]).shape == (2, *img.shape[2:])
    assert time_decoder(m, batch=20, repeats=2, warmup=1) > 0


def test_bad_inputs_are_named():
    m = MirrorAveraged(unet_model())
    img, jt, jn = batch(2)
    code = m.encode(img)
    with pytest.raises(ModelInputError, match="pair"):
        m.decode(code[0], jt, jn)
    with pytest.raises(ModelInputError, match="image_t"):
        m.encode(img * 255)
    with pytest.raises(ModelInputError, match="joints_next"):
        m.decode(code, jt, jn[:, :2])
    with pytest.raises(TypeError, match="wraps one of"):
        MirrorAveraged(m)
    MirrorAveraged(Ensemble([unet_model(0), unet_model(1)]))  # an ensemble may be mirrored
    with pytest.raises(TypeError, match="wraps one of"):
        MirrorAveraged(torch.nn.Linear(2, 2))
    with pytest.raises(ValueError, match="inner model"):
        save_checkpoint(m, "unused.pt")


def _fake_dataset(monkeypatch, tr, va):
    class FakeDataset:
        def split(self, n_val):
            return tr, va

    import cablerepro.dataset as D

    monkeypatch.setattr(D, "load_dataset", lambda path, scale=None: FakeDataset())


def test_an_ablation_row_measures_the_averaged_checkpoint(tmp_path, monkeypatch):
    tr, va = fake_pairs(64, 0), fake_pairs(32, 1)
    _fake_dataset(monkeypatch, tr, va)
    scale = KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1)
    model, rec = T.fit(tr, va, scale, model_config=KinConfig(features=8), device="cpu",
                       progress=False, seed=3)
    ck = T.save_checkpoint(model, tmp_path / "kin.pt", data_key=T.pairs_key(tr, va),
                           history=rec["history"], extra={k: v for k, v in rec.items() if k != "history"})
    variants = A.mirror_rows([{"variant": "kin", "change": "x", "checkpoint": str(ck)}], ["kin"])
    assert [v["variant"] for v in variants] == ["kin", "kin, mirror-averaged"]
    out = A.ablation(scale, "unused", tmp_path / "a.json", section="full", floor=0.002,
                     variants=variants)
    rows = {r["variant"]: r for r in json.loads(out.read_text())["full"]["rows"]}
    plain, avg = rows["kin"], rows["kin, mirror-averaged"]
    data = T.tensors(va, torch.device("cpu"))
    assert plain["val_mse"] == pytest.approx(T.evaluate(model, data))
    assert avg["val_mse"] == pytest.approx(T.evaluate(MirrorAveraged(model), data))
    assert avg["val_mse"] != plain["val_mse"]
    assert avg["mirror_average"] and not plain["mirror_average"] and avg["arch"] == "kin"
    assert avg["checkpoint_sha256"] == plain["checkpoint_sha256"]
    # a trained variant, averaged: its MSE is the averaged model's, not its training record's
    trained = A.ablation(scale, "unused", tmp_path / "b.json", floor=0.002, variants=A.mirror_rows(
        [{"variant": "kin", "change": "x", "scale": {}, "config": KinConfig(features=8)}], ["kin"]))
    rows = {r["variant"]: r for r in json.loads(trained.read_text())["rows"]}
    assert rows["kin, mirror-averaged"]["val_mse"] != rows["kin"]["val_mse"]


def test_an_ablation_row_measures_the_state_model_averaged_as_points(tmp_path, monkeypatch):
    tr, va = fake_pairs(16, 0), fake_pairs(24, 1)
    _fake_dataset(monkeypatch, tr, va)
    inner = state_model(4).eval()
    ck = save_checkpoint(inner, tmp_path / "state.pt", data_key=T.pairs_key(tr, va))
    variants = A.variants_for([f"state={ck}"], None, ["state"], ["state"])
    names = ["state", "state, mirror-averaged", "state, mirror-averaged as points"]
    assert [v["variant"] for v in variants] == names
    out = A.ablation(KIN_QUICK, "unused", tmp_path / "a.json", section="full", floor=0.002,
                     variants=variants)
    rows = {r["variant"]: r for r in json.loads(out.read_text())["full"]["rows"]}
    data = T.tensors(va, torch.device("cpu"))
    points, images = rows[names[2]], rows[names[1]]
    assert points["val_mse"] == pytest.approx(T.evaluate(MirrorAveraged(inner, "points"), data))
    assert images["val_mse"] == pytest.approx(T.evaluate(MirrorAveraged(inner), data))
    assert points["val_mse"] != images["val_mse"]
    assert points["mirror_average"] == "points" and images["mirror_average"] is True
    assert points["decode_ms_per_200"] > 0
    # measured once: a rerun keeps all three rows, each by what made it
    monkeypatch.setattr(A, "time_decoder", lambda *a, **k: pytest.fail("measured again"))
    again = {r["variant"]: r for r in json.loads(A.ablation(
        KIN_QUICK, "unused", tmp_path / "a.json", section="full", floor=0.002,
        variants=variants).read_text())["full"]["rows"]}
    assert again[names[2]] == {**points, "decode_x_paper": None}


def test_only_the_rows_of_a_model_of_points_are_averaged_as_points():
    with pytest.raises(ValueError, match="--mirror-points paper: that architecture predicts "
                                         "images"):
        A.mirror_rows([{"variant": "paper", "change": "x", "checkpoint": "p.pt"}], [], ["paper"])
    with pytest.raises(ValueError, match="--mirror-points state: no such row"):
        A.mirror_rows([{"variant": "paper", "change": "x", "checkpoint": "p.pt"}], [], ["state"])


def test_the_cli_refuses_to_average_a_row_it_was_not_given():
    with pytest.raises(ValueError, match="--mirror-average unet: no such row"):
        A.mirror_rows([{"variant": "kin", "change": "x", "checkpoint": "k.pt"}], ["unet"])
    with pytest.raises(ValueError, match="none given"):
        A.mirror_rows(None, ["kin"])
    assert A.mirror_rows(None, []) is None


def test_an_ensemble_is_its_members_mean_and_never_worse_than_their_mean_error():
    a, b, c = unet_model(0), unet_model(1), unet_model(2)
    ens = Ensemble([a, b, c]).eval()
    img, jt, jn = batch(6, seed=5)
    target = (torch.rand(6, 1, *img.shape[2:], generator=torch.Generator().manual_seed(6)) > 0.8).float()
    with torch.inference_mode():
        outs = [m(img, jt, jn) for m in (a, b, c)]
        out = ens(img, jt, jn)
        code = ens.encode(img[:1])
        one = ens.decode(code, jt[:1], jn)
        full = ens(img[:1].expand(6, -1, -1, -1), jt[:1].expand(6, -1), jn)
    torch.testing.assert_close(out, sum(outs) / 3, rtol=0, atol=1e-6)
    torch.testing.assert_close(one, full, rtol=0, atol=1e-5)
    errors = [float(((o - target) ** 2).mean()) for o in outs]
    assert float(((out - target) ** 2).mean()) < sum(errors) / 3  # they disagree: a strict gain
    assert ens.arch == "unet" and ens.config is a.config and is_forward_model(ens)
    j = jn.clone().requires_grad_(True)
    ens.decode(ens.encode(img[:1]), jt[:1], j).square().mean().backward()
    assert float(j.grad.abs().sum()) > 0


def test_an_ensemble_refuses_what_it_cannot_average():
    with pytest.raises(ValueError, match="at least two"):
        Ensemble([unet_model()])
    with pytest.raises(ValueError, match="one architecture"):
        Ensemble([unet_model(), kin_model()])
    with pytest.raises(TypeError, match="members"):
        Ensemble([unet_model(), MirrorAveraged(unet_model(1))])
    ens = Ensemble([unet_model(0), unet_model(1)])
    img, jt, jn = batch(2)
    with pytest.raises(ModelInputError, match="2 codes"):
        ens.decode(ens.encode(img)[:1], jt, jn)
    with pytest.raises(ValueError, match="members"):
        save_checkpoint(ens, "unused.pt")


def test_an_ablation_row_of_several_checkpoints_measures_their_ensemble(tmp_path, monkeypatch):
    from cablerepro import store

    tr, va = fake_pairs(64, 0), fake_pairs(32, 1)
    _fake_dataset(monkeypatch, tr, va)
    scale = KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1)
    files, models = [], []
    for seed in (3, 4):
        model, rec = T.fit(tr, va, scale, model_config=KinConfig(features=8), device="cpu",
                           progress=False, seed=seed)
        models.append(model)
        files.append(T.save_checkpoint(model, tmp_path / f"kin-{seed}.pt", data_key=T.pairs_key(tr, va),
                                       history=rec["history"],
                                       extra={k: v for k, v in rec.items() if k != "history"}))
    rows = A.mirror_rows(A.checkpoint_rows(A.parse_checkpoints(
        [f"kin={files[0]}", f"kin={files[0]},{files[1]}"])), ["kin"])
    assert [r["variant"] for r in rows] == ["kin", "kin, mirror-averaged", "kin, ensemble of 2",
                                            "kin, ensemble of 2, mirror-averaged"]
    out = A.ablation(scale, "unused", tmp_path / "a.json", floor=0.002, variants=rows)
    got = {r["variant"]: r for r in json.loads(out.read_text())["rows"]}
    data = T.tensors(va, torch.device("cpu"))
    ens = got["kin, ensemble of 2"]
    assert ens["val_mse"] == pytest.approx(T.evaluate(Ensemble(models), data))
    assert got["kin, ensemble of 2, mirror-averaged"]["val_mse"] == pytest.approx(
        T.evaluate(MirrorAveraged(Ensemble(models)), data))
    assert ens["checkpoint"] == "kin-3.pt + kin-4.pt"
    assert ens["checkpoint_sha256"] == [store.sha256(f) for f in files]
    each = [json.loads(json.dumps(load_checkpoint(f)[1]["extra"]))["seconds"] for f in files]
    assert ens["train_seconds"] == pytest.approx(sum(each))


def test_a_mirror_row_reuses_the_model_of_the_row_before_and_a_changed_config_retrains(
        tmp_path, monkeypatch):
    tr, va = fake_pairs(64, 0), fake_pairs(32, 1)
    _fake_dataset(monkeypatch, tr, va)
    scale = KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1)
    trained, loads = [], []
    real_fit, real_load = T.fit, load_checkpoint

    def counted_fit(*a, **k):
        trained.append(k.get("model_config"))
        return real_fit(*a, **k)

    def counted_load(*a, **k):
        loads.append(a[0])
        return real_load(*a, **k)

    monkeypatch.setattr(T, "fit", counted_fit)
    monkeypatch.setattr(A, "load_checkpoint", counted_load)
    rows = A.mirror_rows([{"variant": "kin", "change": "x", "scale": {},
                              "config": KinConfig(features=8)}], ["kin"])
    out = tmp_path / "a.json"
    A.ablation(scale, "unused", out, floor=0.002, variants=rows)
    assert len(trained) == 1  # the mirror-averaged row measured the same trained weights
    # the same variant name with another model configuration is trained again, both rows
    rows = A.mirror_rows([{"variant": "kin", "change": "x", "scale": {},
                              "config": KinConfig(features=4)}], ["kin"])
    A.ablation(scale, "unused", out, floor=0.002, variants=rows)
    assert len(trained) == 2 and trained[-1] == KinConfig(features=4)
    got = {r["variant"]: r for r in json.loads(out.read_text())["rows"]}
    assert got["kin"]["config"]["features"] == got["kin, mirror-averaged"]["config"]["features"] == 4
    A.ablation(scale, "unused", out, floor=0.002, variants=rows)  # unchanged: nothing again
    assert len(trained) == 2
    model, rec = real_fit(tr, va, scale, model_config=KinConfig(features=8), device="cpu",
                          progress=False, seed=3)
    ck = T.save_checkpoint(model, tmp_path / "kin.pt", data_key=T.pairs_key(tr, va),
                           history=rec["history"], extra={k: v for k, v in rec.items() if k != "history"})
    A.ablation(scale, "unused", tmp_path / "b.json", floor=0.002, variants=A.mirror_rows(
        [{"variant": "kin", "change": "x", "checkpoint": str(ck)}], ["kin"]))
    assert loads == [ck]  # loaded once for both rows


# --- the planners' model: a scale's `mirror_average` ---------------------------------------


def test_for_planning_wraps_exactly_when_the_scale_says_so():
    from cablerepro.models import for_planning

    net = ForwardModel(ModelConfig()).train()
    assert for_planning(net, mirror_average=None) is net and not net.training
    assert for_planning(net, mirror_average=False) is net
    wrapped = for_planning(net, mirror_average=True)
    assert isinstance(wrapped, MirrorAveraged) and wrapped.inner is net and not wrapped.training
    assert for_planning(wrapped, mirror_average=True) is wrapped  # never mirrored twice
    img, jt, jn = batch(3)
    with torch.no_grad():
        assert torch.equal(wrapped(img, jt, jn), MirrorAveraged(net)(img, jt, jn))
    with pytest.raises(ValueError, match="mirror_average"):
        for_planning(net, mirror_average="yes")
    with pytest.raises(TypeError, match="forward models"):
        for_planning(torch.nn.Linear(2, 2), mirror_average=True)


def test_for_planning_averages_a_state_model_as_points_where_the_scale_says_points():
    from cablerepro.models import MIRROR_AVERAGES, check_mirror_average, for_planning, mirror_label

    net = state_model().train()
    points = for_planning(net, mirror_average="points")
    assert isinstance(points, MirrorAveraged) and points.combine == "points"
    assert points.inner is net and not points.training
    assert for_planning(points, mirror_average="points") is points
    images = for_planning(net, mirror_average=True)
    assert images.combine == "images"
    img, jt, jn = batch(3)
    with torch.no_grad():
        assert torch.equal(points(img, jt, jn), MirrorAveraged(net, combine="points")(img, jt, jn))
        assert not torch.allclose(points(img, jt, jn), images(img, jt, jn))
    with pytest.raises(ValueError, match="as images already"):
        for_planning(images, mirror_average="points")
    with pytest.raises(ValueError, match="predicts images"):
        for_planning(ForwardModel(ModelConfig()), mirror_average="points")
    for bad in ("yes", "Points", 1, 0.0):
        with pytest.raises(ValueError, match="mirror_average must be one of"):
            check_mirror_average(bad)
    assert [mirror_label(v) for v in MIRROR_AVERAGES] == [
        "as trained", "as trained", "mirror-averaged", "mirror-averaged as points"]


@pytest.mark.parametrize("mirror", [None, True])
def test_the_evaluation_workers_plan_with_the_scales_model(tmp_path, monkeypatch, mirror):
    """`experiment.evaluate` loads the checkpoint in each worker as `scale.mirror_average`
    asks, and `pipeline.load_model` (the figures') does the same."""
    from cablerepro import experiment, pipeline
    from cablerepro.config import QUICK

    path = save_checkpoint(ForwardModel(ModelConfig()), tmp_path / "m.pt")
    experiment._init_worker(str(path), 1, mirror)
    assert isinstance(experiment._MODEL, MirrorAveraged) is bool(mirror)
    scale = QUICK.replace(mirror_average=mirror)
    monkeypatch.setattr(pipeline, "model", lambda s, *a, **k: path)
    net, _ = pipeline.load_model(scale)
    assert isinstance(net, MirrorAveraged) is bool(mirror)


def test_a_worker_plans_with_a_state_model_averaged_as_points(tmp_path):
    from cablerepro import experiment

    path = save_checkpoint(state_model(), tmp_path / "s.pt")
    experiment._init_worker(str(path), 1, "points")
    assert isinstance(experiment._MODEL, MirrorAveraged) and experiment._MODEL.combine == "points"


def test_points_planning_has_keys_of_its_own_and_leaves_the_models_key():
    from cablerepro import pipeline
    from cablerepro.config import FULL

    state = FULL.replace(model_arch="state")
    points = state.replace(mirror_average="points")
    for fields in (pipeline.EVAL_FIELDS, pipeline.SEED_EVAL_FIELDS, pipeline.FIG4_FIELDS):
        keys = {pipeline.key(s, fields) for s in (points, state, state.replace(mirror_average=None))}
        assert len(keys) == 3
    assert pipeline.key(points, pipeline.MODEL_FIELDS) == pipeline.key(state, pipeline.MODEL_FIELDS)


def test_a_comparison_averaged_as_points_of_a_model_of_images_is_refused_before_training(
        monkeypatch):
    from cablerepro import pipeline
    from cablerepro.config import FULL

    trained = []
    monkeypatch.setattr(pipeline, "model", lambda *a, **k: trained.append(a) or "m.pt")
    with pytest.raises(ValueError, match="'kin' predicts images"):
        pipeline.arch_evaluation(FULL.replace(mirror_average="points"), "kin")
    assert trained == []


def test_evaluate_takes_mirror_average_only_with_compare_arch(monkeypatch, capsys):
    from cablerepro import pipeline
    from cablerepro.cli import main

    seen = []
    monkeypatch.setattr(pipeline, "arch_evaluation",
                        lambda scale, arch, **k: seen.append((scale.mirror_average, arch)) or "out")
    with pytest.raises(SystemExit, match="goes with --compare-arch"):
        main(["evaluate", "--scale", "quick", "--mirror-average", "points"])
    for choice, value in (("points", "points"), ("images", True), ("off", None)):
        assert main(["evaluate", "--scale", "quick", "--compare-arch", "state",
                     "--mirror-average", choice]) == 0
        assert seen[-1] == (value, "state")
    assert main(["evaluate", "--scale", "quick", "--compare-arch", "state"]) == 0
    assert seen[-1] == (True, "state")  # the scale's own (quick mirror-averages)


def test_the_switch_re_keys_the_plans_not_the_model_and_off_keeps_the_old_keys():
    from cablerepro import pipeline
    from cablerepro.config import FULL

    plain, off = FULL.replace(mirror_average=None), FULL.replace(mirror_average=False)
    assert FULL.mirror_average is True
    for fields in (pipeline.EVAL_FIELDS, pipeline.SEED_EVAL_FIELDS, pipeline.FIG3_FIELDS,
                   pipeline.FIG4_FIELDS, pipeline.FIG5_FIELDS):
        assert pipeline.key(off, fields) == pipeline.key(plain, fields)
        assert pipeline.key(FULL, fields) != pipeline.key(plain, fields)
    assert pipeline.key(FULL, pipeline.MODEL_FIELDS) == pipeline.key(plain, pipeline.MODEL_FIELDS)


def test_the_runs_planned_as_trained_are_found_for_the_comparison_and_never_made(tmp_path,
                                                                                  monkeypatch):
    """`pipeline.as_trained_evaluations`: the main run planned with the model as trained and
    each further seed's, where they exist (committed first, else cached); nothing without the
    main run or for a scale that does not mirror-average.  `existing_arch_evaluations` falls
    back to another architecture's run planned as trained."""
    from cablerepro import paths, pipeline, store
    from cablerepro.config import FULL

    monkeypatch.setenv("CABLEREPRO_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(paths, "RESULTS", tmp_path / "results")
    plain = FULL.replace(mirror_average=None)

    def make(folder, scale, key):
        path = folder / store.artifact_name("evaluation", scale, key)
        path.mkdir(parents=True)
        return path

    assert pipeline.as_trained_evaluations(FULL) == []
    s1 = make(paths.cache_dir(), plain, pipeline.key(plain, pipeline.SEED_EVAL_FIELDS) + "-s1")
    assert pipeline.as_trained_evaluations(FULL) == []  # a further seed alone is no comparison
    main = make(tmp_path / "results", plain, pipeline.key(plain, pipeline.EVAL_FIELDS))
    assert pipeline.as_trained_evaluations(FULL) == [main, s1]
    assert pipeline.as_trained_evaluations(plain) == []
    assert pipeline.as_trained_evaluations(FULL.replace(mirror_average=False)) == []
    assert not any(p.name.startswith("evaluation") and p.name.endswith(".partial")
                   for p in paths.cache_dir().iterdir())  # nothing was started

    kin, kin_plain = FULL.replace(model_arch="kin"), plain.replace(model_arch="kin")
    assert pipeline.existing_arch_evaluations(FULL, "kin") == []
    old = make(paths.cache_dir(), kin_plain, pipeline.key(kin_plain, pipeline.SEED_EVAL_FIELDS))
    assert pipeline.existing_arch_evaluations(FULL, "kin")[0] == old
    new = make(paths.cache_dir(), kin, pipeline.key(kin, pipeline.SEED_EVAL_FIELDS))
    assert pipeline.existing_arch_evaluations(FULL, "kin")[0] == new  # the scale's own first
    assert pipeline.existing_arch_evaluations(plain, "kin")[0] == old
    points = FULL.replace(model_arch="kin", mirror_average="points")
    pts = make(tmp_path / "results", points, pipeline.key(points, pipeline.SEED_EVAL_FIELDS))
    assert pipeline.existing_arch_evaluations(FULL, "kin") == [new, pts, old]  # own, points, plain
    assert pipeline.existing_arch_evaluations(plain, "kin") == [old, pts]  # its own first
    assert pipeline.existing_arch_evaluations(FULL, "unet") == []
