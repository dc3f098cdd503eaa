"""The grid on a dask.distributed LocalCluster (2 worker processes) gives the serial table."""

from __future__ import annotations

import pytest

from nvslib import datasets, descriptors, experiment, synthesis
from nvslib.errors import ConfigError

distributed = pytest.importorskip("distributed")


def test_dask_grid_equals_the_serial_grid(fixture_root, tmp_path, monkeypatch):
    from nvslib.paths import using_cache

    ds = datasets.load("gardenspoint", root=fixture_root)
    other = datasets.load("essex3in1", root=fixture_root)
    kw = dict(targets=["query", "reference"], ks=[3, 6], levels=["small", "large"], seeds=[0, 1], progress=False)
    descs = [descriptors.get("sad"), descriptors.get("hog")]
    with using_cache(tmp_path / "serial"):
        serial = experiment.run_grid([ds, other], descs, synthesis.get("warp"), **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        assert len(client.scheduler_info()["workers"]) == 2
        with using_cache(tmp_path / "dask"):  # the workers are told this folder, whatever their environment says
            parallel = experiment.run_grid([ds, other], descs, synthesis.get("warp"), backend="dask", **kw)
    columns = [c for c in serial.columns if c != "seconds"]
    assert serial[columns].equals(parallel[columns])
    assert len(serial) == 2 * 2 * 2 * 2 * 2 * 2
    assert any((tmp_path / "dask" / "views").rglob("*.png"))  # written by the workers into the grid's cache


def test_dask_backend_without_a_client_says_how_to_start_one(fixture_root):
    ds = datasets.load("gardenspoint", root=fixture_root)
    with pytest.raises(ConfigError, match="Client\\(LocalCluster\\(\\)\\)"):
        experiment.run_grid([ds], [descriptors.get("sad")], synthesis.get("warp"), ks=[2], backend="dask", progress=False)


@pytest.mark.torch
def test_a_learned_descriptor_gives_the_serial_grid_under_every_backend(fixture_root, tmp_path):
    """A learned descriptor (MegaLoc's layout at reduced width, weights the test makes) travels to joblib's
    process and thread workers and to dask workers, and every backend gives the serial table bit for bit."""
    pytest.importorskip("torch")
    from safetensors.torch import save_file
    from test_modern import tiny_state

    from nvslib.descriptors.weights import WEIGHTS
    from nvslib.paths import using_cache

    weights = tmp_path / WEIGHTS["megaloc"].filename
    save_file({k: v.contiguous() for k, v in tiny_state("megaloc").items()}, str(weights))
    ds = datasets.load("gardenspoint", root=fixture_root)
    kw = dict(targets=["query"], ks=[3], levels=["large"], seeds=[0, 1], progress=False)

    def grid(folder, **options):
        with using_cache(tmp_path / folder):
            table = experiment.run_grid([ds], [descriptors.get("megaloc", weights_file=str(weights))],
                                        synthesis.get("warp"), **kw, **options)
        return table[[c for c in table.columns if c != "seconds"]]

    serial = grid("serial")
    assert len(serial) == 2 and serial.auc.between(0, 1).all()
    for backend in ("loky", "multiprocessing", "threading"):
        assert serial.equals(grid(backend, n_jobs=2, backend=backend)), backend
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster):
        assert serial.equals(grid("dask", backend="dask"))
