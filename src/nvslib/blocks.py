"""Benchmark-scale evaluation: the similarity matrix built from features streamed block by block from the cache, and
the metrics accumulated over blocks of references, equal to :func:`nvslib.metrics.summary` on the same matrix.

A dataset of tens of thousands of references (Pitts30k, MSLS, Tokyo 24/7, Pitts250k in VPR-methods-evaluation's
layout) does not need every image's feature at once, nor the copies and full sorts of the dense metrics:

* :func:`streamed_similarity` holds the queries' features and one block of references' at a time (read from the
  feature cache, described where missing) and scores each block by the one scoring path
  (:func:`nvslib.scoring.score_rows`, one reference against all queries: the same bits as the whole matrix at once);
* :func:`summary_in_blocks` takes the paper's multi-match precision-recall (``createPR``) in two passes over blocks
  of references (the global minimum and maximum first, for its 100 thresholds and the tolerated entries, then the
  true and false positives above each threshold, summed: integer counts, so the curve is the dense curve bit for
  bit) and recall@K by a running top-K per query (the k largest by score, then by reference index: the order of the
  dense path's stable sort, so ties break the same way).

:func:`nvslib.experiment.scores` and :func:`nvslib.experiment.evaluate` take this path for a matrix of more than
:data:`LARGE_PAIRS` pairs; the paper's datasets and the rendered town (at most 0.2 M pairs) keep the dense one.
"""

from __future__ import annotations

import numpy as np

from . import metrics
from .errors import ConfigError

LARGE_PAIRS = 4_000_000  # a matrix of more pairs is scored and evaluated in blocks (the paper's largest: 0.2 M)
BLOCK_ELEMENTS = 4_000_000  # about 32 MB of float64 per block of references x queries


def block_rows(n_query: int, elements: int = BLOCK_ELEMENTS) -> int:
    """References per block for ``n_query`` queries: about ``elements`` similarities a block, at least one."""
    return max(1, elements // max(1, n_query))


def streamed_similarity(descriptor, reference_paths, query_paths, rows: int | None = None, use_cache: bool = True,
                        progress: bool = True) -> np.ndarray:
    """``(n_reference, n_query)`` float64 similarities of ``descriptor`` (bound to the dataset), with the references'
    features read from the cache (described where missing) one block of ``rows`` at a time: memory holds the queries'
    features, one block's and the matrix, never every image's feature. Row for row the scores of
    :func:`nvslib.experiment.base_similarity` (the one scoring path scores each reference on its own)."""
    from .features import describe_paths
    from .progress import tqdm
    from .scoring import score_rows

    query_features = describe_paths(descriptor, query_paths, use_cache=use_cache, progress=progress, label="query")
    rows = rows or block_rows(len(query_paths))
    S = np.empty((len(reference_paths), len(query_paths)), dtype=np.float64)
    for start in tqdm(range(0, len(reference_paths), rows), desc=f"{descriptor.name} references in blocks", unit="block",
                      disable=not progress):
        features = describe_paths(descriptor, reference_paths[start:start + rows], use_cache=use_cache, progress=False)
        S[start:start + rows] = score_rows(descriptor, features, query_features)
    return S


def _blocks(n: int, rows: int):
    return ((start, min(n, start + rows)) for start in range(0, n, rows))


def _as_bool(gt, shape, name: str) -> np.ndarray:
    gt = np.asarray(gt).astype(bool, copy=False)
    if gt.shape != shape:
        raise ConfigError(f"{name} has shape {gt.shape} but S has shape {shape}")
    return gt


def summary_in_blocks(S, gt_hard, gt_soft=None, ks=metrics.SUMMARY_KS, recall_rule: str = metrics.DEFAULT_RECALL_RULE,
                      n_thresh: int = 100, rows: int | None = None) -> dict[str, float]:
    """:func:`nvslib.metrics.summary` (AUC and R@100P by ``createPR``'s multi-match rule, recall@K under
    ``recall_rule``) computed over blocks of ``rows`` references, without a copy of ``S`` or a sort of all of it:
    the same values (the curve's counts are integers summed over blocks; the running top-K keeps the dense path's
    order of ties)."""
    S = np.asarray(S)
    if S.ndim != 2:
        raise ConfigError(f"S must be two-dimensional (reference x query), got shape {S.shape}")
    hard = _as_bool(gt_hard, S.shape, "gt_hard")
    soft = _as_bool(gt_soft, S.shape, "gt_soft") if gt_soft is not None else None
    tolerated_rule = metrics.check_recall_rule(recall_rule) == "tolerant"
    n_ref, n_query = S.shape
    rows = rows or block_rows(n_query)
    # pass 1: the range of the matrix as createPR sees it (tolerated entries set to the global minimum)
    lowest, highest, any_tolerated = np.inf, -np.inf, False
    for a, b in _blocks(n_ref, rows):
        block = S[a:b].astype(np.float64)
        if not np.all(np.isfinite(block)):
            raise ConfigError("S contains NaN or infinite similarities")
        lowest = min(lowest, float(block.min()))
        aside = (soft[a:b] & ~hard[a:b]) if soft is not None else None
        if aside is not None and aside.any():
            any_tolerated = True
            kept = block[~aside]
            highest = max(highest, float(kept.max()) if kept.size else -np.inf)
        else:
            highest = max(highest, float(block.max()))
    if any_tolerated:
        highest = max(highest, lowest)
    n_positives = int(hard.sum())
    if n_positives == 0:
        raise ConfigError("ground truth has no positive match; precision-recall is undefined")
    thresholds = np.linspace(highest, lowest, n_thresh)
    # pass 2: counts above each threshold, and each query's k best references (score, then index: the dense order)
    k = min(max(ks), n_ref)
    tp, fp = np.zeros(n_thresh, dtype=np.int64), np.zeros(n_thresh, dtype=np.int64)
    top_scores, top_index = np.empty((0, n_query)), np.empty((0, n_query), dtype=np.int64)
    for a, b in _blocks(n_ref, rows):
        block = S[a:b].astype(np.float64)
        if soft is not None:
            aside = soft[a:b] & ~hard[a:b]
            curve_block = np.where(aside, lowest, block)
        else:
            curve_block = block
        t, f = metrics.counts_above(curve_block.ravel(), hard[a:b].ravel(), thresholds)
        tp += t
        fp += f
        ranked = curve_block if tolerated_rule else block
        scores = np.concatenate([top_scores, ranked])
        index = np.concatenate([top_index, np.broadcast_to(np.arange(a, b)[:, None], ranked.shape)])
        best = np.argsort(scores, axis=0, kind="stable")[-k:]  # rows in index order: ties by index, as the dense sort
        top_scores, top_index = np.take_along_axis(scores, best, axis=0), np.take_along_axis(index, best, axis=0)
        by_index = np.argsort(top_index, axis=0, kind="stable")
        top_scores, top_index = np.take_along_axis(top_scores, by_index, axis=0), np.take_along_axis(top_index, by_index, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.concatenate([[1.0], tp / (tp + fp)])
    recall = np.concatenate([[0.0], tp / n_positives])
    out = {"auc": float(np.trapezoid(precision, recall))}
    with_match = hard.any(axis=0)
    ranked_best = np.take_along_axis(top_index, np.argsort(top_scores, axis=0, kind="stable")[::-1], axis=0)  # best first
    queries = np.flatnonzero(with_match)
    for asked in ks:
        kk = min(int(asked), n_ref)
        hits = hard[ranked_best[:kk][:, queries], queries[None, :]].any(axis=0)
        out[f"recall@{asked}"] = float(hits.mean())
    out["r@100p"] = float(recall[precision == 1].max())
    return out
