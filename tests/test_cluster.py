"""The book through a real dask cluster: a scheduler and two workers started as their own processes (``dask
scheduler`` / ``dask worker`` command lines) on loopback, the chapters' tables equal to a local build's, a worker
killed mid-build, a worker that does not share the cache folder."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import REPO

pytest.importorskip("distributed")
pytest.importorskip("papermill")

DASK = Path(sys.executable).parent / "dask"
# the quick profile's grid and extra-views chapters, cut further (one seed, one cell, 24 places) to keep the suite lean
CUT = {"grid": {"datasets": ["corridor"], "ks": [10], "levels": ["large"], "seeds": [0]},
       "extra_views": {"places": 24, "per_place": 1, "seeds": [0], "query_offsets": [0.0, 1.0], "learned_depth": [],
                       "datasets": ["corridor"], "n_jobs": 1}}


def book_root(folder: Path) -> Path:
    """A book folder of its own (the chapters' sources and their list, cut), so that a build writes its results there."""
    import yaml

    (folder / "book").mkdir(parents=True)
    shutil.copytree(REPO / "notebooks", folder / "notebooks")
    spec = yaml.safe_load((REPO / "book" / "chapters.yml").read_text())
    chapters = [c | {"parameters": c["parameters"] | CUT[c["name"]]} for c in spec["chapters"] if c["name"] in CUT]
    (folder / "book" / "chapters.yml").write_text(yaml.safe_dump({"chapters": chapters}))
    return folder


def fresh_cache(folder: Path, rendered_town: Path) -> Path:
    """An empty cache but for the session's rendered town (as the registered dataset, rendered once)."""
    cache = folder / "cache"
    (cache / "datasets").mkdir(parents=True)
    (cache / "datasets" / rendered_town.name).symlink_to(rendered_town, target_is_directory=True)
    return cache


def environment(cache: Path, data: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NVSLIB_SCHEDULER", "NVSLIB_CLUSTER")}
    return env | {"NVSLIB_CACHE": str(cache), "NVSLIB_DATA": str(data), "NVSLIB_OFFLINE": "1", "HF_HUB_OFFLINE": "1",
                  "OMP_NUM_THREADS": "1"}


def build(root: Path, env: dict, *extra: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "nvslib.book", "--root", str(root), "--profile", "quick", "--no-html", "--jobs", "2",
               *extra]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=1500)


def tables(root: Path) -> dict:
    """Every HTML table of the executed chapters, in page order (the provenance box, which names the cluster, is not
    a table)."""
    out = {}
    for name in sorted((root / "book" / "results").glob("*.ipynb")):
        nb = json.loads(name.read_text())
        out[name.stem] = ["".join(o["data"]["text/html"]) for c in nb["cells"] for o in c.get("outputs", [])
                          if "<table" in "".join(o.get("data", {}).get("text/html", ""))]
    return out


class Cluster:
    """A scheduler and workers, each its own process, on 127.0.0.1."""

    def __init__(self, folder: Path, env: dict):
        self.folder, self.env, self.workers = folder, env, {}
        self.file = folder / "scheduler.json"
        self.scheduler = subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                           "--scheduler-file", str(self.file)], env=env, stdout=subprocess.DEVNULL,
                                          stderr=open(folder / "scheduler.log", "w"))
        deadline = time.time() + 60
        while not self.file.is_file() and time.time() < deadline:
            time.sleep(0.2)
        self.address = json.loads(self.file.read_text())["address"]

    def start_worker(self, name: str, **env) -> None:
        self.workers[name] = subprocess.Popen(
            [str(DASK), "worker", self.address, "--name", name, "--nthreads", "1", "--no-nanny", "--no-dashboard"],
            env=self.env | env, stdout=subprocess.DEVNULL, stderr=open(self.folder / f"{name}.log", "w"))

    def wait_for(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            client.wait_for_workers(n, timeout=120)

    def close(self) -> None:
        for process in [*self.workers.values(), self.scheduler]:
            process.kill()
            process.wait()


@pytest.fixture(scope="module")
def local_build(tmp_path_factory, rendered_town):
    """The two chapters built on this machine alone, from a cold cache."""
    folder = tmp_path_factory.mktemp("local")
    root = book_root(folder / "book-root")
    result = build(root, environment(fresh_cache(folder, rendered_town), folder / "data"))
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return root, tables(root)


@pytest.fixture
def cluster(tmp_path, rendered_town):
    """A scheduler on loopback (its workers started by the test), the client's and workers' environment sharing
    a cold cache."""
    env = environment(fresh_cache(tmp_path, rendered_town), tmp_path / "data")
    running = Cluster(tmp_path, env)
    yield running
    running.close()


def kill_while_running_a_task(cluster: Cluster, name: str, done: threading.Event) -> None:
    """SIGKILL worker ``name`` while it runs a chapter task (a grid cell or a view) that it has not finished: mid-build,
    so the scheduler must run that task again elsewhere before the chapter can go on. The worker is frozen first
    (SIGSTOP) and the task checked again half a second later, so that it cannot finish between the check and the
    kill; a worker found done by then is let go on (SIGCONT) and watched again."""
    from distributed import Client

    def running_on(dask_scheduler=None, worker_name=None):
        return any(ts.processing_on is not None and ts.processing_on.name == worker_name
                   and str(ts.key).startswith(("_run_cell_in-", "_in_cache-")) for ts in dask_scheduler.tasks.values())

    worker = cluster.workers[name]
    with Client(cluster.address, timeout="30s") as client:
        while not done.is_set():
            if client.run_on_scheduler(running_on, worker_name=name):
                worker.send_signal(signal.SIGSTOP)
                time.sleep(0.5)  # what it sent before it stopped reaches the scheduler
                if client.run_on_scheduler(running_on, worker_name=name):
                    worker.send_signal(signal.SIGKILL)
                    return
                worker.send_signal(signal.SIGCONT)
            time.sleep(0.1)


def test_the_book_through_a_dask_cluster_has_the_local_tables_and_names_the_cluster(local_build, cluster, tmp_path):
    cluster.start_worker("w1")
    cluster.start_worker("w2")
    cluster.wait_for(2)
    root = book_root(tmp_path / "book-root")
    result = build(root, cluster.env, "--scheduler", cluster.address)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert f"[cluster] scheduler {cluster.address}: 2 workers, 2 threads, 0 GPUs" in result.stdout
    assert "[plan] on the cluster" in result.stdout
    assert tables(root) == local_build[1] and all(local_build[1].values())
    page = (root / "book" / "results" / "04_grid.ipynb").read_text()
    assert f"dask scheduler <code>{cluster.address}</code> (2 workers, 2 threads, 0 GPUs)" in page


def test_a_worker_killed_mid_build_changes_no_number(local_build, cluster, tmp_path):
    cluster.start_worker("w1")
    cluster.start_worker("w2")
    cluster.wait_for(2)
    root = book_root(tmp_path / "book-root")
    done = threading.Event()
    killer = threading.Thread(target=kill_while_running_a_task, args=(cluster, "w1", done), daemon=True)
    killer.start()
    result = build(root, cluster.env, "--scheduler", cluster.address)
    done.set()
    killer.join(timeout=30)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert cluster.workers["w1"].poll() == -signal.SIGKILL  # it was killed, mid-build
    assert tables(root) == local_build[1]
    logs = "".join(p.read_text() for p in (root / "_build" / "logs").glob("*.log"))
    assert re.search(r"lost during .*; the scheduler reran [1-9]", logs), logs[-3000:]  # the task it was running, at least


def test_a_worker_without_the_shared_cache_stops_the_build_before_any_work(cluster, tmp_path):
    cluster.start_worker("elsewhere", NVSLIB_CACHE=str(tmp_path / "another-cache"))
    cluster.wait_for(1)
    root = book_root(tmp_path / "book-root")
    result = build(root, cluster.env, "--scheduler", cluster.address)
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith("[book] error")]
    assert len(errors) == 1 and "elsewhere" in errors[0] and str(tmp_path / "cache") in errors[0], result.stderr
    assert not (root / "book" / "results").exists() or not list((root / "book" / "results").glob("*.ipynb"))
