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
    assert tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"] == nvslib.__version__
    assert re.fullmatch(r"\d+\.\d+\.\d+", nvslib.__version__)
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


ACTIONLINT = REPO / ".venv" / "opt" / "actionlint" / "node_modules" / "actionlint" / "node.cjs"  # make setup's


def actionlint(*files: Path) -> subprocess.CompletedProcess:
    import os
    import shutil

    if shutil.which("node") is None or not ACTIONLINT.exists():
        if os.environ.get("CI"):
            pytest.fail(f"actionlint is missing ({ACTIONLINT}; node {shutil.which('node')}): make setup installs it with npm")
        pytest.skip("actionlint is not installed (make setup installs it where npm is)")
    return subprocess.run(["node", str(REPO / "tests" / "actionlint.cjs"), str(ACTIONLINT), *map(str, files)],
                          capture_output=True, text=True, timeout=120)


def test_the_pages_workflow_passes_actionlint_and_builds_the_paper_profile(tmp_path):
    """``.github/workflows/book.yml`` is valid (actionlint finds nothing), builds the ``paper`` profile with ``make
    book`` and deploys ``_build/html`` to GitHub Pages; actionlint is seen to refuse a broken copy."""
    workflows = sorted((REPO / ".github" / "workflows").glob("*.yml"))
    assert [w.name for w in workflows] == ["book.yml"]
    out = actionlint(*workflows)
    assert out.returncode == 0, out.stdout + out.stderr
    flow = yaml.safe_load(workflows[0].read_text())
    steps = [s.get("run", "") + s.get("uses", "") for s in flow["jobs"]["build"]["steps"]]
    assert 'make book BOOK_ARGS="--profile paper"' in steps and any(s.startswith("actions/upload-pages-artifact") for s in steps)
    assert any(s.get("uses", "").startswith("actions/deploy-pages") for s in flow["jobs"]["deploy"]["steps"])
    broken = tmp_path / "broken.yml"
    broken.write_text(workflows[0].read_text().replace("needs: build", "needs: no-such-job")
                      .replace("${{ steps.deployment.outputs.page_url }}", "${{ github.no_such_property }}"))
    out = actionlint(broken)
    assert out.returncode == 1 and "no-such-job" in out.stdout and "no_such_property" in out.stdout, out.stdout


def test_make_publish_pushes_the_built_book_with_ghp_import():
    """``make publish`` (for a fork without Actions) builds the book, then ``ghp-import`` pushes ``_build/html``; the
    target is in the Makefile and ghp-import is installed by make setup."""
    makefile = (REPO / "Makefile").read_text()
    assert re.search(r"^publish: book\n\t\$\(PY\) -m ghp_import --no-jekyll --push --force _build/html$", makefile, re.M)
    out = subprocess.run([sys.executable, "-m", "ghp_import", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "gh-pages" in out.stdout
