"""The code lints clean: ruff (pyflakes's unused and undefined names, pycodestyle's errors; ``[tool.ruff]`` of
pyproject.toml) over the library, the tests, the benchmarks, the book's extension and the example plugin."""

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
