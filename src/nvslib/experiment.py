"""Run the protocol: similarity matrices, evaluation, injection, grids."""

from __future__ import annotations

import hashlib
import time
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from joblib import Parallel, delayed, parallel_config

from . import metrics
from .blocks import LARGE_PAIRS, finalizes_whole_matrix, streamed_similarity, summary_in_blocks, summary_streamed
from .cache import ArrayCache, Recent, file_hash, stable_hash
from .datasets import Dataset
from .datasets.groundtruth import digest
from .descriptors.base import Descriptor
from .errors import ConfigError
from .features import describe_paths
from .injection import TARGETS, _check_level, inject, injection_plan, level_label, view_seed  # noqa: F401 (the API)
from .paths import cache_dir
from .progress import tqdm
from .scoring import score_rows
from .synthesis import Synthesizer, Viewpoint

METRIC_KEYS = metrics.METRICS  # the metrics of every row


def pairwise_scores(descriptor: Descriptor, reference_paths, reference_features, query_paths, query_features,
                    use_cache: bool = True, n_jobs: int = 1) -> np.ndarray:
    """``descriptor.pairwise_similarity`` of two feature sets (float64) by the one scoring path
    (:func:`nvslib.scoring.score_rows`: a pair's score is the same bits wherever it is scored), cached by the
    descriptor's configuration and the images' contents: a block scored once (the base matrix, the new columns of
    one injection, the views of a place) is read back by every chapter and grid cell that needs it."""
    key = stable_hash({"descriptor": descriptor.config_hash, "reference": [file_hash(p) for p in reference_paths],
                       "query": [file_hash(p) for p in query_paths], "scoring": "rows"})
    store = ArrayCache("scores")
    S = store.get(key) if use_cache else None
    if S is None:
        S = score_rows(descriptor, np.asarray(reference_features), np.asarray(query_features), n_jobs)
        if use_cache:
            store.put(key, S)
    return S


_recent_bases = Recent(4)  # a grid's cells read the same base (HOG: 143 KB an image)


def base_similarity(dataset: Dataset, descriptor: Descriptor, use_cache: bool = True,
                    progress: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(S_pairwise, reference_features, query_features)`` of a descriptor bound to ``dataset``
    (:meth:`~nvslib.registry.Configurable.bind`, checked); :func:`similarity_matrix` finalises S. With the cache,
    the last few bases are also kept in this process (:class:`~nvslib.cache.Recent`), keyed as the caches are."""
    descriptor.check_bound(dataset, "base_similarity")

    def compute():
        ref = describe_paths(descriptor, dataset.reference_paths, use_cache=use_cache, progress=progress, label="reference")
        qry = describe_paths(descriptor, dataset.query_paths, use_cache=use_cache, progress=progress, label="query")
        return pairwise_scores(descriptor, dataset.reference_paths, ref, dataset.query_paths, qry, use_cache), ref, qry

    keys = tuple(tuple(map(file_hash, paths)) for paths in (dataset.reference_paths, dataset.query_paths)) if use_cache else ()
    return _recent_bases.get((str(cache_dir()), descriptor.config_hash, keys), compute) if use_cache else compute()


def similarity_matrix(dataset: Dataset, descriptor: Descriptor, use_cache: bool = True, progress: bool = True) -> np.ndarray:
    """``S`` of shape ``(n_reference, n_query)`` for ``dataset`` under ``descriptor`` (bound to it here). An injected
    dataset is scored as the grid scores it: its base matrix and the new rows or columns."""
    descriptor = descriptor.bind(dataset)
    if dataset.injected_target:
        S_base, ref, qry = base_similarity(dataset.base(), descriptor, use_cache=use_cache, progress=progress)
        raw = _extend_similarity(S_base, (ref, qry), dataset, descriptor, progress, use_cache)
    else:
        raw = base_similarity(dataset, descriptor, use_cache=use_cache, progress=progress)[0]
    return np.asarray(descriptor.finalize_similarity(raw), dtype=np.float64)


def scores(S: np.ndarray, dataset: Dataset) -> dict[str, float]:
    """The metrics of :data:`METRIC_KEYS` for a similarity matrix (recall@K by the paper's rule,
    :data:`nvslib.metrics.RECALL_RULES`)."""
    if S.size > LARGE_PAIRS:  # benchmark scale: the same values without a copy or a full sort of S
        return summary_in_blocks(S, dataset.gt_hard, dataset.gt_soft)
    return metrics.summary(S, dataset.gt_hard, dataset.gt_soft)


def streams(dataset: Dataset, descriptor: Descriptor) -> bool:
    """True when ``dataset`` is of benchmark scale, more than :data:`~nvslib.blocks.LARGE_PAIRS` pairs, and
    ``descriptor`` scores pairs on their own (no whole-matrix rescaling): its evaluation and, for a grid's base
    dataset, every grid row are then scored and counted block by block (:func:`nvslib.blocks.summary_streamed`, the
    same values), the matrix never held."""
    return dataset.n_reference * dataset.n_query > LARGE_PAIRS and not finalizes_whole_matrix(descriptor)


def evaluate(dataset: Dataset, descriptor: Descriptor, use_cache: bool = True, progress: bool = True,
             backend: str | None = None) -> dict[str, Any]:
    """Describe, match and score one dataset.

    A dataset of more than :data:`nvslib.blocks.LARGE_PAIRS` (reference, query) pairs is scored with the references'
    features streamed a block at a time and evaluated over blocks (:mod:`nvslib.blocks`: the same values); with
    ``backend="dask"`` (or ``$NVSLIB_SCHEDULER`` set) its blocks are tasks of the cluster, each reading its features
    from the shared cache; the matrix is never held (but for a descriptor that rescales the whole matrix,
    PatchNetVLAD, or without the cache: then it is held here, its features still streamed).

    Returns
    -------
    dict
        ``dataset``, ``descriptor``, ``n_reference``, ``n_query``, the metrics of
        :data:`METRIC_KEYS` and ``seconds`` (wall time, descriptors included).
    """
    start = time.perf_counter()
    large = dataset.n_reference * dataset.n_query > LARGE_PAIRS  # an injected dataset too: its blocks are its pairs
    from .cluster import default_backend

    if use_cache and streams(dataset, descriptor):
        # benchmark scale: block by block, the matrix never held (on the cluster's workers with backend "dask")
        values = summary_streamed(dataset, descriptor.bind(dataset), on_cluster=(backend or default_backend()) == "dask",
                                  progress=progress)
        return {"dataset": dataset.name, "descriptor": descriptor.name, "n_reference": dataset.n_reference,
                "n_query": dataset.n_query, **values, "seconds": time.perf_counter() - start}
    if large:  # a whole-matrix rescaling (PatchNetVLAD), or no cache: the features streamed, the matrix held here
        bound = descriptor.bind(dataset)
        S = np.asarray(bound.finalize_similarity(streamed_similarity(bound, dataset.reference_paths, dataset.query_paths,
                                                                     use_cache=use_cache, progress=progress)), dtype=np.float64)
    else:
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


# ------------------------------------------------------------------ the grid


def _extend_similarity(S_base, base_features, injected: Dataset, descriptor: Descriptor, progress: bool,
                       use_cache: bool = True) -> np.ndarray:
    """Pairwise S of an injected dataset: the base matrix plus only the new rows or columns (scored as one block,
    cached: :func:`pairwise_scores`)."""
    descriptor.check_bound(injected, "the grid")
    ref_features, qry_features = base_features
    n = len(injected.injected_sources)
    if n == 0:
        return S_base
    base = injected.base()
    if injected.injected_target == "query":
        paths = injected.query_paths[-n:]
        new = describe_paths(descriptor, paths, use_cache=use_cache, progress=progress, label="injected")
        block = pairwise_scores(descriptor, base.reference_paths, ref_features, paths, new, use_cache)
        return np.concatenate([S_base, block], axis=1)
    paths = injected.reference_paths[-n:]
    new = describe_paths(descriptor, paths, use_cache=use_cache, progress=progress, label="injected")
    block = pairwise_scores(descriptor, paths, new, base.query_paths, qry_features, use_cache)
    return np.concatenate([S_base, block], axis=0)


def dataset_fingerprint(dataset: Dataset) -> str:
    """Hash of every image's content and of the ground truth."""
    files = [file_hash(p) for p in [*dataset.reference_paths, *dataset.query_paths]]
    gt = hashlib.sha256(digest(dataset.gt_hard) + digest(dataset.gt_soft)).hexdigest()  # dense: its packed bits
    return stable_hash({"name": dataset.name, "files": files, "gt": gt})


@dataclass(frozen=True)
class Cell:
    """One group of grid configurations that share their synthesised views."""

    dataset: str
    descriptor: str
    target: str
    level: str | Viewpoint
    seed: int


@dataclass(frozen=True)
class GridSpec:
    """What a grid varies, checked once: the sets that get views (``targets``), how many views (``ks``),
    how far they move (``levels``: level names or fixed :class:`~nvslib.synthesis.Viewpoint` objects), which
    draws (``seeds``) and the viewpoint sampling ``preset``. A frozen, hashable value: :func:`run_grid`
    takes it (or its fields as keywords), every cached row's key holds its fields
    (:meth:`row_key`, with the metric rules' version), and the grid chapters
    of ``book/chapters.yml`` (grid, uncertainty, controls) give its fields by name, checked under
    every profile by the tests.
    ``ks`` is kept largest first (the largest draw renders every view; smaller ones reuse them)."""

    targets: tuple[str, ...] = ("query",)
    ks: tuple[int, ...] = (10, 50, 100)
    levels: tuple[str | Viewpoint, ...] = ("medium", "large")
    seeds: tuple[int, ...] = (0,)
    preset: str = "paper"

    def __post_init__(self):
        from .synthesis import PRESETS

        targets, levels = self.targets, self.levels
        if isinstance(targets, str) or not targets:
            raise ConfigError(f"targets must be a list of 'query' and/or 'reference', got {targets!r}")
        for t in targets:
            if t not in TARGETS:
                raise ConfigError(f"target must be 'query' or 'reference', got {t!r}")
        if isinstance(levels, (str, Viewpoint)) or not levels:
            raise ConfigError(f"levels must be a list of level names or Viewpoints, got {levels!r}")
        for level in levels:
            _check_level(level)
        if self.preset not in PRESETS:
            raise ConfigError(f"unknown preset {self.preset!r}; choose one of {', '.join(PRESETS)}")
        object.__setattr__(self, "targets", tuple(targets))
        object.__setattr__(self, "levels", tuple(levels))
        object.__setattr__(self, "ks", tuple(sorted(set(_as_int_list("ks", self.ks)), reverse=True)))
        object.__setattr__(self, "seeds", tuple(_as_int_list("seeds", self.seeds)))

    def check_sizes(self, datasets: Sequence[Dataset]) -> None:
        """Every ``k`` fits every target set of ``datasets``."""
        for ds in datasets:
            for t in self.targets:
                if max(self.ks) > len(ds.paths(t)):
                    raise ConfigError(f"cannot inject k={max(self.ks)} views into the {t} set of {ds.name}: it has "
                                      f"{len(ds.paths(t))} images (choose ks <= {len(ds.paths(t))})")

    def cells(self, datasets: Sequence[Dataset], descriptors: Sequence[Descriptor]) -> list[Cell]:
        """One :class:`Cell` per (dataset, descriptor, target, level, seed), in the table's order."""
        return [Cell(ds.name, d.name, t, lv, s) for ds in datasets for d in descriptors
                for t in self.targets for lv in self.levels for s in self.seeds]

    def row_key(self, cell: Cell, k: int, fingerprint: str, descriptor: Descriptor, synthesizer: Synthesizer) -> str:
        """The cache key of one finished row (``synthesizer`` bound to the cell's dataset)."""
        return stable_hash({"data": fingerprint, "descriptor": descriptor.config_hash, "synth": synthesizer.config_hash,
                            "synth_name": synthesizer.name, "target": cell.target, "k": k,
                            "level": level_label(cell.level), "seed": cell.seed, "preset": self.preset,
                            "metrics": metrics.RULES_VERSION, "fields": METRIC_KEYS})


def _run_cell(cell: Cell, dataset: Dataset, descriptor: Descriptor, synthesizer: Synthesizer, spec: GridSpec,
              fingerprint: str, progress: bool, base: tuple | None = None) -> list[dict[str, Any]]:
    """One cell's rows; ``descriptor`` and ``synthesizer`` come bound to ``dataset`` (:func:`run_grid` binds them)."""
    synthesizer.check_bound(dataset, "a grid cell")
    results = ArrayCache("grid")  # one small array per configuration row
    rows, todo = [], []
    preset = spec.preset
    for k in spec.ks:
        key = spec.row_key(cell, k, fingerprint, descriptor, synthesizer)
        cached = results.get(key)
        if cached is None:
            todo.append((k, key))
        else:
            rows.append((k, cached))
    streamed = streams(dataset, descriptor)
    if todo:
        S_base, ref, qry = (None,) * 3 if streamed else base or base_similarity(dataset, descriptor, progress=False)
        for k, key in todo:  # largest k first renders every view once, smaller k reuse them
            start = time.perf_counter()
            injected = inject(dataset, cell.target, k, cell.level, cell.seed, synthesizer, preset, progress=progress)
            if streamed:  # benchmark scale: the injected dataset's blocks scored and counted, no matrix held
                values = summary_streamed(injected, descriptor, progress=False)
            else:
                S = _extend_similarity(S_base, (ref, qry), injected, descriptor, progress)
                values = scores(descriptor.finalize_similarity(S), injected)
            row = metrics.metric_row(values, time.perf_counter() - start)
            results.put(key, row)
            rows.append((k, row))
    out = []  # run_grid sorts the rows of all cells
    for k, row in rows:
        record = {"dataset": cell.dataset, "descriptor": cell.descriptor, "synthesizer": synthesizer.name,
                  "target": cell.target, "k": k, "level": level_label(cell.level), "seed": cell.seed, "preset": preset}
        out.append({**record, **metrics.read_metric_row(row)})
    return out


def _run_cell_in(cache_root: str, *args) -> list[dict[str, Any]]:
    """:func:`_run_cell` under the grid's cache folder (a task on another process or machine)."""
    from .paths import using_cache

    with using_cache(cache_root):
        return _run_cell(*args)


def _as_int_list(name: str, values, minimum: int = 0) -> list[int]:
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise ConfigError(f"{name} must be a list of integers, got {values!r}")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
            raise ConfigError(f"{name} must be a list of integers >= {minimum}, got {list(values)!r}")
        out.append(int(v))
    if not out:
        raise ConfigError(f"{name} is empty; give at least one value")
    return out


BACKENDS = ("loky", "threading", "multiprocessing", "dask")


def check_grid(datasets, descriptors, synthesizer, spec: GridSpec, n_jobs, backend) -> None:
    """Every option of :func:`run_grid` checked at once, before any image is read (``spec`` checks itself)."""
    if not all(isinstance(d, Dataset) for d in datasets):
        raise ConfigError("datasets must be nvslib Dataset objects (nvslib.datasets.load(name))")
    if not all(isinstance(d, Descriptor) for d in descriptors):
        raise ConfigError("descriptors must be nvslib Descriptor objects (nvslib.descriptors.get(name))")
    if not isinstance(synthesizer, Synthesizer):
        raise ConfigError(f"synthesizer must be an nvslib Synthesizer (nvslib.synthesis.get(name)), got {synthesizer!r}")
    spec.check_sizes(datasets)
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, (int, np.integer)) or n_jobs == 0:
        raise ConfigError(f"n_jobs must be a non-zero integer (-1: all cores), got {n_jobs!r}")
    if backend is not None and backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {', '.join(BACKENDS)} or None, got {backend!r}")


def run_grid(datasets: Sequence[Dataset], descriptors: Sequence[Descriptor], synthesizer: Synthesizer,
             spec: GridSpec | None = None, *, n_jobs: int = 1, backend: str | None = None, progress: bool = True,
             **fields) -> pd.DataFrame:
    """Evaluate every (dataset, descriptor, target, k, level, seed) configuration of ``spec`` (a
    :class:`GridSpec`, or its fields as keywords: ``targets``, ``ks``, ``levels``, ``seeds``, ``preset``).

    Views and descriptors are cached on disk, so each view is synthesised once
    and each image described once per descriptor; an injected dataset only adds
    the new rows or columns to the base similarity matrix (a dataset of benchmark
    scale, :func:`streams`, is scored and counted block by block instead, its
    base and every row, the matrix never held). Every finished
    configuration is cached, so a grid killed half-way resumes where it stopped
    and gives the same table as an uninterrupted run. Every option is checked
    before any work starts.

    Parameters
    ----------
    spec, fields
        The grid: a :class:`GridSpec`, or its fields as keywords (not both).
    n_jobs, backend
        Cells run in parallel: ``backend`` ``None``/``"loky"`` (processes),
        ``"threading"`` or ``"multiprocessing"`` through :class:`joblib.Parallel`
        with ``n_jobs`` workers, or ``"dask"``: the cells become tasks of the
        current ``dask.distributed`` client (a ``LocalCluster`` or a cluster of
        machines; ``n_jobs`` is then ignored), with the datasets, descriptors and
        synthesizer scattered once to every worker. Workers on other machines need
        the image files and the cache folder at the same paths: a shared file
        system (the tasks use this process's cache folder, see :mod:`nvslib.paths`).

    Returns
    -------
    pandas.DataFrame
        One row per configuration with the metrics of :data:`METRIC_KEYS`, the
        base-case values (``base_auc``, ...), ``delta_auc`` and ``seconds``.
    """
    spec = grid_spec(spec, fields)
    from .cluster import default_backend

    backend = backend or default_backend()  # $NVSLIB_SCHEDULER: the cells run on that cluster
    check_grid(datasets, descriptors, synthesizer, spec, n_jobs, backend)
    base_rows, bases = [], {}
    fingerprints = {ds.name: dataset_fingerprint(ds) for ds in datasets}
    results_cache = ArrayCache("grid")
    configured = {(ds.name, d.name): d.bind(ds) for ds in datasets for d in descriptors}  # e.g. a learned vocabulary
    synthesizers = {ds.name: synthesizer.bind(ds) for ds in datasets}  # the dataset's depth prior and frame
    for ds in datasets:
        for d in (configured[ds.name, d.name] for d in descriptors):
            key = stable_hash({"data": fingerprints[ds.name], "descriptor": d.config_hash, "base": True,
                               "metrics": metrics.RULES_VERSION, "fields": METRIC_KEYS})
            base = results_cache.get(key)
            if base is None and streams(ds, d):  # benchmark scale: the base in blocks too, its matrix never held
                base = metrics.metric_row(summary_streamed(ds, d, progress=progress))
                results_cache.put(key, base)
            elif base is None:  # a warm grid needs neither the base features nor S
                bases[ds.name, d.name] = base_similarity(ds, d, progress=progress)
                base = metrics.metric_row(scores(d.finalize_similarity(bases[ds.name, d.name][0]), ds))
                results_cache.put(key, base)
            base_rows.append({"dataset": ds.name, "descriptor": d.name,
                              **{f"base_{m}": v for m, v in metrics.read_metric_row(base).items()}})
    by_name = {ds.name: ds for ds in datasets}
    cells = spec.cells(datasets, descriptors)
    cache_root = str(cache_dir())
    if backend == "dask":
        from .cluster import run_cells

        results = run_cells(_run_cell_in, cells, by_name, configured, synthesizers, spec, fingerprints, bases, cache_root, progress)
    else:
        jobs = (delayed(_run_cell_in)(cache_root, c, by_name[c.dataset], configured[c.dataset, c.descriptor], synthesizers[c.dataset], spec,
                                      fingerprints[c.dataset], progress and n_jobs == 1, bases.get((c.dataset, c.descriptor)))
                for c in cells)
        with parallel_config(backend=backend) if backend else nullcontext():
            results = Parallel(n_jobs=n_jobs)(tqdm(jobs, total=len(cells), desc="grid", unit="cell", disable=not progress))
    columns = ["dataset", "descriptor", "synthesizer", "target", "k", "level", "seed", "preset", *METRIC_KEYS, "seconds"]
    table = pd.DataFrame([row for rows in results for row in rows], columns=columns)
    base_columns = ["dataset", "descriptor", *(f"base_{m}" for m in METRIC_KEYS)]
    table = table.merge(pd.DataFrame(base_rows, columns=base_columns), on=["dataset", "descriptor"], how="left")
    table["delta_auc"] = table["auc"] - table["base_auc"]
    return table.sort_values(["dataset", "descriptor", "target", "level", "seed", "k"], kind="stable").reset_index(drop=True)


def grid_spec(spec: GridSpec | None, fields: dict) -> GridSpec:
    """A :class:`GridSpec`: ``spec``, or one made of its ``fields`` (not both): how :func:`run_grid` and
    :func:`nvslib.grid_work.grid_work` read their arguments."""
    if spec is None:
        unknown = set(fields) - set(GridSpec.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"run_grid got unknown options {sorted(unknown)}; a grid has "
                              f"{', '.join(GridSpec.__dataclass_fields__)}, n_jobs, backend and progress")
        return GridSpec(**fields)
    if fields:
        raise ConfigError(f"give run_grid either a GridSpec or its fields ({sorted(fields)}), not both")
    return spec
