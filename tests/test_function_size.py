"""No function that does too much: every function of ``src/camgeo`` fits in 120 lines of code.

Regression test for issue 15 ("Functions that do too much"): ``bundle_adjust`` ran to 314
lines, ``_read_opencv`` to 202 and ``find_camera_pose`` to 174. A line of code is a line of
the body that is neither blank nor a comment, the docstring left out. Ruff's C901 (in
``pyproject.toml``) bounds the branching; this bounds the length.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "camgeo"
MAX_CODE_LINES = 120


def code_lines(source: str) -> dict[str, int]:
    """``{"qualified.name": lines of code}`` of every function in a module's source."""
    lines = source.splitlines()
    sizes = {}

    def visit(node, prefix):
        for child in ast.iter_child_nodes(node):
            name = f"{prefix}{getattr(child, 'name', '')}"
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                body = child.body
                first = body[0]
                docstring = isinstance(first, ast.Expr) and isinstance(
                    getattr(first, "value", None), ast.Constant
                )
                start = body[1].lineno if docstring and len(body) > 1 else first.lineno
                text = (
                    lines[start - 1 : child.end_lineno]
                    if not (docstring and len(body) == 1)
                    else []
                )
                sizes[name] = sum(1 for t in text if t.strip() and not t.strip().startswith("#"))
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                visit(child, f"{name}.")

    visit(ast.parse(source), "")
    return sizes


@pytest.mark.parametrize(
    "path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: str(p.relative_to(PACKAGE))
)
def test_no_function_is_over_120_lines_of_code(path):
    long = {
        name: size
        for name, size in code_lines(path.read_text(encoding="utf-8")).items()
        if size > MAX_CODE_LINES
    }
    assert not long, f"{path.relative_to(PACKAGE)}: over {MAX_CODE_LINES} lines of code: {long}"


def test_the_count_leaves_out_docstrings_comments_and_blank_lines():
    body = "\n".join(f"    x{i} = {i}  # a value" for i in range(MAX_CODE_LINES + 1))
    source = f'def long():\n    """Doc.\n\n    More.\n    """\n    # a comment\n\n{body}\n'
    source += 'class A:\n    def short(self):\n        """Only a docstring."""\n'
    sizes = code_lines(source)
    assert sizes == {"long": MAX_CODE_LINES + 1, "A.short": 0}
