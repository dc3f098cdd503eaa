"""Metrics against hand-computed cases and a literal port of VPR_Tutorial's loop."""

from __future__ import annotations

import numpy as np
import pytest

from nvslib import metrics
from nvslib.errors import ConfigError

EYE2 = np.eye(2, dtype=bool)


def createPR_loop(S, GT, GTsoft=None, n_thresh=100):
    """VPR_Tutorial's createPR (multi-match), written as its original loop."""
    S = S.copy()
    if GTsoft is not None:
        S[GTsoft & ~GT] = S.min()
    GTP = np.count_nonzero(GT)
    R, P = [0], [1]
    for t in np.linspace(S.max(), S.min(), n_thresh):
        B = S >= t
        TP = np.count_nonzero(GT & B)
        FP = np.count_nonzero((~GT) & B)
        P.append(TP / (TP + FP))
        R.append(TP / GTP)
    return np.array(P), np.array(R)


def test_perfect_separation():
    S = np.array([[0.9, 0.1], [0.2, 0.8]])
    P, R = metrics.pr_curve(S, EYE2, n_thresh=3)
    assert P.tolist() == [1, 1, 1, 0.5] and R.tolist() == [0, 0.5, 1, 1]
    assert metrics.auc(S, EYE2, n_thresh=3) == pytest.approx(1.0)
    assert metrics.recall_at_100p(S, EYE2, n_thresh=3) == 1.0


def test_inverted_ranking():
    S = np.array([[0.2, 0.9], [0.8, 0.1]])
    P, R = metrics.pr_curve(S, EYE2, n_thresh=3)
    assert P.tolist() == [1, 0, 0, 0.5] and R.tolist() == [0, 0, 0, 1]
    assert metrics.auc(S, EYE2, n_thresh=3) == pytest.approx(0.25)
    assert metrics.recall_at_100p(S, EYE2, n_thresh=3) == 0.0


def test_soft_ground_truth_hides_tolerated_matches():
    S = np.array([[0.9], [0.5], [0.1]])
    hard = np.array([[False], [True], [False]])
    soft = np.array([[True], [True], [False]])
    assert metrics.auc(S, hard, soft, n_thresh=2) == pytest.approx(1.0)
    assert metrics.auc(S, hard, None, n_thresh=2) == pytest.approx(1 / 6)


def test_recall_at_k():
    S = np.array([[0.9, 0.1], [0.5, 0.3], [0.2, 0.8]])
    gt = np.array([[False, False], [True, False], [False, True]])
    assert metrics.recall_at_k(S, gt, k=1) == 0.5
    assert metrics.recall_at_k(S, gt, k=2) == 1.0
    assert metrics.recall_at_k(S, gt, k=50) == 1.0  # clipped to the number of references


def test_recall_at_k_ignores_queries_without_match():
    S = np.array([[0.9, 0.1], [0.1, 0.9]])
    gt = np.array([[True, False], [False, False]])
    assert metrics.recall_at_k(S, gt, k=1) == 1.0


def test_single_match():
    S = np.array([[0.9, 0.1], [0.5, 0.3], [0.2, 0.8]])
    gt = np.array([[False, False], [True, False], [False, True]])
    P, R = metrics.pr_curve(S, gt, n_thresh=2, matching="single")
    assert P.tolist() == [1, 0, 0.5] and R.tolist() == [0, 0, 0.5]


def test_single_match_refuses_soft_ground_truth():
    with pytest.raises(ValueError, match="gt_soft"):
        metrics.pr_curve(np.eye(2), EYE2, EYE2, matching="single")


@pytest.mark.parametrize("seed", range(5))
def test_matches_upstream_loop_with_ties(seed):
    rng = np.random.default_rng(seed)
    S = np.round(rng.random((30, 25)), 1)  # many ties
    gt = rng.random((30, 25)) < 0.1
    gt[0, 0] = True
    soft = gt | (rng.random((30, 25)) < 0.1)
    P, R = metrics.pr_curve(S, gt, soft)
    P0, R0 = createPR_loop(S, gt, soft)
    assert np.array_equal(P, P0) and np.array_equal(R, R0)


def test_bad_inputs():
    with pytest.raises(ConfigError, match="shape"):
        metrics.auc(np.zeros((2, 3)), EYE2)
    with pytest.raises(ConfigError, match="matching"):
        metrics.auc(np.eye(2), EYE2, matching="best")
    with pytest.raises(ConfigError, match="NaN"):
        metrics.auc(np.array([[np.nan, 0], [0, 1]]), EYE2)
    with pytest.raises(ConfigError, match="n_thresh"):
        metrics.auc(np.eye(2), EYE2, n_thresh=1)
    with pytest.raises(ConfigError, match="k must be"):
        metrics.recall_at_k(np.eye(2), EYE2, k=0)


def recallAtK_as_the_paper_calls_it(S, GT, K=1):
    """VPR_Tutorial's ``recallAtK`` written out as the paper's ``demo.py`` calls it (``recallAtK(S, GThard, K=K)``):
    hard ground truth only, queries without a match dropped, every reference ranked."""
    GT = GT.astype("bool")
    j = GT.sum(0) > 0
    S, GT = S[:, j], GT[:, j]
    i = S.argsort(0)[-K:, :]
    j = np.tile(np.arange(i.shape[1]), [K, 1])
    GT = GT[i, j]
    return np.sum(GT.sum(0) > 0) / GT.shape[1]


@pytest.mark.parametrize("seed", range(6))
def test_default_recall_at_k_is_the_papers_recallAtK(seed):
    rng = np.random.default_rng(seed)
    n_ref, n_query = rng.integers(20, 60, 2)
    S = rng.normal(size=(n_ref, n_query))  # no ties
    hard = rng.random((n_ref, n_query)) < 0.05
    hard[:, 0] = False  # a query without a match is left out
    soft = hard | (rng.random((n_ref, n_query)) < 0.2)
    for k in (1, 5, 10, 25, 100):
        expected = recallAtK_as_the_paper_calls_it(S, hard, K=min(k, n_ref))
        assert metrics.recall_at_k(S, hard, k) == expected  # to the last digit
        assert metrics.summary(S, hard, soft, ks=(k,))[f"recall@{k}"] == expected  # gt_soft given, not used
    assert metrics.summary(S, hard, soft)["auc"] == metrics.auc(S, hard, soft)  # the AUC keeps createPR's GTsoft


def test_the_tolerant_rule_differs_and_is_only_used_where_named():
    """A query whose top reference is a tolerated neighbour: wrong under the paper's rule, right under the
    tolerant one, which only an explicit ``tolerated=`` or ``recall_rule="tolerant"`` selects."""
    S = np.array([[0.9, 0.1], [0.5, 0.8], [0.2, 0.3]])
    hard = np.array([[False, False], [True, True], [False, False]])
    soft = hard | np.array([[True, False], [False, False], [False, False]])
    assert metrics.recall_at_k(S, hard, 1) == 0.5
    assert metrics.recall_at_k(S, hard, 1, tolerated=soft) == 1.0
    assert metrics.summary(S, hard, soft)["recall@1"] == 0.5
    assert metrics.summary(S, hard, soft, recall_rule="tolerant")["recall@1"] == 1.0
    assert metrics.best_match(S, hard).tolist() == [0, 1] and metrics.best_match(S, hard, tolerated=soft).tolist() == [1, 1]
    with pytest.raises(ConfigError, match="recall rule"):
        metrics.summary(S, hard, soft, recall_rule="soft")
    with pytest.raises(ConfigError, match="tolerated=gt_soft"):
        metrics.recall_at_k(S, hard, soft)  # the old positional gt_soft: one clear error


def test_every_recall_in_the_library_uses_the_papers_rule(corridor):
    """Corridor / SAD: recall@1/5/10 = 0.4144 / 0.6306 / 0.7027 under the paper's rule (0.486 / 0.658 / 0.730
    under the tolerant one); the extra-views study scores with the same function (nvslib.augment has none)."""
    from nvslib import augment, descriptors, experiment

    result = experiment.evaluate(corridor, descriptors.get("sad"), progress=False)
    assert [round(result[f"recall@{k}"], 4) for k in (1, 5, 10)] == [0.4144, 0.6306, 0.7027]
    assert round(result["auc"], 4) == 0.2925
    S = experiment.similarity_matrix(corridor, descriptors.get("sad"), progress=False)
    assert augment.scores is experiment.scores
    tolerant = metrics.summary(S, corridor.gt_hard, corridor.gt_soft, recall_rule="tolerant")
    assert [round(tolerant[f"recall@{k}"], 3) for k in (1, 5, 10)] == [0.486, 0.658, 0.730]
