"""The book through a real dask cluster, started as users start it: a scheduler and workers as their own processes
(the guide's ``dask scheduler`` / ``dask worker ADDRESS --nthreads 1`` command lines, so every worker runs under its
nanny) on loopback. The guide's commands run as written; the chapters' tables equal a local build's; a worker
killed mid-build (its nanny restarts it) and a nanny killed with its worker change no number; a ``LocalCluster`` of
nanny-managed processes (what ``dask_jobqueue`` starts) builds the same tables; a worker that does not share the cache
folder stops the build before any work."""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import REPO
from conftest import executed_tables as tables

pytest.importorskip("distributed")
pytest.importorskip("papermill")

BIN = Path(sys.executable).parent
DASK = BIN / "dask"
# the quick profile's grid and extra-views chapters, cut further (one seed, one cell, 24 places) to keep the suite lean
CUT = {"grid": {"datasets": ["corridor"], "ks": [10], "levels": ["large"], "seeds": [0]},
       "extra_views": {"places": 24, "per_place": 1, "seeds": [0], "query_offsets": [0.0, 1.0], "learned_depth": [],
                       "datasets": ["corridor"], "n_jobs": 1}}
TASK_KEYS = ("_run_cell_in-", "_in_cache-")  # a grid cell, a view: the chapters' tasks


def book_root(folder: Path, pages: bool = False) -> Path:
    """A book folder of its own (the chapters' sources and their list, cut), so that a build writes its results there;
    with ``pages`` also the book's pages and Jupyter Book's files (for a build that makes the HTML)."""
    import yaml

    (folder / "book").mkdir(parents=True)
    shutil.copytree(REPO / "notebooks", folder / "notebooks")
    if pages:
        shutil.copytree(REPO / "book", folder / "book", dirs_exist_ok=True, ignore=shutil.ignore_patterns("results"))
        for name in ("_config.yml", "_toc.yml"):
            shutil.copy(REPO / name, folder / name)
    spec = yaml.safe_load((REPO / "book" / "chapters.yml").read_text())
    chapters = [c | {"parameters": c["parameters"] | CUT[c["name"]]} for c in spec["chapters"] if c["name"] in CUT]
    (folder / "book" / "chapters.yml").write_text(yaml.safe_dump({"chapters": chapters}))
    return folder


def fresh_cache(cache: Path, rendered_town: Path) -> Path:
    """An empty cache but for the session's rendered town (as the registered dataset, rendered once)."""
    (cache / "datasets").mkdir(parents=True)
    (cache / "datasets" / rendered_town.name).symlink_to(rendered_town, target_is_directory=True)
    return cache


def environment(cache: Path, data: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NVSLIB_SCHEDULER", "NVSLIB_CLUSTER", "NVSLIB_BOOK_ROOT")}
    return env | {"NVSLIB_CACHE": str(cache), "NVSLIB_DATA": str(data), "NVSLIB_OFFLINE": "1", "HF_HUB_OFFLINE": "1",
                  "OMP_NUM_THREADS": "1", "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}


def build(root: Path, env: dict, *extra: str) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "nvslib.book", "--root", str(root), "--profile", "quick", "--no-html", "--jobs", "2",
               *extra]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=1500)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def stop_group(process: subprocess.Popen) -> None:
    """End a process started in a session of its own, and everything it started (a nanny's worker among them)."""
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    process.wait()


def client_of(address: str):
    """A client of the scheduler at ``address``, once it listens."""
    from distributed import Client

    deadline = time.time() + 60
    while True:  # the scheduler may still be opening its port
        try:
            return Client(address, timeout="10s")
        except OSError:
            if time.time() > deadline:
                raise
            time.sleep(0.5)


def wait_for_workers(address: str, n: int) -> None:
    with client_of(address) as client:
        client.wait_for_workers(n, timeout=120)


class Cluster:
    """A scheduler on 127.0.0.1 and the workers a test starts, each as users start them, in a session of its own."""

    def __init__(self, folder: Path, env: dict):
        self.folder, self.env, self.workers = folder, env, {}
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler = self.start(["dask", "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                     "--no-dashboard"], "scheduler")
        client_of(self.address).close()  # it listens

    def start(self, command, log: str, shell: bool = False, **env) -> subprocess.Popen:
        return subprocess.Popen(command, shell=shell, env=self.env | env, stdout=subprocess.DEVNULL,
                                stderr=open(self.folder / f"{log}.log", "w"), start_new_session=True)

    def start_worker(self, name: str, **env) -> None:
        """``dask worker ADDRESS --nthreads 1``, as the guide says (its nanny on), with a name to find it by."""
        self.workers[name] = self.start(["dask", "worker", self.address, "--nthreads", "1", "--name", name,
                                         "--no-dashboard"], name, **env)

    def client(self):
        return client_of(self.address)

    def wait_for(self, n: int) -> None:
        wait_for_workers(self.address, n)

    def worker_pids(self) -> dict[str, int]:
        """Each worker's name and the process id of the worker itself (the nanny's child)."""
        with self.client() as client:
            pids = client.run(os.getpid)
            names = {a: w["name"] for a, w in client.scheduler_info()["workers"].items()}
        return {str(names[a]): pid for a, pid in pids.items()}

    def close(self) -> None:
        for process in [*self.workers.values(), self.scheduler]:
            stop_group(process)


@pytest.fixture(scope="module")
def local_build(tmp_path_factory, rendered_town):
    """The two chapters built on this machine alone, from a cold cache."""
    folder = tmp_path_factory.mktemp("local")
    root = book_root(folder / "book-root")
    result = build(root, environment(fresh_cache(folder / "cache", rendered_town), folder / "data"))
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return root, tables(root)


@pytest.fixture
def cluster(tmp_path, rendered_town):
    """A scheduler on loopback (its workers started by the test), the client's and workers' environment sharing
    a cold cache."""
    env = environment(fresh_cache(tmp_path / "cache", rendered_town), tmp_path / "data")
    running = Cluster(tmp_path, env)
    yield running
    running.close()


def documented_cluster_commands() -> tuple[str, list[str], list[str]]:
    """The guide's "On a cluster" commands as written (``book/guide/cluster.md``): the scheduler's line, the workers'
    lines and the build's."""
    section = (REPO / "book" / "guide" / "cluster.md").read_text()
    blocks = [[line.strip() for line in block.splitlines() if line.strip()]
              for block in re.findall(r"```bash\n(.*?)```", section, re.S)]
    assert len(blocks) == 3, blocks
    (scheduler,), workers, builds = blocks
    return scheduler, workers, builds


def test_the_guides_cluster_commands_build_the_grid_chapter_with_the_local_tables(local_build, tmp_path, rendered_town):
    """The guide's cluster commands run as written on loopback: the scheduler's address substituted (loopback, a free port),
    its /shared folders under the test's folder; `dask worker ... &` with its nanny; `make book` with the first try
    (one chapter, through the cluster, from a cold cache, its HTML too) and the plan on the cluster. The whole
    book's line is the one not run."""
    scheduler, workers, builds = documented_cluster_commands()
    port = free_port()
    address = f"127.0.0.1:{port}"

    def substituted(line: str) -> str:
        return line.replace("tcp://host:8786", f"tcp://{address}").replace("/shared/", f"{tmp_path}/shared/")

    assert scheduler.split("#")[0].strip() == "dask scheduler"
    assert all("dask worker tcp://host:8786 --nthreads 1 &" in line for line in workers if "dask worker" in line)
    shared = tmp_path / "shared" / "nvslib"
    env = environment(fresh_cache(shared / "cache", rendered_town), shared / "data") | {"NVSLIB_BOOK_ROOT": str(
        book_root(tmp_path / "book-root", pages=True))}
    for name in ("NVSLIB_CACHE", "NVSLIB_DATA"):
        env.pop(name)  # the commands export them
    processes = [subprocess.Popen(f"{scheduler.split('#')[0].strip()} --host 127.0.0.1 --port {port} --no-dashboard",
                                  shell=True, env=env, stdout=subprocess.DEVNULL, stderr=open(tmp_path / "scheduler.log", "w"),
                                  start_new_session=True)]
    try:
        processes.append(subprocess.Popen("\n".join(substituted(line) for line in workers) + "\nwait\n", shell=True,
                                          executable="/bin/bash", env=env, stdout=subprocess.DEVNULL,
                                          stderr=open(tmp_path / "workers.log", "w"), start_new_session=True))
        client_env = environment(shared / "cache", shared / "data") | {"NVSLIB_BOOK_ROOT": env["NVSLIB_BOOK_ROOT"]}
        wait_for_workers(f"tcp://{address}", 2)
        exports = [substituted(line) for line in builds if line.startswith("export ")]
        tried = [line for line in builds if "--only" in line or "--plan" in line]
        assert len(tried) == 2 and len(builds) == len(exports) + 3
        for line in tried:
            out = subprocess.run("\n".join([*exports, substituted(line)]), shell=True, executable="/bin/bash",
                                 cwd=REPO, env=client_env, capture_output=True, text=True, timeout=1200)
            assert out.returncode == 0, (line, out.stdout[-3000:], out.stderr[-3000:])
            assert f"[cluster] scheduler tcp://{address}: 2 workers, 2 threads, 0 GPUs" in out.stdout
            assert "[plan] on the cluster" in out.stdout, out.stdout[-3000:]
    finally:
        for process in processes:
            stop_group(process)
    root = Path(env["NVSLIB_BOOK_ROOT"])
    built = tables(root)
    assert list(built) == ["04_grid"] and built["04_grid"] == local_build[1]["04_grid"] and built["04_grid"]
    assert (root / "_build" / "html" / "book" / "results" / "04_grid.html").is_file()


def kill_while_running_a_task(cluster: Cluster, name: str, done: threading.Event, nanny_too: bool, killed: dict) -> None:
    """SIGKILL worker ``name``'s own process (and with ``nanny_too`` its nanny) while it runs a chapter task (a grid
    cell or a view) that it has not finished: mid-build, so the scheduler must run that task again elsewhere before the
    chapter can go on. The worker is frozen first (SIGSTOP) and the task checked again half a second later, so that it
    cannot finish between the check and the kill; a worker found done by then is let go on (SIGCONT) and watched again."""
    def running_on(dask_scheduler=None, worker_name=None):
        return any(ts.processing_on is not None and str(ts.processing_on.name) == worker_name
                   and str(ts.key).startswith(TASK_KEYS) for ts in dask_scheduler.tasks.values())

    pid = cluster.worker_pids()[name]
    with cluster.client() as client:
        while not done.is_set():
            if client.run_on_scheduler(running_on, worker_name=name):
                os.kill(pid, signal.SIGSTOP)
                time.sleep(0.5)  # what it sent before it stopped reaches the scheduler
                if client.run_on_scheduler(running_on, worker_name=name):
                    if nanny_too:
                        cluster.workers[name].send_signal(signal.SIGKILL)
                    os.kill(pid, signal.SIGKILL)
                    killed["pid"] = pid
                    return
                os.kill(pid, signal.SIGCONT)
            time.sleep(0.1)


@pytest.mark.parametrize("nanny_too", [False, True], ids=["the worker, its nanny restarts it", "the nanny with its worker"])
def test_a_worker_killed_mid_build_changes_no_number(local_build, cluster, tmp_path, nanny_too):
    cluster.start_worker("w1")
    cluster.start_worker("w2")
    cluster.wait_for(2)
    root = book_root(tmp_path / "book-root")
    done, killed = threading.Event(), {}
    killer = threading.Thread(target=kill_while_running_a_task, args=(cluster, "w1", done, nanny_too, killed), daemon=True)
    killer.start()
    result = build(root, cluster.env, "--scheduler", cluster.address)
    done.set()
    killer.join(timeout=30)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert killed, "the worker was never seen running a chapter task"
    if nanny_too:
        assert cluster.workers["w1"].poll() == -signal.SIGKILL and "w1" not in cluster.worker_pids()
    else:  # the nanny lives on and its new worker process joined again, under a new address
        assert cluster.workers["w1"].poll() is None
        cluster.wait_for(2)
        assert cluster.worker_pids()["w1"] != killed["pid"]
    assert tables(root) == local_build[1]
    logs = "".join(p.read_text() for p in (root / "_build" / "logs").glob("*.log"))
    found = re.search(r"worker\(s\) .* lost during .*; the scheduler reran ([1-9]\d*) of their tasks elsewhere", logs)
    assert found, logs[-3000:]  # the task it was running, at least
    print(found.group(0))


LOCAL_CLUSTER = """
import sys
from distributed import LocalCluster

# what dask_jobqueue's SLURMCluster(cores=1, processes=1) starts, one job a worker: a nanny-managed worker process
# with one thread
cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None)
print(cluster.scheduler_address, flush=True)
sys.stdin.read()  # until the test closes it
cluster.close()
"""


def test_a_local_cluster_of_nanny_managed_workers_builds_the_local_tables(local_build, tmp_path, rendered_town):
    env = environment(fresh_cache(tmp_path / "cache", rendered_town), tmp_path / "data")
    process = subprocess.Popen([sys.executable, "-c", LOCAL_CLUSTER], env=env, stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE, stderr=open(tmp_path / "cluster.log", "w"), text=True,
                               start_new_session=True)
    try:
        address = process.stdout.readline().strip()
        assert address.startswith("tcp://127.0.0.1:"), (tmp_path / "cluster.log").read_text()[-2000:]
        root = book_root(tmp_path / "book-root")
        result = build(root, env, "--scheduler", address, "--only", "grid")
        assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
        assert f"[cluster] scheduler {address}: 2 workers, 2 threads, 0 GPUs" in result.stdout
    finally:
        process.stdin.close()
        stop_group(process)
    built = tables(root)
    assert list(built) == ["04_grid"] and built["04_grid"] == local_build[1]["04_grid"]


def test_a_worker_without_the_shared_cache_stops_the_build_before_any_work(cluster, tmp_path):
    cluster.start_worker("elsewhere", NVSLIB_CACHE=str(tmp_path / "another-cache"))
    cluster.wait_for(1)
    root = book_root(tmp_path / "book-root")
    result = build(root, cluster.env, "--scheduler", cluster.address)
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith("[book] error")]
    assert len(errors) == 1 and "elsewhere" in errors[0] and str(tmp_path / "cache") in errors[0], result.stderr
    assert not (root / "book" / "results").exists() or not list((root / "book" / "results").glob("*.ipynb"))


def _chapter_start_in_a_daemon(answers) -> None:
    from nvslib.book.runner import seconds_of_chapter_start
    from nvslib.errors import NvslibError

    try:
        answers.put(("measured", seconds_of_chapter_start(1)))
    except NvslibError as exc:
        answers.put(("refused", str(exc)))


def test_a_chapters_start_is_refused_in_a_daemonic_process_with_one_line():
    """What a worker under its nanny is: a daemonic process, which may not start the stub chapters' processes."""
    import multiprocessing

    context = multiprocessing.get_context("fork")
    answers = context.Queue()
    process = context.Process(target=_chapter_start_in_a_daemon, args=(answers,), daemon=True)
    process.start()
    kind, text = answers.get(timeout=60)
    process.join(timeout=60)
    assert kind == "refused" and "daemonic" in text and "start_s" in text, text


def test_a_build_stopped_by_sigterm_cancels_its_tasks_and_leaves_the_workers_running(cluster, tmp_path):
    def _chapter_tasks(dask_scheduler=None, prefixes=TASK_KEYS) -> dict[str, int]:
        """The chapters' tasks the scheduler holds, by state (a function of the test, sent by value)."""
        states: dict[str, int] = {}
        for ts in dask_scheduler.tasks.values():
            if str(ts.key).startswith(prefixes):
                states[ts.state] = states.get(ts.state, 0) + 1
        return states

    cluster.start_worker("w1")
    cluster.start_worker("w2")
    cluster.wait_for(2)
    root = book_root(tmp_path / "book-root")
    command = [sys.executable, "-m", "nvslib.book", "--root", str(root), "--profile", "quick", "--no-html", "--jobs", "2",
               "--scheduler", cluster.address]
    process = subprocess.Popen(command, env=cluster.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               start_new_session=True)
    try:
        with cluster.client() as client:
            deadline = time.time() + 600
            while not client.run_on_scheduler(_chapter_tasks).get("processing"):
                assert process.poll() is None and time.time() < deadline, process.stdout.read()[-3000:]
                time.sleep(0.1)
            start = time.perf_counter()
            process.send_signal(signal.SIGTERM)
            status = process.wait(timeout=60)
            seconds = time.perf_counter() - start
            output = process.stdout.read()
            deadline = time.time() + 30
            while client.run_on_scheduler(_chapter_tasks) and time.time() < deadline:
                time.sleep(0.2)
            left = client.run_on_scheduler(_chapter_tasks)
    finally:
        stop_group(process)
    print(f"--scheduler, SIGTERM: exit status {status} after {seconds:.1f} s; tasks left on the scheduler: {left}")
    assert status == 143 and seconds < 10 and "Traceback" not in output, output[-5000:]
    assert not left
    assert all(worker.poll() is None for worker in cluster.workers.values()) and len(cluster.worker_pids()) == 2
    logs = "".join(p.read_text() for p in (root / "_build" / "logs").glob("*.log"))
    assert re.search(r"stopped: [1-9]\d* .* tasks cancelled on the dask scheduler", logs), logs[-3000:]
