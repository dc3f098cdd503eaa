"""Running nvslib's work on a ``dask.distributed`` cluster: the grid's cells as tasks of the current client, with
the datasets, descriptors, synthesizers and base matrices scattered once to every worker."""

from __future__ import annotations

from .errors import ConfigError
from .progress import tqdm


def run_cells(task, cells, by_name, configured, synthesizers, spec, fingerprints, bases, cache_root, progress):
    """The cells as tasks (``task(cache_root, cell, ...)``, :func:`nvslib.experiment.run_grid`'s cell runner) of the
    current ``dask.distributed`` client: datasets, descriptors, the synthesizers and the base matrices are scattered
    once to every worker, not shipped with each task."""
    try:
        from distributed import get_client
    except ImportError:
        raise ConfigError("backend='dask' needs dask.distributed: pip install 'nvslib[dask]'") from None
    try:
        client = get_client()
    except ValueError:
        raise ConfigError("backend='dask' runs on the current dask client: create one first, e.g. "
                          "distributed.Client(LocalCluster()) or Client('scheduler-address:8786')") from None
    names = sorted(by_name)
    dataset_futures = dict(zip(names, client.scatter([by_name[n] for n in names], broadcast=True)))
    pairs = sorted(configured)
    descriptor_futures = dict(zip(pairs, client.scatter([configured[p] for p in pairs], broadcast=True)))
    base_pairs = sorted(bases)
    base_futures = dict(zip(base_pairs, client.scatter([bases[p] for p in base_pairs], broadcast=True))) if bases else {}
    synth_futures = dict(zip(names, client.scatter([synthesizers[n] for n in names], broadcast=True)))
    futures = [client.submit(task, cache_root, c, dataset_futures[c.dataset], descriptor_futures[c.dataset, c.descriptor],
                             synth_futures[c.dataset], spec, fingerprints[c.dataset], False, base_futures.get((c.dataset, c.descriptor)),
                             pure=False)
               for c in cells]
    from distributed import as_completed

    done = {}
    for future in tqdm(as_completed(futures), total=len(futures), desc="grid", unit="cell", disable=not progress):
        done[future.key] = future.result()
    return [done[f.key] for f in futures]
