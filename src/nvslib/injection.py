"""Injection: synthetic views of chosen images appended to a set, each with its source's ground truth (the paper's
protocol). :mod:`nvslib.experiment` runs it (its names are there too: ``experiment.inject``, ...)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .datasets import Dataset
from .datasets.groundtruth import extended
from .errors import ConfigError
from .progress import tqdm
from .synthesis import LEVELS, Synthesizer, Viewpoint, viewpoint_for
from .views import synthesize_cached

TARGETS = ("query", "reference")


def view_seed(seed: int, slot: int) -> int:
    """The seed of injection slot ``slot``: a 32-bit integer drawn from ``(seed, slot)`` alone."""
    return int(np.random.SeedSequence([int(seed), int(slot)]).generate_state(1)[0])


def level_label(level: str | Viewpoint) -> str:
    """``"medium"`` for a level name, ``"az0_el30_r0"`` for one fixed viewpoint."""
    if isinstance(level, Viewpoint):
        return f"az{level.azimuth:g}_el{level.elevation:g}_r{level.radius:g}"
    return level


def _check_level(level: str | Viewpoint) -> None:
    if not isinstance(level, Viewpoint) and level not in LEVELS:
        raise ConfigError(f"unknown level {level!r}; choose one of {', '.join(LEVELS)} or pass a Viewpoint")


def injection_plan(n_images: int, k: int, level: str | Viewpoint, seed: int,
                   preset: str = "paper") -> tuple[np.ndarray, list[Viewpoint]]:
    """Source indices and viewpoints of a ``k``-view injection.

    ``level`` is a level name (viewpoints drawn per :data:`~nvslib.synthesis.PRESETS`)
    or one :class:`~nvslib.synthesis.Viewpoint` used for every view (sweeps).
    Nested by construction: the sources are the first ``k`` of one seeded
    permutation and slot ``i`` draws its viewpoint from its own generator, so
    the plan for ``k=10`` is the first 10 entries of the plan for ``k=50``.
    """
    _check_level(level)
    if not 0 <= k <= n_images:
        raise ConfigError(f"cannot inject k={k} views: the set has {n_images} images (choose 0 <= k <= {n_images})")
    order = np.random.default_rng(seed).permutation(n_images)[:k]
    if isinstance(level, Viewpoint):
        return order, [level] * k
    return order, [viewpoint_for(level, seed, i, preset) for i in range(k)]


def inject(dataset: Dataset, target: str, k: int, level: str, seed: int, synthesizer: Synthesizer,
           preset: str = "paper", progress: bool = True) -> Dataset:
    """Append ``k`` synthetic views of randomly chosen ``target`` images to that set.

    A new query copies its source query's ground-truth column; a new reference
    copies its source reference's row. The originals are unchanged.

    Parameters
    ----------
    dataset
        The dataset to extend.
    target
        ``"query"`` or ``"reference"``.
    k
        Number of views; at most the size of the target set.
    level
        ``"small"``, ``"medium"`` or ``"large"`` (:data:`nvslib.synthesis.LEVELS`),
        or one :class:`~nvslib.synthesis.Viewpoint` for every view.
    seed
        Seeds both the choice of sources and the viewpoints.
    synthesizer
        Any :class:`~nvslib.synthesis.Synthesizer`, bound to this dataset here (its depth prior and frame;
        one already bound is used as it is); views are cached on disk (:mod:`nvslib.views`).
        A stochastic one gets the seed :func:`view_seed` ``(seed, slot)`` for
        the view of slot ``slot``, so a plan always gives the same views.
    preset
        How viewpoints are drawn (:data:`nvslib.synthesis.PRESETS`).
    """
    if target not in TARGETS:
        raise ConfigError(f"target must be 'query' or 'reference', got {target!r}")
    paths = dataset.paths(target)
    sources, viewpoints = injection_plan(len(paths), k, level, seed, preset)
    bound = synthesizer.bind(dataset) if k else synthesizer
    new_paths = [
        bound.real_view(paths, int(s)) or synthesize_cached(bound, paths[s], vp, view_seed(seed, slot))
        for slot, (s, vp) in enumerate(tqdm(list(zip(sources, viewpoints)), desc=f"{synthesizer.name} {dataset.name} {target}",
                                            unit="view", disable=not progress or k == 0))
    ]
    if target == "query":
        ref, qry = dataset.reference_paths, dataset.query_paths + new_paths
        hard, soft = extended(dataset.gt_hard, sources, axis=1), extended(dataset.gt_soft, sources, axis=1)
    else:
        ref, qry = dataset.reference_paths + new_paths, dataset.query_paths
        hard, soft = extended(dataset.gt_hard, sources, axis=0), extended(dataset.gt_soft, sources, axis=0)
    return replace(dataset, reference_paths=ref, query_paths=qry, gt_hard=hard, gt_soft=soft, injected_target=target,
                   injected_sources=tuple(int(s) for s in sources), injected_viewpoints=tuple(viewpoints))
