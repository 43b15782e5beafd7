"""Every script in examples/ runs at a small size, and the README's quick start and commands hold.

An example takes ``--quick`` (small inputs, seconds) and ``--output DIR``
(where its pictures go); ``CAMGEO_EXAMPLES_QUICK=1`` says the same to code
that reads the environment. Every PNG it writes must decode and not be blank.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(p for p in (ROOT / "examples").glob("*.py") if not p.name.startswith("_"))
README = ROOT / "README.md"


def _block_after(marker: str, text: str) -> str:
    """The content of the first fenced code block after ``<!-- marker -->``."""
    match = re.search(rf"<!-- {re.escape(marker)} -->\s*```[a-z]*\n(.*?)```", text, re.DOTALL)
    assert match is not None, f"README.md has no code block after <!-- {marker} -->"
    return match.group(1)


def _environment() -> dict[str, str]:
    env = dict(os.environ, CAMGEO_EXAMPLES_QUICK="1", MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT / "src"), env.get("PYTHONPATH")]))
    return env


@pytest.mark.parametrize(
    "script",
    EXAMPLES or [pytest.param(None, marks=pytest.mark.skip(reason="no scripts in examples/ yet"))],
    ids=[path.stem for path in EXAMPLES] or None,
)
def test_example_runs_quick_and_writes_pictures(script, tmp_path):
    import cv2

    done = subprocess.run(
        [sys.executable, str(script), "--quick", "--output", str(tmp_path)],
        capture_output=True,
        text=True,
        env=_environment(),
        cwd=tmp_path,
        stdin=subprocess.DEVNULL,
        timeout=300,
    )
    assert done.returncode == 0, f"{script.name} failed:\n{done.stdout}\n{done.stderr}"
    pictures = sorted(tmp_path.rglob("*.png"))
    assert pictures, f"{script.name} wrote no PNG into --output"
    for picture in pictures:
        image = cv2.imread(str(picture), cv2.IMREAD_UNCHANGED)
        assert image is not None, f"{picture.name} does not decode"
        assert image.size > 0 and image.std() > 0, f"{picture.name} is blank"
    assert not list(tmp_path.rglob("*.tmp")), "a temporary file of the atomic writer was left"


def test_readme_quick_start_runs_and_prints_what_it_says():
    text = README.read_text(encoding="utf-8")
    code = _block_after("quickstart", text)
    expected = _block_after("quickstart-output", text)
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(code, "README.md (quick start)", "exec"), {"__name__": "__readme__"})

    def lines(text):
        return [" ".join(line.split()) for line in text.strip().splitlines()]

    assert lines(printed.getvalue()) == lines(expected)


def test_readme_has_the_two_setup_commands_that_ci_runs():
    text = README.read_text(encoding="utf-8")
    install = _block_after("setup-command: install", text).strip()
    test = _block_after("setup-command: test", text).strip()
    assert install == "pip install . && camgeo calibrate --demo"
    assert test == 'pip install torch==2.13.0 && pip install -e ".[test]" && pytest'
    assert text.count("<!-- setup-command:") == 2
    # .ci/run extracts the commands from README.md itself: check it finds these two.
    done = subprocess.run(
        ["bash", str(ROOT / ".ci" / "run"), "--print-commands"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [install, test]
