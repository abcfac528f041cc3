"""The command layer: every command's parser, its options and what it runs."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from cablerepro import cli
from cablerepro import dataset as ds
from cablerepro.config import QUICK


def test_cli_collect(monkeypatch, tmp_path, capsys):
    small = QUICK.replace(n_chains=1, frames_per_chain=12, sim_noise="zero")
    monkeypatch.setattr(cli.options, "get_scale", lambda name, seed=None: small.replace(seed=seed or 0))
    out = tmp_path / "cli"
    parser = argparse.ArgumentParser()
    cli.COMMANDS["collect"](parser.add_subparsers())

    def main(argv: list[str]) -> int:
        args = parser.parse_args(argv)
        return args.func(args)

    args = ["collect", "--scale", "quick", "--seed", "2", "--out", str(out), "--quiet"]
    assert main(args) == 0
    assert len(ds.load_dataset(out, small)) == 12
    assert main(args) == 0 and "nothing to do" in capsys.readouterr().err
    assert main([*args[:4], "3", *args[5:]]) == 1
    assert "seed" in capsys.readouterr().err
    assert main([*args, "--rig", "real"]) == 1
    assert "bad rig spec 'real'" in capsys.readouterr().err  # a spec names its argument
    assert main([*args, "--rig", "sim:loud"]) == 1
    assert "no noise level 'loud'" in capsys.readouterr().err


def test_cli_registers_train():
    from cablerepro.cli import build_parser

    args = build_parser().parse_args(["train", "--data", "d.npz", "--out", "m.pt",
                                      "--scale", "quick", "--device", "cpu", "--seed", "4"])
    assert (args.data, args.out, args.scale, args.device, args.seed) == \
        ("d.npz", "m.pt", "quick", "cpu", 4)


@pytest.mark.parametrize("command", [None, *cli.COMMANDS])
def test_every_command_has_help(command, capsys):
    argv = ["--help"] if command is None else [command, "--help"]
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: cablerepro")
    if command is None:
        assert all(name in text for name in cli.COMMANDS)


def test_the_installed_command_runs():
    """`python -m cablerepro --help` (what the `cablerepro` script runs) starts and exits 0."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "cablerepro", "--help"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "collect" in proc.stdout and "reproduce" in proc.stdout


def _tree(folder):
    """{relative path: mtime_ns} of every file under `folder`."""
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*") if p.is_file()}


def test_collect_train_evaluate_find_each_others_outputs(tmp_path, monkeypatch, capsys):
    """`cablerepro collect`, `train`, `evaluate` with defaults only: each step uses what the
    step before made (one key scheme, the pipeline's) and records the one seed."""
    import json

    from cablerepro import paths
    from cablerepro.models import load_checkpoint

    small = QUICK.replace(n_chains=1, frames_per_chain=40, n_val_pairs=8, epochs=1, patience=1,
                          n_trials=6, m_samples=8, grad_steps=3, n_episodes=1)
    monkeypatch.setattr(cli.options, "get_scale", lambda name, seed=None: small.replace(seed=seed or 0))
    cache = tmp_path / "cache"
    monkeypatch.setenv("CABLEREPRO_CACHE", str(cache))
    monkeypatch.setattr(paths, "RESULTS", tmp_path / "results")  # nothing committed

    def run(*argv: str) -> str:
        assert cli.main([argv[0], "--scale", "quick", "--seed", "3", "--quiet", *argv[1:]]) == 0
        return capsys.readouterr().out.strip()

    data = run("collect", "--workers", "1")
    assert data.startswith(str(cache / "dataset-quick-")) and len(ds.load_dataset(data, small)) == 40
    before = _tree(cache)
    assert run("collect", "--workers", "1") == data and _tree(cache) == before  # nothing to do

    model = run("train", "--device", "cpu")
    assert model.startswith(str(cache / "model-quick-"))
    after_train = _tree(cache)
    assert {k: v for k, v in after_train.items() if k in before} == before  # not recollected
    folders = {k.split("/")[0] for k in before}
    assert {k.split("/")[0] for k in after_train} == folders | {model.split("/")[-1]}

    results = run("evaluate", "--workers", "1")
    assert results.startswith(str(cache / "evaluation-quick-"))
    after_eval = _tree(cache)
    assert {k: v for k, v in after_eval.items() if k in after_train} == after_train  # not retrained
    assert len({k.split("/")[0] for k in after_eval}) == 3  # one dataset, one model, one evaluation

    # the one seed, recorded in every artifact
    assert json.loads((cache / data.split("/")[-1] / ds.MANIFEST).read_text())["seed"] == 3
    assert load_checkpoint(model)[1]["scale"]["seed"] == 3
    assert json.loads((tmp_path / results / "config.json").read_text())["scale"]["seed"] == 3

    # --commit: the default seed's model into data/results/, copied from the cache, not retrained
    assert cli.main(["train", "--scale", "quick", "--quiet", "--device", "cpu"]) == 0
    cached = Path(capsys.readouterr().out.strip())
    assert cli.main(["train", "--scale", "quick", "--quiet", "--commit"]) == 0
    committed = Path(capsys.readouterr().out.strip())
    assert committed == tmp_path / "results" / cached.name
    assert committed.read_bytes() == cached.read_bytes()
    from cablerepro import store

    assert store.read_manifest()[committed.name]["sha256"] == store.sha256(committed)
    assert cli.main(["train", "--scale", "quick", "--quiet", "--commit", "--seed", "3"]) == 2
    assert "--commit" in capsys.readouterr().err


def test_default_outputs_need_the_default_inputs(capsys):
    assert cli.main(["train", "--scale", "quick", "--data", "elsewhere"]) == 2
    assert "--data needs --out" in capsys.readouterr().err
    assert cli.main(["evaluate", "--scale", "quick", "--model", "m.pt"]) == 2
    assert "--model needs --out" in capsys.readouterr().err
    assert cli.main(["reproduce", "--scale", "quick", "--seed", "5"]) == 2
    assert "--no-commit" in capsys.readouterr().err
    assert cli.main(["collect", "--scale", "quick", "--rig", "real:c.json"]) == 1
    assert "--out" in capsys.readouterr().err


def test_seed_flows_into_the_scale():
    args = cli.build_parser().parse_args(["evaluate", "--scale", "quick", "--seed", "7"])
    assert cli.options.scale_of(args) == QUICK.replace(seed=7)
    args = cli.build_parser().parse_args(["reproduce", "--scale", "full"])
    assert cli.options.scale_of(args).seed == 0
    for command in ("collect", "train", "evaluate", "reproduce", "bench"):
        extra = ["sim"] if command == "bench" else []
        ns = cli.build_parser().parse_args([command, *extra, "--scale", "quick", "--seed", "2"])
        assert ns.seed == 2
    with pytest.raises(ValueError, match="seed"):
        from cablerepro.config import get_scale

        get_scale("quick", -1)


def test_the_default_paths_are_keyed_by_what_made_them(tmp_path, monkeypatch):
    from cablerepro import pipeline

    monkeypatch.setenv("CABLEREPRO_CACHE", str(tmp_path))
    p, m = pipeline.existing_dataset(QUICK), pipeline.existing_model(QUICK)
    assert p.parent == tmp_path and p.name.startswith("dataset-quick-")
    assert pipeline.existing_dataset(QUICK.replace(epochs=1, n_trials=3)) == p
    assert pipeline.existing_model(QUICK.replace(n_trials=3)) == m  # planning only
    for changed in (QUICK.replace(seed=1), QUICK.replace(sim_noise="zero")):
        assert pipeline.existing_dataset(changed) != p and pipeline.existing_model(changed) != m
    assert pipeline.existing_dataset(QUICK.replace(n_val_pairs=7)) == p
    assert pipeline.existing_model(QUICK.replace(lr=3e-4)) != m
    monkeypatch.setattr(pipeline, "_sim_key", lambda: "othersim")
    assert pipeline.existing_dataset(QUICK) != p  # a changed simulator gets a fresh directory


def test_ablation_checkpoint_arguments_are_checked_before_any_work(tmp_path, capsys):
    from cablerepro.cli import main
    from cablerepro.studies.ablation import checkpoint_rows, parse_checkpoints

    ck = tmp_path / "kin.pt"
    ck.write_bytes(b"x")
    ck2 = tmp_path / "kin-s1.pt"
    ck2.write_bytes(b"y")
    assert parse_checkpoints([f"kin={ck}"]) == [("kin", [ck])]
    assert parse_checkpoints([f"kin={ck}", f"kin={ck},{ck2}"]) == [
        ("kin", [ck]), ("kin, ensemble of 2", [ck, ck2])]
    assert parse_checkpoints([f"kin={ck}", f"kin, one block={ck2}"]) == [
        ("kin", [ck]), ("kin, one block", [ck2])]
    assert "earlier design of kin" in checkpoint_rows(parse_checkpoints([f"kin, old={ck}"]))[0][
        "change"]
    for bad, why in (("kin", "takes ARCH"), ("=x", "takes ARCH"), (f"cnn={ck}", "unknown architecture"),
                     ("kin=/no/such/file.pt", "no file"), (f"kin={ck},", "takes ARCH"),
                     (f"kin={ck},/no/such.pt", "no file"), (f"kin,={ck}", "takes ARCH"),
                     (f"kin, two={ck},{ck2}", "one file"), (f"cnn, x={ck}", "unknown")):
        with pytest.raises(ValueError, match=why):
            parse_checkpoints([bad])
    with pytest.raises(ValueError, match="twice"):
        parse_checkpoints([f"kin={ck}", f"kin={ck}"])
    assert main(["ablation", "--checkpoint", "kin=/no/such/file.pt"]) == 2
    assert "no file" in capsys.readouterr().err
    assert main(["ablation", "--arch", "kin", "--checkpoint", f"kin={ck}"]) == 2
    assert "not both" in capsys.readouterr().err
