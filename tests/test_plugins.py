"""Plugins by entry point, installed for real: the example plugin in a fresh environment (nvslib from its wheel),
listed, evaluated, in a grid and in the book; uninstalled, gone; a plugin that raises on import, one warning."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
from conftest import REPO, build_wheel_venv, run_installed

PLUGIN = REPO / "examples" / "nvslib-example-plugin"


def pip(venv, *args):
    out = subprocess.run([sys.executable, "-m", "pip", "--python", str(venv["python"]), *args, "-q"], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    return out


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    """nvslib from its wheel and the example plugin from its own directory (pip, no build isolation: the
    environment's setuptools builds it; no index: nothing is downloaded)."""
    env = build_wheel_venv(tmp_path_factory.mktemp("plugin"))
    pip(env, "install", "--no-deps", "--no-build-isolation", "--no-index", str(PLUGIN))
    return env


def test_the_example_plugin_is_listed_with_its_version_and_evaluates_corridor(venv, tmp_path):
    env = {"NVSLIB_CACHE": str(tmp_path / "cache"), "NVSLIB_OFFLINE": "1"}
    out = run_installed(venv, "descriptors", env=env)
    assert out.returncode == 0, out.stderr
    row = next(line for line in out.stdout.splitlines() if line.lstrip().startswith("gradient-thumbnail"))
    assert "nvslib-example-plugin 0.1.0" in row and "plugin" in row
    out = run_installed(venv, "evaluate", "--dataset", "corridor", "--descriptor", "gradient-thumbnail", "--json", env=env)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["descriptor"] == "gradient-thumbnail" and 0 < result["auc"] < 1
    key = run_installed(venv, "-c", "from nvslib import descriptors; d = descriptors.get('gradient-thumbnail'); "
                        "print(d.plugin, d.config_hash, type(d).__mro__[1].__name__)", program=[str(venv["python"])], env=env)
    assert key.stdout.split()[:2] == ["nvslib-example-plugin", "0.1.0"], key.stderr  # its version is in its cache keys
    print(f"gradient-thumbnail on Corridor: AUC {result['auc']:.4f}")


def test_the_example_plugin_runs_in_a_grid_and_in_the_book(venv, tmp_path):
    env = {"NVSLIB_CACHE": str(tmp_path / "cache"), "NVSLIB_OFFLINE": "1", "MPLBACKEND": "Agg"}
    out = run_installed(venv, "grid", "--dataset", "corridor", "--descriptor", "gradient-thumbnail", "--k", "10", "--level",
                        "small", "--seed", "0", "1", "--out", str(tmp_path / "grid.csv"), env=env)
    assert out.returncode == 0, out.stderr
    assert "gradient-thumbnail" in out.stdout and len((tmp_path / "grid.csv").read_text().splitlines()) == 3
    root = tmp_path / "book"  # a copy of the book's sources: the build writes its pages there
    for part in ("book", "notebooks", "_config.yml", "_toc.yml"):
        (shutil.copytree if (REPO / part).is_dir() else shutil.copy)(REPO / part, root / part)
    shutil.rmtree(root / "book" / "results", ignore_errors=True)
    out = run_installed(venv, "-m", "nvslib.book", "--root", str(root), "--only", "baseline", "--profile", "quick",
                        "--descriptor", "gradient-thumbnail", "--param", "datasets=[corridor]", "--no-html", "--jobs", "1",
                        program=[str(venv["python"])], env=env, timeout=900)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    page = (root / "book" / "results" / "01_baseline.ipynb").read_text()
    assert "GradThumb" in page and "gradient-thumbnail" in page  # its column, and the provenance box
    assert "Parameters overridden for this build" in page


def test_uninstalled_it_is_gone_and_a_plugin_that_raises_is_one_warning(venv, tmp_path):
    pip(venv, "uninstall", "-y", "nvslib-example-plugin")
    broken = tmp_path / "broken"
    (broken / "src" / "broken_plugin").mkdir(parents=True)
    (broken / "src" / "broken_plugin" / "__init__.py").write_text("raise RuntimeError('this plugin is broken')\n")
    (broken / "pyproject.toml").write_text(
        '[build-system]\nrequires = ["setuptools"]\nbuild-backend = "setuptools.build_meta"\n'
        '[project]\nname = "broken-plugin"\nversion = "9.9"\n'
        '[project.entry-points."nvslib.descriptors"]\nbroken = "broken_plugin:Broken"\n'
        '[tool.setuptools.packages.find]\nwhere = ["src"]\n')
    pip(venv, "install", "--no-deps", "--no-build-isolation", "--no-index", str(broken))
    out = run_installed(venv, "descriptors", env={"NVSLIB_OFFLINE": "1"})
    assert out.returncode == 0, out.stderr
    assert "gradient-thumbnail" not in out.stdout and "sad" in out.stdout and "megaloc" in out.stdout
    warnings = [line for line in out.stderr.splitlines() if "plugin" in line]
    assert len(warnings) == 1 and "'broken' (broken-plugin 9.9" in warnings[0] and "this plugin is broken" in warnings[0], out.stderr
    pip(venv, "uninstall", "-y", "broken-plugin")
