"""Module headers that state, and no references to documents outside the repository.

Regression test for issue 15 ("Headers that state, docs that explain"): module docstrings
ran to 168 lines, and the code cited "DESIGN", a document that is not in the repository.
A module header says what the module holds (a solver's: the equation, the paper, the
preconditions) in at most 15 lines; the narrative lives in the pages under ``docs/``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "camgeo"
MAX_HEADER_LINES = 15

BINARY = {".so", ".pyd", ".pyc", ".o", ".a", ".dll", ".dylib"}
MODULES = sorted(PACKAGE.rglob("*.py"))


def header_lines(path: Path) -> int:
    """The number of lines of a module's docstring (0 without one)."""
    docstring = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")), clean=False)
    return len(docstring.splitlines()) if docstring else 0


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_module_header_is_short(path):
    lines = header_lines(path)
    assert lines <= MAX_HEADER_LINES, (
        f"{path.relative_to(SRC)}: module docstring has {lines} lines; at most "
        f"{MAX_HEADER_LINES} (move the narrative into a page under docs/)"
    )


def test_header_count_sees_long_docstrings(tmp_path):
    module = tmp_path / "long.py"
    module.write_text('"""' + "line\n" * 20 + '"""\n\nx = 1\n', encoding="utf-8")
    assert header_lines(module) == 20
    (tmp_path / "none.py").write_text("x = 1\n", encoding="utf-8")
    assert header_lines(tmp_path / "none.py") == 0


def test_no_source_file_cites_design():
    # The rules are stated in place or in docs/ (docs/architecture.md, "Design rules").
    offenders = [
        f"{path.relative_to(SRC)}:{number}"
        for path in sorted(SRC.rglob("*"))
        if path.is_file() and path.suffix not in BINARY and "__pycache__" not in path.parts
        for number, line in enumerate(
            path.read_text(encoding="utf-8", errors="replace").splitlines(), 1
        )
        if "DESIGN" in line
    ]
    assert not offenders, f"files under src/ cite DESIGN: {offenders}"
