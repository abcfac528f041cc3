"""The package's import graph: no cycle among its modules, and the domain never imports the
command layer (`cli`, `bench`, `__main__`, `bookbuild`, `browsercheck`) or argparse.

Every `import` and `from ... import` is read with `ast`, at module level and inside
functions alike, since a function-level import is a dependency all the same.  An import of
a module's own parent package is not an edge: Python imports the parent first anyway."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "cablerepro"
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


def command_layer(root: Path, package: str = PACKAGE) -> set[str]:
    """The command layer's modules: `cli` and its submodules, `bench`, `__main__`,
    `bookbuild`, `browsercheck`."""
    names = {f"{package}.{m}" for m in ("cli", "bench", "__main__", "bookbuild", "browsercheck")}
    return names | {m for m in modules(root, package) if m.startswith(f"{package}.cli.")}


COMMAND_LAYER = command_layer(ROOT)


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
    cli = set().union(*(edges[m] for m in COMMAND_LAYER if m.startswith(f"{PACKAGE}.cli")))
    assert {f"{PACKAGE}.cli.{m}" for m in ("options", "run", "studies", "rig", "tools")} <= COMMAND_LAYER
    for m in ("dataset", "train", "experiment", "pipeline", "real.calibrate", "bench"):
        assert f"{PACKAGE}.{m}" in cli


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
    """A name lives where it is defined; no module keeps another's under an alias."""
    from cablerepro import dataset, emd, experiment, stats, units, verdicts

    for module, name in ((experiment, "TABLE_METHODS"), (experiment, "EMD_PAIRS"),
                         (experiment, "EMD_COSTS"), (stats, "PAPER_THRESHOLDS"),
                         (stats, "PLANNERS"), (stats, "FLOORS"), (verdicts, "TABLE1_METHODS"),
                         (dataset, "package_versions"), (dataset, "_atomic_write"),
                         (dataset, "_npz_bytes")):
        assert not hasattr(module, name), f"{module.__name__}.{name}"
    assert stats.COSTS is units.COSTS is emd.COSTS  # one definition, imported where used


def test_one_checker_per_kind_of_image_and_one_prediction_helper():
    """An EMD input (any grid, mass >= 0) and a model-grid image in [0, 1] are two kinds, each
    checked in one place; predictions for pages and planners come from one helper."""
    from cablerepro import emd, models, optimisers

    assert not hasattr(emd, "check_image") and callable(emd.check_mass)
    assert not hasattr(models, "check_image_array") and not hasattr(models, "predict")
    assert optimisers.check_image is optimisers.checks.check_image
    assert optimisers.predict is optimisers.model_ops.predict


#: The floors of the package, bottom up (README, section Layout): a module may
#: import from its own floor and the floors below, never from one above.  Modules not named
#: here (imaging, kinematics, emd, stats, verdicts, ...) are shared helpers.
FLOORS = {"rig": ("rig", "sim", "simconfig", "simmotion", "real", "rigfactory"),
          "dataset": ("dataset",), "models": ("models",), "train": ("train",),
          "planners": ("optimisers",), "experiment": ("episodes", "experiment", "protocols"),
          "studies": ("studies",),
          "pipeline": ("pipeline", "rigrun"), "pages": ("notebook", "pages")}


def upward_imports(edges: dict[str, set[str]], package: str = PACKAGE) -> list[str]:
    """Every import from a floor of `FLOORS` to one above it."""
    order = list(FLOORS)

    def floor(module: str) -> int | None:
        top = module.split(".")[1] if "." in module else ""
        return next((order.index(f) for f, tops in FLOORS.items() if top in tops), None)

    return [f"{a} -> {b}" for a in sorted(edges) for b in sorted(edges[a])
            if floor(a) is not None and floor(b) is not None and floor(b) > floor(a)]


def test_the_floors_import_only_downwards():
    edges, _ = import_graph(ROOT)
    assert upward_imports(edges) == []
    # the check sees an upward import: the models importing the planners
    assert upward_imports({f"{PACKAGE}.models.kin": {f"{PACKAGE}.optimisers.planners"}}) == [
        f"{PACKAGE}.models.kin -> {PACKAGE}.optimisers.planners"]
