"""Place-recognition metrics: the VPR_Tutorial protocol, as the paper's own code calls it.

``S`` is a similarity matrix of shape ``(n_reference, n_query)`` (higher = more
similar); ``gt_hard`` and ``gt_soft`` are boolean matrices of the same shape.

Two rules, each the line of the paper's ``demo.py`` (zawadsadat/nvs-vpr-eval at
692e871) that it follows:

* **AUC and R@100P** (``createPR(S, GThard, GTsoft, matching='multi', n_thresh=100)``,
  ``recallAt100precision(...)``): entries true only in ``gt_soft`` are set to
  ``min(S)`` before evaluation, so a tolerated near-match is neither a true nor a
  false positive at any threshold but the last. The curve evaluates ``n_thresh``
  thresholds evenly spaced from ``max(S)`` down to ``min(S)``; precision starts at
  1 and recall at 0; the AUC is the trapezoidal area under precision over recall.
* **recall@K, recall@N, precision@N** (``recallAtK(S, GThard, K=K)``): hard ground
  truth only, queries without a hard match left out, no tolerated neighbours
  (VPR_Tutorial dropped GTsoft from ``recallAtK``, commit ac50f79). This is the
  default, :data:`RECALL_RULES` ``"paper"``. The other rule, ``"tolerant"``, first
  sets the tolerated neighbours aside as the PR curve does (``tolerated=gt_soft``);
  it is an option, used only where a caller names it.
"""

from __future__ import annotations

import numpy as np

from .errors import ConfigError

MATCHING = ("multi", "single")
RULES_VERSION = 2  # in the keys of cached metric rows; 2: recall@K by the paper's rule (1: the tolerant rule)
SUMMARY_KS = (1, 5, 10)  # the recall@K of a summary
# the metrics of a summary, in its order: the one list of them (grid rows, tables and caches read it)
METRICS = ("auc", *(f"recall@{k}" for k in SUMMARY_KS), "r@100p")


def metric_row(values: dict[str, float], seconds: float | None = None) -> np.ndarray:
    """A row of metrics as the grid's cache stores it: a structured array with one named field per metric of
    :data:`METRICS` (and ``seconds`` when given), read back by name (:func:`read_metric_row`)."""
    fields = [*METRICS, *(("seconds",) if seconds is not None else ())]
    row = np.zeros((), dtype=[(name, np.float64) for name in fields])
    for name in METRICS:
        row[name] = values[name]
    if seconds is not None:
        row["seconds"] = seconds
    return row


def read_metric_row(row: np.ndarray) -> dict[str, float]:
    """The named values of a stored row (:func:`metric_row`)."""
    return {name: float(row[name]) for name in row.dtype.names}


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


RECALL_RULES = {
    "paper": "hard ground truth only, queries without a hard match left out (the paper's demo.py: "
             "recallAtK(S, GThard, K=K))",
    "tolerant": "tolerated neighbours (true only in gt_soft) set to min(S) before ranking, then the hard ground truth",
}
"""The rules recall@K, recall@N and precision@N can follow; every table that shows a recall names its rule."""
DEFAULT_RECALL_RULE = "paper"


def recall_rule_text(rule: str = DEFAULT_RECALL_RULE) -> str:
    """A short caption fragment naming ``rule`` (e.g. for a table that shows recall@K)."""
    check_recall_rule(rule)
    return ("recall rule: the paper's (hard ground truth only, as its demo.py's recallAtK)" if rule == "paper" else
            "recall rule: tolerant (tolerated neighbours set aside before ranking; not the paper's)")


def check_recall_rule(rule: str) -> str:
    """``rule`` when it is one of :data:`RECALL_RULES` (``"paper"``, ``"tolerant"``), else one clear error."""
    if rule not in RECALL_RULES:
        raise ConfigError(f"recall rule must be one of {', '.join(RECALL_RULES)}, got {rule!r}")
    return rule


def _ranking_inputs(S, gt_hard, tolerated, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``(S, gt)`` restricted to the queries with a hard match; ``tolerated`` (gt_soft) set aside first when given."""
    S, gt = _prepare(S, gt_hard, tolerated)
    with_match = gt.any(axis=0)
    if not with_match.any():
        raise ConfigError(f"ground truth has no positive match; {what} is undefined")
    return S[:, with_match], gt[:, with_match]


def _check_count(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"{name} must be an integer >= 1, got {value!r} (the tolerant rule takes gt_soft as "
                          "tolerated=gt_soft)")
    if value < 1:
        raise ConfigError(f"{name} must be >= 1, got {value}")
    return int(value)


def hits_at_k(S, gt_hard, k: int = 1, *, tolerated=None) -> np.ndarray:
    """Per query with at least one true match (in query order): do its ``k`` most similar references
    include a true match? The queries and rule of :func:`recall_at_k`, which is their mean."""
    k = _check_count("k", k)
    S, gt = _ranking_inputs(S, gt_hard, tolerated, "recall@K")
    k = min(k, S.shape[0])
    top = np.argsort(S, axis=0, kind="stable")[-k:, :]
    return np.take_along_axis(gt, top, axis=0).any(axis=0)


def recall_at_k(S, gt_hard, k: int = 1, *, tolerated=None) -> float:
    """recall@K: the share of queries (with at least one hard match) whose ``k`` most similar references
    include a hard match.

    By default the paper's rule: its ``demo.py`` calls VPR_Tutorial's ``recallAtK(S, GThard, K=K)``,
    which takes the hard ground truth only, drops the queries without a hard match and ranks every
    reference (no tolerated neighbours). ``tolerated=gt_soft`` is the tolerant rule (:data:`RECALL_RULES`):
    the references true only in ``gt_soft`` are set to ``min(S)`` first, as the PR curve does.

    ``k`` larger than the number of references is clipped to it. Ties are broken by a stable sort (the last
    of equal scores ranks first); upstream's ``S.argsort(0)`` uses NumPy's default sort, whose order of
    equal scores is not specified. On scores without ties the two agree exactly (tested).
    """
    return float(hits_at_k(S, gt_hard, k, tolerated=tolerated).mean())


def best_match(S, gt_hard, *, tolerated=None) -> np.ndarray:
    """Per query, the reference that :func:`recall_at_k` with ``k = 1`` takes as its answer (the most
    similar one, the last of equal scores as its stable sort; with ``tolerated``, once the tolerated
    neighbours are set aside)."""
    S, _ = _prepare(S, gt_hard, tolerated)
    return np.argsort(S, axis=0, kind="stable")[-1, :]


def _ranked_hits(S, gt_hard, n: int, tolerated) -> np.ndarray:
    """``(n_queries_with_a_match, n)`` bool: is the reference at rank ``i`` a true match (best first)."""
    S, gt = _ranking_inputs(S, gt_hard, tolerated, "recall@N and precision@N")
    n = min(n, S.shape[0])
    top = np.argsort(S, axis=0, kind="stable")[::-1][:n, :]  # the order of recall_at_k: ties as it breaks them
    return np.take_along_axis(gt, top, axis=0).T


def recall_at_n(S, gt_hard, n_max: int = 25, *, tolerated=None) -> np.ndarray:
    """recall@N for N = 1..n_max (:func:`recall_at_k` at every N, the same rule), as an array."""
    n_max = _check_count("n_max", n_max)
    hits = _ranked_hits(S, gt_hard, n_max, tolerated)
    curve = np.logical_or.accumulate(hits, axis=1).mean(axis=0)
    return np.concatenate([curve, np.full(n_max - len(curve), curve[-1])])


def precision_at_n(S, gt_hard, n_max: int = 25, *, tolerated=None) -> np.ndarray:
    """precision@N for N = 1..n_max: the share of each query's N most similar references that
    are true matches, averaged over the queries with at least one true match (the rule of :func:`recall_at_k`)."""
    n_max = _check_count("n_max", n_max)
    hits = _ranked_hits(S, gt_hard, n_max, tolerated)
    n = np.arange(1, hits.shape[1] + 1)
    curve = (np.cumsum(hits, axis=1) / n).mean(axis=0)
    if len(curve) < n_max:  # fewer references than N: the extra ranks hold no match
        total = hits.sum(axis=1).mean()
        curve = np.concatenate([curve, total / np.arange(len(curve) + 1, n_max + 1)])
    return curve


def tolerated_for(rule: str, gt_soft):
    """What the ranking metrics take as ``tolerated`` under ``rule``: ``None`` for the paper's, ``gt_soft`` for the tolerant."""
    return gt_soft if check_recall_rule(rule) == "tolerant" else None


def summary(S, gt_hard, gt_soft=None, ks=SUMMARY_KS, recall_rule: str = DEFAULT_RECALL_RULE) -> dict[str, float]:
    """AUC and R@100P (with ``gt_soft``, as ``createPR``), recall@K for each K under ``recall_rule`` (default the
    paper's: hard ground truth only), as a flat dict (with the default ``ks``, the names of :data:`METRICS`)."""
    tolerated = tolerated_for(recall_rule, gt_soft)
    out = {"auc": auc(S, gt_hard, gt_soft)}
    out.update({f"recall@{k}": recall_at_k(S, gt_hard, k, tolerated=tolerated) for k in ks})
    out["r@100p"] = recall_at_100p(S, gt_hard, gt_soft)
    return out
