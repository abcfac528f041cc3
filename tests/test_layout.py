"""The package's layout stays livable: no module over about 500 lines, the architecture
registry the only place that lists the architectures, no module that only re-exports, and a
return type on every public function.

Each rule is a function over source text (read with `ast`), tested on constructed modules
that break it, then applied to the package."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from cablerepro import models

ROOT = Path(__file__).resolve().parents[1] / "cablerepro"
MAX_LINES = 500


def sources(root: Path = ROOT) -> dict[str, str]:
    """Path relative to `root` -> text, for every .py file under it."""
    return {str(p.relative_to(root)): p.read_text() for p in sorted(root.rglob("*.py"))}


def too_long(files: dict[str, str], limit: int = MAX_LINES) -> list[tuple[int, str]]:
    """(lines, path) of every file over `limit` lines."""
    return sorted(((n, f) for f, t in files.items() if (n := len(t.splitlines())) > limit),
                  reverse=True)


def architecture_lists(text: str, names: set[str]) -> list[int]:
    """Lines of every tuple, list, set or dict key set in `text` that names two or more of
    `names`: a second place that lists the architectures."""
    lines = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            elts = node.elts
        elif isinstance(node, ast.Dict):
            elts = [k for k in node.keys if k is not None]
        else:
            continue
        found = {e.value for e in elts if isinstance(e, ast.Constant) and e.value in names}
        if len(found) >= 2:
            lines.append(node.lineno)
    return lines


def only_reexports(text: str) -> bool:
    """Whether a module's body (its docstring aside) is nothing but imports and `__all__`."""
    body = [n for n in ast.parse(text).body
            if not (isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant))]

    def plain(n: ast.stmt) -> bool:
        return isinstance(n, (ast.Import, ast.ImportFrom)) or (
            isinstance(n, ast.Assign) and [getattr(t, "id", None) for t in n.targets] == ["__all__"])

    return bool(body) and all(plain(n) for n in body)


def missing_return_types(text: str) -> list[str]:
    """Public module-level functions and public methods of public classes without a return
    annotation, as "name (line)"."""
    tree = ast.parse(text)
    out = []

    def check(nodes, prefix=""):
        for f in nodes:
            if (isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
                    and not f.name.startswith("_") and f.returns is None):
                out.append(f"{prefix}{f.name} ({f.lineno})")

    check(tree.body)
    for c in tree.body:
        if isinstance(c, ast.ClassDef) and not c.name.startswith("_"):
            check(c.body, f"{c.name}.")
    return out


# --- each rule catches what it is for ---------------------------------------------------


def test_the_rules_catch_constructed_offenders():
    files = {"small.py": "x = 1\n", "big.py": "x = 1\n" * 501}
    assert too_long(files) == [(501, "big.py")]
    names = {"a", "b", "c"}
    assert architecture_lists('ARCHS = ("a", "b")\n', names) == [1]
    assert architecture_lists('x = 1\nif k in {"c": 1, "a": 2}: pass\n', names) == [2]
    assert architecture_lists('arch = "a"\nx = ["a", "z"]\n', names) == []
    assert only_reexports('"""doc"""\nfrom .m import f\n__all__ = ["f"]\n')
    assert not only_reexports('from .m import f\n\n\ndef g():\n    return f()\n')
    assert missing_return_types("def f(x):\n    pass\n\n\ndef _g(): pass\n") == ["f (1)"]
    assert missing_return_types("class A:\n    def m(self): pass\n"
                                "    def n(self) -> int: return 1\n") == ["A.m (2)"]


# --- the package -------------------------------------------------------------------------


def test_no_module_is_over_about_500_lines():
    files = sources()
    longest = max((len(t.splitlines()), f) for f, t in files.items())
    print(f"largest module: cablerepro/{longest[1]}, {longest[0]} lines")
    assert too_long(files) == []


def test_only_the_registry_lists_the_architectures():
    names = set(models.ARCHITECTURES)
    assert {"paper", "kin", "unet", "frame"} <= names
    found = {f: lines for f, t in sources().items() if (lines := architecture_lists(t, names))}
    assert found == {}, f"architectures listed outside the registry: {found}"


def test_every_architecture_registered_by_its_own_module():
    for name, arch in models.ARCHITECTURES.items():
        module = arch.model.__module__
        assert module.startswith("cablerepro.models."), (name, module)
        assert arch.config.__module__ == module, name


@pytest.mark.parametrize("command", ["train", "ablation", "evaluate"])
def test_the_commands_offer_exactly_the_registered_architectures(command):
    from cablerepro.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    arch = next(a for a in sub._actions if a.dest in ("arch", "compare_arch"))
    assert sorted(arch.choices) == sorted(models.ARCHITECTURES)


def test_no_module_only_reexports():
    """A package's `__init__` gathers its modules; any other module must do something."""
    found = [f for f, t in sources().items()
             if not f.endswith("__init__.py") and only_reexports(t)]
    assert found == []


def test_every_public_function_has_a_return_type():
    found = {f: m for f, t in sources().items() if (m := missing_return_types(t))}
    assert found == {}
