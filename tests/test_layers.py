"""The layers of ``docs/architecture.md`` hold: no module imports one of a higher layer.

The table is read from the page itself (its numbered "Layers" list), so the page and
the code cannot drift apart: each backticked path there (``lie/``, ``io/atomic.py``)
names the modules under it, the longest path wins, and every module of
``src/camgeo`` must fall under one. Imports are read with ``ast``, at the top of a
module and inside functions alike (an import on first use still goes upward), and an
import counts the ``__init__`` of every package it runs; an import under
``if TYPE_CHECKING:`` is left out, since it never runs. Beside it: what ``import
camgeo.io.atomic`` and ``import camgeo.lie`` load, and that every function-level import
says why in a comment (issue 15, "Layers that hold").
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "src" / "camgeo"
ARCHITECTURE = ROOT / "docs" / "architecture.md"


def read_layers(text: str) -> dict[str, int]:
    """Path prefix (relative to ``src/camgeo``, e.g. ``"lie/"``) -> layer number, from the page."""
    section = text.split("\n## Layers\n", 1)[1].split("\n## ", 1)[0]
    layers: dict[str, int] = {}
    number = None
    for line in section.splitlines():
        start = re.match(r"(\d+)\. ", line)
        if start:
            number = int(start.group(1))
        elif not line.startswith("   "):
            number = None  # the list ended
        if number is None:
            continue
        for token in re.findall(r"`([^`]+)`", line):
            if token.endswith((".py", "/")):
                assert layers.get(token, number) == number, f"{token} is in two layers"
                layers[token] = number
    return layers


def module_name(path: Path) -> str:
    parts = path.relative_to(SOURCE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str, layers: dict[str, int]) -> int | None:
    """The layer of a module ``camgeo.x.y``: the longest path of the table that holds it."""
    rel = module.split(".")[1:]
    candidates = []
    for prefix, number in layers.items():
        parts = prefix.rstrip("/").removesuffix(".py").split("/")
        if parts[-1] == "__init__":  # a package's own module: ``io/__init__.py`` is camgeo.io
            parts = parts[:-1]
        if prefix.endswith("/") and rel[: len(parts)] == parts:
            candidates.append((len(parts), number))
        elif prefix.endswith(".py") and rel == parts:
            candidates.append((len(parts) + 1, number))  # a file beats its folder
    return max(candidates)[1] if candidates else None


def is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports_of(path: Path, modules: set[str], package: str | None = None) -> list[tuple[int, str]]:
    """``(line, camgeo module)`` for every import that runs, resolved to the module it loads."""
    if package is None:
        package = module_name(path)
        if path.name != "__init__.py":
            package = package.rpartition(".")[0]
    found: list[tuple[int, str]] = []

    def visit(node: ast.AST) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and is_type_checking(child):
                for other in child.orelse:
                    visit_one(other)
                continue
            visit_one(child)

    def visit_one(node: ast.AST) -> None:
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[: len(anchor) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            for alias in node.names:
                full = f"{base}.{alias.name}"
                found.append((node.lineno, full if full in modules else base))
        visit(node)

    visit(ast.parse(path.read_text(), filename=str(path)))
    return [(line, name) for line, name in found if name.split(".")[0] == "camgeo"]


def runs(target: str, importer: str) -> list[str]:
    """The modules an import of ``target`` runs: it and each package above it, less the
    importer's own packages (which ran before the importer could)."""
    own = {importer.rsplit(".", i)[0] for i in range(importer.count(".") + 1)}
    parts = target.split(".")
    return [
        name for name in (".".join(parts[:i]) for i in range(2, len(parts) + 1)) if name not in own
    ]


def source_modules() -> dict[str, Path]:
    return {module_name(path): path for path in sorted(SOURCE.rglob("*.py"))}


LAYERS = read_layers(ARCHITECTURE.read_text())
MODULES = source_modules()


def test_the_page_lists_eight_layers():
    assert sorted(set(LAYERS.values())) == list(range(1, 9))
    assert LAYERS["lie/"] == 2 and LAYERS["io/atomic.py"] == 1 and LAYERS["testing/"] == 8


def test_every_module_has_a_layer():
    missing = [name for name in MODULES if layer_of(name, LAYERS) is None]
    assert not missing, f"modules outside the layer table of docs/architecture.md: {missing}"


def test_no_import_goes_upward():
    names = set(MODULES)
    upward = []
    for name, path in MODULES.items():
        own = layer_of(name, LAYERS)
        for line, target in imports_of(path, names):
            for loaded in runs(target, name):
                other = layer_of(loaded, LAYERS)
                if own is not None and other is not None and other > own:
                    rel = path.relative_to(ROOT)
                    via = "" if loaded == target else f" through {loaded}"
                    upward.append(
                        f"{rel}:{line} (layer {own}) imports {target}{via} (layer {other})"
                    )
    assert not upward, "imports that go up a layer:\n" + "\n".join(upward)


def test_the_checker_sees_function_level_relative_and_parent_package_imports(tmp_path):
    fake = tmp_path / "lie" / "so3.py"
    fake.parent.mkdir()
    fake.write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from camgeo.optim import Problem\n"
        "def f():\n    from ..camera import camera\n    import camgeo.testing.scenes\n"
    )
    found = imports_of(fake, set(MODULES), package="camgeo.lie")
    assert found == [(5, "camgeo.camera.camera"), (6, "camgeo.testing.scenes")]
    assert runs("camgeo.testing.scenes", "camgeo.lie.so3") == [
        "camgeo.testing",
        "camgeo.testing.scenes",
    ]


def run_python(code: str) -> str:
    env = {"PYTHONPATH": str(ROOT / "src"), "PATH": "", "PYTHONNOUSERSITE": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    return out.stdout


LOADED = (
    "import sys, {module}\n"
    "print(' '.join(sorted(m for m in sys.modules if m.split('.')[0] == 'camgeo')))"
)


@pytest.mark.parametrize(
    ("module", "allowed"),
    [
        # issue 15: io/__init__ imported calibration_files, and with it camera/ and lie/
        ("camgeo.io.atomic", {"camgeo.io", "camgeo.io.atomic", "camgeo._validation"}),
        # issue 15: the root __init__ imported calibration and pose, 58 modules in all
        ("camgeo.lie", {"camgeo.lie", "camgeo.lie.so3", "camgeo.lie.se3", "camgeo._validation"}),
    ],
)
def test_a_low_layer_loads_only_what_it_needs(module, allowed):
    loaded = set(run_python(LOADED.format(module=module)).split())
    allowed = allowed | {"camgeo", "camgeo._backend", "camgeo._lazy"}
    assert loaded <= allowed, f"import {module} also loads {sorted(loaded - allowed)}"


def function_level_imports(path: Path) -> list[ast.stmt]:
    tree = ast.parse(path.read_text(), filename=str(path))
    functions = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]
    found = {
        node.lineno: node
        for function in functions
        for node in ast.walk(function)
        if isinstance(node, ast.Import | ast.ImportFrom)
    }
    return [found[line] for line in sorted(found)]


def says_why(lines: list[str], node: ast.stmt) -> bool:
    """A comment on the import's lines, or just above the run of imports it belongs to."""
    if any("#" in line for line in lines[node.lineno - 1 : node.end_lineno]):
        return True
    above = node.lineno - 2
    while above >= 0 and lines[above].strip().startswith(("import ", "from ")):
        above -= 1
    return above >= 0 and lines[above].strip().startswith("#")


def test_every_function_level_import_says_why():
    """Issue 15: an import inside a function hides a cost or a cycle; the comment names it."""
    silent = []
    for path in MODULES.values():
        lines = path.read_text().splitlines()
        for node in function_level_imports(path):
            if not says_why(lines, node):
                rel = path.relative_to(ROOT)
                silent.append(f"{rel}:{node.lineno}: {lines[node.lineno - 1].strip()}")
    assert not silent, "function-level imports without a comment saying why:\n" + "\n".join(silent)
