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

:func:`summary_streamed` does both without the matrix in memory: each block is scored, its range kept and the
block written to the cache, then read back for its counts (here, or as tasks of a dask cluster, each reading its
features from the shared cache). :func:`nvslib.experiment.evaluate` takes it for a dataset of more than
:data:`LARGE_PAIRS` pairs, :func:`nvslib.experiment.scores` the block metrics for such a matrix; the paper's
datasets and the rendered town (at most 0.2 M pairs) keep the dense path.
"""

from __future__ import annotations

import numpy as np

from . import metrics
from .datasets.groundtruth import LARGE_PAIRS, dense_rows, has_positive, hits, is_sparse, matched_queries  # noqa: F401 (LARGE_PAIRS: the API)
from .errors import ConfigError

BLOCK_ELEMENTS = 4_000_000  # about 32 MB of float64 per block of references x queries


def block_rows(n_query: int, elements: int | None = None) -> int:
    """References per block for ``n_query`` queries: about ``elements`` (:data:`BLOCK_ELEMENTS`) similarities a
    block, at least one."""
    return max(1, (elements or BLOCK_ELEMENTS) // max(1, n_query))


def streamed_similarity(descriptor, reference_paths, query_paths, rows: int | None = None, use_cache: bool = True,
                        progress: bool = True) -> np.ndarray:
    """``(n_reference, n_query)`` float64 similarities of ``descriptor`` (bound to the dataset), with the references'
    features read from the cache (described where missing) one block of ``rows`` at a time: memory holds the queries'
    features, one block's and the matrix, never every image's feature. Row for row the scores of
    :func:`nvslib.experiment.base_similarity` (the one scoring path scores each reference on its own)."""
    from .features import describe_paths
    from .progress import tqdm

    query_features = describe_paths(descriptor, query_paths, use_cache=use_cache, progress=progress, label="query")
    rows = rows or block_rows(len(query_paths))
    S = np.empty((len(reference_paths), len(query_paths)), dtype=np.float64)
    for start in tqdm(range(0, len(reference_paths), rows), desc=f"{descriptor.name} references in blocks", unit="block",
                      disable=not progress):
        S[start:start + rows] = _score_block(descriptor, reference_paths[start:start + rows], query_features, use_cache)
    return S


def _blocks(n: int, rows: int):
    return [(start, min(n, start + rows)) for start in range(0, n, rows)]


def _as_bool(gt, shape, name: str):
    """``gt`` checked against ``shape``: a dense boolean matrix, or a sparse one kept sparse (its blocks are made
    dense one at a time, :func:`~nvslib.datasets.groundtruth.dense_rows`)."""
    gt = gt if is_sparse(gt) else np.asarray(gt).astype(bool, copy=False)
    if gt.shape != shape:
        raise ConfigError(f"{name} has shape {gt.shape} but S has shape {shape}")
    return gt


def block_range(block: np.ndarray, hard: np.ndarray, soft: np.ndarray | None) -> tuple[float, float, bool]:
    """A block's part of ``createPR``'s range: its minimum, its maximum over the entries not set aside (true only in
    ``soft``), and whether it sets any aside."""
    block = np.asarray(block, dtype=np.float64)
    if not np.all(np.isfinite(block)):
        raise ConfigError("S contains NaN or infinite similarities")
    aside = (soft & ~hard) if soft is not None else None
    if aside is not None and aside.any():
        kept = block[~aside]
        return float(block.min()), float(kept.max()) if kept.size else -np.inf, True
    return float(block.min()), float(block.max()), False


def block_counts(block: np.ndarray, hard: np.ndarray, soft: np.ndarray | None, start: int, lowest: float,
                 thresholds: np.ndarray, k: int, tolerant: bool) -> tuple:
    """A block's true and false positives above each threshold (its tolerated entries at the global ``lowest``, as
    ``createPR`` sets them) and each query's ``k`` best references of the block (``start``: its first reference's
    index), as ``(tp, fp, scores, indices)``: the rows of each query's top-K in reference order."""
    block = np.asarray(block, dtype=np.float64)
    curve = np.where(soft & ~hard, lowest, block) if soft is not None else block
    tp, fp = metrics.counts_above(curve.ravel(), hard.ravel(), thresholds)
    ranked = curve if tolerant else block
    return (tp, fp, *_top_k(ranked, np.broadcast_to(np.arange(start, start + len(block))[:, None], block.shape), k))


def _top_k(scores: np.ndarray, index: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Each column's ``k`` largest by (score, index), rows given in index order; returned in index order. A stable
    sort keeps equal scores in index order, so the last ``k`` are those the dense path's stable sort takes."""
    best = np.argsort(scores, axis=0, kind="stable")[-k:]
    top_scores, top_index = np.take_along_axis(scores, best, axis=0), np.take_along_axis(index, best, axis=0)
    by_index = np.argsort(top_index, axis=0, kind="stable")
    return np.take_along_axis(top_scores, by_index, axis=0), np.take_along_axis(top_index, by_index, axis=0)


def merged_summary(counts: list, hard: np.ndarray, n_ref: int, ks) -> dict[str, float]:
    """:func:`nvslib.metrics.summary`'s values from the blocks' :func:`block_counts` (in reference order)."""
    tp = np.sum([c[0] for c in counts], axis=0)
    fp = np.sum([c[1] for c in counts], axis=0)
    k = min(max(ks), n_ref)
    top_scores, top_index = counts[0][2], counts[0][3]
    for _, _, scores, index in counts[1:]:
        top_scores, top_index = _top_k(np.concatenate([top_scores, scores]), np.concatenate([top_index, index]), k)
    n_positives = int(hard.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.concatenate([[1.0], tp / (tp + fp)])
    recall = np.concatenate([[0.0], tp / n_positives])
    out = {"auc": float(np.trapezoid(precision, recall))}
    ranked_best = np.take_along_axis(top_index, np.argsort(top_scores, axis=0, kind="stable")[::-1], axis=0)  # best first
    queries = np.flatnonzero(matched_queries(hard))
    for asked in ks:
        kk = min(int(asked), n_ref)
        out[f"recall@{asked}"] = float(hits(hard, ranked_best[:kk][:, queries], queries).any(axis=0).mean())
    out["r@100p"] = float(recall[precision == 1].max())
    return out


def thresholds_of(ranges: list, n_thresh: int) -> tuple[float, np.ndarray]:
    """The global minimum and ``createPR``'s ``n_thresh`` thresholds from the blocks' :func:`block_range`: from the
    maximum of the matrix with its tolerated entries at the minimum down to the minimum."""
    lowest = min(r[0] for r in ranges)
    highest = max(r[1] for r in ranges)
    if any(r[2] for r in ranges):
        highest = max(highest, lowest)
    return lowest, np.linspace(highest, lowest, n_thresh)


def _checked(gt_hard, gt_soft, shape, recall_rule):
    hard = _as_bool(gt_hard, shape, "gt_hard")
    soft = _as_bool(gt_soft, shape, "gt_soft") if gt_soft is not None else None
    if not has_positive(hard):
        raise ConfigError("ground truth has no positive match; precision-recall is undefined")
    return hard, soft, metrics.check_recall_rule(recall_rule) == "tolerant"


def summary_in_blocks(S, gt_hard, gt_soft=None, ks=metrics.SUMMARY_KS, recall_rule: str = metrics.DEFAULT_RECALL_RULE,
                      n_thresh: int = 100, rows: int | None = None) -> dict[str, float]:
    """:func:`nvslib.metrics.summary` (AUC and R@100P by ``createPR``'s multi-match rule, recall@K under
    ``recall_rule``) computed over blocks of ``rows`` references, without a copy of ``S`` or a sort of all of it:
    the same values (the curve's counts are integers summed over blocks; the running top-K keeps the dense path's
    order of ties)."""
    S = np.asarray(S)
    if S.ndim != 2:
        raise ConfigError(f"S must be two-dimensional (reference x query), got shape {S.shape}")
    hard, soft, tolerant = _checked(gt_hard, gt_soft, S.shape, recall_rule)
    spans = _blocks(S.shape[0], rows or block_rows(S.shape[1]))
    side = lambda gt, a, b: dense_rows(gt, a, b) if gt is not None else None
    ranges = [block_range(S[a:b], side(hard, a, b), side(soft, a, b)) for a, b in spans]
    lowest, thresholds = thresholds_of(ranges, n_thresh)
    k = min(max(ks), S.shape[0])
    counts = [block_counts(S[a:b], side(hard, a, b), side(soft, a, b), a, lowest, thresholds, k, tolerant) for a, b in spans]
    return merged_summary(counts, hard, S.shape[0], ks)


# ---------------------------------------------------------------------- one block at a time, here or on a cluster


def _score_block(descriptor, reference_paths, queries, use_cache: bool = True) -> np.ndarray:
    """One block of references scored against every query; ``queries``: their features, or their image files (a
    cluster task reads their features from the shared cache)."""
    from .features import describe_paths
    from .scoring import score_rows

    if not isinstance(queries, np.ndarray):
        queries = describe_paths(descriptor, queries, use_cache=use_cache, progress=False)
    return score_rows(descriptor, describe_paths(descriptor, reference_paths, use_cache=use_cache, progress=False), queries)


def _block_key(descriptor, reference_paths, query_key: str) -> str:
    from .cache import file_hash, stable_hash

    return stable_hash({"descriptor": descriptor.config_hash, "reference": [file_hash(p) for p in reference_paths],
                        "query": query_key, "scoring": "rows"})


def _range_task(descriptor, reference_paths, queries, query_key, hard, soft):
    """First pass, one block: scored, written to the cache (``blocks/``) for the second pass; returns only its
    :func:`block_range`."""
    from .cache import ArrayCache

    block = _score_block(descriptor, reference_paths, queries)
    ArrayCache("blocks").put(_block_key(descriptor, reference_paths, query_key), block)
    return block_range(block, hard, soft)


def _counts_task(descriptor, reference_paths, queries, query_key, hard, soft, start, lowest, thresholds, k, tolerant):
    """Second pass, one block: the first pass's block read back (and removed: the cache keeps features, not
    matrices), or scored again where it is missing; returns only its :func:`block_counts`."""
    from .cache import ArrayCache

    store, key = ArrayCache("blocks"), _block_key(descriptor, reference_paths, query_key)
    block = store.get(key)
    if block is None:  # the cache lost it (a worker whose cache folder is not shared): score it again
        block = _score_block(descriptor, reference_paths, queries)
    store.path(key).unlink(missing_ok=True)
    return block_counts(block, hard, soft, start, lowest, thresholds, k, tolerant)


def finalizes_whole_matrix(descriptor) -> bool:
    """Whether ``descriptor`` rescales the whole matrix after scoring (PatchNetVLAD's per-query z-score): its blocks
    cannot be evaluated apart, so it is evaluated on the matrix held in one process."""
    from .descriptors.base import Descriptor

    return type(descriptor).finalize_similarity is not Descriptor.finalize_similarity


def summary_streamed(dataset, descriptor, ks=metrics.SUMMARY_KS, recall_rule: str = metrics.DEFAULT_RECALL_RULE,
                     n_thresh: int = 100, rows: int | None = None, on_cluster: bool = False,
                     progress: bool = True) -> dict[str, float]:
    """:func:`summary_in_blocks` of ``dataset`` under ``descriptor`` (bound to it) without the matrix in memory: each
    block of references is scored (its features read from the cache) and its range kept, then read back for its
    counts and top-K lists. Here, the queries' features are read once; ``on_cluster``, the blocks are tasks of the
    current dask client (:func:`nvslib.cluster.map_in_cache`), each reading its features from the shared cache and
    returning only its range, then its counts and top-K, and this process never holds the matrix. The same values
    as the dense path."""
    from .cache import file_hash, stable_hash
    from .paths import cache_dir
    from .progress import tqdm

    shape = (dataset.n_reference, dataset.n_query)
    hard, soft, tolerant = _checked(dataset.gt_hard, dataset.gt_soft, shape, recall_rule)
    n_ref = dataset.n_reference
    spans = _blocks(n_ref, rows or (max(block_rows(dataset.n_query), -(-n_ref // 64)) if on_cluster else block_rows(dataset.n_query)))
    side = lambda gt, a, b: dense_rows(gt, a, b) if gt is not None else None
    refs, query_key = dataset.reference_paths, stable_hash([file_hash(p) for p in dataset.query_paths])
    if on_cluster:
        from .cluster import map_in_cache

        queries, root = dataset.query_paths, str(cache_dir())
        run = lambda task, items, desc: map_in_cache(task, items, root, desc, progress)
    else:
        from .features import describe_paths

        queries = describe_paths(descriptor, dataset.query_paths, progress=progress, label="query")
        run = lambda task, items, desc: [task(*item) for item in tqdm(items, desc=desc, unit="block", disable=not progress)]
    ranges = run(_range_task, [(descriptor, refs[a:b], queries, query_key, side(hard, a, b), side(soft, a, b))
                                for a, b in spans],
                 f"{descriptor.name}: blocks scored")
    lowest, thresholds = thresholds_of(ranges, n_thresh)
    k = min(max(ks), n_ref)
    counts = run(_counts_task, [(descriptor, refs[a:b], queries, query_key, side(hard, a, b), side(soft, a, b), a, lowest, thresholds,
                                 k, tolerant) for a, b in spans], f"{descriptor.name}: blocks counted")
    return merged_summary(counts, hard, n_ref, ks)
