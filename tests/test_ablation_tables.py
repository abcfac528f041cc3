"""The scaling curves read from the ablation file (`studies.ablation_tables`), on a
constructed file: which rows make which curve, and the collection each point is named by."""

from __future__ import annotations

from cablerepro.studies import ablation_tables as tables


def section(arch: str, n: int, mse: float, *, val_key: str = "v1", noise: str = "default",
            variant: str | None = None) -> dict:
    return {"settings": {"data_key": f"d{n}", "val_key": val_key, "sim_noise": noise,
                         "n_train": n},
            "rows": [{"variant": variant or arch, "arch": arch, "val_mse": mse, "epochs": 3,
                      "best_epoch": 3, "ratio_to_floor": mse / 0.0026, "train_seconds": 1.0}]}


def test_an_architecture_with_a_scaling_section_gets_its_all_pairs_row_on_its_curve():
    full = section("paper", 9999, 0.009)
    full["rows"] += [
        {**full["rows"][0], "variant": "state", "arch": "state", "val_mse": 0.006},
        {**full["rows"][0], "variant": "state, mirror-averaged", "arch": "state",
         "val_mse": 0.0058},
        {**full["rows"][0], "variant": "unet", "arch": "unet", "val_mse": 0.0062}]
    ablation = {"full": full, "scalingA-state-22000": section("state", 22000, 0.0055),
                "scalingA-paper-30000": section("paper", 30000, 0.0085),
                "scaling2-paper-30000": section("paper", 30000, 0.0087, val_key="v2")}
    c = tables.scaling_curves(ablation)
    state = c[c.arch == "state"]
    assert list(state.n_train) == [9999, 22000] and list(state.val_mse) == [0.006, 0.0055]
    assert set(state.collection) == {tables.FIRST_COLLECTION}
    assert "unet" not in set(c.arch)  # no curve of its own: its row stays off the plot
    paper = c[c.arch == "paper"]
    assert sorted(zip(paper.collection, paper.n_train, strict=True)) == [("A", 9999), ("A", 30000),
                                                           ("B", 30000)]
    # without a scaling section the state model's row makes no curve
    del ablation["scalingA-state-22000"]
    assert "state" not in set(tables.scaling_curves(ablation).arch)


def test_a_scaling_section_measured_mirror_averaged_makes_a_curve_of_its_own():
    full = section("state", 9999, 0.006)
    full["rows"].append({**full["rows"][0], "variant": "state, mirror-averaged", "val_mse": 0.0058})
    scaled = section("state", 22000, 0.0055)
    scaled["rows"].append({**scaled["rows"][0], "variant": "state, mirror-averaged",
                           "val_mse": 0.0051})
    c = tables.scaling_curves({"full": full, "scalingA-state-22000": scaled})
    plain, mirrored = c[c.arch == "state"], c[c.arch == "state, mirror-averaged"]
    assert list(plain.val_mse) == [0.006, 0.0055]
    assert list(mirrored.n_train) == [9999, 22000] and list(mirrored.val_mse) == [0.0058, 0.0051]
    # a scaling section without the mirror-averaged row: the all-pairs one makes no curve
    scaled["rows"].pop()
    assert set(tables.scaling_curves({"full": full, "scalingA-state-22000": scaled}).arch) == {
        "state"}


def test_an_earlier_design_keeps_a_curve_of_its_own():
    """A labelled earlier design's scaling rows and its all-pairs row make its own curve, apart
    from the architecture's current design."""
    full = section("state", 9999, 0.006)
    full["rows"] += [{**full["rows"][0], "variant": "state, old", "val_mse": 0.0061},
                     {**full["rows"][0], "variant": "state, old, mirror-averaged",
                      "val_mse": 0.0058}]
    old = section("state", 46000, 0.0055, variant="state, old")
    old["rows"].append({**old["rows"][0], "variant": "state, old, mirror-averaged",
                        "val_mse": 0.0051})
    new = section("state", 46000, 0.0053)
    c = tables.scaling_curves({"full": full, "scalingA-state-46000": new,
                               "scalingA-state-old-46000": old})
    assert list(c[c.arch == "state"].val_mse) == [0.006, 0.0053]
    assert list(c[c.arch == "state, old"].val_mse) == [0.0061, 0.0055]
    assert list(c[c.arch == "state, old, mirror-averaged"].val_mse) == [0.0058, 0.0051]
    assert "state, mirror-averaged" not in set(c.arch)
