"""ruff (configured in pyproject.toml, [tool.ruff]) passes on the whole repository.

A lint regression then fails the README's test command and CI like any other test. ruff is in the
``test`` extra; the test is skipped only when it is not installed.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _ruff_command() -> list[str] | None:
    """How to run ruff: the module of this interpreter, else the binary next to it or on PATH."""
    if importlib.util.find_spec("ruff") is not None:
        return [sys.executable, "-m", "ruff"]
    beside = Path(sys.executable).with_name("ruff")
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("ruff")
    return [found] if found else None


def test_ruff_check_passes_on_the_repository():
    command = _ruff_command()
    if command is None:
        pytest.skip("ruff is not installed (it is in the 'test' extra: pip install -e '.[test]')")
    result = subprocess.run(
        [*command, "check", "--no-cache", "--output-format", "concise", str(ROOT)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, f"ruff check failed (exit {result.returncode}):\n{result.stdout}{result.stderr}"
