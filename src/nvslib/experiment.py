"""Run the protocol: similarity matrices, evaluation, injection, grids."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from . import metrics
from .datasets import Dataset
from .descriptors.base import Descriptor
from .features import describe_paths

METRIC_KEYS = ("auc", "recall@1", "recall@5", "recall@10", "r@100p")


def similarity_matrix(dataset: Dataset, descriptor: Descriptor, use_cache: bool = True, progress: bool = True) -> np.ndarray:
    """``S`` of shape ``(n_reference, n_query)`` for ``dataset`` under ``descriptor``."""
    ref = describe_paths(descriptor, dataset.reference_paths, use_cache=use_cache, progress=progress, label="reference")
    qry = describe_paths(descriptor, dataset.query_paths, use_cache=use_cache, progress=progress, label="query")
    return np.asarray(descriptor.similarity(ref, qry), dtype=np.float64)


def scores(S: np.ndarray, dataset: Dataset) -> dict[str, float]:
    """The five metrics of :data:`METRIC_KEYS` for a similarity matrix."""
    return metrics.summary(S, dataset.gt_hard, dataset.gt_soft, ks=(1, 5, 10))


def evaluate(dataset: Dataset, descriptor: Descriptor, use_cache: bool = True, progress: bool = True) -> dict[str, Any]:
    """Describe, match and score one dataset.

    Returns
    -------
    dict
        ``dataset``, ``descriptor``, ``n_reference``, ``n_query``, the metrics of
        :data:`METRIC_KEYS` and ``seconds`` (wall time, descriptors included).
    """
    start = time.perf_counter()
    S = similarity_matrix(dataset, descriptor, use_cache=use_cache, progress=progress)
    result: dict[str, Any] = {
        "dataset": dataset.name,
        "descriptor": descriptor.name,
        "n_reference": dataset.n_reference,
        "n_query": dataset.n_query,
    }
    result.update(scores(S, dataset))
    result["seconds"] = time.perf_counter() - start
    return result
