"""Your dataset and your descriptor in every table of the book: a dataset folder made by the test (VPR-methods-evaluation's
layout, Corridor's images under UTM names) given with ``--dataset`` and a descriptor plugin installed as a distribution
by the test (the example plugin, ``pip install --target``) given with ``--descriptor``, through every chapter that runs
a list of datasets (the quick profile, cut to Corridor beside the folder). The folder's row is in every table that
shows Corridor's, except the comparisons with the paper; the plugin's column is in every table that shows SAD's, except
those; Table I and Table IV hold the values ``nvslib evaluate`` and ``nvslib grid`` give for the same folder; no page
shows the test's temporary path."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from conftest import GRID, LABEL, PLUGIN, REPO, run, utm_name  # noqa: F401 - the shared book's inputs

pytest.importorskip("papermill")
bs4 = pytest.importorskip("bs4")

MARKED = f"{LABEL} (not in the paper)"  # its row's label in the tables that compare datasets
PLUGIN_LABEL = "GradThumb"  # the plugin descriptor's label (its class says so; this process does not load it)


def cell_texts(table) -> tuple[list[str], list[str]]:
    """A table's headings and its body's cells (row headings and values: a tidy table names its datasets in a
    column), as shown."""
    heads = [th.get_text(strip=True) for th in table.select("thead th")]
    cells = [cell.get_text(strip=True) for cell in table.select("tbody th, tbody td")]
    return heads, cells


def page_tables(notebook: Path) -> list:
    nb = json.loads(notebook.read_text())
    html = ["".join(o["data"]["text/html"]) for c in nb["cells"] for o in c.get("outputs", []) if "text/html" in o.get("data", {})]
    return [t for h in html for t in bs4.BeautifulSoup(h, "html.parser").find_all("table")]


@pytest.fixture(scope="module")
def built(book_with_your_data):
    """The book of every chapter, built from a cold cache with the folder and the plugin (conftest)."""
    return book_with_your_data


def test_every_table_with_corridors_row_has_the_folders_and_with_sads_column_the_plugins(built):
    from nvslib.tables import dataset_label, descriptor_label

    corridor, sad, plugin = dataset_label("corridor"), descriptor_label("sad"), PLUGIN_LABEL
    outputs = {c["name"]: c["output"] for c in __import__("yaml").safe_load((built["root"] / "book" / "chapters.yml").read_text())["chapters"]}
    seen = {}
    for name in built["chapters"]:
        checked = {"folder rows": 0, "plugin columns": 0}
        for table in page_tables(built["root"] / outputs[name]):
            heads, cells = cell_texts(table)
            shown = heads + cells
            caption = table.find("caption").get_text(strip=True) if table.find("caption") else ""
            with_paper = "paper" in heads
            if corridor in shown or "corridor" in shown:  # a table of the datasets (labels, or a tidy table's names)
                assert ({LABEL, MARKED} & set(shown) != set()) != with_paper, (name, "the folder's row", with_paper, shown[:40])
                checked["folder rows"] += not with_paper
            elif caption.startswith((f"{LABEL}:", f"{MARKED}:")):  # a table of its own, as Corridor has
                checked["folder rows"] += 1
            if sad in shown or "sad" in shown:
                assert {plugin, "gradient-thumbnail"} & set(shown) or with_paper, (name, "the plugin's column", shown[:40])
                checked["plugin columns"] += not with_paper
        seen[name] = checked
    print(json.dumps(seen))
    every_dataset_chapter = [n for n in built["chapters"] if n not in ("fidelity", "reproduction", "pr_curves")]
    assert all(seen[n]["folder rows"] for n in every_dataset_chapter), seen  # a table of its own in each
    assert sum(c["plugin columns"] for c in seen.values()) >= 10, seen


def shown_value(notebook: Path, caption_start: str, row: str, column: str) -> str:
    for table in page_tables(notebook):
        caption = table.find("caption")
        if caption is not None and caption.get_text(strip=True).startswith(caption_start):
            columns = [th.get_text(strip=True) for th in table.select_one("thead tr").find_all(["th", "td"])]
            body = [[cell.get_text(strip=True) for cell in tr.find_all(["th", "td"])] for tr in table.select("tbody tr")]
            return next(cells for cells in body if cells[0] == row)[columns.index(column)]
    raise AssertionError(f"no table captioned {caption_start!r} in {notebook.name}")


def test_table_one_and_table_four_hold_what_the_command_line_gives_for_the_folder(built):
    from nvslib.tables import descriptor_label

    env, folder, results = built["env"], str(built["folder"]), built["root"] / "book" / "results"
    found = {}
    for descriptor in ("sad", "gradient-thumbnail"):
        evaluated = json.loads(run(sys.executable, "-m", "nvslib.cli", "evaluate", "--dataset", folder, "--descriptor",
                                   descriptor, "--json", env=env).stdout.strip().splitlines()[-1])
        shown = shown_value(results / "01_baseline.ipynb", "AUC on the unaltered datasets", MARKED,
                            PLUGIN_LABEL if descriptor == "gradient-thumbnail" else descriptor_label(descriptor))
        assert shown == f"{evaluated['auc']:.3f}", (descriptor, shown, evaluated)
        found[descriptor] = shown
    csv = built["work"] / "grid.csv"
    run(sys.executable, "-m", "nvslib.cli", "grid", "--dataset", folder, "--descriptor", "sad", "--synthesizer", "warp",
        "--target", "query", "--k", "10", "--level", "large", "--seed", "0", "--out", str(csv), env=env)
    import pandas as pd

    row = pd.read_csv(csv).iloc[0]
    shown = shown_value(results / "04_grid.ipynb", "10 generated query views, large viewpoint", MARKED, descriptor_label("sad"))
    assert shown == f"{row.auc:.3f}", (shown, row.to_dict())
    print(f"Table I, {LABEL}: SAD {found['sad']}, gradient-thumbnail {found['gradient-thumbnail']} (as nvslib evaluate); "
          f"Table IV, 10 query views, large, SAD: {shown} (as nvslib grid)")


def test_no_page_shows_the_builders_path_and_the_first_page_names_the_folder_by_its_label(built):
    secret = str(built["work"])
    pages = [*(built["root"] / "book" / "results").glob("*.ipynb"), *(built["root"] / "_build" / "html").rglob("*.html"),
             *(built["root"] / "_build" / "html").rglob("*.ipynb")]
    assert len(pages) > 20
    leaks = [str(p.relative_to(built["root"])) for p in pages if secret in p.read_text(errors="replace")]
    assert not leaks, leaks
    first = (built["root"] / "_build" / "html" / "book" / "intro.html").read_text()
    assert "your dataset folder" in first and ".../campus-walk" in first
