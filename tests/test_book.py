"""The book's spec and build helpers; chapters with datasets missing render gaps."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest
import yaml

from nvslib import book

REPO = Path(__file__).resolve().parents[1]
SPEC = yaml.safe_load((REPO / "book" / "chapters.yml").read_text())


def parameter_names(notebook: Path) -> set[str]:
    nb = json.loads(notebook.read_text())
    cell = next(c for c in nb["cells"] if "parameters" in c.get("metadata", {}).get("tags", []))
    tree = ast.parse("".join(cell["source"]))
    return {t.id for node in tree.body if isinstance(node, ast.Assign) for t in node.targets}


@pytest.mark.parametrize("chapter", SPEC["chapters"], ids=lambda c: c["name"])
def test_spec_parameters_exist_in_their_notebook(chapter):
    """A typo in book/chapters.yml would silently run a chapter with its small defaults."""
    source = REPO / chapter["notebook"]
    assert source.is_file()
    unknown = set(chapter.get("parameters", {})) - parameter_names(source)
    assert not unknown, f"{chapter['name']}: {unknown} are not parameters of {source.name}"
    toc = (REPO / "_toc.yml").read_text()
    assert chapter["output"].removesuffix(".ipynb") in toc


def test_notebook_sources_are_stripped():
    for path in sorted((REPO / "notebooks").glob("*.ipynb")):
        nb = json.loads(path.read_text())
        assert not any(c.get("outputs") for c in nb["cells"]), path.name


def test_tagging_hides_injected_parameters(tmp_path):
    nb = {"cells": [{"cell_type": "code", "metadata": {"tags": ["parameters"]}, "source": "a = 1", "outputs": []},
                    {"cell_type": "code", "metadata": {"tags": ["injected-parameters"]}, "source": "a = 2", "outputs": []},
                    {"cell_type": "markdown", "metadata": {}, "source": "text"}], "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path = tmp_path / "x.ipynb"
    path.write_text(json.dumps(nb))
    book._tag_cells(path)
    cells = json.loads(path.read_text())["cells"]
    assert "remove-cell" in cells[0]["metadata"]["tags"] and "hide-cell" in cells[1]["metadata"]["tags"]
    assert cells[2]["metadata"] == {"tags": []}


def test_missing_dataset_is_a_marked_gap(tmp_path, monkeypatch):
    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    loaded, missing = book.load_datasets(["corridor", "sfu"])
    assert not loaded and set(missing) == {"corridor", "sfu"}
    text = book.provenance(loaded, missing, [], {})
    assert "*Dataset `sfu` missing* (shown as n/a)" in text


@pytest.mark.parametrize("name", ["04_grid", "08_uncertainty"])
def test_chapter_runs_with_no_dataset_present(tmp_path, monkeypatch, name):
    papermill = pytest.importorskip("papermill")
    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    out = tmp_path / f"{name}.ipynb"
    papermill.execute_notebook(str(REPO / "notebooks" / f"{name}.ipynb"), str(out), kernel_name="python3",
                               progress_bar=False, cwd=str(REPO))
    text = out.read_text()
    assert "missing* (shown as n/a)" in text


def test_a_chapter_run_twice_gives_identical_outputs(tmp_path, corridor):
    """Same parameters and seeds: the same bytes in every output (tables, figures), cold then warm cache."""
    papermill = pytest.importorskip("papermill")
    from conftest import SHARED_DATA

    outputs = []
    for run in ("cold", "warm"):
        out = tmp_path / f"{run}.ipynb"
        papermill.execute_notebook(str(REPO / "notebooks" / "04_grid.ipynb"), str(out), kernel_name="python3",
                                   progress_bar=False, cwd=str(REPO), parameters={"ks": [10, 20]})
        nb = json.loads(out.read_text())
        outputs.append([o.get("data", o.get("text")) for c in nb["cells"] if c["cell_type"] == "code" for o in c["outputs"]])
    assert outputs[0] == outputs[1]
    assert any("text/html" in (o or {}) for o in outputs[0] if isinstance(o, dict))
    del SHARED_DATA


def test_first_page_states_every_dataset_scene_prior():
    """The assumptions table on the book's first page is the registry's, word for word."""
    from nvslib import datasets

    intro = (REPO / "book" / "intro.md").read_text()
    for spec in datasets.DATASETS.values():
        assert f"| {spec.title} | {spec.scene.describe()} | {spec.scene.note} |" in intro, spec.name
