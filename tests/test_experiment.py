"""Injection protocol, the grid (resumable, deterministic) and the paper's tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from nvslib import datasets, descriptors, experiment, synthesis, tables
from nvslib.errors import ConfigError


@pytest.fixture
def essex(fixture_root):
    return datasets.load("essex3in1", root=fixture_root)


WARP = synthesis.get("warp", depth="plane")


def test_query_injection_copies_ground_truth_columns(essex):
    inj = experiment.inject(essex, "query", 4, "small", 0, WARP, progress=False)
    assert inj.n_query == 16 and inj.n_reference == 12
    src = list(inj.injected_sources)
    np.testing.assert_array_equal(inj.gt_hard[:, 12:], essex.gt_hard[:, src])
    np.testing.assert_array_equal(inj.gt_soft[:, 12:], essex.gt_soft[:, src])
    np.testing.assert_array_equal(inj.gt_hard[:, :12], essex.gt_hard)
    assert len(inj.injected_viewpoints) == 4 and inj.injected_target == "query"
    assert inj.query_paths[:12] == essex.query_paths


def test_reference_injection_copies_rows(essex):
    inj = experiment.inject(essex, "reference", 3, "medium", 1, WARP, progress=False)
    assert inj.n_reference == 15
    np.testing.assert_array_equal(inj.gt_hard[12:], essex.gt_hard[list(inj.injected_sources)])
    np.testing.assert_array_equal(inj.gt_soft[:12], essex.gt_soft)


def test_nested_sampling(essex):
    small = experiment.inject(essex, "query", 3, "large", 5, WARP, progress=False)
    big = experiment.inject(essex, "query", 8, "large", 5, WARP, progress=False)
    assert big.injected_sources[:3] == small.injected_sources
    assert big.injected_viewpoints[:3] == small.injected_viewpoints
    assert big.query_paths[12:15] == small.query_paths[12:]  # the same cached view files


def test_views_follow_their_viewpoints(essex):
    inj = experiment.inject(essex, "query", 2, "large", 0, WARP, progress=False)
    for path, src, vp in zip(inj.query_paths[12:], inj.injected_sources, inj.injected_viewpoints):
        expected = WARP.synthesize(essex.query_image(src), vp).image
        np.testing.assert_array_equal(datasets.load_image(path), expected)


def test_injection_errors(essex):
    with pytest.raises(ConfigError, match="k=13.*12 images"):
        experiment.inject(essex, "query", 13, "small", 0, WARP)
    with pytest.raises(ConfigError, match="target"):
        experiment.inject(essex, "database", 1, "small", 0, WARP)
    with pytest.raises(ConfigError, match="unknown level"):
        experiment.inject(essex, "query", 1, "tiny", 0, WARP)


@pytest.mark.parametrize("target", ["query", "reference"])
def test_grid_extends_the_base_matrix_exactly(essex, target):
    """The grid's shortcut (the base matrix plus only the new rows or columns) equals the whole matrix built from
    scratch: every image of the injected dataset decoded and described in one batch, every pair scored in one
    product, then the metrics."""
    from nvslib.images import load_image

    sad = descriptors.get("sad")
    grid = experiment.run_grid([essex], [sad], WARP, targets=[target], ks=[5], levels=["medium"], seeds=[2], progress=False)
    inj = experiment.inject(essex, target, 5, "medium", 2, WARP, progress=False)
    references = sad.describe([load_image(p) for p in inj.reference_paths])
    queries = sad.describe([load_image(p) for p in inj.query_paths])
    whole = sad.similarity(references, queries)
    shortcut = experiment.similarity_matrix(inj, sad, progress=False)
    assert whole.shape == shortcut.shape == (inj.n_reference, inj.n_query)
    np.testing.assert_allclose(shortcut, whole, rtol=0, atol=1e-12)
    full = experiment.scores(whole, inj)
    for metric in experiment.METRIC_KEYS:
        assert grid.loc[0, metric] == pytest.approx(full[metric], abs=1e-12), metric
    assert grid.loc[0, "base_auc"] == pytest.approx(experiment.evaluate(essex, sad, progress=False)["auc"])


def test_the_grid_spec_is_one_checked_hashable_value_shared_by_run_grid_and_the_cache(essex):
    from nvslib.synthesis import Viewpoint

    spec = experiment.GridSpec(targets=["query"], ks=[2, 6, 2], levels=["small", Viewpoint(0, 30, 0)], seeds=[1, 0])
    assert spec.ks == (6, 2) and spec.seeds == (1, 0) and spec.levels == ("small", Viewpoint(0, 30, 0))
    assert hash(spec) == hash(experiment.GridSpec(targets=("query",), ks=(6, 2), levels=("small", Viewpoint(0, 30, 0)), seeds=(1, 0)))
    cell = spec.cells([essex], [descriptors.get("sad")])[0]
    keys = {spec.row_key(cell, 2, "data", descriptors.get("sad"), WARP)}
    for changed in (dict(preset="elevation-only"), dict(seeds=[2])):
        other = experiment.GridSpec(**{**spec.__dict__, **changed})
        keys.add(other.row_key(other.cells([essex], [descriptors.get("sad")])[0], 2, "data", descriptors.get("sad"), WARP))
    assert len(keys) == 3  # every field is in the key
    by_spec = experiment.run_grid([essex], [descriptors.get("sad")], WARP, experiment.GridSpec(ks=[3], levels=["small"]), progress=False)
    by_fields = experiment.run_grid([essex], [descriptors.get("sad")], WARP, ks=[3], levels=["small"], progress=False)
    pd.testing.assert_frame_equal(by_spec.drop(columns="seconds"), by_fields.drop(columns="seconds"))
    with pytest.raises(ConfigError, match="not both"):
        experiment.run_grid([essex], [descriptors.get("sad")], WARP, experiment.GridSpec(), ks=[3])
    with pytest.raises(ConfigError, match="unknown options \\['k'\\]"):
        experiment.run_grid([essex], [descriptors.get("sad")], WARP, k=[3])
    with pytest.raises(ConfigError, match="unknown level"):
        experiment.GridSpec(levels=["huge"])


def _grid(essex, **kw):
    return experiment.run_grid([essex], [descriptors.get("sad"), descriptors.get("hog")], WARP,
                               targets=["query", "reference"], ks=[2, 6], levels=["small", "large"], seeds=[0, 1],
                               progress=False, **kw)


def test_grid_is_deterministic_and_resumes(essex, monkeypatch, tmp_path):
    cold = _grid(essex)
    assert len(cold) == 2 * 2 * 2 * 2 * 2
    warm = _grid(essex)
    metric_cols = [c for c in cold.columns if c != "seconds"]
    pd.testing.assert_frame_equal(cold[metric_cols], warm[metric_cols])

    # A fresh cache, killed after three cells, then rerun.
    monkeypatch.setenv("NVSLIB_CACHE", str(tmp_path / "fresh"))
    real, calls = experiment._run_cell, {"n": 0}

    def dying(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt("killed")
        return real(*args, **kwargs)

    with monkeypatch.context() as patch, pytest.raises(KeyboardInterrupt):
        patch.setattr(experiment, "_run_cell", dying)
        _grid(essex)
    resumed = _grid(essex)
    pd.testing.assert_frame_equal(cold[metric_cols], resumed[metric_cols])


def test_grid_in_parallel_matches_serial(essex):
    serial = _grid(essex)
    parallel = _grid(essex, n_jobs=2)
    cols = [c for c in serial.columns if c != "seconds"]
    pd.testing.assert_frame_equal(serial[cols], parallel[cols])


def test_colour_rule():
    assert tables.change_class(0.300, 0.300) == "unchanged"
    assert tables.change_class(0.3004, 0.2996) == "unchanged"  # equal at three decimals
    assert tables.change_class(0.301, 0.300) == "green"
    assert tables.change_class(0.291, 0.300) == "green"  # -0.009
    assert tables.change_class(0.290, 0.300) == "black"  # -0.010
    assert tables.change_class(0.211, 0.300) == "black"  # -0.089
    assert tables.change_class(0.210, 0.300) == "red"  # -0.090
    assert tables.change_class(float("nan"), 0.3) == "missing"


def test_paper_transcription_is_consistent_with_its_own_averages():
    """The transcribed rows reproduce the paper's Avg rows (to rounding) and its Change rows."""
    base = tables.paper_table("I")
    for spec in [("I", "none", 0, "none"), ("III", "query", 10, "small"), ("III", "reference", 10, "small"),
                 *[("IV", "query", k, lv) for k in (10, 50, 100) for lv in ("medium", "large")]]:
        full = tables.paper_table(*spec, summary=True)
        ours = tables.with_summary(tables.paper_table(*spec), base)
        np.testing.assert_allclose(ours.loc["Avg"], full.loc["Avg"], atol=0.0021, err_msg=str(spec))
        if "Change" in full.index:
            np.testing.assert_allclose(ours.loc["Change"], full.loc["Change"], atol=0.0031, err_msg=str(spec))


def test_styled_table_renders_colours():
    base = tables.paper_table("I")
    html = tables.style(tables.with_summary(tables.paper_table("IV", "query", 100, "large"), base), base).to_html()
    import re

    def cells_with(colour):  # Styler groups cells sharing a style into one CSS rule
        rules = re.findall(r"([^{}]*)\{([^}]*)\}", html)
        return sum(sel.count("_row") for sel, body in rules if colour in body)

    counts = tables.count_colours(tables.paper_table("IV", "query", 100, "large"), base)
    assert cells_with("#cf222e") == counts["red"] == 20
    assert cells_with("#1a7f37") == counts["green"] == 2
    assert cells_with("font-weight: bold") == counts["unchanged"] == 1
    assert "GardensPoint" in html and "Patch" in html


def test_inclusion_percentages_match_paper_table_ii():
    t = tables.inclusion_percentages({"gardenspoint": 200, "sfu": 385, "corridor": 111, "essex3in1": 210})
    assert t.loc["SFU", "+50 (%)"] == 12.99 and t.loc["Corridor", "+100 (%)"] == 90.09
    assert t.loc["ESSEX3IN1", "+10 (%)"] == 4.76


def test_side_by_side_shows_every_paper_column_and_ours_where_computed():
    paper = tables.paper_table("IV", "query", 10, "medium")
    ours = pd.DataFrame({"sad": [0.28], "hog": [0.29], "netvlad": [float("nan")]}, index=["corridor"])
    joined = tables.side_by_side(ours, paper)
    assert ("SAD", "this build") in joined.columns and ("SAD", "paper") in joined.columns
    assert ("Net", "paper") in joined.columns and ("Net", "this build") not in joined.columns  # not computed here
    assert "HOG" not in joined.columns.get_level_values(0)  # not in the paper: nothing to compare against
    assert len(joined.columns) == 7 + 1  # the paper's seven, plus this build's SAD
    assert joined.loc["Corridor", ("SAD", "this build")] == 0.28
    assert joined.loc["Corridor", ("SAD", "paper")] == paper.loc["corridor", "sad"]
    assert joined.loc["Corridor", ("Patch", "paper")] == paper.loc["corridor", "patchnetvlad"]
    nowhere = tables.side_by_side(ours, tables.paper_table("IV", "query", 20, "medium"))  # the paper has no k = 20
    assert nowhere.empty and nowhere.columns.nlevels == 2 and list(nowhere.index) == ["Corridor"]


def test_grid_rows_are_stored_with_their_metric_names_and_the_list_is_declared_once(essex):
    """A cached grid row is a table with a named field per metric (and ``seconds``), read back by name; a warm
    grid reads them back to the same table; and no list in the library spells the metrics out (three names or more)
    but ``metrics.METRICS`` itself (a figure's choice of two panels, AUC and recall@1, is not the list)."""
    import ast
    from pathlib import Path

    from nvslib import metrics
    from nvslib.paths import cache_dir

    first = experiment.run_grid([essex], [descriptors.get("sad")], WARP, ks=[3], levels=["small"], progress=False)
    stored = [np.load(p) for p in (cache_dir() / "grid").rglob("*.npy")]
    assert len(stored) == 2  # the base row and the one configuration's row
    assert sorted(r.dtype.names for r in stored) == sorted([metrics.METRICS, (*metrics.METRICS, "seconds")])
    again = experiment.run_grid([essex], [descriptors.get("sad")], WARP, ks=[3], levels=["small"], progress=False)
    pd.testing.assert_frame_equal(first, again)
    names = set(metrics.METRICS)
    lists = []
    for path in (Path(experiment.__file__).parent).rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.List, ast.Tuple, ast.Set)):
                spelled = {e.value for e in node.elts if isinstance(e, ast.Constant)} & names
                if len(spelled) >= 3:
                    lists.append(f"{path.name}:{node.lineno}")
    assert lists == [], lists  # METRICS = ("auc", *(f"recall@{k}" for k in SUMMARY_KS), "r@100p"): not spelled out
    assert metrics.METRICS == ("auc", "recall@1", "recall@5", "recall@10", "r@100p")
