"""What a release carries: one version everywhere (``nvslib --version``, the package, CITATION.cff, the changelog's
first entry), the MIT licence, a citation file that validates, and the default profile a plain ``make book`` builds."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import yaml

from conftest import REPO

import nvslib


def test_one_version_everywhere():
    out = subprocess.run([sys.executable, "-m", "nvslib.cli", "--version"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == f"nvslib {nvslib.__version__}", out
    assert tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"] == nvslib.__version__ == "0.2.0"
    assert yaml.safe_load((REPO / "CITATION.cff").read_text())["version"] == nvslib.__version__
    first = next(line for line in (REPO / "CHANGELOG.md").read_text().splitlines() if line.startswith("## "))
    assert first.startswith(f"## {nvslib.__version__} ")


def test_the_licence_and_a_citation_file_that_validates(tmp_path):
    assert (REPO / "LICENSE").read_text().startswith("MIT License")
    cffconvert = Path(sys.executable).parent / "cffconvert"
    if not cffconvert.is_file():
        pytest.skip("cffconvert is installed by make setup")
    good = subprocess.run([str(cffconvert), "--validate", "-i", str(REPO / "CITATION.cff")], capture_output=True, text=True)
    assert good.returncode == 0 and "valid" in good.stdout, good.stdout + good.stderr
    bad = tmp_path / "CITATION.cff"
    bad.write_text((REPO / "CITATION.cff").read_text().replace("cff-version: 1.2.0", "cff-version: 1.2.0\nbogus: 1"))
    refused = subprocess.run([str(cffconvert), "--validate", "-i", str(bad)], capture_output=True, text=True)
    assert refused.returncode != 0  # the validator can fail
    paper = yaml.safe_load((REPO / "CITATION.cff").read_text())["references"][0]
    assert paper["title"] == "Systematic Evaluation of Novel View Synthesis for Video Place Recognition"
    assert [a["family-names"] for a in paper["authors"]] == ["Mahmud", "Islam", "Lyons"]
    intro = (REPO / "book" / "intro.md").read_text()  # the book's first page says how to cite
    assert "## How to cite" in intro and paper["title"] in intro and "CITATION.cff" in intro


def test_a_plain_build_is_the_paper_profile_named_first_and_the_plan_says_what_full_adds(tmp_path, monkeypatch, capsys):
    """``make book`` with no arguments: the ``paper`` profile, said in the first lines (before anything is fetched
    or planned); the plan's last line names what ``--profile full`` would add and its time here."""
    from nvslib.book import build

    monkeypatch.delenv("NVSLIB_PROFILE", raising=False)
    spec = tmp_path / "chapters.yml"
    spec.write_text(yaml.safe_dump({"chapters": [{"name": "descriptors", "part": "beyond", "notebook": "notebooks/07_descriptors.ipynb",
                                                  "output": "book/results/07_descriptors.ipynb",
                                                  "parameters": {"datasets": ["corridor"], "descriptors_used": ["sad", "cosplace"]}}]}))
    monkeypatch.setattr(build, "fetch_inputs", lambda *a: {})
    monkeypatch.setattr(build, "plan_lines", lambda chapters, jobs=None, measured=None: [])
    assert build.main(["--spec", str(spec), "--plan", "--jobs", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("[book] profile"))
    assert first <= 2 and lines[first].startswith("[book] profile paper (the default;"), lines
    full = [line for line in lines if line.startswith("[plan] the full profile runs every registered descriptor")]
    assert len(full) == 1 and re.search(r"about \d+ min of wall time here", full[0]) and "--profile full" in full[0]
    assert re.search(r": \d+ more chapter x descriptor runs here \((.*hog.*)\)", full[0]), full[0]
    assert re.search(r"those of [a-z, -]*cosplace[a-z, -]* once their weights are on disk", full[0]), full[0]  # offline
