"""Benchmark-scale evaluation (:mod:`nvslib.blocks`): the block path gives the dense path's values, on Corridor, the
rendered town and random matrices with ties; the streamed matrix is the cached one bit for bit; a folder's ground
truth from radius neighbours is the dense comparison's."""

from __future__ import annotations

import numpy as np
import pytest

from nvslib import blocks, descriptors, experiment, metrics
from nvslib.datasets.folders import within


def _equal(a: dict, b: dict):
    assert a.keys() == b.keys()
    for key in a:
        assert a[key] == b[key] or (np.isnan(a[key]) and np.isnan(b[key])), (key, a[key], b[key])


@pytest.mark.parametrize("seed", range(6))
def test_the_block_metrics_are_the_dense_ones_on_random_matrices_with_ties(seed):
    rng = np.random.default_rng(seed)
    n_ref, n_query = rng.integers(5, 60, 2)
    S = rng.integers(0, 6, (n_ref, n_query)).astype(float) / 5  # few levels: ties everywhere
    hard = rng.random((n_ref, n_query)) < 0.1
    hard[rng.integers(0, n_ref), :] |= rng.random(n_query) < 0.5
    soft = hard | (rng.random((n_ref, n_query)) < 0.1)
    for rule in metrics.RECALL_RULES:
        for gt_soft in (soft, None):
            dense = metrics.summary(S, hard, gt_soft, recall_rule=rule)
            for rows in (1, 3, 7, int(n_ref)):
                _equal(blocks.summary_in_blocks(S, hard, gt_soft, recall_rule=rule, rows=rows), dense)


def test_the_block_metrics_are_the_dense_ones_on_corridor_and_the_town(corridor, town):
    for ds in (corridor, town):
        for name in ("sad", "hog"):
            S = experiment.similarity_matrix(ds, descriptors.get(name), progress=False)
            dense = metrics.summary(S, ds.gt_hard, ds.gt_soft)
            for rows in (1, 17, 64):
                _equal(blocks.summary_in_blocks(S, ds.gt_hard, ds.gt_soft, rows=rows), dense)


def test_the_streamed_matrix_is_the_cached_one_bit_for_bit_and_evaluate_takes_the_block_path_at_scale(corridor, monkeypatch,
                                                                                                         tmp_path):
    """Corridor counted as large: evaluate scores it block by block without the matrix (the blocks written to the
    cache between the two passes, then removed), or, without the cache, holds the streamed matrix; both give the
    dense path's values."""
    from nvslib.paths import using_cache

    hog = descriptors.get("hog").bind(corridor)
    cached = experiment.base_similarity(corridor, hog, progress=False)[0]
    streamed = blocks.streamed_similarity(hog, corridor.reference_paths, corridor.query_paths, rows=10, progress=False)
    assert np.array_equal(streamed, cached)
    dense = experiment.evaluate(corridor, hog, progress=False)
    monkeypatch.setattr(experiment, "LARGE_PAIRS", 1000)  # Corridor's 12,321 pairs count as large
    monkeypatch.setattr(blocks, "BLOCK_ELEMENTS", 25 * corridor.n_query)
    called = []
    for name in ("summary_streamed", "streamed_similarity"):
        real = getattr(experiment, name)
        monkeypatch.setattr(experiment, name, lambda *a, _real=real, _name=name, **k: called.append(_name) or _real(*a, **k))
    with using_cache(tmp_path):
        large = experiment.evaluate(corridor, hog, progress=False)
        assert not [f for f in (tmp_path / "blocks").rglob("*") if f.is_file()]  # the matrix is not kept
    uncached = experiment.evaluate(corridor, hog, use_cache=False, progress=False)
    assert called == ["summary_streamed", "streamed_similarity"]
    for values in (large, uncached):
        assert {m: values[m] for m in metrics.METRICS} == {m: dense[m] for m in metrics.METRICS}


def test_a_folders_radius_neighbours_are_the_dense_comparison_boundary_included():
    rng = np.random.default_rng(0)
    references = rng.integers(0, 100, (300, 2)) + rng.choice([0.0, 0.25, 0.5], (300, 2))
    queries = rng.integers(0, 100, (200, 2)).astype(float)
    distance = np.sqrt(((references[:, None, :] - queries[None, :, :]) ** 2).sum(axis=2))
    assert np.isclose(distance, 25).sum() > 0  # pairs exactly on the boundary
    assert np.array_equal(within(references, queries, 25.0), distance <= 25.0)
    assert np.array_equal(within(references, queries, 25.0, sparse=True).toarray(), distance <= 25.0)
    assert within(references[:0], queries, 25.0).shape == (0, 200)
    assert within(references[:0], queries, 25.0, sparse=True).shape == (0, 200)


def test_on_a_loopback_cluster_the_blocks_are_tasks_and_the_values_the_local_ones(corridor, monkeypatch, tmp_path):
    """Corridor counted as large: its blocks of references as tasks of two worker processes, each reading its features
    from the shared cache and returning only its range, then its counts and top-K lists; the values are the local
    dense path's."""
    distributed = pytest.importorskip("distributed")
    from nvslib.paths import using_cache

    hog = descriptors.get("hog")
    local = experiment.evaluate(corridor, hog, progress=False)
    monkeypatch.setattr(experiment, "LARGE_PAIRS", 1000)
    monkeypatch.setattr(blocks, "BLOCK_ELEMENTS", 30 * corridor.n_query)  # four blocks of 30 references
    from nvslib import cluster

    tasks, real = [], cluster.map_in_cache

    def counting(function, items, *args):
        tasks.append((function.__name__, len(items)))
        return real(function, items, *args)

    monkeypatch.setattr(cluster, "map_in_cache", counting)
    with using_cache(tmp_path / "cache"), distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                                                   dashboard_address=None) as lc, distributed.Client(lc):
        on_cluster = experiment.evaluate(corridor, hog, progress=False, backend="dask")
    assert tasks == [("_range_task", 4), ("_counts_task", 4)]
    assert {m: on_cluster[m] for m in metrics.METRICS} == {m: local[m] for m in metrics.METRICS}


def test_a_grid_at_benchmark_scale_streams_its_base_and_every_row_and_gives_the_dense_grids_rows(corridor, monkeypatch,
                                                                                                  tmp_path):
    """Corridor counted as large: run_grid scores the base and every injected row block by block (the matrix never
    held: no base_similarity), query and reference injection, and its rows are the dense grid's, value for value."""
    from nvslib import synthesis
    from nvslib.paths import using_cache

    sad, warp = descriptors.get("sad"), synthesis.get("warp")
    grid = dict(targets=["query", "reference"], ks=[5, 10], levels=["medium"], seeds=[0], progress=False)
    dense = experiment.run_grid([corridor], [sad], warp, **grid)
    monkeypatch.setattr(experiment, "LARGE_PAIRS", 1000)
    monkeypatch.setattr(blocks, "BLOCK_ELEMENTS", 30 * corridor.n_query)  # four blocks of 30 references
    called = []
    real = experiment.summary_streamed
    monkeypatch.setattr(experiment, "summary_streamed", lambda *a, **k: called.append(a[0].injected_target) or real(*a, **k))
    monkeypatch.setattr(experiment, "base_similarity", lambda *a, **k: pytest.fail("the matrix was held"))
    with using_cache(tmp_path):
        streamed = experiment.run_grid([corridor], [sad], warp, **grid)
    assert sorted(called, key=str) == [None, "query", "query", "reference", "reference"]
    columns = [*metrics.METRICS, "base_auc", "delta_auc"]
    assert streamed[columns].equals(dense[columns]), (streamed[columns] - dense[columns]).abs().max()


def test_a_benchmark_scale_folder_keeps_sparse_positives_and_gives_the_dense_values(corridor, monkeypatch, tmp_path):
    """Corridor as a VPR-methods-evaluation folder (10 m apart, 25 m: +/-2 places), counted as large: its ground truth
    is sparse positives, the same as the dense one; evaluate and a grid (query and reference injection) give the
    dense folder's values; a small subset and a small injected copy are dense again."""
    import shutil

    from conftest import utm_name

    from nvslib import datasets, synthesis
    from nvslib.datasets import folders, groundtruth
    from nvslib.paths import using_cache

    folder = tmp_path / "corridor-folder"
    for side, paths in (("database", corridor.reference_paths), ("queries", corridor.query_paths)):
        (folder / side).mkdir(parents=True)
        for i, path in enumerate(paths):
            shutil.copyfile(path, folder / side / utm_name(i))
    dense_ds = datasets.load(str(folder))
    hog, warp = descriptors.get("hog"), synthesis.get("warp")
    grid = dict(targets=["query", "reference"], ks=[5], levels=["medium"], seeds=[0], progress=False)
    dense_values = experiment.evaluate(dense_ds, hog, progress=False)
    dense_grid = experiment.run_grid([dense_ds], [hog], warp, **grid)
    for module in (folders, groundtruth, experiment):
        monkeypatch.setattr(module, "LARGE_PAIRS", 1000)
    monkeypatch.setattr(blocks, "BLOCK_ELEMENTS", 30 * corridor.n_query)
    large = datasets.load(str(folder))
    assert groundtruth.is_sparse(large.gt_hard) and groundtruth.is_sparse(large.gt_soft)
    assert np.array_equal(large.gt_hard.toarray(), dense_ds.gt_hard) and np.array_equal(large.gt_soft.toarray(), dense_ds.gt_soft)
    assert experiment.dataset_fingerprint(large) != experiment.dataset_fingerprint(dense_ds)  # its own keys
    values = experiment.evaluate(large, hog, progress=False)
    assert {m: values[m] for m in metrics.METRICS} == {m: dense_values[m] for m in metrics.METRICS}
    with using_cache(tmp_path / "cache"):
        streamed = experiment.run_grid([large], [hog], warp, **grid)
    columns = [*metrics.METRICS, "base_auc", "delta_auc"]
    assert streamed[columns].equals(dense_grid[columns])
    small = large.subset(range(20), range(20))
    assert not groundtruth.is_sparse(small.gt_hard) and np.array_equal(small.gt_hard, dense_ds.gt_hard[:20, :20])
    injected = experiment.inject(large, "query", 5, "medium", 0, warp, progress=False)
    expected = experiment.inject(dense_ds, "query", 5, "medium", 0, warp, progress=False)
    assert groundtruth.is_sparse(injected.gt_hard)
    assert np.array_equal(injected.gt_hard.toarray(), expected.gt_hard) and np.array_equal(injected.base().gt_soft.toarray(), dense_ds.gt_soft)
