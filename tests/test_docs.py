"""The book's code examples run as written."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def python_blocks(markdown: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", markdown.read_text(), flags=re.S)


def test_reproduce_page_example_runs(monkeypatch):
    from nvslib import datasets
    from nvslib.descriptors.base import DESCRIPTORS

    monkeypatch.setattr(DESCRIPTORS, "_classes", dict(DESCRIPTORS.classes))  # the example registers a descriptor
    fixture = datasets.load("rendered")  # 120 places rendered by nvslib: room for k = 50
    namespace = {"reference_paths": fixture.reference_paths, "query_paths": fixture.query_paths,
                 "gt_hard": fixture.gt_hard, "gt_soft": fixture.gt_soft}
    blocks = python_blocks(REPO / "book" / "reproduce.md")
    assert blocks, "book/reproduce.md has no python example"
    for block in blocks:
        exec(compile(block, "book/reproduce.md", "exec"), namespace)
    grid = namespace["grid"]
    assert set(grid.descriptor) == {"tiny-grey", "sad"} and set(grid.k) == {10, 50} and set(grid.seed) == {0, 1, 2}
    assert np.isfinite(grid.auc).all()


def rerun_commands() -> list[str]:
    """The commands of the README's and the reproduce page's rerun sections, as written."""
    commands = []
    for path, heading in (("README.md", "## Rerun a chapter"), ("book/reproduce.md", "## Rerun a chapter with your own parameters")):
        text = (REPO / path).read_text()
        section = text[text.index(heading):].split("\n## ", 1)[0]
        for block in re.findall(r"```bash\n(.*?)```", section, re.S):
            commands += [line for line in block.replace("\\\n", " ").splitlines() if line.strip() and not line.startswith("#")]
    return commands


def test_the_documented_rerun_commands_run_verbatim(tmp_path, town):
    """Every rerun command of the README and the reproduce page, verbatim, in a scratch copy of the book's sources
    (the checkout's .venv linked in; the book build pointed at the copy; the session's rendered town in the cache
    they share): each succeeds, and the book's --param run rebuilds its page with the new value and names it in the
    provenance box."""
    import shutil
    import subprocess

    commands = rerun_commands()
    assert len(commands) == 6 and any("--param" in c for c in commands)
    scratch = tmp_path / "scratch"
    for part in ("book", "notebooks"):
        shutil.copytree(REPO / part, scratch / part, ignore=shutil.ignore_patterns("results"))
    for part in ("_config.yml", "_toc.yml"):
        shutil.copy(REPO / part, scratch / part)
    (scratch / ".venv").symlink_to(REPO / ".venv")
    env = {**os.environ, "NVSLIB_BOOK_ROOT": str(scratch), "NVSLIB_DATA": str(tmp_path / "empty"), "NVSLIB_OFFLINE": "1",
           "MPLBACKEND": "Agg"}
    for command in dict.fromkeys(commands):  # the two pages share their commands: each runs once
        out = subprocess.run(command, shell=True, cwd=scratch, env=env, capture_output=True, text=True, timeout=1200)
        assert out.returncode == 0, (command, out.stdout[-2000:], out.stderr[-2000:])
    page = (scratch / "book" / "results" / "04_grid.ipynb").read_text()
    assert "Parameters overridden for this build" in page and "ks = [10, 50]" in page
