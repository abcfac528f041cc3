"""Training the kinematic forward model: mirrored pairs, the schedule, the ablation table."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from cablerepro import kinematics, models, paths
from cablerepro import train as T
from cablerepro.config import FULL, QUICK
from cablerepro.models import KinConfig, KinematicForwardModel
from cablerepro.models.registry import Recipe, clipped_step, lr_factor, recipe_key_values
from cablerepro.rigfactory import make_rig
from cablerepro.studies import ablation as A

KIN_QUICK = QUICK.replace(model_arch="kin")

MOVES = ([30.0, -20.0, 40.0], [-50.0, 35.0, 10.0], [10.0, 60.0, -45.0])


def _run(moves) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    rig = make_rig("sim:zero", seed=0)
    rig._lay_straight(np.zeros(3))  # a symmetric start: the cable straight out of the arm
    images, joints, cables = [], [], []
    for j in moves:
        obs = rig.move(np.asarray(j))
        images.append(obs.image.copy())
        joints.append(obs.joints.copy())
        cables.append(rig.cable_points())
    return images, joints, cables


@pytest.fixture(scope="module")
def runs():
    return _run(MOVES), _run([[-v for v in j] for j in MOVES]), _run([MOVES[0], MOVES[2], MOVES[1]])


def test_kinematics_is_mirror_symmetric_about_the_base_axis():
    rng = np.random.default_rng(0)
    for _ in range(20):
        j = kinematics.random_target(rng)
        p, q = kinematics.joint_positions(j), kinematics.joint_positions(-j)
        np.testing.assert_allclose(q[:, 0], kinematics.WORKSPACE_MM[0] - p[:, 0], atol=1e-9)
        np.testing.assert_allclose(q[:, 1], p[:, 1], atol=1e-9)


def test_the_simulator_is_mirror_symmetric(runs):
    """Negated joint commands from a mirrored state give the mirrored cable and image, so a
    mirrored training pair (`models.averages.mirror_batch`, which training uses) is one the
    rig could produce."""
    (img_a, j_a, cab_a), (img_b, j_b, cab_b), (img_c, _, _) = runs
    for a, b in zip(cab_a, cab_b, strict=True):
        mirrored = np.stack([kinematics.WORKSPACE_MM[0] - a[:, 0], a[:, 1]], axis=1)
        assert np.abs(mirrored - b).max() < 3.0  # mm, of a 250 mm cable
    for a, b in zip(j_a, j_b, strict=True):
        np.testing.assert_allclose(a, -b, atol=0.5)
    for a, b in zip(img_a, img_b, strict=True):
        flipped = a[:, ::-1]
        assert np.mean(flipped != b) < 0.004  # a few cells on the cable's edge at most
        assert a.sum() > 10
    # and the comparison can fail: another motion's outcome is not the mirror image
    assert np.mean(img_a[-1][:, ::-1] != img_c[-1]) > 0.01
    # mirror_batch maps the rig's pair onto the mirrored rig's pair
    f = lambda x: torch.as_tensor(np.ascontiguousarray(x), dtype=torch.float32)[None]  # noqa: E731
    jt, jn = (f(kinematics.normalise(j)) for j in (j_a[0], j_a[1]))
    it, inext = f(img_a[0])[None], f(img_a[1])[None]
    mt, mjt, mjn, mn = T.mirror_batch(it, jt, jn, inext)
    assert float((mt[0, 0] != f(img_b[0])[0]).float().mean()) < 0.004
    assert float((mn[0, 0] != f(img_b[1])[0]).float().mean()) < 0.004
    torch.testing.assert_close(mjt, f(kinematics.normalise(j_b[0])), atol=0.003, rtol=0)
    torch.testing.assert_close(mjn, f(kinematics.normalise(j_b[1])), atol=0.003, rtol=0)


def test_lr_schedule():
    assert lr_factor("constant", 57, 100, 10) == 1.0
    warm = [lr_factor("cosine", s, 100, 10) for s in range(10)]
    assert warm[0] == pytest.approx(0.1) and warm[-1] == pytest.approx(1.0)
    assert np.all(np.diff(warm) > 0)
    decay = [lr_factor("cosine", s, 100, 10) for s in range(10, 100)]
    assert decay[0] == pytest.approx(1.0) and decay[-1] < 0.01 and np.all(np.diff(decay) < 0)


def test_clipped_step_bounds_the_gradient_norm_only_when_larger():
    def one_step(grad: list[float], clip):
        w = torch.nn.Parameter(torch.zeros(len(grad)))
        opt = torch.optim.SGD([w], lr=1.0)
        w.grad = torch.tensor(grad)
        return clipped_step(opt, clip), -w.detach()

    over, step = one_step([30.0, 40.0], 10.0)  # norm 50: scaled to 10
    assert over and torch.allclose(step, torch.tensor([6.0, 8.0]))
    over, step = one_step([3.0, 4.0], 10.0)  # norm 5: as it is
    assert not over and torch.allclose(step, torch.tensor([3.0, 4.0]))
    over, step = one_step([300.0, 400.0], None)  # no bound
    assert not over and torch.allclose(step, torch.tensor([300.0, 400.0]))
    for bad in (0, -1.0, float("inf"), float("nan"), True, "1"):
        with pytest.raises(ValueError, match="clip must be a positive number"):
            Recipe(epochs=2, lr=1e-3, clip=bad)


def test_a_clipped_recipe_records_its_share_of_clipped_steps_and_changes_the_key():
    tr, va = fake_pairs(64, 0), fake_pairs(16, 1)
    scale = KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=2)
    _, plain = T.fit(tr, va, scale, device="cpu", progress=False, seed=0)
    assert all("clipped" not in e for e in plain["history"])
    tight = scale.with_recipe("kin", clip=1e-6)  # every step's gradient is larger
    _, rec = T.fit(tr, va, tight, device="cpu", progress=False, seed=0)
    assert [e["clipped"] for e in rec["history"]] == [1.0, 1.0]
    _, rec = T.fit(tr, va, scale.with_recipe("kin", clip=1e9), device="cpu", progress=False,
                   seed=0)
    assert [e["clipped"] for e in rec["history"]] == [0.0, 0.0]
    assert rec["history"][-1]["val_loss"] == pytest.approx(plain["history"][-1]["val_loss"])
    assert "kin_clip" not in recipe_key_values(scale)
    assert recipe_key_values(tight)["kin_clip"] == 1e-6
    assert recipe_key_values(QUICK.replace(model_arch="state"))["state_clip"] == 100.0


@dataclasses.dataclass
class FakePairs:
    image_t: np.ndarray
    joints_t: np.ndarray
    joints_next: np.ndarray
    image_next: np.ndarray


def fake_pairs(n: int, seed: int) -> FakePairs:
    rng = np.random.default_rng(seed)
    img = (rng.random((n, 42, 64)) > 0.97).astype(np.float32)
    j = rng.random((n, 3)).astype(np.float32)
    nxt = np.roll(img, 1, axis=2) * (j[:, :1, None] > 0.5)
    return FakePairs(img, j, rng.random((n, 3)).astype(np.float32), nxt.astype(np.float32))


def test_kin_fit_runs_its_epochs_and_keeps_the_best():
    tr, va = fake_pairs(96, 0), fake_pairs(32, 1)
    scale = KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=3)
    model, rec = T.fit(tr, va, scale, device="cpu", progress=False, seed=0)
    assert isinstance(model, KinematicForwardModel) and rec["arch"] == "kin"
    h = rec["history"]
    assert len(h) == 3 and rec["stopped"] == "max_epochs"
    assert rec["best_val_loss"] == min(e["val_loss"] for e in h)
    assert h[-1]["train_loss"] < h[0]["train_loss"]
    with pytest.raises(ValueError, match="schedule must be one of"):
        T.fit(tr, va, scale.with_recipe("kin", schedule="step"), device="cpu", progress=False)
    with pytest.raises(ValueError, match="unknown forward-model architecture"):
        T.fit(tr, va, scale.replace(model_arch="transformer"), device="cpu", progress=False)


def test_unet_fit_runs_its_own_epochs():
    from cablerepro.models import UNetConfig, UNetForwardModel

    tr, va = fake_pairs(64, 0), fake_pairs(16, 1)
    scale = KIN_QUICK.replace(model_arch="unet", batch_size=32).with_recipe(
        "unet", epochs=2).with_recipe("kin", epochs=5)
    model, rec = T.fit(tr, va, scale, model_config=UNetConfig(channels=(4, 8, 8)), device="cpu",
                       progress=False, seed=0)
    assert isinstance(model, UNetForwardModel) and rec["arch"] == "unet"
    assert len(rec["history"]) == 2 and rec["stopped"] == "max_epochs"


def test_each_architecture_trains_at_its_own_batch(monkeypatch):
    steps = []
    real_step = torch.optim.Adam.step

    def counted(self, *a, **k):
        steps.append(1)
        return real_step(self, *a, **k)

    monkeypatch.setattr(torch.optim.Adam, "step", counted)
    tr, va = fake_pairs(64, 0), fake_pairs(16, 1)
    scale = KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1)
    T.fit(tr, va, scale, device="cpu", progress=False)
    assert len(steps) == 2  # 64 pairs at batch_size 32
    steps.clear()
    T.fit(tr, va, scale.with_recipe("kin", batch=16).with_recipe("unet", batch=64), device="cpu",
          progress=False)
    assert len(steps) == 4  # its own recipe's batch wins; another architecture's is not read
    assert models.train_batch(scale.with_recipe("kin", batch=16)) == 16
    assert models.train_batch(scale.replace(model_arch="paper").with_recipe("kin", batch=16)) == 32
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="batch must be a positive integer"):
            models.train_batch(scale.with_recipe("kin", batch=bad))
    with pytest.raises(ValueError, match="batch_size must be a positive integer"):
        models.train_batch(scale.replace(batch_size=0))


def test_checkpoint_batch_reads_the_field_its_architecture_trained_at():
    plain = {"arch": "unet", "scale": {"batch_size": 128}}  # a scale without a batch of its own
    assert A.checkpoint_batch(plain) == 128
    assert A.checkpoint_batch({**plain, "extra": {"batch": 16}}) == 16  # its record wins
    assert A.checkpoint_batch({"arch": "unet", "scale": {"batch_size": 128, "unet_batch": 32}}) == 32
    assert A.checkpoint_batch({"arch": "paper", "scale": {"batch_size": 128, "unet_batch": 32}}) == 128
    assert A.checkpoint_batch({"arch": "frame", "scale": {"batch_size": 64, "frame_batch": None}}) == 64
    recipes = {"batch_size": 128, "recipes": {"unet": {"batch": 16}}}
    assert A.checkpoint_batch({"arch": "unet", "scale": recipes}) == 16
    assert A.checkpoint_batch({"arch": "kin", "scale": recipes}) == 128


def test_ablation_writes_its_table_and_resumes(tmp_path, monkeypatch):
    tr, va = fake_pairs(64, 0), fake_pairs(32, 1)

    class FakeDataset:
        def split(self, n_val):
            return tr, va

    import cablerepro.dataset as D

    monkeypatch.setattr(D, "load_dataset", lambda path, scale=None: FakeDataset())
    variants = [{"variant": "kin", "change": "chosen", "scale": {}, "config": KinConfig(features=8)},
                {"variant": "paper", "change": "paper", "scale": {"model_arch": "paper", "epochs": 1},
                 "config": None}]
    out = A.ablation(KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1), "unused",
                     tmp_path / "a.json",
                     variants=variants, floor=0.002)
    table = json.loads(out.read_text())
    rows = {r["variant"]: r for r in table["rows"]}
    assert set(rows) == {"kin", "paper"} and table["floor_mse"] == 0.002
    mean = A.mean_image_mse(tr, va)
    assert table["mean_image_mse"] == pytest.approx(mean)
    for r in rows.values():
        assert r["ratio_to_floor"] == pytest.approx(r["val_mse"] / 0.002)
        assert r["ratio_to_mean_image"] == pytest.approx(r["val_mse"] / mean)
        assert r["train_seconds"] > 0 and r["decode_ms_per_200"] > 0
    assert rows["paper"]["arch"] == "paper" and rows["kin"]["config"]["features"] == 8
    assert rows["kin"]["batch"] == rows["paper"]["batch"] == 32
    # every row's predictions of the same validation pairs, beside the table
    arrays, meta = A.read_examples(A.examples_path(out, None), table["settings"])
    idx = arrays["index"]
    assert len(idx) == A.EXAMPLE_PAIRS and idx[0] == 0 and idx[-1] == len(va.image_t) - 1
    np.testing.assert_array_equal(arrays["image_next"], va.image_next[idx])
    assert set(meta["variants"]) == {"kin", "paper"}
    preds = [arrays[n] for n in meta["variants"].values()]
    assert all(p.shape == (len(idx), 42, 64) and 0 <= p.min() and p.max() <= 1 for p in preds)
    assert not np.array_equal(preds[0], preds[1])
    assert A.read_examples(A.examples_path(out, None), {"other": "settings"}) == ({}, {})

    def no_training(*a, **k):
        raise AssertionError("a finished variant was trained again")

    real_fit = T.fit

    monkeypatch.setattr(T, "fit", no_training)
    again = json.loads(A.ablation(KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1), "unused",
                                  tmp_path / "a.json", variants=variants, floor=0.002).read_text())
    assert again["rows"] == table["rows"]
    # a changed recipe (here the kin batch) trains that variant again, and only that one
    trained = []

    def counted_fit(tr_, va_, sc, **k):
        trained.append(sc.model_arch)
        return real_fit(tr_, va_, sc, **k)

    monkeypatch.setattr(T, "fit", counted_fit)
    third = json.loads(A.ablation(KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1, batch=16),
                                  "unused", tmp_path / "a.json", variants=variants,
                                  floor=0.002).read_text())
    assert trained == ["kin"]
    new_rows = {r["variant"]: r for r in third["rows"]}
    assert new_rows["kin"]["batch"] == 16 and new_rows["kin"]["recipe"] != rows["kin"]["recipe"]
    assert new_rows["paper"] == rows["paper"] | {"decode_x_paper": new_rows["paper"]["decode_x_paper"]}


def test_ablation_sections_and_checkpoint_rows(tmp_path, monkeypatch):
    """A section sits beside the top-level table without touching it; a variant with a
    checkpoint is measured, not trained, and must have been trained on the same split."""
    from cablerepro import store
    from cablerepro.models import CheckpointError

    tr, va = fake_pairs(64, 0), fake_pairs(32, 1)

    class FakeDataset:
        def split(self, n_val):
            return tr, va

    import cablerepro.dataset as D

    monkeypatch.setattr(D, "load_dataset", lambda path, scale=None: FakeDataset())
    scale = KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1)
    small = [{"variant": "kin", "change": "chosen", "scale": {}, "config": KinConfig(features=8)}]
    out = tmp_path / "a.json"
    A.ablation(scale, "unused", out, variants=small, floor=0.002)
    top = json.loads(out.read_text())
    model, rec = T.fit(tr, va, scale, model_config=KinConfig(features=8), device="cpu",
                       progress=False, seed=3)
    ck = T.save_checkpoint(model, tmp_path / "kin.pt", data_key=T.pairs_key(tr, va),
                           history=rec["history"],
                           extra={k: v for k, v in rec.items() if k != "history"})

    def no_training(*a, **k):
        raise AssertionError("a variant with a checkpoint was trained")

    monkeypatch.setattr(T, "fit", no_training)
    A.ablation(scale, "unused", out, section="full", floor=0.0, variants=[
        {"variant": "kin", "change": "trained elsewhere", "checkpoint": str(ck)}])
    both = json.loads(out.read_text())
    assert {k: both[k] for k in top} == top  # the top-level table is untouched
    # a section written while another variant trained is not lost when that one finishes
    def fit_while_another_writes(*a, **k):
        out.write_text(json.dumps({**json.loads(out.read_text()), "meanwhile": {"rows": []}}))
        return model, rec

    monkeypatch.setattr(T, "fit", fit_while_another_writes)
    A.ablation(scale, "unused", out, section="late", floor=0.002, variants=small)
    after = json.loads(out.read_text())
    assert "meanwhile" in after and after["late"]["rows"][0]["variant"] == "kin"
    monkeypatch.setattr(T, "fit", no_training)
    row = both["full"]["rows"][0]
    assert row["checkpoint"] == "kin.pt" and row["checkpoint_sha256"] == store.sha256(ck)
    # a checkpoint row measured before its examples were kept gets them on a rerun (loaded,
    # not trained): the model's own predictions of those pairs
    ex = A.examples_path(out, "full")
    kept, _ = A.read_examples(ex)
    ex.unlink()
    A.ablation(scale, "unused", out, section="full", floor=0.0, variants=[
        {"variant": "kin", "change": "trained elsewhere", "checkpoint": str(ck)}])
    again, meta = A.read_examples(ex, both["full"]["settings"])
    assert json.loads(out.read_text())["full"]["rows"][0] == row
    np.testing.assert_array_equal(again[meta["variants"]["kin"]], kept[meta["variants"]["kin"]])
    with torch.no_grad():
        own = model(torch.from_numpy(va.image_t[again["index"]]).unsqueeze(1),
                    torch.from_numpy(va.joints_t[again["index"]]),
                    torch.from_numpy(va.joints_next[again["index"]]))[:, 0].numpy()
    np.testing.assert_allclose(again[meta["variants"]["kin"]], own, atol=2e-3)  # float16
    assert row["val_mse"] == pytest.approx(T.evaluate(model, T.tensors(va, torch.device("cpu"))))
    assert row["ratio_to_floor"] is None  # a zero floor (the deterministic simulator)
    assert row["epochs"] == 1 and row["block_artefact_ratio_7x8"] > 0 and row["batch"] == 32
    # a new checkpoint under a measured variant's name is measured, not skipped
    for p_ in model.parameters():
        p_.data.add_(0.01)
    ck2 = T.save_checkpoint(model, tmp_path / "kin2.pt", data_key=T.pairs_key(tr, va),
                            history=rec["history"],
                            extra={k: v for k, v in rec.items() if k != "history"})
    A.ablation(scale, "unused", out, section="full", floor=0.0, variants=[
        {"variant": "kin", "change": "trained elsewhere", "checkpoint": str(ck2)}])
    remeasured = json.loads(out.read_text())["full"]["rows"][0]
    assert remeasured["checkpoint"] == "kin2.pt" and remeasured["checkpoint_sha256"] == store.sha256(ck2)
    assert remeasured["val_mse"] != row["val_mse"]
    other = T.save_checkpoint(model, tmp_path / "other.pt", data_key="0" * 16)
    with pytest.raises(CheckpointError, match="trained on other data"):
        A.ablation(scale, "unused", out, section="other", floor=0.002, variants=[
            {"variant": "kin", "change": "other data", "checkpoint": str(other)}])


def test_ablation_extra_data_joins_training_only_and_must_be_other_chains(tmp_path, monkeypatch):
    """`extra_data` appends a further collection's pairs to the training pairs (so n_train
    can pass the dataset's own size) and leaves the validation pairs alone; a collection with
    the dataset's own seed (its chains again) or at another noise level is refused."""
    import cablerepro.dataset as D

    tr, va, more = fake_pairs(40, 0), fake_pairs(16, 1), fake_pairs(30, 2)

    class Fake:
        def __init__(self, pairs, seed, noise="default"):
            self.meta = {"seed": seed, "rig": "sim", "collection": {"sim_noise": noise}}
            self._pairs = pairs

        def split(self, n_val):
            return tr, va

        def pairs(self):
            return np.zeros((len(self._pairs.image_t), 2), np.int64)

        def take(self, index):
            return self._pairs

    sets = {"base": Fake(tr, 0), "more": Fake(more, 1), "same": Fake(more, 0),
            "zero": Fake(more, 1, "zero")}
    monkeypatch.setattr(D, "load_dataset", lambda path, scale=None: sets[str(path)])
    seen = {}

    def fit(train_pairs, val_pairs, scale, **kw):
        seen["train"], seen["val"] = train_pairs, val_pairs
        return real_fit(train_pairs, val_pairs, scale, **kw)

    real_fit = T.fit
    monkeypatch.setattr(T, "fit", fit)
    scale = KIN_QUICK.replace(batch_size=32).with_recipe("kin", epochs=1)
    small = [{"variant": "kin", "change": "chosen", "scale": {}, "config": KinConfig(features=8)}]
    out = A.ablation(scale, "base", tmp_path / "a.json", variants=small, floor=0.002,
                     extra_data="more", n_train=60, section="scaling-60")
    table = json.loads(out.read_text())["scaling-60"]
    assert table["settings"]["n_train"] == 60 and len(seen["train"].image_t) == 60
    np.testing.assert_array_equal(seen["train"].image_t[:40], tr.image_t)
    np.testing.assert_array_equal(seen["train"].image_t[40:], more.image_t[:20])
    assert seen["val"] is va
    # the points of one curve name the same validation pairs, whatever their training pairs
    again = A.ablation(scale, "base", tmp_path / "a.json", variants=small, floor=0.002,
                       n_train=30, section="scaling-30")
    both = json.loads(again.read_text())
    assert both["scaling-30"]["settings"]["val_key"] == table["settings"]["val_key"] == T.arrays_key(va)
    assert both["scaling-30"]["settings"]["data_key"] != table["settings"]["data_key"]
    assert T.arrays_key(tr) != T.arrays_key(va) and T.pairs_key(tr, va) == T.arrays_key(tr, va)
    with pytest.raises(ValueError, match="n_train must be in"):
        A.ablation(scale, "base", tmp_path / "b.json", variants=small, floor=0.002, n_train=60)
    with pytest.raises(ValueError, match="own seed"):
        A.ablation(scale, "base", tmp_path / "b.json", variants=small, floor=0.002,
                   extra_data="same")
    with pytest.raises(ValueError, match="must not mix"):
        A.ablation(scale, "base", tmp_path / "b.json", variants=small, floor=0.002,
                   extra_data="zero")


def test_model_fields_key_every_new_setting():
    from cablerepro import pipeline

    for f in ("model_arch", "recipes"):
        assert f in pipeline.MODEL_FIELDS
    kin = FULL.replace(model_arch="kin")
    base = pipeline.key(kin, pipeline.MODEL_FIELDS)
    assert pipeline.key(FULL, pipeline.MODEL_FIELDS) != base  # the architecture is in the key
    assert pipeline.key(kin.with_recipe("kin", mirror=False), pipeline.MODEL_FIELDS) != base
    # a field only the other architecture reads does not re-key an artifact
    assert pipeline.key(FULL.with_recipe("kin", mirror=False), pipeline.MODEL_FIELDS) == pipeline.key(
        FULL, pipeline.MODEL_FIELDS)
    assert pipeline.key(kin.replace(patience=99), pipeline.MODEL_FIELDS) == base
    assert pipeline.key(kin.with_recipe("unet", lr=0.5), pipeline.MODEL_FIELDS) == base
    unet = FULL.replace(model_arch="unet")
    assert pipeline.key(unet.with_recipe("unet", lr=0.5), pipeline.MODEL_FIELDS) != pipeline.key(
        unet, pipeline.MODEL_FIELDS)
    # a recipe field that is not keyed by name re-keys its architecture once it differs
    assert pipeline.key(unet.with_recipe("unet", mirror=False), pipeline.MODEL_FIELDS) != pipeline.key(
        unet, pipeline.MODEL_FIELDS)
    assert pipeline.key(unet.with_recipe("unet", mirror=True), pipeline.MODEL_FIELDS) == pipeline.key(
        unet, pipeline.MODEL_FIELDS)
    # a per-architecture batch re-keys its own architecture's model once set, and only then
    for arch in ("kin", "unet", "frame"):
        s = FULL.replace(model_arch=arch)
        assert pipeline.key(s.with_recipe(arch, batch=7), pipeline.MODEL_FIELDS) != pipeline.key(
            s, pipeline.MODEL_FIELDS)
    assert models.recipe(FULL.replace(model_arch="kin")).batch is None  # kin trains at batch_size
    assert pipeline.key(FULL.with_recipe("unet", batch=32), pipeline.MODEL_FIELDS) == pipeline.key(
        FULL, pipeline.MODEL_FIELDS)
    # every architecture's current key names a committed checkpoint (kin's, with its batch
    # unset, the key it has had all along)
    committed = {p.name.split("-")[2] for p in (paths.RESULTS).glob("model-full-*-*.pt")}
    for arch in ("paper", "kin", "unet", "frame"):
        k = pipeline.key(FULL.replace(model_arch=arch), pipeline.MODEL_FIELDS)
        assert k.split("-")[0] in committed, (arch, k)


def test_architecture_choice_comes_out_each_way():
    def rows(*specs):
        return [{"variant": v, "val_mse": m, "decode_ms_per_200": ms} for v, m, ms in specs]

    both = A.architecture_choice(rows(("paper", 0.009, 5), ("fast", 0.005, 20), ("slow", 0.004, 900)))
    assert both["met_both"] == ["fast"] and both["best_in_budget"] == "fast"
    assert both["most_accurate"] == "slow" and '"fast" meets both bars' in both["sentence"]
    slow = A.architecture_choice(rows(("paper", 0.009, 5), ("slow", 0.005, 900)))
    assert slow["met_both"] == [] and slow["accurate"] == ["slow"]
    assert slow["best_in_budget"] == "paper" and '"slow" reaches' in slow["sentence"]
    assert "decodes too slowly" in slow["sentence"]
    many = A.architecture_choice(rows(("paper", 0.009, 5), ("unet", 0.0062, 600),
                                      ("unet, mirror-averaged", 0.0059, 1200),
                                      ("unet, ensemble of 2", 0.0058, 1300)))
    assert ('"unet, mirror-averaged" and "unet, ensemble of 2" reach the accuracy bar but decode '
            "too slowly") in many["sentence"]
    two_fast = A.architecture_choice(rows(("a", 0.005, 5), ("b", 0.004, 20)))
    assert '"a" and "b" meet both bars' in two_fast["sentence"]
    none = A.architecture_choice(rows(("paper", 0.0092, 5.8), ("unet", 0.0079, 979)))
    assert none["accurate"] == [] and none["best_in_budget"] == "paper"
    assert "1.32 times the bar and 39 times the decode budget" in none["sentence"]
    over = A.architecture_choice(rows(("kin", 0.008, 80)))
    assert over["best_in_budget"] is None and over["in_budget"] == []
    with pytest.raises(ValueError, match="at least one"):
        A.architecture_choice([])


def test_pairs_to_reach_comes_out_each_way():
    # a power law MSE = 0.1 n^-0.25: the bar 0.006 is reached at (0.1 / 0.006)^4 pairs
    n = np.array([2500, 10000, 30000])
    law = A.pairs_to_reach(n, 0.1 * n ** -0.25, target=0.006)
    assert law["slope"] == pytest.approx(-0.25)
    assert law["pairs"] == pytest.approx((0.1 / 0.006) ** 4, rel=1e-9)
    assert law["step_factor"] == pytest.approx(3.0)
    assert law["gain_last_pct"] == pytest.approx(100 * (1 - 3 ** -0.25))
    # the points may come in any order; only the last two (by pairs) decide
    assert A.pairs_to_reach(n[::-1], (0.1 * n ** -0.25)[::-1], 0.006) == law
    flat = A.pairs_to_reach([10000, 30000], [0.0090, 0.0091], target=0.006)
    assert flat["pairs"] == float("inf") and flat["slope"] > 0 and flat["gain_last_pct"] < 0
    there = A.pairs_to_reach([10000, 30000], [0.0070, 0.0055], target=0.006)
    assert there["pairs"] == 30000
    for bad in (([1], [0.1]), ([1, 2], [0.1]), ([0, 2], [0.1, 0.1]), ([1, 2], [0.1, np.nan]),
                ([5, 5], [0.1, 0.2])):
        with pytest.raises(ValueError):
            A.pairs_to_reach(*bad)


def test_a_config_keyed_architecture_is_rekeyed_by_its_default_design(monkeypatch):
    """The state model's keys hold its default configuration's hash: another default design
    gives another key, and no other architecture's key holds one."""
    import dataclasses

    from cablerepro import pipeline
    from cablerepro.models import StateConfig, registry

    state = FULL.replace(model_arch="state")
    before = pipeline.key(state, pipeline.MODEL_FIELDS)
    assert recipe_key_values(state)["state_config"] == StateConfig().key()
    for arch in ("paper", "kin", "unet", "frame"):
        assert not any(k.endswith("_config")
                       for k in recipe_key_values(FULL.replace(model_arch=arch)))

    @dataclasses.dataclass(frozen=True)
    class Wider(StateConfig):
        dyn_hidden: int = 512

    monkeypatch.setitem(registry.ARCHITECTURES, "state",
                        dataclasses.replace(registry.ARCHITECTURES["state"], config=Wider))
    assert pipeline.key(state, pipeline.MODEL_FIELDS) != before
