"""The book's code examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def python_blocks(markdown: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", markdown.read_text(), flags=re.S)


def test_reproduce_page_example_runs(monkeypatch):
    from nvslib import datasets
    from nvslib.descriptors.base import DESCRIPTORS

    monkeypatch.setattr(DESCRIPTORS, "classes", dict(DESCRIPTORS.classes))  # the example registers a descriptor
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
