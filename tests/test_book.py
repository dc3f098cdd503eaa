"""The book's spec and build helpers; chapters with datasets missing render gaps."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest
import yaml

from nvslib import book
from nvslib.book import build, runner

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


@pytest.mark.parametrize("profile", list(book.PROFILES))
def test_every_grid_chapter_of_every_profile_is_a_valid_grid_spec(profile):
    """The grid chapters' parameters are :class:`nvslib.experiment.GridSpec` fields: checked here, as run_grid will.
    The grid chapters are those with ``ks`` and ``levels`` (the controls chapter runs its grid at one level,
    ``levels: [medium]``; the PR curves and the why-AUC-moves case draw one injection of the grid's kind)."""
    from nvslib import experiment

    fields = set(experiment.GridSpec.__dataclass_fields__)
    grids = [c for c in build.chapters_of(REPO / "book" / "chapters.yml", None, profile)
             if {"ks", "levels"} <= set(c.get("parameters", {}))]
    assert {c["name"] for c in grids} == {"grid", "reference_grid", "uncertainty", "controls", "query_vs_reference",
                                          "pr_curves", "why_auc_moves"}
    for chapter in grids:
        parameters = dict(chapter["parameters"])
        spec = experiment.GridSpec(**{k: v for k, v in parameters.items() if k in fields})
        assert sorted(spec.ks) == sorted(parameters["ks"]) and set(spec.levels) == set(parameters["levels"])


def test_a_chapter_parameter_has_one_spelling_and_one_type():
    """Across ``book/chapters.yml`` and the notebooks' parameter cells, a parameter name means one thing with one
    type: the lists are plural (``datasets``, ``descriptors_used``, ``targets``, ``ks``, ``levels``, ``seeds``), also
    where a chapter takes one value; the one case a chapter studies is singular (``dataset``, ``descriptor``,
    ``target``: strings, never beside their plural); the old spellings are gone."""
    import yaml

    gone = {"k", "level", "seed", "descriptor_name", "grid_ks", "grid_levels"}
    case = {"dataset": "datasets", "descriptor": "descriptors_used", "target": "targets"}
    plural = {"datasets", "descriptors_used", "targets", "ks", "levels", "seeds", "angles", "positions", "query_offsets"}
    types: dict[str, set] = {}
    chapters = yaml.safe_load((REPO / "book" / "chapters.yml").read_text())["chapters"]
    for chapter in chapters:
        defaults = notebook_defaults(REPO / chapter["notebook"])
        parameters = {**defaults, **chapter.get("parameters", {})}
        for name, value in parameters.items():
            assert name not in gone, f"{chapter['name']}: {name!r} is an old spelling"
            if name in case:
                assert isinstance(value, str) and case[name] not in parameters, (chapter["name"], name)
            types.setdefault(name, set()).add("list" if isinstance(value, list) else type(value).__name__)
    for name in plural & set(types):
        assert types[name] <= {"list", "dict", "str"}, (name, types[name])  # a list, or a selection ({tags}, "all")
    mixed = {name: kinds for name, kinds in types.items() if len(kinds - {"dict", "str"} if name in plural else kinds) > 1}
    assert not mixed, mixed


def notebook_defaults(path) -> dict:
    """The values of a notebook's ``parameters`` cell."""
    import ast

    nb = json.loads(path.read_text())
    cell = next(c for c in nb["cells"] if "parameters" in c.get("metadata", {}).get("tags", []))
    values = {}
    for node in ast.parse("".join(cell["source"])).body:
        if isinstance(node, ast.Assign) and isinstance(node.targets[0], ast.Name):
            values[node.targets[0].id] = ast.literal_eval(node.value)
    return values


def test_notebook_sources_are_stripped_and_valid():
    import nbformat

    for path in sorted((REPO / "notebooks").glob("*.ipynb")):
        nb = json.loads(path.read_text())
        assert not any(c.get("outputs") for c in nb["cells"]), path.name
        assert all("id" in c for c in nb["cells"]), f"{path.name}: a cell without an id (nbformat 4.5)"
        nbformat.validate(nbformat.reads(path.read_text(), as_version=4))


def test_tagging_hides_injected_parameters(tmp_path):
    nb = {"cells": [{"cell_type": "code", "metadata": {"tags": ["parameters"]}, "source": "a = 1", "outputs": []},
                    {"cell_type": "code", "metadata": {"tags": ["injected-parameters"]}, "source": "a = 2", "outputs": []},
                    {"cell_type": "markdown", "metadata": {}, "source": "text"}], "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path = tmp_path / "x.ipynb"
    path.write_text(json.dumps(nb))
    runner._tag_cells(path)
    cells = json.loads(path.read_text())["cells"]
    assert "remove-cell" in cells[0]["metadata"]["tags"] and "hide-cell" in cells[1]["metadata"]["tags"]
    assert cells[2]["metadata"] == {"tags": []}


def test_missing_dataset_is_a_marked_gap_in_one_compact_box(tmp_path, monkeypatch):
    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))
    loaded, missing = book.load_datasets(["essex3in1", "sfu"])
    assert not loaded and set(missing) == {"essex3in1", "sfu"}
    html = book.what_made_this(loaded, missing, [], {"patchnetvlad": "weights not on disk"}).data
    assert html.count('class="admonition note nvslib-provenance"') == 1
    assert "<details><summary>Not in this build: 2 datasets, 1 descriptors" in html
    assert "dataset <code>sfu</code> (shown as n/a)" in html and 'nvslib.datasets.load(\\"sfu\\")'.replace("\\", "") in html
    assert "tu-chemnitz.de" in html  # where to get it


def test_names_are_checked_before_anything_loads(tmp_path, monkeypatch):
    from nvslib.errors import ConfigError

    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))
    with pytest.raises(ConfigError, match="unknown dataset 'tokyo'"):
        book.load_datasets(["corridor", "tokyo"])
    with pytest.raises(ConfigError, match="unknown descriptor 'vlad'"):
        book.load_descriptors(["sad", "vlad"])


DATASET_CHAPTERS = sorted(p.stem for p in (REPO / "notebooks").glob("*.ipynb")
                          if parameter_names(p) & {"datasets", "dataset"})


@pytest.mark.parametrize("name", DATASET_CHAPTERS)
def test_chapter_runs_with_no_dataset_present(tmp_path, monkeypatch, name):
    """Every chapter that reads datasets runs to the end on a machine with no data folder and no network:
    it computes the bundled Corridor and says plainly which dataset it lacks."""
    papermill = pytest.importorskip("papermill")
    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    out = tmp_path / f"{name}.ipynb"
    several = "datasets" in parameter_names(REPO / "notebooks" / f"{name}.ipynb") and name != "11_fidelity"  # GardensPoint's two traverses
    papermill.execute_notebook(str(REPO / "notebooks" / f"{name}.ipynb"), str(out), kernel_name="python3",
                               progress_bar=False, cwd=str(REPO), parameters={"datasets": ["corridor", "sfu"]} if several else {})
    text = out.read_text()
    assert "nvslib-provenance" in text
    if name != "11_fidelity":  # every other chapter computes the bundled Corridor
        assert "corridor (111x111)" in text
    if several:
        assert "Not in this build" in text and "dataset <code>sfu</code>" in text
    assert "Warning" not in text, "a chapter with no data must not print warnings"
    if name in ("04_grid", "08_uncertainty"):
        assert "(shown as n/a)" in text


def test_a_chapter_run_twice_gives_identical_outputs(tmp_path, corridor, monkeypatch):
    """Same parameters and seeds: the same bytes in every output (tables, figures), cold then warm cache."""
    papermill = pytest.importorskip("papermill")
    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))  # no data root: the chapter's kernel reads the bundled Corridor
    outputs = []
    for run in ("cold", "warm"):
        out = tmp_path / f"{run}.ipynb"
        papermill.execute_notebook(str(REPO / "notebooks" / "04_grid.ipynb"), str(out), kernel_name="python3",
                                   progress_bar=False, cwd=str(REPO), parameters={"ks": [10, 20]})
        nb = json.loads(out.read_text())
        outputs.append([o.get("data", o.get("text")) for c in nb["cells"] if c["cell_type"] == "code" for o in c["outputs"]])
    assert outputs[0] == outputs[1]
    assert any("text/html" in (o or {}) for o in outputs[0] if isinstance(o, dict))
    assert "corridor (111x111)" in json.dumps(outputs[0])  # it ran on the data, not on an empty root


def test_first_page_tables_are_the_registries():
    """The first page includes the tables the build writes from the registries: every dataset's scene prior and
    ground-truth rule, every descriptor with its group and tags, word for word."""
    from nvslib import datasets, descriptors
    from nvslib.book.inputs import registry_tables

    assert "```{include} results/registry.md" in (REPO / "book" / "intro.md").read_text()
    text = registry_tables()
    for spec in datasets.DATASETS.values():
        assert f"| {spec.title} | {spec.scene.describe()} | {spec.scene.note} |" in text, spec.name
        assert f"| {spec.title} | {spec.ground_truth_rule} |" in text, spec.name
    for name in descriptors.available():
        assert f"| `{name}` |" in text, name
    assert "| `megaloc` | today's learned | modern |" in text


def tiny_spec(tmp_path, name="inclusion", notebook="02_inclusion", parameters=None):
    spec = tmp_path / "chapters.yml"
    spec.write_text(yaml.safe_dump({"chapters": [{"name": name, "notebook": f"notebooks/{notebook}.ipynb",
                                                  "output": str(tmp_path / "results" / f"{notebook}.ipynb"),
                                                  "parameters": parameters or {"datasets": ["corridor"]}}]}))
    return spec


def test_book_pages_carry_no_logs_warnings_or_progress(tmp_path, monkeypatch):
    """A chapter built by the book runner: warnings and library logs go to its log file, not the page."""
    pytest.importorskip("papermill")
    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))
    build.run_chapters(build.chapters_of(tiny_spec(tmp_path)), jobs=1, force=True)
    nb = json.loads((tmp_path / "results" / "02_inclusion.ipynb").read_text())
    streams = [o for c in nb["cells"] for o in c.get("outputs", []) if o.get("output_type") == "stream" and o["name"] == "stderr"]
    assert streams == []
    text = json.dumps(nb)
    assert "Downloading" not in text and "Warning" not in text and "it/s]" not in text
    log = (REPO / "_build" / "logs" / "inclusion.log").read_text()
    assert not [line for line in log.splitlines() if line.strip() and line in text]  # what the log holds is not on the page


def test_an_unchanged_chapter_is_not_re_executed(tmp_path, monkeypatch):
    pytest.importorskip("papermill")
    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))
    record = REPO / "book" / "results" / ".build.json"
    saved = record.read_text() if record.is_file() else None
    try:
        spec = tiny_spec(tmp_path, name="inclusion-test")
        first = build.run_chapters(build.chapters_of(spec), jobs=1)
        output = tmp_path / "results" / "02_inclusion.ipynb"
        stamp = output.stat().st_mtime_ns
        second = build.run_chapters(build.chapters_of(spec), jobs=1)
        assert not first[0].get("skipped") and second[0].get("skipped")
        assert output.stat().st_mtime_ns == stamp
        changed = build.run_chapters(build.chapters_of(tiny_spec(tmp_path, name="inclusion-test", parameters={"datasets": ["corridor"], "ks": [10]})), jobs=1)
        assert not changed[0].get("skipped")  # new parameters: executed again
    finally:
        if saved is None:
            record.unlink(missing_ok=True)
        else:
            record.write_text(saved)


def test_book_chapters_draw_their_figures_whatever_the_shell_backend(tmp_path, monkeypatch):
    pytest.importorskip("papermill")
    monkeypatch.setenv("MPLBACKEND", "Agg")  # as CI and many headless shells set it
    spec = tiny_spec(tmp_path, name="fidelity-test", notebook="11_fidelity",
                     parameters={"descriptors_used": ["sad"], "positions": [0.0], "angles": [5], "datasets": []})
    build.run_chapters(build.chapters_of(spec), jobs=1, force=True)
    nb = json.loads((tmp_path / "results" / "11_fidelity.ipynb").read_text())
    assert any("image/png" in o.get("data", {}) for c in nb["cells"] for o in c.get("outputs", []))


def test_make_book_fetches_before_it_plans_and_plan_alone_says_what_it_left_out(tmp_path, monkeypatch, capsys):
    """On a first online run the datasets and weights are not on disk yet: ``make book`` fetches them (for the
    largest profile auto may pick) before it plans, so the plan and the profile count them; ``--plan`` downloads
    nothing and names what it could not count."""
    calls = []
    monkeypatch.setattr(build, "fetch_inputs", lambda names, used, record: calls.append(("fetch", sorted(used))) or {})
    monkeypatch.setattr(build, "plan_lines", lambda chapters, jobs=None, measured=None: calls.append(("plan",)) or [])
    monkeypatch.setattr(build, "run_chapters", lambda *a, **k: calls.append(("run", k.get("fetch"))) or [])
    monkeypatch.setattr(build, "write_build_summary", lambda *a, **k: None)
    spec = tiny_spec(tmp_path, name="descriptors", notebook="07_descriptors",
                     parameters={"datasets": ["corridor"], "descriptors_used": ["sad", "cosplace"]})
    assert build.main(["--spec", str(spec), "--profile", "full", "--no-html", "--jobs", "1"]) == 0
    assert [c[0] for c in calls] == ["fetch", "plan", "run"] and calls[-1] == ("run", False)
    assert "cosplace" in calls[0][1]
    calls.clear()
    monkeypatch.setenv("NVSLIB_WEIGHTS", str(tmp_path / "no-weights"))
    assert build.main(["--spec", str(spec), "--profile", "full", "--plan", "--jobs", "1"]) == 0
    assert [c[0] for c in calls] == ["plan"]
    import re

    assert re.search(r"\[plan\] not counted: descriptors [a-z, -]*cosplace[a-z, -]* \(weights not on disk\)",
                     capsys.readouterr().out)


def _fake_chapter_run(chapter, log_dir, threads):
    """Stands in for papermill in the build's pool (which forks, so the children see the patched function):
    notes the chapter's start, "takes" a fixed time."""
    import os

    with open(os.environ["STARTED_LOG"], "a") as stream:
        stream.write(chapter["name"] + "\n")
    seconds = {"a": 1.0, "b": 5.0, "c": 9.0, "wide": 2.0}[chapter["name"]]
    return {"chapter": chapter["name"], "ok": True, "seconds": seconds, "log": os.environ["STARTED_LOG"]}


def _fake_build(tmp_path, monkeypatch, run_one, names, parameters=None):
    """A spec of the chapters ``names`` (each the inclusion notebook, with ``parameters[name]`` added), whose runs
    ``run_one`` stands in for, and the file those runs note their starts in."""
    started = tmp_path / "started.txt"
    monkeypatch.setenv("STARTED_LOG", str(started))
    monkeypatch.setenv(build.ROOT_ENV, str(tmp_path))
    (tmp_path / "notebooks").mkdir()
    (tmp_path / "notebooks" / "02_inclusion.ipynb").write_bytes((REPO / "notebooks" / "02_inclusion.ipynb").read_bytes())
    monkeypatch.setattr(build, "_run_one", run_one)
    monkeypatch.setattr(build, "fetch_inputs", lambda *a, **k: {})
    spec = tmp_path / "chapters.yml"
    entries = [{"name": n, "notebook": "notebooks/02_inclusion.ipynb", "output": f"results/{n}.ipynb",
                "parameters": {"datasets": []} | (parameters or {}).get(n, {})} for n in names]
    spec.write_text(yaml.safe_dump({"chapters": entries}))
    return spec, started


def test_a_first_build_starts_the_plans_longest_chapter_first_and_a_later_build_the_measured(tmp_path, monkeypatch):
    """No record of a previous build: chapters start in the plan's longest-first order, a chapter with its own
    worker processes (``n_jobs``) first of all (it holds that many slots); once timed, by the measured seconds."""
    spec, started = _fake_build(tmp_path, monkeypatch, _fake_chapter_run, ["a", "b", "c", "wide"], {"wide": {"n_jobs": 2}})
    estimates = {"a": 300.0, "b": 20.0, "c": 100.0, "wide": 50.0}
    build.run_chapters(build.chapters_of(spec), jobs=1, estimates=estimates)  # one slot: "wide" holds one too
    assert started.read_text().split() == ["a", "c", "wide", "b"]
    started.unlink()
    build.run_chapters(build.chapters_of(spec), jobs=1, force=True, estimates=estimates)
    assert started.read_text().split() == ["c", "b", "wide", "a"]  # the recorded seconds: c 9, b 5, wide 2, a 1
    slots = {c["name"]: build.slots_of(c, 2) for c in build.chapters_of(spec)}
    assert slots == {"a": 1, "b": 1, "c": 1, "wide": 2}
    assert build.launch_order(slots, {}, estimates) == ["wide", "a", "c", "b"]  # two slots: "wide" while both are free
    assert build.launch_order({"x": 1, "y": 1}, {}, {}) == ["x", "y"]  # ties keep the spec's order


def _sleeping_chapter_run(chapter, log_dir, threads):
    """Stands in for papermill (as :func:`_fake_chapter_run`), taking a tenth of its seconds of real time."""
    import os
    import time

    with open(os.environ["STARTED_LOG"], "a") as stream:
        stream.write(chapter["name"] + "\n")
    seconds = {"grid": 5.0, "uncertainty": 20.0, "controls": 3.0, "wide": 4.0}[chapter["name"]]
    time.sleep(seconds / 10)
    return {"chapter": chapter["name"], "ok": True, "seconds": seconds, "log": os.environ["STARTED_LOG"]}


def test_the_build_starts_a_chapter_that_shares_work_with_a_running_one_after_one_that_does_not(tmp_path, monkeypatch):
    """The build follows the plan's schedule (:func:`nvslib.scheduling.next_to_start`): with "controls" sharing work
    with "uncertainty", "wide" takes the slot "grid" frees while "uncertainty" still runs."""
    spec, started = _fake_build(tmp_path, monkeypatch, _sleeping_chapter_run, ["grid", "uncertainty", "controls", "wide"])
    estimates = {"grid": 50.0, "uncertainty": 40.0, "controls": 30.0, "wide": 20.0}
    shares = {"grid": set(), "uncertainty": {"controls"}, "controls": {"uncertainty"}, "wide": set()}
    build.run_chapters(build.chapters_of(spec), jobs=2, estimates=estimates, shares=shares)
    order = started.read_text().split()
    assert sorted(order[:2]) == ["grid", "uncertainty"]  # both start at once: which notes its start first is a race
    assert order[2:] == ["wide", "controls"]


def test_a_newly_registered_descriptor_tagged_paper_is_in_the_paper_profiles_tables(monkeypatch):
    """The chapter specs read the registry: a descriptor registered with the ``paper`` tag (and no weights) joins
    every paper chapter that compares descriptors under the paper profile, with no file edited; untagged, it does not
    (both have weights: a weight-free descriptor is in the paper profile whatever its tags)."""
    from nvslib import descriptors
    from nvslib.book.profiles import chapters_of
    from nvslib.descriptors.sad import SAD

    spec = REPO / "book" / "chapters.yml"
    for tags, expected in ((("paper",), True), ((), False)):
        cls = type("MyPaperDescriptor", (SAD,), {"name": "my-paper-descriptor", "tags": tags, "weights": ("alexnet",)})
        monkeypatch.setitem(descriptors.DESCRIPTORS.classes, cls.name, cls)
        chapters = [c for c in chapters_of(spec, None, "paper") if c.get("part") == "paper"]
        comparing = [c for c in chapters if "descriptors_used" in c["parameters"]]
        assert comparing and all((cls.name in c["parameters"]["descriptors_used"]) == expected for c in comparing), tags
