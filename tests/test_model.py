"""The forward model (paper section II-A, Fig. 2, eq. 1), its training and checkpoints.

Training tests use synthetic pairs: a cable drawn through the real imaging pipeline,
hanging from the arm's end-effector and swung by the motion from J_t to J_t+1, so that
I_t+1 depends on I_t, J_t and J_t+1."""

from __future__ import annotations

import io
import json
import pickle
from dataclasses import dataclass
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

from cablerepro import imaging, kinematics
from cablerepro.config import QUICK
from cablerepro.models import (
    CheckpointError,
    CheckpointNotFoundError,
    ForwardModel,
    FrameConfig,
    FrameForwardModel,
    KinConfig,
    KinematicForwardModel,
    ModelConfig,
    ModelInputError,
    UNetConfig,
    UNetForwardModel,
    block_artefact_ratio,
    build_model,
    is_forward_model,
    layer_summary,
    layer_table,
    load_checkpoint,
    save_checkpoint,
    time_decoder,
)
from cablerepro.models.drawing import (
    CABLE_CELLS,
    N_KIN_MAPS,
    end_effector_frame,
    joints_to_cells,
    kinematic_maps,
)
from cablerepro.train import (
    check_pairs,
    default_config,
    fit,
    pairs_key,
    train_on_pairs,
)

H, W = imaging.GRID_H, imaging.GRID_W
CABLE_MM = 220.0


@dataclass
class Pairs:
    image_t: np.ndarray
    joints_t: np.ndarray
    joints_next: np.ndarray
    image_next: np.ndarray


def draw_cable(tip_mm: np.ndarray, angle: float) -> np.ndarray:
    """A straight cable of CABLE_MM from the end-effector, through the imaging pipeline."""
    end = tip_mm + CABLE_MM * np.array([np.cos(angle), np.sin(angle)])
    a, b = imaging.mm_to_px([tip_mm, end]).round().astype(int)
    mask = np.zeros((imaging.CAMERA_H, imaging.CAMERA_W), np.uint8)
    cv2.line(mask, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), 255, 12)
    return imaging.to_grid(imaging.dilate(mask))


def synthetic_pairs(n: int, seed: int = 0) -> Pairs:
    """Pairs whose next cable angle mixes the current angle (read from I_t) with the
    direction of the end-effector's motion from J_t to J_t+1."""
    rng = np.random.default_rng(seed)
    jt = np.stack([kinematics.random_target(rng, 80) for _ in range(n)])
    jn = np.stack([kinematics.random_target(rng, 80) for _ in range(n)])
    ang_t = rng.uniform(0, 2 * np.pi, n)
    pt, pn = kinematics.end_effector(jt), kinematics.end_effector(jn)
    move = np.arctan2(pt[:, 1] - pn[:, 1], pt[:, 0] - pn[:, 0])  # trails the motion
    ang_n = np.angle(0.4 * np.exp(1j * ang_t) + np.exp(1j * move))
    img_t = np.stack([draw_cable(p, a) for p, a in zip(pt, ang_t, strict=True)])
    img_n = np.stack([draw_cable(p, a) for p, a in zip(pn, ang_n, strict=True)])
    f32 = np.float32
    return Pairs(img_t.astype(f32), kinematics.normalise(jt).astype(f32),
                 kinematics.normalise(jn).astype(f32), img_n.astype(f32))


def split(p: Pairs, n_val: int) -> tuple[Pairs, Pairs]:
    a = Pairs(*(getattr(p, k)[:-n_val] for k in Pairs.__dataclass_fields__))
    b = Pairs(*(getattr(p, k)[-n_val:] for k in Pairs.__dataclass_fields__))
    return a, b


@pytest.fixture(scope="module")
def data() -> tuple[Pairs, Pairs]:
    return split(synthetic_pairs(1200, seed=1), 150)


PAPER = QUICK.replace(model_arch="paper")  # the paper-architecture path of `fit`
KIN = QUICK.replace(model_arch="kin")
TINY = PAPER.replace(epochs=3, batch_size=64, patience=2)


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    """One short training run shared by the checkpoint tests."""
    out = tmp_path_factory.mktemp("ckpt") / "model.pt"
    path = train_on_pairs(*data, TINY, out, device="cpu", progress=False, seed=3)
    return path


def batch(b: int = 4, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    img = (torch.rand(b, 1, H, W, generator=g) > 0.9).float()
    return img, torch.rand(b, 3, generator=g), torch.rand(b, 3, generator=g)


# --- the network ---------------------------------------------------------------------
def test_shapes_and_range():
    torch.manual_seed(0)
    m = ForwardModel().eval()
    img, jt, jn = batch(5)
    with torch.inference_mode():
        code = m.encode(img)
        out = m(img, jt, jn)
    assert code.shape == (5, ModelConfig().code_size)
    assert out.shape == (5, 1, H, W) and out.dtype == torch.float32 and out.is_contiguous()
    assert float(out.min()) >= 0 and float(out.max()) <= 1


def test_encode_decode_split_equals_forward_and_code_broadcasts():
    torch.manual_seed(0)
    m = ForwardModel().eval()
    img, jt, jn = batch(6)
    with torch.inference_mode():
        full = m(img, jt, jn)
        code = m.encode(img)
        assert torch.equal(m.decode(code, jt, jn), full)
        one = m.decode(code[:1], jt[:1], jn)  # one code and J_t, six candidates J_t+1
        each = m.decode(code[:1].expand(6, -1), jt[:1].expand(6, -1), jn)
    torch.testing.assert_close(one, each, rtol=0, atol=1e-6)
    assert not torch.allclose(one[0], one[1])  # the candidates really differ


def test_fast_decoder_matches_the_transposed_convolution_modules():
    torch.manual_seed(0)
    m = ForwardModel().eval()
    with torch.no_grad():
        for p in m.parameters():
            p.normal_(0, 0.3)  # large enough that every layer matters
    img, jt, jn = batch(3)
    with torch.inference_mode():
        code = m.encode(img)
        fast = m.decode(code, jt, jn)
        ref = m.decode(code, jt, jn, reference=True)
    torch.testing.assert_close(fast, ref, rtol=0, atol=1e-5)
    assert float((ref - ref.mean()).abs().max()) > 0.1


def test_gradients_reach_the_joints():
    """The gradient planners (section I) differentiate the prediction w.r.t. J_t+1."""
    torch.manual_seed(0)
    m = ForwardModel().eval()
    img, jt, jn = batch(2)
    jn = jn.clone().requires_grad_(True)
    m(img, jt, jn).square().mean().backward()
    assert jn.grad is not None and float(jn.grad.abs().sum()) > 0


def test_layer_summary_describes_the_real_model():
    m = ForwardModel()
    rows = layer_table(m)
    assert sum(r["params"] for r in rows) == sum(p.numel() for p in m.parameters())
    assert rows[-1]["output_shape"] == (1, H, W)
    decoder_macs = sum(r["macs"] for r in rows if r["part"] in ("fc", "decoder"))
    assert decoder_macs < 1_000_000  # the planners' inner loop stays small
    text = layer_summary(m)
    assert "ConvTranspose2d" in text and "Conv2d" in text and "total" in text


def test_time_decoder_measures_the_planners_call():
    """The figure itself is printed by `cablerepro bench model` (a speed target is no test)."""
    m = ForwardModel().eval()
    t = time_decoder(m, batch=200, repeats=5)
    assert 0 < t < 10 and torch.get_num_threads() >= 1


# --- bad input -------------------------------------------------------------------------
@pytest.mark.parametrize("bad, match", [
    (torch.zeros(2, 42, 64), "shape"),
    (torch.zeros(2, 1, 64, 42), "shape"),
    (torch.zeros(2, 1, 42, 64, dtype=torch.float64), "float32"),
    (torch.full((2, 1, 42, 64), 255.0), r"\[0, 1\]"),
    (torch.full((2, 1, 42, 64), float("nan")), "NaN"),
    (np.zeros((2, 1, 42, 64), np.float32), "torch.Tensor"),
])
def test_bad_images_raise(bad, match):
    m = ForwardModel()
    with pytest.raises(ModelInputError, match=match):
        m.encode(bad)


def test_bad_joints_raise():
    m = ForwardModel()
    img, jt, jn = batch(2)
    code = m.encode(img)
    nan = jn.clone()
    nan[1, 2] = float("nan")
    with pytest.raises(ModelInputError, match="joints_next contains NaN"):
        m.decode(code, jt, nan)
    with pytest.raises(ModelInputError, match=r"joints_t must have shape \(B, 3\)"):
        m.decode(code, jt[:, :2], jn)
    with pytest.raises(ModelInputError, match="float32"):
        m.decode(code, jt.double(), jn)
    with pytest.raises(ModelInputError, match="batch"):
        m.decode(code, jt, torch.rand(3, 3))
    with pytest.raises(ModelInputError, match="code"):
        m.decode(code[:, :10], jt, jn)


def test_predict_helper_and_its_checks():
    """`optimisers.predict`, the one prediction helper (pages and planners): one target or a
    batch; J_t+1 may leave the range of motion (MOBBO's samples are fed unclipped)."""
    from cablerepro.optimisers import PlanInputError, predict

    torch.manual_seed(0)
    m = ForwardModel().eval()
    img = np.zeros((H, W), np.float32)
    out = predict(m, img, [0, 10, -20], [30, 0, 5])
    assert out.shape == (H, W) and out.dtype == np.float32
    with torch.inference_mode():
        ref = m(torch.from_numpy(img)[None, None],
                torch.tensor(kinematics.normalise([0, 10, -20]), dtype=torch.float32)[None],
                torch.tensor(kinematics.normalise([30, 0, 5]), dtype=torch.float32)[None])
    np.testing.assert_allclose(out, ref[0, 0].numpy(), atol=1e-6)
    batch = predict(m, img, [0, 10, -20], [[30, 0, 5], [0, 120, 0]])
    assert batch.shape == (2, H, W)
    np.testing.assert_allclose(batch[0], out, atol=1e-6)
    with pytest.raises(PlanInputError, match="shape"):
        predict(m, np.zeros((64, 42), np.float32), [0, 0, 0], [0, 0, 0])
    with pytest.raises(PlanInputError, match="dtype uint8"):
        predict(m, np.zeros((H, W), np.uint8), [0, 0, 0], [0, 0, 0])
    with pytest.raises(PlanInputError, match="joints_t.*not finite"):
        predict(m, img, [0, float("nan"), 0], [0, 0, 0])
    with pytest.raises(PlanInputError, match="joints_next"):
        predict(m, img, [0, 0, 0], [0, float("nan"), 0])


def test_bad_training_pairs_raise(data):
    tr, _ = data
    cfg = ModelConfig()
    with pytest.raises(ValueError, match=r"normalised joints must lie in \[0, 1\]"):
        check_pairs(Pairs(tr.image_t, tr.joints_t * 180 - 90, tr.joints_next, tr.image_next), cfg)
    with pytest.raises(ValueError, match="float32"):
        check_pairs(Pairs(tr.image_t.astype(np.float64), tr.joints_t, tr.joints_next,
                          tr.image_next), cfg)
    with pytest.raises(ValueError, match="shape"):
        check_pairs(Pairs(tr.image_t[:, :40], tr.joints_t, tr.joints_next, tr.image_next), cfg)


# --- training ----------------------------------------------------------------------------
def test_training_reduces_validation_loss_and_keeps_the_best(data):
    tr, va = data
    scale = PAPER.replace(epochs=10, batch_size=32, lr=3e-3, patience=10)
    model, rec = fit(tr, va, scale, device="cpu", progress=False, seed=0)
    h = rec["history"]
    assert len(h) == 10 and rec["stopped"] == "max_epochs"
    assert rec["best_val_loss"] < 0.9 * h[0]["val_loss"], h
    # the floor to beat: always predicting the training set's mean image
    baseline = float(((va.image_next - tr.image_next.mean(0)) ** 2).mean())
    assert rec["best_val_loss"] < 0.9 * baseline, (rec["best_val_loss"], baseline)
    best = min(e["val_loss"] for e in h)
    assert rec["best_val_loss"] == best
    assert h[rec["best_epoch"] - 1]["val_loss"] == best
    assert all(e["train_loss"] > 0 and e["seconds"] > 0 for e in h)


def test_early_stopping_on_a_plateau_restores_the_best_weights(data):
    from cablerepro.train import evaluate, tensors

    tr, va = data
    scale = PAPER.replace(epochs=30, batch_size=64, patience=2, lr=1e-5)  # barely moves
    model, rec = fit(tr, va, scale, device="cpu", progress=False, seed=0)
    h = rec["history"]
    assert rec["stopped"] == "plateau" and len(h) == rec["best_epoch"] + 2 < 30
    assert h[-1]["val_loss"] != h[rec["best_epoch"] - 1]["val_loss"]
    # the model returned is the best epoch's, not the last one's (compared by distance: the
    # sums are summed in another order under another thread count)
    again = evaluate(model, tensors(va, torch.device("cpu")))
    assert abs(again - rec["best_val_loss"]) < abs(again - h[-1]["val_loss"])


def test_training_is_deterministic_for_a_seed(data):
    tr, va = data
    small = split(Pairs(*(getattr(tr, k)[:256] for k in Pairs.__dataclass_fields__)), 64)
    scale = PAPER.replace(epochs=2, batch_size=64)
    runs = [fit(*small, scale, device="cpu", progress=False, seed=7, threads=2)
            for _ in range(2)]
    assert [e["val_loss"] for e in runs[0][1]["history"]] == \
        [e["val_loss"] for e in runs[1][1]["history"]]
    for a, b in zip(runs[0][0].parameters(), runs[1][0].parameters(), strict=True):
        assert torch.equal(a, b)


# --- checkpoints ---------------------------------------------------------------------
def test_checkpoint_round_trip_gives_identical_outputs(trained, data):
    model, meta = load_checkpoint(trained, expect_model_config=ModelConfig(),
                                  expect_data_key=pairs_key(*data))
    assert meta["model_config"] == ModelConfig()
    assert meta["scale"] == json.loads(json.dumps(TINY.to_dict()))
    assert meta["torch_version"] == torch.__version__
    assert len(meta["history"]) == 3 and meta["extra"]["stopped"] == "max_epochs"
    assert {"epoch", "train_loss", "val_loss"} <= set(meta["history"][0])
    again, _ = load_checkpoint(trained)
    img, jt, jn = batch(4)
    with torch.inference_mode():
        assert torch.equal(model(img, jt, jn), again(img, jt, jn))
    # and the weights saved are the best epoch's: its validation loss is reproduced
    va = data[1]
    from cablerepro.train import evaluate, tensors
    val = evaluate(model, tensors(va, torch.device("cpu")))
    assert val == pytest.approx(meta["extra"]["best_val_loss"], rel=1e-5)


def test_save_is_atomic_and_overwrites(tmp_path):
    m = ForwardModel()
    p = save_checkpoint(m, tmp_path / "sub" / "m.pt")
    save_checkpoint(m, p)
    assert [f.name for f in p.parent.iterdir()] == ["m.pt"]


def test_missing_checkpoint(tmp_path):
    with pytest.raises(CheckpointNotFoundError, match="no forward-model checkpoint.*train"):
        load_checkpoint(tmp_path / "nope.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "nope.pt")


def test_corrupt_checkpoint(trained, tmp_path):
    raw = trained.read_bytes()
    bad = tmp_path / "truncated.pt"
    bad.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(bad)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(junk)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a forward-model checkpoint"):
        load_checkpoint(other)


class Boom:
    """An object whose unpickling would run code."""

    def __reduce__(self):
        return (print, ("unpickled!",))


def test_loading_never_unpickles_objects(trained, tmp_path, capsys):
    blob = torch.load(trained, weights_only=True)
    blob["extra"] = Boom()
    evil = tmp_path / "evil.pt"
    torch.save(blob, evil)
    with pytest.raises(CheckpointError, match="refusing to unpickle"):
        load_checkpoint(evil)
    assert "unpickled!" not in capsys.readouterr().out
    # a plain pickle is refused as well
    plain = tmp_path / "plain.pt"
    buf = io.BytesIO()
    pickle.dump({"format": "cablerepro.forward_model/1", "x": Boom()}, buf, protocol=2)
    plain.write_bytes(buf.getvalue())
    with pytest.raises(CheckpointError):
        load_checkpoint(plain)
    assert "unpickled!" not in capsys.readouterr().out


def test_mismatched_checkpoint_names_the_difference(trained):
    with pytest.raises(CheckpointError, match=r"code_size: checkpoint 128 != expected 64"):
        load_checkpoint(trained, expect_model_config=ModelConfig(code_size=64))
    with pytest.raises(CheckpointError, match="trained on other data"):
        load_checkpoint(trained, expect_data_key="0123456789abcdef")


def test_weights_that_do_not_fit_their_configuration(trained, tmp_path):
    blob = torch.load(trained, weights_only=True)
    blob["model_config"] = blob["model_config"].replace('"hidden_size": 256',
                                                        '"hidden_size": 128')
    bad = tmp_path / "mixed.pt"
    torch.save(blob, bad)
    with pytest.raises(CheckpointError, match="do not fit"):
        load_checkpoint(bad)


def test_the_scale_chooses_the_architecture():
    assert default_config(KIN) == KinConfig() and default_config(PAPER) == ModelConfig()
    assert default_config(KIN, KinConfig(features=16)) == KinConfig(features=16)
    with pytest.raises(ValueError, match="takes a KinConfig"):
        default_config(KIN, ModelConfig())
    with pytest.raises(ValueError, match="unknown forward-model architecture"):
        default_config(KIN.replace(model_arch="transformer"))
    assert default_config(KIN.replace(model_arch="unet")) == UNetConfig()


def test_synthetic_data_is_not_trivial(data):
    tr, _ = data
    assert 0.01 < tr.image_next.mean() < 0.3
    tr, va = data
    key = pairs_key(tr, va)
    assert len(key) == 16
    copy = SimpleNamespace(**{k: np.array(getattr(tr, k), copy=True) for k in
                              ("image_t", "joints_t", "joints_next", "image_next")})
    assert pairs_key(copy, va) == key  # the key is of the content, not of the objects
    copy.image_next[0, 0, 0] = 1 - copy.image_next[0, 0, 0]
    assert pairs_key(copy, va) != key  # one pixel changes it
    assert pairs_key(va, tr) != key  # and which part is training data


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error without CUDA")
def test_asking_for_cuda_without_it_is_a_clear_error(data):
    with pytest.raises(RuntimeError, match="no CUDA device"):
        fit(*data, TINY, device="cuda", progress=False)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_training_and_loading_on_cuda(data, tmp_path):
    tr, va = data
    path = train_on_pairs(tr, va, TINY.replace(epochs=1), tmp_path / "m.pt", device="cuda",
                          progress=False)
    model, meta = load_checkpoint(path, device="cuda")
    assert meta["extra"]["device"].startswith("cuda")
    img, jt, jn = (t.cuda() for t in batch(2))
    with torch.inference_mode():
        assert model(img, jt, jn).device.type == "cuda"


# --- the kinematic architecture ("kin") --------------------------------------------------
def perturbed(model: torch.nn.Module) -> torch.nn.Module:
    """`model` in eval mode with weights large enough that every layer matters (drawn from
    torch's global generator, which the caller seeds)."""
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.2 * torch.randn_like(p))
    return model.eval()


def kin_model(seed: int = 0, **cfg) -> KinematicForwardModel:
    torch.manual_seed(seed)
    return perturbed(KinematicForwardModel(KinConfig(**cfg)))


def test_kin_shapes_range_and_code():
    m = kin_model()
    img, jt, jn = batch(5)
    with torch.inference_mode():
        feat, skip = m.encode(img)
        out = m(img, jt, jn)
    assert feat.shape == (5, 21 * 32, KinConfig().features) and skip.shape == (5, 1, H, W)
    assert out.shape == (5, 1, H, W) and out.dtype == torch.float32
    assert float(out.min()) >= 0 and float(out.max()) <= 1
    assert m.decode_broadcasts and m.arch == "kin" and is_forward_model(m)


def test_kin_gradients_reach_the_joints_through_the_drawn_arm():
    img, jt, jn = batch(3)
    for m in (kin_model(), kin_model(draw_arm=False)):
        j = jn.clone().requires_grad_(True)
        code = m.encode(img[:1])
        m.decode(code, jt[:1], j).square().mean().backward()
        assert j.grad is not None and float(j.grad.abs().sum()) > 0
    # the maps alone carry a gradient: zero the FiLM MLP's output layer
    m = kin_model()
    with torch.no_grad():
        m.film[-1].weight.zero_()
        m.film[-1].bias.zero_()
    j = jn.clone().requires_grad_(True)
    m.decode(m.encode(img[:1]), jt[:1], j).square().mean().backward()
    assert float(j.grad.abs().sum()) > 0


def test_forward_kinematics_in_torch_matches_kinematics():
    rng = np.random.default_rng(0)
    deg = np.stack([kinematics.random_target(rng) for _ in range(20)])
    cols, rows = joints_to_cells(torch.tensor(kinematics.normalise(deg), dtype=torch.float32))
    mm = kinematics.joint_positions(deg)
    px = imaging.mm_to_px(mm) / imaging.CAMERA_PX_PER_CELL  # camera px -> grid cells
    np.testing.assert_allclose(cols.numpy(), px[..., 0], atol=1e-3)
    np.testing.assert_allclose(rows.numpy(), px[..., 1], atol=1e-3)


def test_kinematic_maps_draw_the_end_effector_where_it_is():
    m = KinematicForwardModel()
    deg = np.array([[20.0, -30.0, 40.0], [-60.0, 10.0, 0.0]])
    j = torch.tensor(kinematics.normalise(deg), dtype=torch.float32)
    maps = kinematic_maps(j[:1], j, m.px, m.py, 1.5, 4)  # J_t batch 1 against 2 candidates
    assert maps.shape == (2, 21 * 32, N_KIN_MAPS) and torch.isfinite(maps).all()
    cols, rows = joints_to_cells(j)
    for b in range(2):
        k = int(maps[b, :, 3].argmax())  # channel 3: the end-effector at J_t+1
        assert abs(float(m.px[k] - cols[b, 3])) <= 1.01 and abs(float(m.py[k] - rows[b, 3])) <= 1.01
        k = int(maps[b, :, 5].argmax())  # channel 5: the end-effector at J_t (J_t is deg[0])
        assert abs(float(m.px[k] - cols[0, 3])) <= 1.01 and abs(float(m.py[k] - rows[0, 3])) <= 1.01
    assert torch.allclose(maps[0, :, 3], maps[0, :, 5])  # J_t = J_t+1 for the first candidate


def test_kin_bad_inputs_raise():
    m = kin_model()
    img, jt, jn = batch(2)
    code = m.encode(img)
    with pytest.raises(ModelInputError, match="shape"):
        m.encode(torch.zeros(2, 1, 64, 42))
    with pytest.raises(ModelInputError, match="code must be"):
        m.decode(code[0], jt, jn)
    with pytest.raises(ModelInputError, match="code must be"):
        m.decode((code[0][:, :10], code[1]), jt, jn)
    nan = jn.clone()
    nan[0, 1] = float("nan")
    with pytest.raises(ModelInputError, match="joints_next contains NaN"):
        m.decode(code, jt, nan)
    with pytest.raises(ModelInputError, match="batch"):
        m.decode(code, jt, torch.rand(3, 3))
    with pytest.raises(ValueError, match="head_blocks"):
        KinConfig(head_blocks=-1)
    with pytest.raises(ValueError, match="draw_arm"):
        KinConfig(draw_arm="yes")
    with pytest.raises(ValueError, match="unknown forward-model architecture"):
        build_model("transformer")
    with pytest.raises(ValueError, match="takes a KinConfig"):
        build_model("kin", ModelConfig())


def test_kin_checkpoint_round_trip_and_old_paper_checkpoints(tmp_path):
    m = kin_model(head_blocks=1, features=16)
    p = save_checkpoint(m, tmp_path / "kin.pt", scale=QUICK.to_dict())
    again, meta = load_checkpoint(p, expect_model_config=KinConfig(head_blocks=1, features=16))
    assert isinstance(again, KinematicForwardModel) and meta["arch"] == "kin"
    img, jt, jn = batch(4)
    with torch.inference_mode():
        assert torch.equal(m(img, jt, jn), again(img, jt, jn))
    with pytest.raises(CheckpointError, match="holds a 'kin' model"):
        load_checkpoint(p, expect_model_config=ModelConfig())
    with pytest.raises(CheckpointError, match="features: checkpoint 16 != expected 32"):
        load_checkpoint(p, expect_model_config=KinConfig(head_blocks=1))
    # a checkpoint written before the architecture was recorded is the paper's
    old = save_checkpoint(ForwardModel(), tmp_path / "old.pt")
    blob = torch.load(old, weights_only=True)
    del blob["arch"]
    torch.save(blob, old)
    net, meta = load_checkpoint(old)
    assert isinstance(net, ForwardModel) and meta["arch"] == "paper"


def test_kin_time_decoder_runs():
    assert time_decoder(kin_model(), batch=50, repeats=3) > 0


# --- the U-Net architecture ("unet") ----------------------------------------------------
def unet_model(seed: int = 0, **cfg) -> UNetForwardModel:
    torch.manual_seed(seed)
    return perturbed(UNetForwardModel(UNetConfig(**{"channels": (4, 8, 8), **cfg})))


def frame_model(seed: int = 0, **cfg) -> FrameForwardModel:
    torch.manual_seed(seed)
    small = {"enc_channels": (4, 8, 8), "features": 4, "global_features": 4, "window": 8,
             "width": 8}
    return perturbed(FrameForwardModel(FrameConfig(**{**small, **cfg})))


def test_unet_shapes_range_and_code():
    m = unet_model()
    img, jt, jn = batch(5)
    with torch.inference_mode():
        code = m.encode(img)
        out = m(img, jt, jn)
    assert code.shape == (5, 4, H, W)
    assert out.shape == (5, 1, H, W) and out.dtype == torch.float32
    assert float(out.min()) >= 0 and float(out.max()) <= 1
    assert m.decode_broadcasts and m.arch == "unet" and is_forward_model(m)
    assert isinstance(build_model("unet"), UNetForwardModel)


@pytest.mark.parametrize("n", [6, 60])  # 60 > DECODE_CHUNK: the chunked path
@pytest.mark.parametrize("make", [kin_model, unet_model, lambda: frame_model()],
                         ids=["kin", "unet", "frame"])
def test_broadcast_equals_explicit_batch(make, n):
    m = make()
    img, jt, jn = batch(n)

    def expand(c):  # the code of one I_t repeated for n candidates
        return tuple(expand(x) for x in c) if isinstance(c, tuple) else c.expand(n, *c.shape[1:])

    with torch.inference_mode():
        code = m.encode(img[:1])
        one = m.decode(code, jt[:1], jn)  # one code and J_t, n candidates J_t+1
        each = m.decode(expand(code), jt[:1].expand(n, -1), jn)
        full = m(img[:1].expand(n, -1, -1, -1), jt[:1].expand(n, -1), jn)
    torch.testing.assert_close(one, each, rtol=0, atol=1e-5)
    torch.testing.assert_close(one, full, rtol=0, atol=1e-5)
    assert not torch.allclose(one[0], one[1])  # the candidates really differ
    with torch.inference_mode():  # a per-candidate J_t against one code (chunked as well)
        per = m.decode(code, jt, jn)
        ref = torch.cat([m.decode(code, jt[i:i + 1], jn[i:i + 1]) for i in range(n)])
    torch.testing.assert_close(per, ref, rtol=0, atol=1e-5)


def test_unet_output_depends_on_every_input_and_gradients_reach_the_joints():
    m = unet_model()
    img, jt, jn = batch(3)
    with torch.inference_mode():
        base = m(img, jt, jn)
        assert not torch.allclose(base, m(img.flip(-1), jt, jn))
        assert not torch.allclose(base, m(img, jt.flip(0), jn))
    j = jn.clone().requires_grad_(True)
    m.decode(m.encode(img[:1]), jt[:1], j).square().mean().backward()
    assert j.grad is not None and float(j.grad.abs().sum()) > 0


def test_unet_bad_inputs_and_checkpoint(tmp_path):
    m = unet_model()
    img, jt, jn = batch(2)
    code = m.encode(img)
    with pytest.raises(ModelInputError, match="code must be"):
        m.decode(code[:, :2], jt, jn)
    with pytest.raises(ModelInputError, match="batch"):
        m.decode(code, jt, torch.rand(3, 3))
    with pytest.raises(ValueError, match="channels"):
        UNetConfig(channels=(4, 8))
    p = save_checkpoint(m, tmp_path / "unet.pt", scale=QUICK.to_dict())
    again, meta = load_checkpoint(p, expect_model_config=UNetConfig(channels=(4, 8, 8)))
    assert isinstance(again, UNetForwardModel) and meta["arch"] == "unet"
    with torch.inference_mode():
        assert torch.equal(m(img, jt, jn), again(img, jt, jn))
    with pytest.raises(CheckpointError, match="holds a 'unet' model"):
        load_checkpoint(p, expect_model_config=KinConfig())


# --- block artefacts ---------------------------------------------------------------------
def test_block_artefact_ratio_on_constructed_images():
    rng = np.random.default_rng(0)
    smooth = cv2.GaussianBlur(rng.random((42, 64)).astype(np.float32), (0, 0), 3)[None]
    blocky = np.kron(rng.random((6, 8)), np.ones((7, 8)))[None]
    assert 0.8 < block_artefact_ratio(smooth, (7, 8)) < 1.25
    assert block_artefact_ratio(blocky, (7, 8)) == float("inf")
    assert block_artefact_ratio(blocky + 0.05 * smooth, (7, 8)) > 3
    with pytest.raises(ValueError, match="shape"):
        block_artefact_ratio(np.zeros((42, 64)), (7, 8))


def test_the_kin_model_has_no_block_artefacts_and_the_paper_model_does(data):
    """Trained briefly on the synthetic cable pairs; predictions on the validation set.
    The paper model's 7 x 8 patches show as jumps across their boundaries; the kin
    model's output changes as much across those boundaries (and across its own 2 x 2
    sub-pixels) as inside them."""
    tr, va = data
    kin, _ = fit(tr, va, QUICK.replace(model_arch="kin", batch_size=64).with_recipe("kin", epochs=4),
                 device="cpu", progress=False, seed=0)
    paper, _ = fit(tr, va, PAPER.replace(epochs=4, batch_size=64, patience=4), device="cpu",
                   progress=False, seed=0)
    img, jt, jn = (torch.from_numpy(a) for a in (va.image_t[:, None], va.joints_t, va.joints_next))
    with torch.inference_mode():
        pk, pp = kin(img, jt, jn).numpy(), paper(img, jt, jn).numpy()
    paper_ratio, kin_ratio = block_artefact_ratio(pp, (7, 8)), block_artefact_ratio(pk, (7, 8))
    assert paper_ratio > 1.5
    # after 4 epochs the kin model's 2 x 2 sub-pixels (every 8th column boundary is one of
    # theirs) still show a little; the trained full-scale model measures 1.2 (paper: 2.8)
    assert kin_ratio < 1.6 and kin_ratio < paper_ratio


# --- the gripper-frame architecture ("frame") ---------------------------------------------
def test_frame_shapes_range_code_and_nothing_beyond_the_cable():
    m = frame_model()
    img, jt, jn = batch(5)
    with torch.inference_mode():
        feat, g = m.encode(img)
        out = m(img, jt, jn)
    assert feat.shape == (5, 4, H, W) and g.shape == (5, 4)
    assert out.shape == (5, 1, H, W) and out.dtype == torch.float32
    assert float(out.min()) >= 0 and float(out.max()) <= 1 and float(out.max()) > 0.1
    assert m.decode_broadcasts and m.arch == "frame" and is_forward_model(m)
    assert isinstance(build_model("frame"), FrameForwardModel)
    # the cable hangs from the end-effector at J_t+1: nothing beyond the window's corners
    # (and the half sub-pixel that bilinear sampling reaches past its edge)
    cfg = m.config
    ee, _ = end_effector_frame(jn)
    ys, xs = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
    dist = torch.hypot(xs - ee[:, 0, None, None], ys - ee[:, 1, None, None])
    far = dist > cfg.radius * 2 ** 0.5 + cfg.radius / cfg.window
    assert far.any() and float(out[:, 0][far].abs().max()) == 0.0
    assert FrameConfig().radius > CABLE_CELLS  # the window holds the whole cable


def test_end_effector_frame_follows_the_kinematics():
    deg = np.array([[0.0, 0.0, 0.0], [30.0, -45.0, 60.0], [-80.0, 20.0, -10.0]])
    pos, axis = end_effector_frame(torch.tensor(kinematics.normalise(deg), dtype=torch.float64))
    mm = kinematics.joint_positions(deg)
    scale = W / kinematics.WORKSPACE_MM[0]
    want = np.stack([mm[:, 3, 0], kinematics.WORKSPACE_MM[1] - mm[:, 3, 1]], -1) * scale
    np.testing.assert_allclose(pos.numpy(), want, atol=1e-9)
    link = mm[:, 3] - mm[:, 2]
    link = np.stack([link[:, 0], -link[:, 1]], -1)  # rows grow downwards
    np.testing.assert_allclose(axis.numpy(), link / np.linalg.norm(link, axis=1, keepdims=True),
                               atol=1e-9)


def _passing_model(sample: int) -> FrameForwardModel:
    """A frame model whose features are I_t itself and whose head passes the window's
    `sample`-th sampling of it (0: where the window lies at t+1, 1: where it lay at J_t)
    through a steep sigmoid: its output is I_t as that sampling sees it."""
    m = FrameForwardModel(FrameConfig(enc_channels=(1, 1, 1), features=1, global_features=1,
                                      width=1, head_blocks=0))
    with torch.no_grad():
        for p in m.parameters():
            p.zero_()
        m.enc1.weight[0, 0, 1, 1] = 1.0  # e1 = I_t
        m.merge.weight[0, 0] = 1.0  # features = e1
        m.inp.weight[0, sample] = 1.0
        m.out.weight.fill_(20.0)
        m.out.bias.fill_(-10.0)
    return m.eval()


def test_frame_samples_carry_the_cable_with_the_gripper_and_leave_it_in_place():
    """A turn of the base joint alone moves the whole arm rigidly about the base: the
    sampling at J_t carries a cable held near the gripper through the same turn (its
    centroid keeps its distance from the base and turns by the joint's angle), and the
    sampling at J_t+1 sees the cable where it lay."""
    j0 = np.array([[10.0, 30.0, -20.0]])
    turn = 60.0
    jt = torch.tensor(kinematics.normalise(j0), dtype=torch.float32)
    jn = torch.tensor(kinematics.normalise(j0 + [turn, 0.0, 0.0]), dtype=torch.float32)
    (ex, ey), (ax, ay) = (t[0].numpy() for t in end_effector_frame(jt))
    img, core = torch.zeros(1, 1, H, W), torch.zeros(H, W, dtype=torch.bool)
    for k in range(2, 16):  # a straight cable, 3 cells wide, leaving the gripper along its link
        for side in (-1, 0, 1):
            row, col = int(ey + k * ay + side * ax), int(ex + k * ax - side * ay)
            img[0, 0, row, col] = 1.0
            core[row, col] |= side == 0
    x, y = joints_to_cells(jt)
    base = np.array([float(x[0, 0]), float(y[0, 0])])

    def centroid(a):
        a = a[0, 0].numpy()
        rows, cols = np.nonzero(a > 0.5)
        return np.array([cols.mean() + 0.5, rows.mean() + 0.5])

    with torch.inference_mode():
        carried = _passing_model(1)(img, jt, jn)
        stayed = _passing_model(0)(img, jt, jn)
    before, after = centroid(img) - base, centroid(carried) - base
    assert abs(np.hypot(*after) - np.hypot(*before)) < 0.7
    angle = np.degrees(np.arctan2(after[1], after[0]) - np.arctan2(before[1], before[0]))
    assert abs(abs(angle) - turn) < 2.0
    # the sampling at J_t+1 keeps I_t's cells as they are, inside the new window only
    (nx, ny), (bx, by) = (t[0].numpy() for t in end_effector_frame(jn))
    rows, cols = np.nonzero(core.numpy())
    du, dv = cols + 0.5 - nx, rows + 0.5 - ny
    u, v = du * bx + dv * by, -du * by + dv * bx
    r = FrameConfig().radius
    inside = (np.abs(u) < r - 1) & (np.abs(v) < r - 1)
    outside = (np.abs(u) > r + 1) | (np.abs(v) > r + 1)
    assert inside.any() and outside.any()  # the turn takes part of the cable out of view
    seen = stayed[0, 0].numpy() > 0.5
    assert seen[rows[inside], cols[inside]].all() and not seen[rows[outside], cols[outside]].any()
    band = cv2.dilate(img[0, 0].numpy(), np.ones((3, 3), np.uint8)) > 0
    assert not (seen & ~band).any()


def test_frame_gradients_reach_the_joints_and_bad_inputs_raise(tmp_path):
    m = frame_model()
    img, jt, jn = batch(3)
    j = jn.clone().requires_grad_(True)
    m.decode(m.encode(img[:1]), jt[:1], j).square().mean().backward()
    assert j.grad is not None and float(j.grad.abs().sum()) > 0
    feat, g = m.encode(img)
    with pytest.raises(ModelInputError, match="code must be"):
        m.decode((feat[:, :2], g), jt, jn)
    with pytest.raises(ModelInputError, match="code must be"):
        m.decode(feat, jt, jn)
    with pytest.raises(ModelInputError, match="batch"):
        m.decode((feat, g), jt, torch.rand(2, 3))
    with pytest.raises(ValueError, match="radius"):
        FrameConfig(radius=0.0)
    with pytest.raises(ValueError, match="window"):
        FrameConfig(window=0)
    cfg = m.config
    p = save_checkpoint(m, tmp_path / "frame.pt", scale=QUICK.to_dict())
    again, meta = load_checkpoint(p, expect_model_config=cfg)
    assert isinstance(again, FrameForwardModel) and meta["arch"] == "frame"
    with torch.inference_mode():
        assert torch.equal(m(img, jt, jn), again(img, jt, jn))
