"""Mutation testing of the modules that make the paper's numbers (`make mutate`).

Each module is mutated by mutmut in a copy of the repository of its own and run against the
tests that are about it only (MODULES), which keeps a run to minutes.  Prints, per module and
in all, the mutants killed, survived and the score (killed / (killed + survived); timeouts
count as killed, mutants no test reaches as survived), and the surviving mutants by name;
`python -m mutmut show NAME` in the copy (printed) shows one.

    python tests/mutate.py [emd stats verdicts optimisers experiment dataset] [--keep]
    python tests/mutate.py optimisers/planners dataset/files      # one file of a package
    python tests/mutate.py experiment --sample 150 --keep         # a seeded sample of mutants
    python tests/mutate.py --again /tmp/mutate-emd-XXXX ... [--sample N]
                                    # a kept run's survivors (and unrun), against today's tests
"""

from __future__ import annotations

import json
import math
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULES: dict[str, list[str]] = {
    "emd": ["tests/test_emd.py", "tests/test_emd_checks.py", "tests/test_emd_grid.py",
            "tests/test_properties.py"],
    "stats": ["tests/test_stats.py", "tests/test_emd.py", "tests/test_stats_checks.py",
              "tests/test_mutants.py", "tests/test_table1.py"],
    "verdicts": ["tests/test_verdicts.py", "tests/test_verdicts_checks.py",
                 "tests/test_verdicts_fields.py", "tests/test_units.py",
                 "tests/test_paper.py", "tests/test_display_helpers.py", "tests/test_table1.py",
                 "tests/test_book.py",
                 "tests/test_mutants.py::test_verdict_interval_covers_the_truth_at_its_level",
                 "tests/test_mutants.py::test_paired_compare_interval_covers_the_true_difference"],
    "optimisers": ["tests/test_model_ops.py", "tests/test_optimisers.py", "tests/test_planners.py",
                   "tests/test_mutants.py"],
    "experiment": ["tests/test_experiment.py", "tests/test_repeat_spread.py",
                   "tests/test_real_e2e.py::test_evaluate_on_emulated_rig_follows_the_paper_protocol",
                   "tests/test_mutants.py", "tests/test_atomic.py", "tests/test_protocols.py"],
    "episodes": ["tests/test_experiment.py", "tests/test_protocols.py", "tests/test_mutants.py",
                 "tests/test_planners.py"],
    "dataset": ["tests/test_dataset.py", "tests/test_atomic.py",
                "tests/test_real_e2e.py::test_collect_resume_on_emulated_rig"],
    # the writers every artifact goes through (atomic files, npz, the results manifest)
    "store": ["tests/test_store.py", "tests/test_atomic.py",
              "tests/test_experiment.py::test_artifact_computes_once_and_checks_committed_hashes",
              "tests/test_experiment.py::test_reproduce_keeps_other_scales_and_the_comparison_"
              "models_and_drops_the_rest", "tests/test_trained_model.py"],
}


def tests_of(module: str) -> list[str]:
    """The tests of `module`; one file of a package ("optimisers/planners") has the
    package's tests."""
    name = module.split("/")[0]
    if name not in MODULES or ("/" in module and not
                               (ROOT / "cablerepro" / f"{module}.py").is_file()):
        raise SystemExit(f"unknown module {module!r}; choose from {list(MODULES)} or "
                         "PACKAGE/FILE for one file of a package")
    return MODULES[name]


IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis")
MODULE_FILE = ".mutate-module"


def mutated_files(module: str) -> str:
    """The files mutmut mutates for `module`: the module's file, or every file of a package."""
    if (ROOT / "cablerepro" / module).is_dir():
        return f"cablerepro/{module}/*"
    return f"cablerepro/{module}.py"


def _copy(work: Path, module: str) -> None:
    for d in ("cablerepro", "tests", "book"):  # tests/test_book.py reads the book
        shutil.copytree(ROOT / d, work / d, ignore=IGNORE)
    for f in ("_toc.yml", "_config.yml"):
        shutil.copy2(ROOT / f, work / f)
    (work / "data").mkdir()
    shutil.copytree(ROOT / "data" / "results", work / "data" / "results")
    (work / MODULE_FILE).write_text(module)
    _configure(work, module)


def _configure(work: Path, module: str) -> None:
    cfg = (ROOT / "pyproject.toml").read_text()
    cfg += ("\n[tool.mutmut]\n"
            'source_paths = ["cablerepro"]\n'
            f'only_mutate = ["{mutated_files(module)}"]\n'
            f"pytest_add_cli_args_test_selection = {json.dumps(tests_of(module))}\n"
            'pytest_add_cli_args = ["-p", "no:cacheprovider", "-q"]\n'
            'also_copy = ["data", "book", "_toc.yml", "_config.yml"]\n'
            # torch's thread pool is not fork-safe: a worker forked from a process that ran
            # the suite can hang until its time limit, which mutmut counts as a kill
            'process_isolation = "forkserver"\n')
    (work / "pyproject.toml").write_text(cfg)


def _env(work: Path) -> dict:
    # one thread per mutant: mutmut already runs one worker per core, and its time limit is
    # CPU seconds, which a multi-threaded test spends faster than wall time
    return {**os.environ, "PYTHONPATH": str(work), "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def _mutmut(work: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "mutmut", *args], cwd=work, env=_env(work),
                          capture_output=True, text=True)


# mutmut's exit codes by verdict (mutmut.stats.status_by_exit_code); a timeout counts as a kill
KILLED, TIMEOUT, SURVIVED, NO_TESTS = {1, 3}, {36, -24, 24, 152, 255}, {0}, {5, 33}


def _metas(work: Path) -> dict[Path, dict]:
    """mutmut's result file of every mutated source file in the copy `work`, by path."""
    return {f.relative_to(work): json.loads(f.read_text())
            for f in sorted((work / "mutants").rglob("*.meta"))}


def _codes(work: Path) -> dict[str, int | None]:
    """Every mutant of the copy `work` and its verdict (exit code; None: not run yet)."""
    return {k: v for meta in _metas(work).values() for k, v in meta["exit_code_by_key"].items()}


def _summary(codes: dict[str, int | None], pool: list[str]) -> tuple[dict, list[str]]:
    stats = {"killed": 0, "timeout": 0, "survived": 0, "no_tests": 0, "not_checked": 0, "other": 0}
    survivors = []
    for name in pool:
        c = codes.get(name)
        key = ("killed" if c in KILLED else "timeout" if c in TIMEOUT else
               "survived" if c in SURVIVED else "no_tests" if c in NO_TESTS else
               "not_checked" if c is None else "other")
        stats[key] += 1
        if key in ("survived", "no_tests"):
            survivors.append(f"{name}: {key.replace('_', ' ')}")
    return stats, survivors


def _pool(codes: dict, sample: int | None) -> list[str]:
    """The mutants a score is over: all, or a seeded uniform sample of `sample` of them."""
    names = sorted(codes)
    return names if sample is None or sample >= len(names) else sorted(
        random.Random(0).sample(names, sample))


def _result(work: Path, module: str, proc, seconds: float, pool: list[str], keep: bool) -> dict:
    codes = _codes(work)
    stats, survivors = _summary(codes, pool)
    if stats["killed"] + stats["timeout"] + stats["survived"] + stats["no_tests"] == 0:
        print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
        raise SystemExit(f"mutmut checked no mutant of {module} (did the tests fail unmutated? {work})")
    if not keep:
        shutil.rmtree(work, ignore_errors=True)
    return {"module": module, "stats": stats, "survivors": survivors, "seconds": seconds,
            "pool": len(pool), "mutants": len(codes), "work": str(work) if keep else None}


# mutmut 3.8's first steps of `run` (copy, then mutate every file), without running a test
GENERATE = ("import os, mutmut.__main__ as m; m.copy_src_dir(); m.copy_also_copy_files(); "
            "m.setup_source_paths(); m.create_mutants(os.cpu_count() or 2)")


def run_module(module: str, keep: bool, sample: int | None = None) -> dict:
    """Mutate `module` in a fresh copy and run its tests against every mutant, or against a
    seeded uniform sample of `sample` mutants (a score with a known sampling error, where all
    of them take hours)."""
    work = Path(tempfile.mkdtemp(prefix=f"mutate-{module.replace('/', '-')}-"))
    _copy(work, module)
    t0 = time.perf_counter()
    if sample is None:
        proc = _mutmut(work, "run")
    else:  # only generate the mutants (mutmut's own steps of `run`), then run the sample
        proc = subprocess.run([sys.executable, "-c", GENERATE], cwd=work, env=_env(work),
                              capture_output=True, text=True)
        codes = _codes(work)
        if not codes:
            print(proc.stdout[-3000:], proc.stderr[-3000:], sep="\n")
            raise SystemExit(f"mutmut made no mutants of {module} (in {work})")
        todo = [n for n in _pool(codes, sample) if codes[n] is None]
        if todo:
            proc = _mutmut(work, "run", *todo)
    pool = _pool(_codes(work), sample)
    return _result(work, module, proc, time.perf_counter() - t0, pool, keep)


def _function(key: str) -> str:
    """The mangled function a mutant key belongs to (the keys of hash_by_function_name)."""
    return key.rsplit("__mutmut_", 1)[0].rsplit(".", 1)[1]


def _carry(work: Path, old: dict[Path, dict]) -> None:
    """Give every mutant without a verdict the one it had in `old`, where its function's
    source is unchanged (the same mutant then)."""
    for rel, before in old.items():
        f = work / rel
        if not f.exists():
            continue
        meta = json.loads(f.read_text())
        codes, hashes = meta["exit_code_by_key"], meta.get("hash_by_function_name", {})
        old_hashes = before.get("hash_by_function_name", {})
        for k, code in before["exit_code_by_key"].items():
            fn = _function(k)
            if k in codes and codes[k] is None and hashes.get(fn) == old_hashes.get(fn):
                codes[k] = code
        f.write_text(json.dumps(meta))


def run_again(work: Path, sample: int | None = None) -> dict:
    """A kept copy (`--keep`) run again against today's tests and library: the mutants of its
    pool (all, or a seeded sample) that no test had killed, that were not run yet, or whose
    function changed since; what new tests kill, without running every mutant anew.

    mutmut forgets every verdict when the test selection changes; a kill already made is
    carried over where the function's source is unchanged (tests are only added to, so what
    they killed stays killed)."""
    work = Path(work)
    if not (work / MODULE_FILE).is_file():
        raise SystemExit(f"{work} is no copy that `mutate.py --keep` left")
    module = (work / MODULE_FILE).read_text().strip()
    old = _metas(work)
    for d in ("cablerepro", "tests"):
        shutil.rmtree(work / d)
        shutil.copytree(ROOT / d, work / d, ignore=IGNORE)
    _configure(work, module)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", GENERATE], cwd=work, env=_env(work),
                          capture_output=True, text=True)
    _carry(work, old)
    codes = _codes(work)
    pool = _pool(codes, sample)
    todo = [n for n in pool if codes[n] not in KILLED | TIMEOUT]
    carried = _metas(work)
    if todo:
        proc = _mutmut(work, "run", *todo)
        _carry(work, carried)
    return _result(work, module, proc, time.perf_counter() - t0, pool, keep=True)


def score(stats: dict) -> tuple[int, int, float]:
    killed = stats.get("killed", 0) + stats.get("timeout", 0)
    survived = stats.get("survived", 0) + stats.get("no_tests", 0)
    return killed, survived, killed / max(killed + survived, 1)


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a share k / n (the sampled score's error; unlike the
    normal one it does not shrink to a point at 0 or 100 %)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, mid - half), min(1.0, mid + half)


def _option(argv: list[str], name: str) -> int | None:
    if name not in argv:
        return None
    i = argv.index(name)
    try:
        value = int(argv[i + 1])
    except (IndexError, ValueError):
        raise SystemExit(f"{name} needs a number of mutants, e.g. {name} 150") from None
    if value < 1:
        raise SystemExit(f"{name} must be >= 1, got {value}")
    del argv[i:i + 2]
    return value


def main(argv: list[str]) -> int:
    argv = list(argv)
    sample = _option(argv, "--sample")
    keep = "--keep" in argv
    again = "--again" in argv
    args = [a for a in argv if not a.startswith("--")]
    if again:
        if not args:
            raise SystemExit("--again needs the folders a --keep run printed")
        runs = [lambda w=w: run_again(Path(w), sample) for w in args]
    else:
        names = args or list(MODULES)
        for name in names:
            tests_of(name)
        runs = [lambda n=n: run_module(n, keep, sample) for n in names]
    total_k = total_s = 0
    for run in runs:
        r = run()
        name = r["module"]
        k, s, sc = score(r["stats"])
        total_k, total_s = total_k + k, total_s + s
        lo, hi = wilson(k, k + s)
        over = (f"all {r['mutants']} mutants" if r["pool"] == r["mutants"] else
                f"a seeded sample of {r['pool']} of {r['mutants']} mutants, 95 % interval "
                f"[{lo:.1%}, {hi:.1%}]")
        print(f"[mutate] {name}: {k} killed, {s} survived, score {sc:.1%} over {over} "
              f"({r['seconds']:.0f} s; tests {' '.join(tests_of(name))})"
              + (f"; copy in {r['work']}" if r["work"] else ""), flush=True)
        print(f"[mutate]   verdicts: {json.dumps(r['stats'])}")
        for line in r["survivors"]:
            print(f"[mutate]   {line}")
    print(f"[mutate] all: {total_k} killed, {total_s} survived, score "
          f"{total_k / max(total_k + total_s, 1):.1%}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
