"""Place-recognition metrics, exactly the VPR_Tutorial protocol.

``S`` is a similarity matrix of shape ``(n_reference, n_query)`` (higher = more
similar); ``gt_hard`` and ``gt_soft`` are boolean matrices of the same shape.
Entries that are true only in ``gt_soft`` are set to ``min(S)`` before
evaluation, so a tolerated near-match is neither a true nor a false positive at
any threshold but the last.

The precision-recall curve evaluates ``n_thresh`` thresholds evenly spaced from
``max(S)`` down to ``min(S)``; precision starts at 1 and recall at 0, and the AUC
is the trapezoidal area under precision over recall.
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError

MATCHING = ("multi", "single")


def _prepare(S, gt_hard, gt_soft) -> tuple[np.ndarray, np.ndarray]:
    S = np.asarray(S, dtype=float)
    gt = np.asarray(gt_hard).astype(bool)
    if S.ndim != 2:
        raise ConfigError(f"S must be two-dimensional (reference x query), got shape {S.shape}")
    if gt.shape != S.shape:
        raise ConfigError(f"gt_hard has shape {gt.shape} but S has shape {S.shape}")
    if not np.all(np.isfinite(S)):
        raise ConfigError("S contains NaN or infinite similarities")
    S = S.copy()
    if gt_soft is not None:
        soft = np.asarray(gt_soft).astype(bool)
        if soft.shape != S.shape:
            raise ConfigError(f"gt_soft has shape {soft.shape} but S has shape {S.shape}")
        S[soft & ~gt] = S.min()
    return S, gt


def pr_curve(S, gt_hard, gt_soft=None, n_thresh: int = 100, matching: str = "multi") -> tuple[np.ndarray, np.ndarray]:
    """Precision and recall at ``n_thresh`` thresholds (VPR_Tutorial ``createPR``).

    Parameters
    ----------
    S
        Similarities, ``(n_reference, n_query)``.
    gt_hard, gt_soft
        Ground truth; ``gt_soft`` is optional.
    n_thresh
        Number of thresholds, ``> 1``.
    matching
        ``"multi"`` counts every (reference, query) pair above the threshold;
        ``"single"`` only each query's best match.

    Returns
    -------
    precision, recall
        Arrays of length ``n_thresh + 1`` starting with ``P = 1``, ``R = 0``.
    """
    if matching not in MATCHING:
        raise ConfigError(f"matching must be one of {MATCHING}, got {matching!r}")
    if n_thresh <= 1:
        raise ConfigError(f"n_thresh must be > 1, got {n_thresh}")
    S, gt = _prepare(S, gt_hard, gt_soft)
    if matching == "single":
        if gt_soft is not None:
            # upstream: GTsoft with single-best-match is ill-defined (the best match
            # may be a tolerated one); VPR_Tutorial's own metrics refuse it.
            raise ConfigError("single-best-match evaluation does not support gt_soft; pass gt_soft=None")
        n_positives = np.count_nonzero(gt.any(axis=0))
        best = np.argmax(S, axis=0)
        gt = gt[best, np.arange(gt.shape[1])]
        S = S.max(axis=0)
    else:
        n_positives = np.count_nonzero(gt)
    if n_positives == 0:
        raise ConfigError("ground truth has no positive match; precision-recall is undefined")
    thresholds = np.linspace(S.max(), S.min(), n_thresh)
    tp, fp = counts_above(S.ravel(), gt.ravel(), thresholds)
    precision = np.concatenate([[1.0], tp / (tp + fp)])
    recall = np.concatenate([[0.0], tp / n_positives])
    return precision, recall


def counts_above(values: np.ndarray, labels: np.ndarray, thresholds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """True and false positives among ``values >= t`` for every threshold ``t``.

    One sort instead of a full comparison per threshold: the same counts in
    O(N log N) time and O(N) memory.
    """
    order = np.argsort(-values, kind="stable")
    descending = -values[order]  # ascending sequence of -S
    true_so_far = np.concatenate([[0], np.cumsum(labels[order])])
    n_above = np.searchsorted(descending, -np.asarray(thresholds), side="right")
    tp = true_so_far[n_above]
    return tp, n_above - tp


def prepared(S, gt_hard, gt_soft=None) -> tuple[np.ndarray, np.ndarray]:
    """``(S, gt_hard)`` as the PR curve sees them: entries true only in ``gt_soft`` set to ``min(S)``."""
    return _prepare(S, gt_hard, gt_soft)


def auc(S, gt_hard, gt_soft=None, n_thresh: int = 100, matching: str = "multi") -> float:
    """Area under the precision-recall curve of :func:`pr_curve` (trapezoid rule)."""
    precision, recall = pr_curve(S, gt_hard, gt_soft, n_thresh=n_thresh, matching=matching)
    return float(np.trapezoid(precision, recall))


def recall_at_100p(S, gt_hard, gt_soft=None, n_thresh: int = 100, matching: str = "multi") -> float:
    """Largest recall on the curve of :func:`pr_curve` where precision is exactly 1."""
    precision, recall = pr_curve(S, gt_hard, gt_soft, n_thresh=n_thresh, matching=matching)
    return float(recall[precision == 1].max())


def hits_at_k(S, gt_hard, gt_soft=None, k: int = 1) -> np.ndarray:
    """Per query with at least one true match (in query order): do its ``k`` most similar references
    include a true match? The queries and rule of :func:`recall_at_k`, which is their mean."""
    if k < 1:
        raise ConfigError(f"k must be >= 1, got {k}")
    S, gt = _prepare(S, gt_hard, gt_soft)
    k = min(k, S.shape[0])
    with_match = gt.any(axis=0)
    if not with_match.any():
        raise ConfigError("ground truth has no positive match; recall@K is undefined")
    S, gt = S[:, with_match], gt[:, with_match]
    top = np.argsort(S, axis=0, kind="stable")[-k:, :]
    return np.take_along_axis(gt, top, axis=0).any(axis=0)


def recall_at_k(S, gt_hard, gt_soft=None, k: int = 1) -> float:
    """Fraction of queries (with at least one true match) whose ``k`` most similar
    references include a true match (VPR_Tutorial ``recallAtK``).

    ``k`` larger than the number of references is clipped to it, as the
    tutorial's demo does.
    """
    return float(hits_at_k(S, gt_hard, gt_soft, k).mean())


def best_match(S, gt_hard, gt_soft=None) -> np.ndarray:
    """Per query, the reference that :func:`recall_at_k` with ``k = 1`` takes as its answer (the most
    similar one once tolerated neighbours are set aside; the last of equal scores, as its stable sort)."""
    S, _ = _prepare(S, gt_hard, gt_soft)
    return np.argsort(S, axis=0, kind="stable")[-1, :]


def _ranked_hits(S, gt_hard, gt_soft, n: int) -> np.ndarray:
    """``(n_queries_with_a_match, n)`` bool: is the reference at rank ``i`` a true match (best first)."""
    S, gt = _prepare(S, gt_hard, gt_soft)
    with_match = gt.any(axis=0)
    if not with_match.any():
        raise ConfigError("ground truth has no positive match; recall@N and precision@N are undefined")
    S, gt = S[:, with_match], gt[:, with_match]
    n = min(n, S.shape[0])
    top = np.argsort(S, axis=0, kind="stable")[::-1][:n, :]  # the order of recall_at_k: ties as it breaks them
    return np.take_along_axis(gt, top, axis=0).T


def recall_at_n(S, gt_hard, gt_soft=None, n_max: int = 25) -> np.ndarray:
    """recall@N for N = 1..n_max (VPR_Tutorial's ``recallAtK`` at every N), as an array."""
    if n_max < 1:
        raise ConfigError(f"n_max must be >= 1, got {n_max}")
    hits = _ranked_hits(S, gt_hard, gt_soft, n_max)
    curve = np.logical_or.accumulate(hits, axis=1).mean(axis=0)
    return np.concatenate([curve, np.full(n_max - len(curve), curve[-1])])


def precision_at_n(S, gt_hard, gt_soft=None, n_max: int = 25) -> np.ndarray:
    """precision@N for N = 1..n_max: the share of each query's N most similar references that
    are true matches, averaged over the queries with at least one true match."""
    if n_max < 1:
        raise ConfigError(f"n_max must be >= 1, got {n_max}")
    hits = _ranked_hits(S, gt_hard, gt_soft, n_max)
    n = np.arange(1, hits.shape[1] + 1)
    curve = (np.cumsum(hits, axis=1) / n).mean(axis=0)
    if len(curve) < n_max:  # fewer references than N: the extra ranks hold no match
        total = hits.sum(axis=1).mean()
        curve = np.concatenate([curve, total / np.arange(len(curve) + 1, n_max + 1)])
    return curve


def summary(S, gt_hard, gt_soft=None, ks=(1, 5, 10)) -> dict[str, float]:
    """AUC, recall@K for each K and R@100P, as a flat dict."""
    out = {"auc": auc(S, gt_hard, gt_soft)}
    out.update({f"recall@{k}": recall_at_k(S, gt_hard, gt_soft, k) for k in ks})
    out["r@100p"] = recall_at_100p(S, gt_hard, gt_soft)
    return out
