"""The project's own lint settings hold: ruff (pyproject ``[tool.ruff]``) over the whole tree, mypy
(``[tool.mypy]``) over the modules its ``files`` lists, and no function over `MAX_FUNCTION_LINES` lines."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _tool(name: str) -> str:
    path = shutil.which(name) or str(Path(sys.executable).with_name(name))
    if not Path(path).exists():
        pytest.skip(f"{name} is not installed (it is in the test extra)")
    return path


def test_ruff_finds_nothing():
    proc = subprocess.run([_tool("ruff"), "check", "--no-cache", str(ROOT)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_mypy_finds_nothing():
    # the files and settings are pyproject's [tool.mypy]; no cache, so a stale one cannot hide an error
    proc = subprocess.run([_tool("mypy"), "--no-incremental", "--cache-dir", "/dev/null"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "no issues found in" in proc.stdout


#: Longest function body (lines from ``def`` to its last line) in the package.
MAX_FUNCTION_LINES = 80


def test_no_function_is_longer_than_the_limit():
    import ast

    long = []
    for path in sorted((ROOT / "skydesign").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, "split these functions:\n" + "\n".join(long)
