"""Stopping long commands cleanly: Ctrl-C (SIGINT), SIGTERM (``timeout``, a job scheduler at its time limit,
systemd) and SIGHUP (a closed terminal or SSH session) end the book build, ``nvslib grid`` and ``nvslib evaluate``
the same way: every process they started is ended (the chapters' runners, their kernels, which run in sessions of
their own, joblib's loky workers and resource trackers), one line says what was kept, and the exit status is
``128 + signal`` (130, 143, 129).

:func:`stop_on_signals` turns the three signals into :class:`Stopped` in the main thread; :func:`end_descendants`
ends everything below this process (frozen first, so that nothing forks while it is collected); a second Ctrl-C
while it runs ends the command at once. Pools made by :func:`process_pool` ignore Ctrl-C in their workers (their
parent ends them) and are shut down without waiting for a stopped task.
"""

from __future__ import annotations

import os
import signal
from contextlib import contextmanager

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
KERNEL_GRACE_S = 1.5  # seconds a kernel has to end its running cell (and cancel its cluster tasks) after SIGINT
TERM_GRACE_S = 3.0  # seconds every process has to exit after SIGTERM before SIGKILL


class Stopped(KeyboardInterrupt):
    """A stop signal arrived (``signum``); a subclass of :class:`KeyboardInterrupt`, so that code which already ends
    cleanly on Ctrl-C (joblib, concurrent.futures) does so on SIGTERM and SIGHUP too."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def _raise_stopped(signum, frame):
    raise Stopped(signum)


@contextmanager
def stop_on_signals():
    """Within the block, SIGINT, SIGTERM and SIGHUP raise :class:`Stopped` in the main thread (the previous handlers
    come back after it). Outside the main thread it changes nothing."""
    if not _in_main_thread():
        yield
        return
    previous = {s: signal.signal(s, _raise_stopped) for s in SIGNALS}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def ignore_interrupts() -> None:
    """A pool worker's initializer: Ctrl-C reaches the whole process group, but only the parent acts on it (it ends
    its workers), so a worker prints no traceback of its own; SIGTERM and SIGHUP end it at once (a forked worker would
    otherwise inherit its parent's :func:`stop_on_signals` handlers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def ignore_stop_signals() -> None:
    """After a stop has been acted on: further stop signals change nothing (what is left is to say so)."""
    if _in_main_thread():
        for s in SIGNALS:
            signal.signal(s, signal.SIG_IGN)


def end_after_stop() -> None:
    """What a command does once :class:`Stopped` reached it: SIGTERM and SIGHUP are already being acted on (a second
    Ctrl-C still ends the clean-up at once), every process below this one is ended (:func:`end_descendants`), then
    no stop signal changes anything while the command says what it kept."""
    if _in_main_thread():
        for s in (signal.SIGTERM, signal.SIGHUP):
            signal.signal(s, signal.SIG_IGN)
    end_descendants()
    ignore_stop_signals()


def _descendants():
    import psutil

    try:
        return psutil.Process().children(recursive=True)
    except psutil.Error:
        return []


def _send(processes, signum) -> None:
    import psutil

    for p in processes:
        try:
            p.send_signal(signum)
        except psutil.Error:
            pass


def _runs(process, what: str) -> bool:
    """Whether ``process``'s command line names ``what`` (``ipykernel``, ``resource_tracker``)."""
    import psutil

    try:
        return any(what in part for part in process.cmdline())
    except psutil.Error:
        return False


def end_descendants(interrupt_kernels: bool | None = None) -> int:
    """End every process below this one and return how many there were.

    With ``interrupt_kernels`` (``None``: when a dask scheduler is in use, ``$NVSLIB_SCHEDULER``), running Jupyter
    kernels first get SIGINT (what Jupyter's "interrupt" sends), so that a chapter's cell stops as on Ctrl-C and
    cancels its tasks on the cluster (:func:`nvslib.cluster.gather`). Then
    the whole tree is frozen (SIGSTOP) and collected again until nothing new appears, so that no process escapes by
    forking while the tree is read (a kernel's parent dying first would hand the kernel to init), sent SIGTERM and
    SIGCONT, and what is still there after :data:`TERM_GRACE_S` gets SIGKILL. A second Ctrl-C meanwhile kills the tree
    at once and exits with status 130."""
    import psutil

    found = _descendants()
    if not found:
        return 0
    if interrupt_kernels is None:
        from .cluster import scheduler_address

        interrupt_kernels = scheduler_address() is not None
    kernels = [p for p in found if _runs(p, "ipykernel")] if interrupt_kernels else []
    if kernels:
        _send(kernels, signal.SIGINT)
        psutil.wait_procs(kernels, timeout=KERNEL_GRACE_S)
    tree: dict[int, psutil.Process] = {}  # every process found, frozen

    def at_once(signum, frame):
        _send(list(tree.values()), signal.SIGKILL)
        os._exit(130)

    # while it runs, a second Ctrl-C ends at once; SIGTERM and SIGHUP are already being acted on (and the kernel sends
    # SIGHUP to a process group left orphaned with frozen members, as this one may be)
    handlers = {signal.SIGINT: at_once, signal.SIGTERM: signal.SIG_IGN, signal.SIGHUP: signal.SIG_IGN}
    previous = {s: signal.signal(s, h) for s, h in handlers.items()} if _in_main_thread() else {}
    try:
        while True:  # freeze, then read again: what a process started before it froze is found in the next round
            new = [p for p in _descendants() if p.pid not in tree]
            if not new:
                break
            tree.update((p.pid, p) for p in new)
            _send(new, signal.SIGSTOP)
        frozen = list(tree.values())
        # a resource tracker (multiprocessing's, loky's) ends by itself once the processes it serves are gone, and
        # removes what they left (shared memory, semaphores); this process's own trackers serve it until it exits
        trackers = [p for p in frozen if _runs(p, "resource_tracker")]
        own = {p.pid for p in trackers if _parent_pid(p) == os.getpid()}
        _send([p for p in frozen if p not in trackers], signal.SIGTERM)
        _send(frozen, signal.SIGCONT)
        _, alive = psutil.wait_procs([p for p in frozen if p.pid not in own], timeout=TERM_GRACE_S)
        _send(alive, signal.SIGKILL)
        psutil.wait_procs(alive, timeout=TERM_GRACE_S)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    return len({p.pid for p in found} | set(tree))


def _parent_pid(process) -> int | None:
    import psutil

    try:
        return process.ppid()
    except psutil.Error:
        return None


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


@contextmanager
def process_pool(max_workers: int):
    """A :class:`concurrent.futures.ProcessPoolExecutor` whose workers ignore Ctrl-C (:func:`ignore_interrupts`); when
    the block ends with an exception (a :class:`Stopped` among them) its workers and everything below them are ended
    (:func:`end_descendants`) and the pool is shut down without waiting for their tasks."""
    from concurrent.futures import ProcessPoolExecutor

    pool = ProcessPoolExecutor(max_workers=max_workers, initializer=ignore_interrupts)
    try:
        yield pool
    except BaseException:
        end_descendants()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
