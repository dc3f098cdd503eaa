"""Why an AUC moves: per-view match reports, true and false positive examples, and a decomposition.

With multi-match precision-recall (VPR_Tutorial's ``createPR``), every (reference, query) pair
is one prediction and all pairs share one sweep of thresholds (100 values from ``max(S)`` to
``min(S)``). An injection therefore changes the AUC in two ways: through the new views' own
pairs (their true and false positives), and through where the thresholds fall (the new pairs
widen the range of S, so the original pairs are scored at other thresholds).
:func:`decompose_auc` separates the two.

Definitions, for an injected dataset and its similarity matrix ``S`` (GTsoft-only entries set
to ``min(S)`` as the metric does):

* ``auc_base``: the AUC of the unaltered dataset (its own matrix, its own thresholds);
* ``auc_original``: the original pairs alone (original references x original queries), at the
  thresholds of the injected matrix;
* ``auc_new``: the new pairs alone (the injected views' rows or columns), at the same thresholds;
* ``auc_all``: all pairs, at the same thresholds (the reported AUC).

``auc_original - auc_base`` is the *threshold effect*, ``auc_all - auc_original`` the
*new-pairs effect*; they add up to the change. A subset with no prediction above a threshold
has precision 1 there (as the curve's starting point). :func:`fp_share` gives, per threshold,
the share of false positives that come from new pairs.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.stats import norm

from . import metrics
from .datasets import Dataset
from .errors import ConfigError


def auto_threshold(S: np.ndarray) -> float:
    """VPR_Tutorial's automatic threshold (``matching.thresholding(S, 'auto')``): median plus the
    1 - 1e-6 quantile of a normal with the median absolute deviation's scale."""
    mu = np.median(S)
    sigma = np.median(np.abs(S - mu)) / 0.675
    return float(norm.ppf(1 - 1e-6, loc=mu, scale=sigma))


def true_and_false_positives(S: np.ndarray, dataset: Dataset, threshold: float | None = None):
    """``(TP, FP)``: ``(n, 2)`` arrays of (reference, query) pairs with ``S >= threshold``
    (default :func:`auto_threshold`) that are true (GThard) or false (not GTsoft) matches."""
    t = auto_threshold(S) if threshold is None else threshold
    M = S >= t
    return np.argwhere(M & dataset.gt_hard), np.argwhere(M & ~dataset.gt_soft)


def new_pair_mask(dataset: Dataset) -> np.ndarray:
    """Bool mask of the pairs that involve an injected view."""
    n = len(dataset.injected_sources)
    if not dataset.injected_target or n == 0:
        raise ConfigError("this dataset has no injected views; pass the result of nvslib.experiment.inject")
    mask = np.zeros(dataset.gt_hard.shape, bool)
    if dataset.injected_target == "query":
        mask[:, -n:] = True
    else:
        mask[-n:, :] = True
    return mask


def view_report(dataset: Dataset, S: np.ndarray) -> pd.DataFrame:
    """One row per injected view: slot, source index, viewpoint, its best match in the other set,
    the rank of its first true match (1 = best), and the class of its best match.

    Classes: ``true`` (GThard), ``tolerated`` (GTsoft only: neither true nor false for the
    metric), ``false`` (a false positive at any threshold at or below its score).
    """
    n = len(dataset.injected_sources)
    if S.shape != dataset.gt_hard.shape:
        raise ConfigError(f"S has shape {S.shape}, the dataset's ground truth {dataset.gt_hard.shape}")
    new_pair_mask(dataset)
    query_side = dataset.injected_target == "query"
    scores = S[:, -n:].T if query_side else S[-n:, :]  # (views, candidates)
    hard = dataset.gt_hard[:, -n:].T if query_side else dataset.gt_hard[-n:, :]
    soft = dataset.gt_soft[:, -n:].T if query_side else dataset.gt_soft[-n:, :]
    order = np.argsort(-scores, axis=1, kind="stable")
    best = order[:, 0]
    ranked_true = np.take_along_axis(hard, order, axis=1)
    first_true = np.where(ranked_true.any(axis=1), ranked_true.argmax(axis=1) + 1, -1)
    rows = np.arange(n)
    kind = np.where(hard[rows, best], "true", np.where(soft[rows, best], "tolerated", "false"))
    own = dataset.n_query - n if query_side else dataset.n_reference - n
    other = "reference" if query_side else "query"
    return pd.DataFrame({
        "slot": rows, "view": own + rows, "source": list(dataset.injected_sources),
        "azimuth": [v.azimuth for v in dataset.injected_viewpoints], "elevation": [v.elevation for v in dataset.injected_viewpoints],
        "radius": [v.radius for v in dataset.injected_viewpoints],
        f"best_{other}": best, "best_score": scores[rows, best], "first_true_rank": first_true, "best_match": kind,
    })


def _subset_auc(values, labels, thresholds) -> tuple[float, np.ndarray, np.ndarray]:
    tp, fp = metrics.counts_above(values, labels, thresholds)
    n_pos = int(labels.sum())
    if n_pos == 0:
        raise ConfigError("this set of pairs has no true match: its precision-recall curve is undefined")
    with np.errstate(divide="ignore", invalid="ignore"):
        precision = np.where(tp + fp > 0, tp / (tp + fp), 1.0)
    precision = np.concatenate([[1.0], precision])
    recall = np.concatenate([[0.0], tp / n_pos])
    return float(np.trapezoid(precision, recall)), precision, recall


def decompose_auc(S: np.ndarray, dataset: Dataset, S_base: np.ndarray, base: Dataset, n_thresh: int = 100) -> dict[str, float]:
    """The AUCs of :mod:`nvslib.diagnostics`' definitions, and the two effects.

    ``S``, ``dataset``: the injected matrix and dataset; ``S_base``, ``base``: the unaltered ones
    (its top-left block for query injection, the first rows for reference injection).
    """
    new = new_pair_mask(dataset)
    prepared, gt = metrics.prepared(S, dataset.gt_hard, dataset.gt_soft)
    thresholds = np.linspace(prepared.max(), prepared.min(), n_thresh)
    values, labels = prepared.ravel(), gt.ravel()
    auc_all, _, _ = _subset_auc(values, labels, thresholds)
    auc_original, _, _ = _subset_auc(values[~new.ravel()], labels[~new.ravel()], thresholds)
    auc_new, _, _ = _subset_auc(values[new.ravel()], labels[new.ravel()], thresholds)
    auc_base = metrics.auc(S_base, base.gt_hard, base.gt_soft, n_thresh=n_thresh)
    return {"auc_base": auc_base, "auc_original": auc_original, "auc_new": auc_new, "auc_all": auc_all,
            "threshold_effect": auc_original - auc_base, "new_pairs_effect": auc_all - auc_original,
            "change": auc_all - auc_base}


def fp_share(S: np.ndarray, dataset: Dataset, n_thresh: int = 100) -> pd.DataFrame:
    """Per threshold of the sweep: false positives in all pairs, in the new pairs, and the share from new pairs."""
    new = new_pair_mask(dataset).ravel()
    prepared, gt = metrics.prepared(S, dataset.gt_hard, dataset.gt_soft)
    thresholds = np.linspace(prepared.max(), prepared.min(), n_thresh)
    values, labels = prepared.ravel(), gt.ravel()
    tp_all, fp_all = metrics.counts_above(values, labels, thresholds)
    tp_new, fp_new = metrics.counts_above(values[new], labels[new], thresholds)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(fp_all > 0, fp_new / fp_all, np.nan)
    return pd.DataFrame({"threshold": thresholds, "recall": tp_all / labels.sum(), "fp_all": fp_all, "fp_new": fp_new,
                         "tp_all": tp_all, "tp_new": tp_new, "fp_share_new": share})


def threshold_range_text(S: np.ndarray, dataset: Dataset) -> str:
    """One paragraph: the range of S the threshold sweep runs over, for the original and the new pairs, and when
    the threshold effect vanishes."""
    prepared, _ = metrics.prepared(S, dataset.gt_hard, dataset.gt_soft)  # S as the threshold sweep sees it
    new = new_pair_mask(dataset)
    return (f"The sweep runs from max(S) to min(S) of the injected matrix. Original pairs span "
            f"[{prepared[~new].min():.4g}, {prepared[~new].max():.4g}], new pairs "
            f"[{prepared[new].min():.4g}, {prepared[new].max():.4g}]. When the new pairs stay inside the original range "
            "the sweep's ends do not move, and for a descriptor that scores each pair alone the original pairs "
            "keep their thresholds: the threshold effect is then zero.")
