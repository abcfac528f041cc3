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
from cablerepro.model import (
    CheckpointError,
    CheckpointNotFoundError,
    ForwardModel,
    ModelConfig,
    ModelInputError,
    layer_summary,
    layer_table,
    load_checkpoint,
    predict,
    save_checkpoint,
    time_decoder,
)
from cablerepro.train import (
    check_pairs,
    default_model_path,
    fit,
    model_key,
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


TINY = QUICK.replace(epochs=3, batch_size=64, patience=2)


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


def test_decoder_is_fast_enough_for_mobbo():
    """m = 200 samples per trial (eq. 3); the model's share of a 1000-trial MOBBO run must
    stay under half of Optuna's ~6.8 s.  Loose bound here: the test machine is shared."""
    m = ForwardModel().eval()
    assert time_decoder(m, batch=200, repeats=30) < 0.010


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
    with pytest.raises(ModelInputError, match="shape"):
        predict(m, np.zeros((64, 42), np.float32), [0, 0, 0], [0, 0, 0])
    with pytest.raises(ModelInputError, match="dtype uint8"):
        predict(m, np.zeros((H, W), np.uint8), [0, 0, 0], [0, 0, 0])
    with pytest.raises(kinematics.JointTargetError, match="not finite"):
        predict(m, img, [0, float("nan"), 0], [0, 0, 0])
    with pytest.raises(kinematics.JointTargetError, match="range of motion"):
        predict(m, img, [0, 0, 0], [0, 120, 0])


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
    scale = QUICK.replace(epochs=10, batch_size=32, lr=3e-3, patience=10)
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
    from cablerepro.train import _tensors, evaluate

    tr, va = data
    scale = QUICK.replace(epochs=30, batch_size=64, patience=2, lr=1e-5)  # barely moves
    model, rec = fit(tr, va, scale, device="cpu", progress=False, seed=0)
    h = rec["history"]
    assert rec["stopped"] == "plateau" and len(h) == rec["best_epoch"] + 2 < 30
    assert h[-1]["val_loss"] != h[rec["best_epoch"] - 1]["val_loss"]
    # the model returned is the best epoch's, not the last one's
    assert evaluate(model, _tensors(va, torch.device("cpu"))) == rec["best_val_loss"]


def test_training_is_deterministic_for_a_seed(data):
    tr, va = data
    small = split(Pairs(*(getattr(tr, k)[:256] for k in Pairs.__dataclass_fields__)), 64)
    scale = QUICK.replace(epochs=2, batch_size=64)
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
    from cablerepro.train import _tensors, evaluate
    val = evaluate(model, _tensors(va, torch.device("cpu")))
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


def test_default_model_path_is_keyed_by_configuration(tmp_path, monkeypatch):
    monkeypatch.setenv("CABLEREPRO_CACHE", str(tmp_path))
    a = default_model_path(QUICK, 0)
    assert a.parent == tmp_path and a.name.startswith("model-quick-") and a.suffix == ".pt"
    assert default_model_path(QUICK, 0) == a
    assert default_model_path(QUICK, 1) != a
    assert default_model_path(QUICK.replace(lr=3e-4), 0) != a
    assert default_model_path(QUICK, 0, ModelConfig(hidden_size=128)) != a
    assert model_key(QUICK.replace(n_trials=5), 0) == model_key(QUICK, 0)  # planning only


def test_cli_registers_train():
    from cablerepro.cli import build_parser

    args = build_parser().parse_args(["train", "--data", "d.npz", "--out", "m.pt",
                                      "--scale", "quick", "--device", "cpu", "--seed", "4"])
    assert (args.data, args.out, args.scale, args.device, args.seed) == \
        ("d.npz", "m.pt", "quick", "cpu", 4)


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
