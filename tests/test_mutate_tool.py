"""tests/mutate.py, the `make mutate` tool: its module map, its sample and its score."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mutate  # noqa: E402


def test_every_module_and_test_the_tool_names_exists():
    for module, tests in mutate.MODULES.items():
        assert (mutate.ROOT / mutate.mutated_files(module).removesuffix("/*")).exists()
        for t in tests:
            assert (mutate.ROOT / t.split("::")[0]).is_file(), t
    assert mutate.tests_of("dataset/files") == mutate.MODULES["dataset"]
    assert mutate.mutated_files("dataset/files") == "cablerepro/dataset/files.py"
    for bad in ("nope", "dataset/nope"):
        with pytest.raises(SystemExit, match="unknown module"):
            mutate.tests_of(bad)


def test_the_sample_is_seeded_and_the_score_counts_timeouts_as_kills():
    codes = {f"m.x_f__mutmut_{i}": (1 if i % 3 else 0) for i in range(50)}
    pool = mutate._pool(codes, 20)
    assert pool == mutate._pool(dict(reversed(list(codes.items()))), 20)
    assert len(set(pool)) == 20 and set(pool) <= set(codes)
    assert mutate._pool(codes, 80) == sorted(codes) == mutate._pool(codes, None)
    stats, survivors = mutate._summary({"a": 1, "b": 36, "c": 0, "d": 33, "e": None}, list("abcde"))
    assert stats == {"killed": 1, "timeout": 1, "survived": 1, "no_tests": 1, "not_checked": 1,
                     "other": 0}
    assert survivors == ["c: survived", "d: no tests"]
    assert mutate.score(stats) == (2, 2, 0.5)


def test_the_sampled_score_has_an_interval_that_covers_it():
    lo, hi = mutate.wilson(60, 60)
    assert 0.93 < lo < 0.95 and hi == pytest.approx(1.0)
    lo, hi = mutate.wilson(90, 100)
    assert lo < 0.9 < hi and hi - lo < 0.13
    assert mutate.wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(SystemExit, match="--sample needs a number"):
        mutate._option(["--sample", "x"], "--sample")
    argv = ["emd", "--sample", "5"]
    assert mutate._option(argv, "--sample") == 5 and argv == ["emd"]
