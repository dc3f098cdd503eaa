"""nvslib's heavy work on a ``dask.distributed`` cluster.

``NVSLIB_SCHEDULER`` (or ``python -m nvslib.book --scheduler ADDRESS``) names a running scheduler; then the grid's
cells (:func:`nvslib.experiment.run_grid`) and the extra views of a place (:func:`nvslib.augment.augment`) run as
its tasks, while the chapters stay on the machine that builds the book. Every task runs under the cache folder
of the process that submitted it, and its seeds and cache keys do not depend on where it ran, so a table is the
same bit for bit whichever worker computed which cell. Workers need nvslib at the client's version and the data
and cache folders at the same paths (a shared file system): :func:`check_workers` says which worker lacks what
before any work. A worker that dies loses only its running tasks, which the scheduler reruns elsewhere.
"""

from __future__ import annotations

import logging
import os
import uuid

from .errors import ConfigError, NvslibError
from .progress import tqdm

SCHEDULER_ENV = "NVSLIB_SCHEDULER"
CLUSTER_ENV = "NVSLIB_CLUSTER"  # set by the book build: the checked cluster's facts (JSON), for each chapter's provenance
log = logging.getLogger(__name__)
_connected: dict = {}  # address -> the client connect() made


def scheduler_address() -> str | None:
    """The scheduler the chapters send their heavy work to (``$NVSLIB_SCHEDULER``), or ``None`` (run locally)."""
    return os.environ.get(SCHEDULER_ENV) or None


def connect(address: str):
    """A client of the scheduler at ``address``, once per process (it becomes the default client)."""
    if address in _connected:
        return _connected[address]
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("a dask scheduler needs dask.distributed: pip install 'nvslib[dask]'") from None
    try:
        client = _connected[address] = Client(address, timeout="20s")
        return client
    except (OSError, TimeoutError) as exc:
        raise NvslibError(f"cannot reach the dask scheduler at {address} ({type(exc).__name__}: {exc}); start it with "
                          "`dask scheduler` and its workers with `dask worker ADDRESS --nthreads 1`") from None


def disconnect() -> None:
    """Close this process's clients of :func:`connect` (before it forks the chapters' processes)."""
    for address in list(_connected):
        _connected.pop(address).close()


def current_client():
    """The client of ``$NVSLIB_SCHEDULER`` when it is set, else the current default client, else ``None``."""
    address = scheduler_address()
    if address:
        return connect(address)
    try:
        from distributed import get_client

        return get_client()
    except (ImportError, ValueError):
        return None


def default_backend() -> str | None:
    """``"dask"`` when ``$NVSLIB_SCHEDULER`` is set: the runners then send their tasks to that cluster."""
    return "dask" if scheduler_address() else None


# ------------------------------------------------------------------ checking the workers


def worker_facts(probe: str, needs: dict) -> dict:
    """What one worker sees (run on every worker by :func:`check_workers`)."""
    from pathlib import Path

    from . import __version__
    from .paths import cache_dir, data_root

    facts = {"version": __version__, "data": str(data_root()), "cache": str(cache_dir()),
             "probe": Path(probe).is_file(), "missing": []}
    if needs.get("weights"):
        from .descriptors.weights import is_present

        facts["missing"] += [f"weights {k}" for k in needs["weights"] if not is_present(k)]
    if needs.get("genwarp"):
        from .synthesis import get

        why = get("genwarp").unavailable_reason()
        if why:
            facts["missing"].append(f"GenWarp ({why.split(';')[0]})")
    try:
        import torch

        facts["gpus"] = torch.cuda.device_count()
    except ImportError:
        facts["gpus"] = 0
    return facts


def check_workers(client, needs: dict | None = None) -> dict:
    """Every worker has nvslib at this version, the data and cache folders at this process's paths (it sees a file
    written here into the cache), and what ``needs`` lists (``weights``: checkpoint keys; ``genwarp``: True).
    Returns ``{"workers": n, "threads": n, "gpus": n}``; raises one :class:`NvslibError` naming the worker and what
    it lacks."""
    from . import __version__
    from .paths import cache_dir, data_root

    cache = cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    probe = cache / f".cluster-probe-{uuid.uuid4().hex}"
    probe.write_text("nvslib")
    try:
        facts = client.run(worker_facts, str(probe), needs or {})
    finally:
        probe.unlink(missing_ok=True)
    info = client.scheduler_info()["workers"]
    names = {address: f"{w.get('name', address)} ({address})" if str(w.get("name")) != address else address
             for address, w in info.items()}
    if not facts:
        raise NvslibError(f"the dask scheduler at {client.scheduler.address} has no worker; start one with "
                          f"`dask worker {client.scheduler.address} --nthreads 1`")
    for address, f in sorted(facts.items()):
        worker = names.get(address, address)
        if f["version"] != __version__:
            raise NvslibError(f"worker {worker} has nvslib {f['version']}, this machine {__version__}: install the same version there")
        if f["cache"] != str(cache):
            raise NvslibError(f"worker {worker} uses the cache folder {f['cache']}, this machine {cache}: start it with "
                              f"NVSLIB_CACHE={cache} on a file system both see")
        if not f["probe"]:
            raise NvslibError(f"worker {worker} does not see this machine's cache folder {cache} (a file written here is "
                              "not there): put the cache on a file system both see")
        if f["data"] != str(data_root()):
            raise NvslibError(f"worker {worker} reads datasets from {f['data']}, this machine from {data_root()}: start it "
                              f"with NVSLIB_DATA={data_root()} on a file system both see")
        if f["missing"]:
            raise NvslibError(f"worker {worker} lacks {', '.join(f['missing'])}")
    return {"workers": len(info), "threads": sum(w["nthreads"] for w in info.values()),
            "gpus": sum(f.get("gpus", 0) for f in facts.values())}


# ------------------------------------------------------------------ running tasks


def _scheduler_time(dask_scheduler=None) -> float:
    """The scheduler's clock (run on the scheduler): its events are stamped with it."""
    from distributed.metrics import time

    return time()


def _losses(keys, since: float, dask_scheduler=None) -> tuple[list[str], int]:
    """The workers the scheduler lost (removed unexpectedly) since ``since`` on its clock, and how many of ``keys``
    it started more than once (a worker died while running one, or holding its result): read from its event and
    transition logs (run on the scheduler)."""
    lost = sorted({msg["worker"] for stamp, msg in dask_scheduler.get_events("all") if stamp >= since
                   and isinstance(msg, dict) and msg.get("action") == "remove-worker" and not msg.get("expected")})
    started = {}
    for key, _, finish, *_ in dask_scheduler.story(*keys):
        if finish == "processing":
            started[key] = started.get(key, 0) + 1
    return lost, sum(1 for n in started.values() if n > 1)


def scheduler_time(client) -> float:
    """The scheduler's clock now: taken before tasks are submitted, it is where :func:`gather` starts looking for
    lost workers (a snapshot of the workers taken after the tasks started could miss one killed in between)."""
    return client.run_on_scheduler(_scheduler_time)


def gather(client, futures, since: float, desc: str, progress: bool):
    """The futures' results in order, with a line when a worker was lost after ``since`` (the scheduler's clock,
    :func:`scheduler_time`) and its tasks were rerun; a lost scheduler is one error saying that what finished is in the
    cache."""
    from distributed import as_completed

    done = {}
    try:
        for future in tqdm(as_completed(futures), total=len(futures), desc=desc, unit="task", disable=not progress):
            done[future.key] = future.result()
    except KeyboardInterrupt:  # Ctrl-C, or the build stopped (it interrupts its kernels): the cluster's tasks go too
        pending = [f for f in futures if f.key not in done]
        client.cancel(pending)
        log.warning(f"stopped: {len(pending)} {desc} tasks cancelled on the dask scheduler {client.scheduler.address} "
                    f"({len(done)} had finished; they are in the cache)")
        raise
    except OSError as exc:  # the comm to the scheduler closed
        raise NvslibError(f"the dask scheduler at {client.scheduler.address} was lost ({type(exc).__name__}); what finished "
                          "is in the cache: start it again and rerun to resume") from None
    lost, reruns = client.run_on_scheduler(_losses, [f.key for f in futures], since)
    if lost:
        log.warning(f"worker(s) {', '.join(lost)} lost during {desc}; the scheduler reran {reruns} of their "
                    "tasks elsewhere")
    return [done[f.key] for f in futures]


def _value(value):
    return value


def shared(client, values: list) -> list:
    """Futures of ``values`` that every task can depend on and that survive a lost worker: each is a task returning
    its value (the value travels in the task, so the scheduler can run it again), not scattered data, which the
    scheduler cannot recover once its last copy is gone (and whose extra copies dask's active memory manager
    drops)."""
    return [client.submit(_value, value, pure=False) for value in values]


def run_cells(task, cells, by_name, configured, synthesizers, spec, fingerprints, bases, cache_root, progress):
    """The grid's cells as tasks (``task(cache_root, cell, ...)``, :func:`nvslib.experiment.run_grid`'s cell runner):
    datasets, descriptors, the synthesizers and the base matrices are sent once each, as tasks of their own
    (:func:`shared`), so that a lost worker's copy is made again."""
    client = current_client()
    if client is None:
        raise ConfigError("backend='dask' runs on the current dask client: create one first, e.g. "
                          "distributed.Client(LocalCluster()) or Client('scheduler-address:8786'), or set NVSLIB_SCHEDULER")
    since = scheduler_time(client)
    names = sorted(by_name)
    dataset_futures = dict(zip(names, shared(client, [by_name[n] for n in names])))
    pairs = sorted(configured)
    descriptor_futures = dict(zip(pairs, shared(client, [configured[p] for p in pairs])))
    base_pairs = sorted(bases)
    base_futures = dict(zip(base_pairs, shared(client, [bases[p] for p in base_pairs])))
    synth_futures = dict(zip(names, shared(client, [synthesizers[n] for n in names])))
    futures = [client.submit(task, cache_root, c, dataset_futures[c.dataset], descriptor_futures[c.dataset, c.descriptor],
                             synth_futures[c.dataset], spec, fingerprints[c.dataset], False,
                             base_futures.get((c.dataset, c.descriptor)), pure=False)
               for c in cells]
    return gather(client, futures, since, "grid", progress)


def map_in_cache(function, items, cache_root: str, desc: str, progress: bool):
    """``function(*item)`` for every item as tasks of the current client, each under ``cache_root``."""
    client = current_client()
    since = scheduler_time(client)
    futures = [client.submit(_in_cache, cache_root, function, *item, pure=False) for item in items]
    return gather(client, futures, since, desc, progress)


def _in_cache(cache_root, function, *args):
    from .paths import using_cache

    with using_cache(cache_root):
        return function(*args)
