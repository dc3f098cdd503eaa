"""Stopping a build as users do: Ctrl-C (SIGINT to the terminal's process group), SIGTERM (``timeout``, a job
scheduler at its time limit, systemd) and SIGHUP (a closed SSH session) to the build's process. Each ends the build
within seconds with its exit status and one line instead of tracebacks, leaves no process that carries the build's
cache folder in its environment (chapter runners, kernels in their own sessions, loky workers, resource trackers),
and the next build runs the interrupted chapter again and gives the tables of an uninterrupted build. The same for
``nvslib grid``'s worker pool."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import REPO
from conftest import executed_tables as tables

psutil = pytest.importorskip("psutil")
pytest.importorskip("papermill")

# a short chapter that finishes first and a grid that is still running then (two chapters at a time)
CUT = {"inclusion": {"datasets": ["corridor"], "ks": [10]},
       "grid": {"datasets": ["corridor"], "ks": [10, 50], "levels": ["large"], "seeds": [0]}}
SIGNALS = {"SIGINT": (signal.SIGINT, True, 130), "SIGTERM": (signal.SIGTERM, False, 143),
           "SIGHUP": (signal.SIGHUP, False, 129)}  # signal, to the whole process group (a terminal's Ctrl-C), status


def book_root(folder: Path) -> Path:
    import yaml

    (folder / "book").mkdir(parents=True)
    shutil.copytree(REPO / "notebooks", folder / "notebooks")
    spec = yaml.safe_load((REPO / "book" / "chapters.yml").read_text())
    chapters = [c | {"parameters": c["parameters"] | CUT[c["name"]]} for c in spec["chapters"] if c["name"] in CUT]
    (folder / "book" / "chapters.yml").write_text(yaml.safe_dump({"chapters": chapters}))
    return folder


def environment(cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NVSLIB_SCHEDULER", "NVSLIB_CLUSTER", "NVSLIB_BOOK_ROOT")}
    return env | {"NVSLIB_CACHE": str(cache), "NVSLIB_DATA": str(cache.parent / "data"), "NVSLIB_OFFLINE": "1",
                  "HF_HUB_OFFLINE": "1"}


def build_command(root: Path) -> list[str]:
    return [sys.executable, "-m", "nvslib.book", "--root", str(root), "--profile", "quick", "--no-html", "--jobs", "2"]


class Running:
    """A command started in a session of its own, as a terminal runs a job (SIGINT at its default), its output read
    as it comes; as a context, whatever it left is ended when the block ends."""

    def __init__(self, command: list[str], env: dict):
        self.cache = Path(env["NVSLIB_CACHE"])
        self.process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                        start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        self.lines: list[str] = []
        self.reader = threading.Thread(target=lambda: self.lines.extend(iter(self.process.stdout.readline, "")), daemon=True)
        self.reader.start()

    def wait_for(self, text: str, timeout: float = 600) -> None:
        deadline = time.time() + timeout
        while not any(text in line for line in self.lines):
            assert self.process.poll() is None, "".join(self.lines)[-3000:]
            assert time.time() < deadline, f"no line with {text!r} in {timeout} s:\n" + "".join(self.lines)[-3000:]
            time.sleep(0.05)

    def stop(self, signum: int, group: bool) -> tuple[int, float]:
        """Send ``signum`` (to the process group with ``group``); the exit status and the seconds it took to exit."""
        start = time.perf_counter()
        (os.killpg if group else os.kill)(self.process.pid, signum)
        try:
            status = self.process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(self.process.pid, signal.SIGKILL)
            status = self.process.wait()
        seconds = time.perf_counter() - start
        self.reader.join(timeout=10)
        return status, seconds

    def stop_and_count(self, signum: int, group: bool) -> tuple[int, float, list[str]]:
        """:meth:`stop`, then the processes carrying the command's cache folder a second after it exited."""
        status, seconds = self.stop(signum, group)
        time.sleep(1.0)
        return status, seconds, left_running(self.cache)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait()
        end_left_running(self.cache)

    @property
    def output(self) -> str:
        return "".join(self.lines)


def left_running(cache: Path) -> list[str]:
    """The processes that carry ``cache`` as their NVSLIB_CACHE (the build's own, whatever their session)."""
    found = []
    for p in psutil.process_iter(["pid", "cmdline"]):
        try:
            if p.environ().get("NVSLIB_CACHE") == str(cache):
                found.append(f"{p.pid} {' '.join(p.info['cmdline'] or [])[:120]}")
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            pass
    return found


def end_left_running(cache: Path) -> None:
    for p in psutil.process_iter():
        try:
            if p.environ().get("NVSLIB_CACHE") == str(cache):
                p.kill()
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            pass


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """The two chapters built without a stop, from a cold cache."""
    folder = tmp_path_factory.mktemp("uninterrupted")
    root = book_root(folder / "root")
    out = subprocess.run(build_command(root), env=environment(folder / "cache"), capture_output=True, text=True,
                         timeout=1200)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return tables(root)


@pytest.mark.parametrize("name", list(SIGNALS))
def test_a_stopped_build_ends_its_processes_says_one_line_and_the_next_build_resumes(uninterrupted, tmp_path, name):
    signum, group, status = SIGNALS[name]
    root, cache = book_root(tmp_path / "root"), tmp_path / "cache"
    env = environment(cache)
    with Running(build_command(root), env) as build:
        build.wait_for("[book] inclusion: done in")  # the first chapter finished; the grid still runs
        assert not any("[book] grid: done" in line for line in build.lines), build.output
        exit_status, seconds, left = build.stop_and_count(signum, group)
    print(f"{name}: exit status {exit_status} after {seconds:.1f} s; {len(left)} processes left")
    assert (exit_status, left) == (status, []), build.output[-3000:]
    assert seconds < 10, seconds
    assert "Traceback" not in build.output, build.output[-5000:]
    stopped = [line for line in build.lines if line.startswith("[book] stopped by")]
    assert len(stopped) == 1 and name in stopped[0] and "kept: inclusion" in stopped[0] and "grid" in stopped[0], build.output
    assert "make book" in stopped[0] and "resumes" in stopped[0]
    assert not list((root / "book" / "results").glob(".*.running.ipynb"))  # nothing half-done is left
    assert not (root / "book" / "results" / "04_grid.ipynb").exists()

    again = subprocess.run(build_command(root), env=env, capture_output=True, text=True, timeout=1200)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "[book] inclusion: unchanged, kept" in again.stdout and "[book] grid: done in" in again.stdout, again.stdout
    assert tables(root) == uninterrupted and all(uninterrupted.values())


@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_a_stopped_grid_command_ends_its_worker_pool_with_one_line(tmp_path, name):
    """``nvslib grid --n-jobs 2`` stopped while its loky workers compute (Ctrl-C to its process group, SIGTERM to it
    alone): its status, one line, no worker left; the same command again finishes from the cache."""
    signum, group, status = SIGNALS[name]
    cache = tmp_path / "cache"
    env = environment(cache)
    command = [str(Path(sys.executable).parent / "nvslib"), "grid", "--dataset", "corridor", "--descriptor", "sad",
               "--descriptor", "hog", "--k", "10", "50", "--level", "small", "large", "--seed", "0", "1", "--n-jobs", "2",
               "--out", str(tmp_path / "grid.csv")]
    with Running(command, env) as run:
        deadline = time.time() + 300
        while not any("loky" in " ".join(p) for p in _children_cmdlines(run.process.pid)):
            assert run.process.poll() is None and time.time() < deadline, run.output
            time.sleep(0.1)
        written = _files(cache)
        while _files(cache) <= written:  # its workers compute (past their start: see the README on a worker's start)
            assert run.process.poll() is None and time.time() < deadline, run.output
            time.sleep(0.1)
        exit_status, seconds, left = run.stop_and_count(signum, group)
    print(f"nvslib grid, {name}: exit status {exit_status} after {seconds:.1f} s; {len(left)} processes left")
    assert (exit_status, left) == (status, []), run.output[-3000:]
    assert seconds < 10 and "Traceback" not in run.output, run.output[-3000:]
    assert [line for line in run.lines if line.startswith(f"nvslib: stopped by {name}")], run.output
    again = subprocess.run(command, env=env, capture_output=True, text=True, timeout=1200)
    assert again.returncode == 0 and (tmp_path / "grid.csv").is_file(), again.stderr[-3000:]


def _children_cmdlines(pid: int) -> list[list[str]]:
    try:
        return [p.cmdline() for p in psutil.Process(pid).children(recursive=True)]
    except psutil.Error:
        return []


def _files(folder: Path) -> int:
    return sum(1 for p in folder.rglob("*") if p.is_file()) if folder.is_dir() else 0
