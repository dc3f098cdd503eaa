"""The code lints clean: ruff with ``[tool.ruff.lint]`` of pyproject.toml (pyflakes, pycodestyle's errors, import order,
bugbear, pyupgrade; what ``make lint`` and ``.ci/run`` run) over the library, the tests, the benchmarks, the book's extension and the example plugin."""

from __future__ import annotations

import subprocess

import pytest
from conftest import REPO

pytest.importorskip("ruff")


def test_ruff_finds_nothing():
    from ruff.__main__ import find_ruff_bin

    out = subprocess.run([find_ruff_bin(), "check", "--no-cache", "src", "tests", "benchmarks", "book/_ext", "examples"],
                         cwd=REPO, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_ruff_is_seen_to_find_an_unused_import(tmp_path):
    from ruff.__main__ import find_ruff_bin

    bad = tmp_path / "bad.py"
    bad.write_text("import os\n")
    out = subprocess.run([find_ruff_bin(), "check", "--no-cache", "--config", str(REPO / "pyproject.toml"), str(bad)],
                         capture_output=True, text=True)
    assert out.returncode == 1 and "F401" in out.stdout, out.stdout + out.stderr


def test_the_library_raises_its_own_errors():
    """Every ``raise`` in ``src/nvslib`` raises one of :mod:`nvslib.errors`' classes (so the command line prints
    it on one line and a caller can catch ``NvslibError``), a re-raise, ``NotImplementedError`` in an abstract
    method, the build's ``Stopped``, or the reproduction check's ``AssertionError`` (a notebook's assertion)."""
    import ast

    from nvslib import errors

    own = {name for name, value in vars(errors).items() if isinstance(value, type) and issubclass(value, Exception)}
    allowed = own | {"NotImplementedError", "Stopped", "AssertionError"}
    found = []
    for path in (REPO / "src" / "nvslib").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                call = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                name = call.id if isinstance(call, ast.Name) else call.attr if isinstance(call, ast.Attribute) else ""
                if name[:1].isupper() and name not in allowed:
                    found.append(f"{path.relative_to(REPO)}:{node.lineno} raises {name}")
    assert not found, found


def test_ruff_holds_the_import_order_and_bugbear(tmp_path):
    """The rule set is the one pyproject.toml names: isort's import order and bugbear's closure-over-a-loop check."""
    from ruff.__main__ import find_ruff_bin

    bad = tmp_path / "bad.py"
    bad.write_text("import sys\nimport os\n\nprint(os, sys)\nfs = []\nfor i in range(3):\n    fs.append(lambda: i)\n")
    out = subprocess.run([find_ruff_bin(), "check", "--no-cache", "--config", str(REPO / "pyproject.toml"), str(bad)],
                         capture_output=True, text=True)
    assert out.returncode == 1 and "I001" in out.stdout and "B023" in out.stdout, out.stdout + out.stderr
