"""The command layer: every command's parser, its options and what it runs."""

from __future__ import annotations

import argparse

import pytest

from cablerepro import cli
from cablerepro import dataset as ds
from cablerepro.config import QUICK


def test_cli_collect(monkeypatch, tmp_path, capsys):
    small = QUICK.replace(n_chains=1, frames_per_chain=12, sim_noise="zero")
    monkeypatch.setattr(cli, "get_scale", lambda name: small)
    out = tmp_path / "cli"
    parser = argparse.ArgumentParser()
    cli.add_collect(parser.add_subparsers())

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
    assert "--calibration" in capsys.readouterr().err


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
