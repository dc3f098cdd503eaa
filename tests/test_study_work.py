"""Each study's stated work (:mod:`nvslib.work`) is what a small run of it computes, counted by the caches it fills:
the features described (``descriptors/``), the views made (``views/``), the blocks of pairs scored (``scores/``) and
the grid rows (``grid/``), in a cache that starts empty."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from nvslib import descriptors, experiment, plan, scheduling, studies, synthesis
from nvslib.paths import using_cache
from nvslib.work import work_of

SMALL = {"datasets": ["corridor"], "descriptors_used": ["sad"], "synthesizer_name": "warp", "synthesizer_options": {},
         "seeds": [0, 1]}


def _run_pr_curves(p, ds, d, synth):  # the PR-curve chapter: each injected matrix from the features
    for level in p["levels"]:
        for seed in p["seeds"]:
            experiment.similarity_matrix(experiment.inject(ds, "query", max(p["ks"]), level, seed, synth, progress=False),
                                         d, progress=False)


# study -> (its parameters beside SMALL, what the chapter runs with them: the study's own function)
RUNS = {
    "base matrices": ({}, lambda p, ds, d, synth: experiment.evaluate(ds, d, progress=False)),
    "injection grid": ({"targets": ["query", "reference"], "ks": [3, 5], "levels": ["medium"]},
                       lambda p, ds, d, synth: experiment.run_grid([ds], [d], synth, targets=p["targets"], ks=p["ks"],
                                                                    levels=p["levels"], seeds=p["seeds"], progress=False)),
    "control grid": ({"ks": [3, 5], "levels": ["medium"]},
                     lambda p, ds, d, synth: studies.control_grid([ds], [d], synth, p["ks"], p["levels"][0], p["seeds"])),
    "viewpoint sweep": ({"ks": [4], "angles": [0, 10]},
                        lambda p, ds, d, synth: studies.viewpoint_sweep([ds], [d], synth, max(p["ks"]), p["angles"], p["seeds"])),
    "auc decomposition": ({"dataset": "corridor", "descriptor": "sad", "target": "query", "ks": [3, 5],
                           "levels": ["medium", "large"]},
                          lambda p, ds, d, synth: studies.decomposition_grid(ds, d, synth, p["target"], p["ks"], p["levels"],
                                                                             p["seeds"][0])),
    "pr curves": ({"ks": [4], "levels": ["large"]}, _run_pr_curves),
}


def _files(root: Path) -> Counter:
    """Files per cache namespace (its top folder)."""
    return Counter(path.relative_to(root).parts[0] for path in root.rglob("*") if path.is_file())


@pytest.mark.parametrize("name", sorted(RUNS))
def test_a_studys_stated_work_is_what_its_run_fills_the_caches_with(name, corridor, tmp_path):
    extra, run = RUNS[name]
    parameters = {**SMALL, **extra}
    small = corridor.subset(range(12), range(12))
    sad = descriptors.get("sad")
    with using_cache(tmp_path):
        works = work_of(name, parameters, {"corridor": small}, {"sad": sad})
        lines = scheduling.shared_once([plan.line_of("chapter", w) for w in works], ["chapter"])  # each piece once
        run(parameters, small, sad, synthesis.get("warp"))
    made = _files(tmp_path)
    kinds = lambda kind: [line for line, w in zip(lines, works) if w.kind == kind]
    described = sum(line.images - line.cached - line.shared_images for line in kinds("describe"))
    assert described == made["descriptors"], (name, made)
    assert sum(line.images - line.shared_images for line in kinds("view")) == made["views"], (name, made)
    blocks = {key for line in kinds("describe") for key, _ in line.pair_work}
    assert len(blocks) == made["scores"], (name, made)  # each scored block once, the base's included
    rows = {key for line in kinds("row") for key, _ in line.pair_work}
    base_rows = len({(w.dataset, w.label) for w in works if w.kind == "row"})  # run_grid's base row per descriptor
    assert len(rows) + base_rows == made["grid"], (name, made)
    assert described > 0


def test_a_chapter_of_your_own_is_planned_as_the_guide_writes_it_with_no_change_to_the_library(tmp_path, corridor):
    """The guide's own chapter (``book/guide/rerun.md``'s entry, a copy of the grid notebook) in a chapters.yml of
    its own: the plan counts its grid's views, images, rows and figure panels from its study and figures alone,
    and the library holds no word of it."""
    import re
    import shutil
    import subprocess

    import yaml
    from conftest import REPO

    from nvslib.book.inputs import plan_lines
    from nvslib.book.profiles import chapters_of

    guide = (REPO / "book" / "guide" / "rerun.md").read_text()
    (entry,) = yaml.safe_load(re.search(r"```yaml\n(.*?)```", guide, flags=re.S).group(1))
    (tmp_path / "notebooks").mkdir()
    shutil.copy(REPO / "notebooks" / "04_grid.ipynb", tmp_path / entry["notebook"])
    spec = tmp_path / "chapters.yml"
    spec.write_text(yaml.safe_dump({"chapters": [entry]}))
    before = subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=REPO, capture_output=True, text=True).stdout
    with using_cache(tmp_path / "cache"):
        lines = [line for line in plan_lines(chapters_of(spec), start_s=1.0) if line.chapter == "my_grid"]
    by_label = {line.descriptor: line for line in lines}
    p = entry["parameters"]
    assert by_label["(views: warp)"].images == max(p["ks"])  # one draw: the largest k's views, the smaller k's among them
    assert by_label["sad"].images == corridor.n_reference + corridor.n_query + max(p["ks"])
    assert by_label["sad"].pairs == corridor.n_reference * corridor.n_query + sum(p["ks"]) * corridor.n_reference
    assert by_label["(grid rows)"].pairs == len(p["ks"])
    assert by_label["(figures)"].images == 1  # delta_against_k, one target set
    assert subprocess.run(["git", "status", "--porcelain", "--", "src"], cwd=REPO, capture_output=True, text=True).stdout == before
    assert not any("my_grid" in path.read_text() for path in (REPO / "src" / "nvslib").rglob("*.py"))


def _library_strings() -> list[tuple[str, int, str]]:
    """Every string literal of the library but docstrings and ``__all__`` lists (names of functions), with its place."""
    import ast

    from conftest import REPO

    out = []
    for path in sorted((REPO / "src" / "nvslib").rglob("*.py")):
        tree = ast.parse(path.read_text())
        skip = set()
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                skip.add(id(body[0].value))  # a docstring
            if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in node.targets):
                skip |= {id(c) for c in ast.walk(node.value)}
        out += [(str(path.relative_to(REPO)), node.lineno, node.value) for node in ast.walk(tree)
                if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in skip]
    return out


# the library's words that happen to be chapter names too, each where it means something else
NOT_CHAPTERS = {
    ("src/nvslib/cli.py", "grid"): "the `nvslib grid` command",
    ("src/nvslib/cli.py", "descriptors"): "the `nvslib descriptors` command",
    ("src/nvslib/cluster.py", "grid"): "the grid's progress bar on a cluster",
    ("src/nvslib/experiment.py", "grid"): "the grid rows' cache namespace and progress bar",
    ("src/nvslib/fidelity.py", "descriptors"): "a calibration key's field",
    ("src/nvslib/book/build.py", "descriptors"): "the build's list of added descriptors, by parameter kind",
}


def _chapter_words(strings, names) -> list[tuple[str, int, str]]:
    return [(path, line, s) for path, line, s in strings if s in names and (path, s) not in NOT_CHAPTERS]


def test_no_chapter_name_is_a_word_of_the_library():
    """The plan asks each chapter's study (book/chapters.yml): no chapter is named in the library's code, and the
    scan is seen to find one that is."""
    import yaml
    from conftest import REPO

    names = {c["name"] for c in yaml.safe_load((REPO / "book" / "chapters.yml").read_text())["chapters"]}
    strings = _library_strings()
    assert _chapter_words(strings, names) == []
    assert {(path, s) for path, _, s in strings if s in names} == set(NOT_CHAPTERS)  # no stale exception
    assert _chapter_words([*strings, ("src/nvslib/plan.py", 1, "why_auc_moves")], names) == [("src/nvslib/plan.py", 1, "why_auc_moves")]
    assert not (REPO / "src" / "nvslib" / "chapter_work.py").exists()
