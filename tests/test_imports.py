"""The package's import graph: no cycle among its modules, and the domain never imports the
command layer (`cli`, `bench`, `__main__`, `bookbuild`) or argparse.

Every `import` and `from ... import` is read with `ast`, at module level and inside
functions alike, since a function-level import is a dependency all the same.  An import of
a module's own parent package is not an edge: Python imports the parent first anyway."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "cablerepro"
COMMAND_LAYER = {f"{PACKAGE}.cli", f"{PACKAGE}.bench", f"{PACKAGE}.__main__", f"{PACKAGE}.bookbuild"}
FORBIDDEN_IN_DOMAIN = {"argparse"}


def modules(root: Path, package: str = PACKAGE) -> dict[str, Path]:
    """Module name -> file, for every .py file of `package` under `root`."""
    out = {}
    for f in sorted((root / package).rglob("*.py")):
        parts = f.relative_to(root).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imported_names(name: str, file: Path) -> set[str]:
    """Every module name an import statement in `file` may load (absolute, dotted)."""
    base = name.split(".") if file.name == "__init__.py" else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(file.read_text(), str(file))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                prefix = base[:len(base) - (node.level - 1)]
                module = ".".join(prefix + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{a.name}" for a in node.names)
    return found


def import_graph(root: Path, package: str = PACKAGE) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(edges between the package's modules, every imported top-level name per module)."""
    mods = modules(root, package)
    edges, external = {}, {}
    for name, file in mods.items():
        names = imported_names(name, file)
        ancestors = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)}
        edges[name] = {m for m in names if m in mods and m != name and m not in ancestors}
        external[name] = {m.split(".")[0] for m in names}
    return edges, external


def cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def violations(root: Path, package: str = PACKAGE,
               command_layer: set[str] = COMMAND_LAYER) -> list[str]:
    """What is wrong with the package's imports, one line each (empty when all is well)."""
    edges, external = import_graph(root, package)
    problems = [f"import cycle: {' <-> '.join(c)}" for c in cycles(edges)]
    for name in sorted(edges):
        if name in command_layer:
            continue
        for target in sorted(edges[name] & command_layer):
            problems.append(f"domain module {name} imports the command layer ({target})")
        for lib in sorted(external[name] & FORBIDDEN_IN_DOMAIN):
            problems.append(f"domain module {name} imports {lib}")
    return problems


def test_the_package_has_no_import_cycle_and_a_clean_command_layer():
    assert modules(ROOT)[f"{PACKAGE}.cli"].exists()
    assert violations(ROOT) == []


def test_the_command_layer_reaches_every_command_module():
    edges, _ = import_graph(ROOT)
    for m in ("dataset", "train", "experiment", "pipeline", "real.calibrate", "bench"):
        assert f"{PACKAGE}.{m}" in edges[f"{PACKAGE}.cli"]


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        f = root / "pkg" / rel
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_text(text)


def test_the_check_finds_a_cycle_through_a_function_level_import(tmp_path):
    _write(tmp_path, {"__init__.py": "", "a.py": "from . import b\n",
                      "b.py": "def f():\n    from .c import g\n", "c.py": "import pkg.a\n",
                      "sub/__init__.py": "from .d import x\n", "sub/d.py": "from .. import sub\nx = 1\n"})
    assert violations(tmp_path, "pkg", set()) == ["import cycle: pkg.a <-> pkg.b <-> pkg.c"]


def test_the_check_finds_a_domain_module_using_argparse_or_the_commands(tmp_path):
    _write(tmp_path, {"__init__.py": "", "cli.py": "import argparse\nfrom . import a\n",
                      "a.py": "def f():\n    import argparse\n", "b.py": "from .cli import main\n"})
    found = violations(tmp_path, "pkg", {"pkg.cli"})
    assert found == ["domain module pkg.a imports argparse",
                     "domain module pkg.b imports the command layer (pkg.cli)"]


@pytest.mark.parametrize("source", ["from .x import (", "import"])
def test_a_module_that_does_not_parse_is_an_error(tmp_path, source):
    _write(tmp_path, {"__init__.py": "", "a.py": source + "\n"})
    with pytest.raises(SyntaxError):
        violations(tmp_path, "pkg", set())


def test_each_concept_is_defined_once():
    """Names kept in several modules for their callers are one object, not copies."""
    from cablerepro import dataset, experiment, paper, stats, store, verdicts

    assert experiment.TABLE_METHODS is paper.TABLE1_METHODS is verdicts.TABLE1_METHODS
    assert experiment.EMD_PAIRS is paper.TABLE1_PAIRS is verdicts.TABLE1_PAIRS
    assert stats.PAPER_THRESHOLDS is paper.TABLE1_THRESHOLDS is verdicts.TABLE1_THRESHOLDS
    assert dataset.package_versions is store.package_versions
    assert dataset._atomic_write is store.atomic_write_bytes
    assert dataset._npz_bytes is store.npz_bytes


def test_one_checker_per_kind_of_image_and_one_prediction_helper():
    """An EMD input (any grid, mass >= 0) and a model-grid image in [0, 1] are two kinds, each
    checked in one place; predictions for pages and planners come from one helper."""
    from cablerepro import emd, model, optimisers

    assert not hasattr(emd, "check_image") and callable(emd.check_mass)
    assert not hasattr(model, "check_image_array") and not hasattr(model, "predict")
    assert optimisers.check_image is optimisers.checks.check_image
    assert optimisers.predict is optimisers.model_ops.predict
