"""Diagnostics of an injection: the AUC decomposition on cases computed by hand, per-view reports,
recall@N and precision@N, the supplementary tables' transcription, and the figures."""

from __future__ import annotations

import numpy as np
import pytest

from nvslib import diagnostics, metrics, tables
from nvslib.datasets import Dataset
from nvslib.synthesis import Viewpoint


def two_by_two(S_base, new, target="query"):
    """A 2 x 2 dataset (GT = eye, no tolerance) and its injection of one view of item 0."""
    files = [f"{i}.png" for i in range(3)]
    base = Dataset("toy", files[:2], files[:2], np.eye(2, dtype=bool), np.eye(2, dtype=bool))
    if target == "query":
        S = np.column_stack([S_base, new])
        gt = np.column_stack([np.eye(2, dtype=bool), np.eye(2, dtype=bool)[:, 0]])
        injected = Dataset("toy", files[:2], files, gt, gt, injected_target="query", injected_sources=(0,),
                           injected_viewpoints=(Viewpoint(3, 4, 0.1),))
    else:
        S = np.vstack([S_base, new])
        gt = np.vstack([np.eye(2, dtype=bool), np.eye(2, dtype=bool)[0]])
        injected = Dataset("toy", files, files[:2], gt, gt, injected_target="reference", injected_sources=(0,),
                           injected_viewpoints=(Viewpoint(3, 4, 0.1),))
    return S, injected, base


def test_decomposition_new_pairs_effect_by_hand():
    """S_base = [[.9, .2], [.3, .8]]; the view of query 0 scores .5 against its true reference 0
    and .6 against reference 1. Thresholds (n_thresh = 3) for both matrices: .9, .55, .2.

    all pairs:      P = 1, 1, 2/3, 1/2 at R = 0, 1/3, 2/3, 1 -> AUC = 1/3 + 5/18 + 7/36 = 29/36
    original pairs: P = 1, 1, 1, 1/2 at R = 0, 1/2, 1, 1    -> AUC = 1 (= the base AUC)
    new pairs:      P = 1, 1, 0, 1/2 at R = 0, 0, 0, 1      -> AUC = 1/4
    """
    S_base = np.array([[0.9, 0.2], [0.3, 0.8]])
    S, injected, base = two_by_two(S_base, [0.5, 0.6])
    d = diagnostics.decompose_auc(S, injected, S_base, base, n_thresh=3)
    assert d["auc_all"] == pytest.approx(29 / 36)
    assert d["auc_all"] == pytest.approx(metrics.auc(S, injected.gt_hard, injected.gt_soft, n_thresh=3))
    assert d["auc_original"] == pytest.approx(1.0) and d["auc_base"] == pytest.approx(1.0)
    assert d["auc_new"] == pytest.approx(0.25)
    assert d["threshold_effect"] == pytest.approx(0.0)
    assert d["new_pairs_effect"] == pytest.approx(29 / 36 - 1) == pytest.approx(d["change"])
    share = diagnostics.fp_share(S, injected, n_thresh=3)
    assert np.isnan(share.fp_share_new[0]) and share.fp_share_new[1] == 1.0 and share.fp_share_new[2] == pytest.approx(1 / 3)


def test_decomposition_threshold_effect_by_hand():
    """S_base = [[.9, .45], [.5, .6]] (base thresholds .9, .675, .45 -> AUC 7/8). The view of query 0
    scores .55 (true) and .1: the injected matrix's thresholds become .9, .5, .1.

    original pairs at .9, .5, .1: P = 1, 1, 2/3, 1/2 at R = 0, 1/2, 1, 1 -> AUC = 11/12
    new pairs:                    P = 1, 1, 1, 1/2 at R = 0, 0, 1, 1     -> AUC = 1
    all pairs:                    P = 1, 1, 3/4, 1/2 at R = 0, 1/3, 1, 1 -> AUC = 11/12
    The change, +1/24, is all threshold effect.
    """
    S_base = np.array([[0.9, 0.45], [0.5, 0.6]])
    S, injected, base = two_by_two(S_base, [0.55, 0.1])
    d = diagnostics.decompose_auc(S, injected, S_base, base, n_thresh=3)
    assert d["auc_base"] == pytest.approx(7 / 8)
    assert d["auc_original"] == pytest.approx(11 / 12)
    assert d["auc_new"] == pytest.approx(1.0)
    assert d["auc_all"] == pytest.approx(11 / 12)
    assert d["threshold_effect"] == pytest.approx(1 / 24) and d["new_pairs_effect"] == pytest.approx(0.0)


def test_decomposition_of_a_reference_injection():
    S_base = np.array([[0.9, 0.2], [0.3, 0.8]])
    S, injected, base = two_by_two(S_base, [0.5, 0.6], target="reference")  # the same numbers, transposed roles
    d = diagnostics.decompose_auc(S, injected, S_base, base, n_thresh=3)
    assert d["auc_all"] == pytest.approx(29 / 36) and d["auc_new"] == pytest.approx(0.25)


def test_view_report_names_each_views_best_match_and_first_true_rank():
    S, injected, _ = two_by_two(np.array([[0.9, 0.2], [0.3, 0.8]]), [0.5, 0.6])
    report = diagnostics.view_report(injected, S)
    row = report.iloc[0]
    assert (row.slot, row.view, row.source, row.best_reference, row.first_true_rank, row.best_match) == (0, 2, 0, 1, 2, "false")
    assert (row.azimuth, row.elevation, row.radius) == (3, 4, 0.1)
    tolerant = Dataset("toy", injected.reference_paths, injected.query_paths, injected.gt_hard,
                       injected.gt_soft | np.array([[False, False, False], [False, False, True]]), injected_target="query",
                       injected_sources=(0,), injected_viewpoints=injected.injected_viewpoints)
    assert diagnostics.view_report(tolerant, S).best_match[0] == "tolerated"
    S_r, injected_r, _ = two_by_two(np.array([[0.9, 0.2], [0.3, 0.8]]), [0.7, 0.6], target="reference")
    r = diagnostics.view_report(injected_r, S_r).iloc[0]
    assert (r.view, r.best_query, r.first_true_rank, r.best_match) == (2, 0, 1, "true")


def test_true_and_false_positives_at_a_threshold():
    S, injected, _ = two_by_two(np.array([[0.9, 0.2], [0.3, 0.8]]), [0.5, 0.6])
    tp, fp = diagnostics.true_and_false_positives(S, injected, threshold=0.55)
    assert {tuple(p) for p in tp} == {(0, 0), (1, 1)} and {tuple(p) for p in fp} == {(1, 2)}
    t = diagnostics.auto_threshold(np.random.default_rng(0).normal(size=(50, 50)))
    assert 4.5 < t < 5.2  # the 1 - 1e-6 quantile of a standard normal is 4.75


def test_recall_and_precision_at_n_by_hand():
    """Query 0: references ranked 0, 1, 2, the true one is 1. Query 1: ranked 2, 1, 0, true ones 0 and 2."""
    S = np.array([[0.9, 0.2], [0.8, 0.3], [0.1, 0.7]])
    gt = np.array([[False, True], [True, False], [False, True]])
    np.testing.assert_allclose(metrics.recall_at_n(S, gt, n_max=4), [0.5, 1, 1, 1])
    np.testing.assert_allclose(metrics.precision_at_n(S, gt, n_max=5), [0.5, 0.5, 0.5, 0.375, 0.3])


def test_recall_at_n_agrees_with_recall_at_k_on_ties():
    rng = np.random.default_rng(1)
    S = rng.integers(0, 4, (30, 20)).astype(float)  # many ties
    gt = rng.random((30, 20)) < 0.1
    gt[0] = True
    curve = metrics.recall_at_n(S, gt, n_max=25)
    for k in range(1, 26):
        assert curve[k - 1] == metrics.recall_at_k(S, gt, k=k), k


# ------------------------------------------------------------------ the paper's supplementary tables


def test_supplementary_tables_are_complete_and_sourced():
    paper = tables.paper_auc()
    supp = paper[paper.table == "S"]
    assert len(supp) == 6 * 5 * 7
    counts = supp.groupby(["k", "level", "dataset", "descriptor"]).size()
    assert counts.max() == 1 and len(counts) == 210
    assert set(supp.k) == {50, 100} and set(supp.level) == {"small", "medium", "large"} and set(supp.target) == {"reference"}
    assert supp.source.str.contains("zawadsadat/nvs-vpr-eval README.md").all()
    assert set(supp["mark"].fillna("")) <= {"", "green", "red"}
    corridor = supp[(supp.dataset == "corridor") & (supp.descriptor == "patchnetvlad")].set_index(["k", "level"]).auc
    assert [corridor[50, lv] for lv in ("small", "medium", "large")] == [0.713, 0.702, 0.65]
    assert [corridor[100, lv] for lv in ("small", "medium", "large")] == [0.621, 0.597, 0.539]


# ------------------------------------------------------------------ figures


def test_diagnostic_figures_render(fixture_root):
    import matplotlib

    matplotlib.use("Agg")
    from nvslib import datasets, descriptors, experiment, figures, synthesis

    ds = datasets.load("gardenspoint", root=fixture_root)
    d = descriptors.get("sad")
    injected = experiment.inject(ds, "query", 4, "small", 0, synthesis.get("warp"), progress=False)
    S = experiment.similarity_matrix(injected, d, progress=False)
    report = diagnostics.view_report(injected, S)
    assert len(report) == 4 and set(report.best_match) <= {"true", "tolerated", "false"}
    for fig in (figures.match_examples(injected, S, threshold=float(S.min())), figures.view_matches(injected, report)):
        assert fig.axes
    assert figures.match_examples(injected, S, threshold=float(S.max()) + 1) is None  # nothing to draw
    ax = figures.similarity_image(S, injected)
    (image,) = ax.get_images()
    np.testing.assert_array_equal(image.get_array(), S)  # the matrix itself, one pixel a pair
    assert len(ax.lines) == 1 and ax.lines[0].get_xdata()[0] == injected.n_query - 4 - 0.5  # where the views begin
    base = experiment.similarity_matrix(ds, d, progress=False)
    recall, precision = figures.rank_curves({"base": (base, ds), "injected": (S, injected)}, n_max=5)
    assert [line.get_label() for line in recall.get_lines()] == ["base", "injected"]
    np.testing.assert_allclose(recall.get_lines()[1].get_ydata(), metrics.recall_at_n(S, injected.gt_hard, 5))
    np.testing.assert_allclose(precision.get_lines()[0].get_ydata(), metrics.precision_at_n(base, ds.gt_hard, 5))
    framed = figures.framed(np.zeros((10, 20, 3), np.uint8), (1, 2, 3))
    assert framed.shape == (14, 24, 3) and (framed[0, 0] == (1, 2, 3)).all()
