"""The augmented database: a dataset's references plus their views, scored over places (a place scores a query
by the best of its images, ``max``, or the mean of its best two, ``top2``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import metrics
from ..datasets import Dataset
from ..descriptors.base import Descriptor
from ..errors import ConfigError
from ..experiment import pairwise_scores
from ..features import describe_paths
from ..synthesis import Motion
from .arms import ViewSource

POOLING = ("max", "top2")


# ---------------------------------------------------------------------- the augmented database


@dataclass(frozen=True)
class Augmented:
    """A dataset's references plus views: ``view_paths[j]`` is a view of reference place ``view_places[j]``."""

    dataset: Dataset
    view_paths: tuple[Path, ...] = ()
    view_places: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    motions: tuple[Motion, ...] = ()


def augment(dataset: Dataset, source: ViewSource, motions: Sequence[Sequence[Motion]], seed: int = 0,
            n_jobs: int = 1, progress: bool = False) -> Augmented:
    """Every reference place's views from ``source`` (bound to ``dataset`` here; ``motions[i]``: those of place
    ``i``), the missing ones made in ``n_jobs`` processes (:func:`make_views`)."""
    source = source.bind(dataset)
    make_views(dataset, [(source, motions, seed)], n_jobs, progress)
    return augmented_with(dataset, source, motions, seed)


def augmented_with(dataset: Dataset, source: ViewSource, motions: Sequence[Sequence[Motion]],
                   seed: int = 0) -> Augmented:
    """The :class:`Augmented` of views already made (``source`` bound to ``dataset``): their files, places and
    motions, in place order."""
    jobs = [(i, m) for i, place in enumerate(motions) for m in place]
    paths = [source.view_file(dataset, i, m, seed, make=False) for i, m in jobs]
    return Augmented(dataset, tuple(paths), np.array([i for i, _ in jobs], dtype=int), tuple(m for _, m in jobs))


def make_views(dataset: Dataset, arms: Sequence[tuple[ViewSource, Sequence[Sequence[Motion]], int]], n_jobs: int = 1,
               progress: bool = False) -> None:
    """The views not yet in the cache of every ``(source, motions, seed)`` of ``arms`` (sources bound to
    ``dataset``), each view a task of its own: in ``n_jobs`` processes (joblib), or on the dask cluster of
    ``$NVSLIB_SCHEDULER`` (written into this process's cache folder)."""
    from joblib import Parallel, delayed

    from ..cluster import map_in_cache, scheduler_address
    from ..paths import cache_dir
    from ..progress import tqdm

    for _, motions, _ in arms:
        if len(motions) != dataset.n_reference:
            raise ConfigError(f"motions are given for {len(motions)} places, {dataset.name} has {dataset.n_reference}")
    todo = [(source, dataset, i, m, seed) for source, motions, seed in arms for i, place in enumerate(motions)
            for m in place if not source.view_file(dataset, i, m, seed, make=False).is_file()]
    desc = "views: " + ", ".join(dict.fromkeys(source.label for source, *_ in todo))
    if todo and scheduler_address():
        map_in_cache(_make_view, todo, str(cache_dir()), desc, progress)
    elif todo and n_jobs == 1:
        for item in tqdm(todo, desc=desc, disable=not progress):
            _make_view(*item)
    elif todo:
        Parallel(n_jobs=n_jobs)(delayed(_make_view)(*item) for item in tqdm(todo, desc=desc, disable=not progress))


def _make_view(source: ViewSource, dataset: Dataset, index: int, motion: Motion, seed: int) -> Path:
    return source.view_file(dataset, index, motion, seed)


def pool(S_views: np.ndarray, view_places: np.ndarray, S_places: np.ndarray, rule: str = "max") -> np.ndarray:
    """Place-by-query scores: each place's own score ``S_places`` and its views' rows of ``S_views`` pooled
    by ``rule``: ``max`` (the best image of the place) or ``top2`` (the mean of its best two images)."""
    if rule not in POOLING:
        raise ConfigError(f"pooling must be one of {', '.join(POOLING)}, got {rule!r}")
    n_places, n_query = S_places.shape
    counts = np.bincount(view_places, minlength=n_places)
    if len(np.unique(counts)) > 1:
        raise ConfigError("every place needs the same number of views")
    per_place = int(counts[0]) if n_places else 0
    order = np.argsort(view_places, kind="stable")
    stacked = np.concatenate([S_places[:, None, :], S_views[order].reshape(n_places, per_place, n_query)], axis=1)
    if rule == "max":
        return stacked.max(axis=1)
    best_two = -np.partition(-stacked, 1, axis=1)[:, :2] if stacked.shape[1] > 1 else stacked
    return best_two.mean(axis=1)


def pairwise_parts(augmented: Augmented, descriptor: Descriptor, progress: bool = False,
                   n_jobs: int = 1, reference_scores: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """The descriptor's pairwise scores of the references and of the views against the queries
    (``None`` without views); ``descriptor`` bound to the dataset (checked). ``n_jobs`` processes describe the
    images not cached and score the views' rows. ``reference_scores``: the references' rows, already scored (by an
    earlier call on the same dataset).

    Scored by the one scoring path (:func:`nvslib.experiment.pairwise_scores`, one image against all queries at a
    time, cached by content): a view with a reference's features scores as the reference does, and a pair scored
    here has the bits the injection grid gives it."""
    dataset = augmented.dataset
    descriptor.check_bound(dataset, "nvslib.augment")
    qry = describe_paths(descriptor, dataset.query_paths, progress=progress, label="query", n_jobs=n_jobs)
    if reference_scores is None:
        ref = describe_paths(descriptor, dataset.reference_paths, progress=progress, label="reference", n_jobs=n_jobs)
        reference_scores = pairwise_scores(descriptor, dataset.reference_paths, ref, dataset.query_paths, qry, n_jobs=n_jobs)
    if not augmented.view_paths:
        return reference_scores, None
    views = describe_paths(descriptor, list(augmented.view_paths), progress=progress, label="views", n_jobs=n_jobs)
    return reference_scores, pairwise_scores(descriptor, list(augmented.view_paths), views, dataset.query_paths, qry,
                                             n_jobs=n_jobs)


def pooled_similarity(augmented: Augmented, descriptor: Descriptor, parts: tuple[np.ndarray, np.ndarray | None],
                      rule: str = "max") -> np.ndarray:
    """:func:`place_similarity` from :func:`pairwise_parts` (one scoring serves every pooling rule)."""
    S, S_views = parts
    if S_views is not None:
        S = pool(S_views, augmented.view_places, S, rule)
    return np.asarray(descriptor.finalize_similarity(S), dtype=np.float64)


def place_similarity(augmented: Augmented, descriptor: Descriptor, rule: str = "max",
                     progress: bool = False, n_jobs: int = 1) -> np.ndarray:
    """``(n_places, n_query)`` similarity of the augmented database (``Augmented(dataset)``: no views).

    Pairwise scores are pooled per place first and the descriptor's whole-matrix
    step (Patch-NetVLAD's per-query z-score) is applied to the pooled matrix, so
    duplicate views leave every score as it was. ``n_jobs``: :func:`pairwise_parts`'.
    """
    d = descriptor.bind(augmented.dataset)
    return pooled_similarity(augmented, d, pairwise_parts(augmented, d, progress, n_jobs), rule)


def top1_correct(S: np.ndarray, dataset: Dataset) -> np.ndarray:
    """Per query with a true match: is its answer a true match (the paper's recall@1: hard ground truth only)?"""
    return metrics.hits_at_k(S, dataset.gt_hard, 1)


def top1(S: np.ndarray, dataset: Dataset) -> np.ndarray:
    """Per query, the place recall@1 takes as its answer."""
    return metrics.best_match(S, dataset.gt_hard)


