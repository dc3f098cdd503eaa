"""Build the book: run every chapter notebook with papermill, then Jupyter Book.

``python -m nvslib.book`` (what ``make book`` runs) reads ``book/chapters.yml``,
executes each chapter's source notebook from ``notebooks/`` with the chapter's
parameters into ``book/results/``, hides the injected-parameters cell, and
builds the HTML with ``jupyter-book build .`` (``execute_notebooks: "off"``).
Before the chapters run it fetches what is missing once and prints the plan
(:mod:`nvslib.plan`); the chapters themselves call :mod:`nvslib.book.chapter`.
With ``--scheduler ADDRESS`` the chapters' heavy work runs as tasks of that
``dask.distributed`` cluster (:mod:`nvslib.cluster`), checked before any work.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from .. import __version__, scheduling
from .. import datasets as datasets_module
from ..cluster import SCHEDULER_ENV
from ..errors import NvslibError
from ..scheduling import SHARED_BASES, after_bases, launch_order, next_to_start, sharing, slots_of, wall_seconds
from ..stopping import Stopped, end_after_stop, process_pool, stop_on_signals
from .chapter import UNAVAILABLE_ENV, load_descriptors
from .fingerprints import chapter_fingerprint, data_fingerprint, source_fingerprint
from .inputs import (
    check_cluster,
    choose_profile,
    cluster_plan_line,
    compute_shared_bases,
    fetch_inputs,
    not_counted,
    plan_lines,
    write_build_summary,
    write_registry_tables,
    write_town_strip,
)
from .parameters import parse_overrides, with_overrides
from .profiles import DATASET_LISTS, DESCRIPTOR_LISTS, PROFILE_ENV, PROFILES, chapters_of, inputs_of
from .runner import ROOT_ENV, _run_one, book_root

BUDGET_ENV = "NVSLIB_BUDGET_MIN"
DEFAULT_PROFILE = "paper"  # what a plain `make book` builds: about 15-20 minutes on 2 cores, whatever else is present
DEFAULT_BUDGET_MIN = 20.0  # --profile auto: the largest profile whose plan fits this many minutes of wall time


def unavailable_record() -> Path:
    """Where :func:`fetch_inputs` writes what could not be had (read by the chapters' kernels)."""
    return book_root() / "_build" / "logs" / "unavailable.json"


def build_record() -> tuple[Path, dict]:
    """The record of past builds (``book/results/.build.json``: per chapter its fingerprint and seconds), and its path."""
    record_path = book_root() / "book" / "results" / ".build.json"
    return record_path, json.loads(record_path.read_text()) if record_path.is_file() else {}


def measured_seconds(record: dict | None = None) -> dict[str, float]:
    """Each chapter's seconds in the last build that ran it (``record``: :func:`build_record`'s, read if not given)."""
    record = build_record()[1] if record is None else record
    return {name: entry["seconds"] for name, entry in record.items() if "seconds" in entry}


def run_chapters(chapters: list[dict], jobs: int | None = None, force: bool = False,
                 estimates: dict[str, float] | None = None, fetch: bool = True,
                 order_by: dict[str, float] | None = None, shares: dict[str, set[str]] | None = None) -> list[dict]:
    """Execute the chapters (from :func:`chapters_of`) that changed since the last build, ``jobs`` at a time.

    A chapter is skipped when its notebook, parameters, the library's code, the
    datasets and weights present are those of its last successful run (recorded
    in ``book/results/.build.json``). Pending chapters run longest first (by the
    last build's times), each in its own process and kernel. With ``estimates``
    (the plan's seconds per chapter, :func:`nvslib.scheduling.chapter_seconds`), each
    finished chapter's line says how much is left (:func:`nvslib.plan.time_left`). The launch order
    (:func:`nvslib.scheduling.launch_order`) reads ``order_by`` (default ``estimates``): :func:`main` gives the plan's
    seconds of each chapter after the shared bases (:func:`nvslib.scheduling.after_bases`), the order its sharing
    was counted in (:func:`nvslib.scheduling.shared_once`). With ``shares`` (:func:`nvslib.scheduling.sharing`: the
    chapters each shares work with), a chapter that shares work with a running one waits while a later one can
    start instead (:func:`nvslib.scheduling.next_to_start`, the rule the plan's schedule follows).
    ``fetch=False``: the caller has already fetched the inputs (:func:`fetch_inputs`, as :func:`main` does before
    planning).
    """
    from concurrent.futures import FIRST_COMPLETED, wait

    from .. import plan
    from ..descriptors.weights import WEIGHTS, is_present

    record_path, record = build_record()
    names, descriptor_names = inputs_of(chapters)
    unavailable = unavailable_record()
    if fetch or not unavailable.is_file():
        fetch_inputs(names, descriptor_names, unavailable)
    os.environ[UNAVAILABLE_ENV] = str(unavailable)  # the chapters' kernels inherit it: nothing is tried twice
    code, data = source_fingerprint(), data_fingerprint(names)
    weights = {k: is_present(k) for k in WEIGHTS}
    pending, done = [], []
    for chapter in chapters:
        fingerprint = chapter_fingerprint(chapter, code, data, weights, book_root())
        previous = record.get(chapter["name"], {})
        if not force and previous.get("fingerprint") == fingerprint and (book_root() / chapter["output"]).is_file():
            print(f"[book] {chapter['name']}: unchanged, kept", flush=True)
            done.append({"chapter": chapter["name"], "ok": True, "seconds": 0.0, "skipped": True})
        else:
            pending.append((chapter, fingerprint))
    measured = measured_seconds(record)
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(pending) or 1))
    order = launch_order({c["name"]: slots_of(c, jobs) for c, _ in pending}, measured,
                         order_by if order_by is not None else estimates or {})
    pending.sort(key=lambda cf: order.index(cf[0]["name"]))
    threads = max(1, (os.cpu_count() or 1) // jobs)
    log_dir = book_root() / "_build" / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    failures = []
    if pending:
        print(f"[book] running {len(pending)} chapters, {jobs} at a time (logs in {log_dir})", flush=True)
        planned = {c["name"]: estimates[c["name"]] for c, _ in pending if c["name"] in (estimates or {})}
        finished: dict[str, float] = {}
        waiting, running = {c["name"]: (c, f) for c, f in pending}, {}  # waiting: in launch order
        need = {name: slots_of(c, jobs) for name, (c, _) in waiting.items()}
        try:  # what this build finishes is kept at once; a chapter still running when it stops is run again next time
            with process_pool(jobs) as pool:
                while waiting or running:
                    free = jobs - sum(need[c["name"]] for c, _ in running.values())
                    while (name := next_to_start(list(waiting), [c["name"] for c, _ in running.values()], free, need,
                                                 shares)) is not None:
                        item = waiting.pop(name)
                        running[pool.submit(_run_one, item[0], str(log_dir), threads)] = item
                        free -= need[name]
                    finished_now, _ = wait(running, return_when=FIRST_COMPLETED)
                    future = next(iter(finished_now))
                    chapter, fingerprint = running.pop(future)
                    result = future.result()
                    done.append(result)
                    if result["ok"]:
                        record[chapter["name"]] = {"fingerprint": fingerprint, "seconds": round(result["seconds"], 1)}
                        record_path.parent.mkdir(parents=True, exist_ok=True)
                        record_path.write_text(json.dumps(record, indent=1, sort_keys=True))
                        finished[chapter["name"]] = result["seconds"]
                        eta = f"; {plan.time_left(planned, finished, jobs)}" if planned else ""
                        against = f" (plan {planned[chapter['name']]:.0f} s)" if chapter["name"] in planned else ""
                        print(f"[book] {chapter['name']}: done in {result['seconds']:.1f} s{against}{eta}", flush=True)
                    else:
                        failures.append(result)
                        print(f"[book] {chapter['name']}: FAILED after {result['seconds']:.1f} s: {result['error']}", flush=True)
                        tail = Path(result["log"]).read_text().splitlines()[-15:]
                        if tail:
                            print("\n".join(f"    {line}" for line in tail), flush=True)
        except Stopped as stop:
            stop.kept = [d["chapter"] for d in done if d["ok"]]
            stop.interrupted = [c["name"] for c, _ in running.values()]
            raise
        if planned and finished:
            print("[book] the plan against the measured times:\n" + plan.against_measured(planned, finished), flush=True)
    if failures:
        raise NvslibError(f"{len(failures)} chapter(s) failed: {', '.join(f['chapter'] for f in failures)}; "
                          f"see the messages above and the logs in {log_dir}")
    return done


def full_profile_line(full: list[dict], chapters: list[dict], side_by_side: int, this_s: float,
                      measured: dict[str, float]) -> str:
    """The plan's line on what the ``full`` profile would add to this build (each chapter's descriptors beyond this
    profile's: those whose weights are present run, the others are named) and how long it would take here, by the
    same plan."""
    def runs(chapter_list):
        return {(c["name"], d) for c in chapter_list for key in DESCRIPTOR_LISTS for d in c.get("parameters", {}).get(key, [])}

    added = runs(full) - runs(chapters)
    names = list(dict.fromkeys(d for _, d in sorted(added)))
    present = [d.name for d in load_descriptors(names)[0]]
    absent = [n for n in names if n not in present]
    pairs = sum(1 for _, d in added if d in present)
    full_s = wall_seconds(plan_lines(full, side_by_side, measured), side_by_side)
    return (f"[plan] the full profile runs every registered descriptor in every chapter: {pairs} more chapter x descriptor "
            f"runs here ({', '.join(present) or 'none'})"
            + (f", and those of {', '.join(absent)} once their weights are on disk" if absent else "")
            + f"; about {full_s / 60:.0f} min of wall time here against {this_s / 60:.0f} for this build: "
            '`make book BOOK_ARGS="--profile full"` builds it')


def labelled(names: list) -> list[str]:
    """``names`` (datasets: registered names and folders) checked, each folder named by its label
    (:func:`nvslib.datasets.name_folder`, which the chapters' kernels inherit)."""
    for name in names:
        datasets_module.key_of(name)
    return [datasets_module.name_folder(n) if datasets_module.is_folder(n) else n for n in names]


def main(argv: list[str] | None = None) -> int:
    """``python -m nvslib.book``: build the book (:func:`build`). Ctrl-C, SIGTERM and SIGHUP stop it cleanly
    (:func:`stopped`): exit status 130, 143 or 129."""
    with stop_on_signals():
        try:
            return build_book(argv)
        except Stopped as stop:
            return stopped(stop)


def stopped(stop: Stopped) -> int:
    """After a stop signal: end every process the build started (:func:`nvslib.stopping.end_after_stop`), remove
    what the interrupted chapters had half-written, and say in one line what was kept; returns the exit status."""
    end_after_stop()
    for partial in (book_root() / "book" / "results").glob(".*.running.ipynb"):
        partial.unlink(missing_ok=True)
    kept, interrupted = getattr(stop, "kept", []), getattr(stop, "interrupted", [])
    parts = [f"kept: {', '.join(kept)} (finished)" if kept else "no chapter finished"]
    if interrupted:
        parts.append(f"stopped: {', '.join(interrupted)} (not kept: the next build runs it again)")
    print(f"[book] stopped by {stop.name}; {'; '.join(parts)}. `make book` resumes from the cache.", flush=True)
    return stop.exit_status


def build_book(argv: list[str] | None = None) -> int:
    """The build itself, as :func:`main` runs it (without its handling of stop signals)."""
    parser = argparse.ArgumentParser(description="Execute the chapters and build the HTML book")
    parser.add_argument("--root", default=None, help="the book folder (default: this checkout, else the working directory)")
    parser.add_argument("--spec", default=None, help="the chapter list (default: <root>/book/chapters.yml)")
    parser.add_argument("--only", nargs="*", help="run only these chapters (by name)")
    parser.add_argument("--jobs", type=int, default=None, help="chapters at a time (default: one per core)")
    parser.add_argument("--profile", choices=[*PROFILES, "auto"], default=os.environ.get(PROFILE_ENV, DEFAULT_PROFILE),
                        help=f"what to compute (default {DEFAULT_PROFILE}, or ${PROFILE_ENV}; auto: the largest profile whose "
                             "estimate fits the budget, e.g. full on a CUDA machine)")
    parser.add_argument("--budget", type=float, default=float(os.environ.get(BUDGET_ENV, DEFAULT_BUDGET_MIN)),
                        help=f"minutes of wall time --profile auto may plan for (default {DEFAULT_BUDGET_MIN:g})")
    parser.add_argument("--force", action="store_true", help="re-execute chapters even when unchanged")
    parser.add_argument("--no-html", action="store_true", help="execute the chapters but skip jupyter-book")
    parser.add_argument("--plan", action="store_true",
                        help="print what the build will describe and an estimated time on this machine, then stop")
    parser.add_argument("--descriptor", action="append", default=[], metavar="NAME",
                        help="add a registered or plugin descriptor to every chapter that compares descriptors (repeatable)")
    parser.add_argument("--dataset", action="append", default=[], metavar="NAME_OR_FOLDER",
                        help="add a dataset (a registered name or a dataset folder) to every chapter that runs datasets")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="override a parameter of the chapters being run (the value read as YAML, e.g. ks='[10, 50]')")
    parser.add_argument("--scheduler", default=os.environ.get(SCHEDULER_ENV) or None, metavar="ADDRESS",
                        help="run the chapters' heavy work (grid cells, views) as tasks of this dask.distributed scheduler, "
                             f"e.g. tcp://host:8786 (default ${SCHEDULER_ENV}); the chapters stay on this machine")
    args = parser.parse_args(argv)
    from ..errors import one_line_warnings

    one_line_warnings()
    if args.root:
        os.environ[ROOT_ENV] = str(Path(args.root).expanduser().resolve())
    spec = Path(args.spec) if args.spec else book_root() / "book" / "chapters.yml"
    if not spec.is_file():
        print(f"[book] error: no chapter list at {spec}; pass --root with the book folder (the one holding _toc.yml)",
              file=sys.stderr)
        return 2
    present = datasets_module.present()
    print("[book] datasets present: " + ", ".join(f"{n}={'yes' if p else 'no'}" for n, p in present.items()), flush=True)
    print(f"[book] data root: {datasets_module.data_root()}", flush=True)
    try:
        from .. import plan

        jobs = max(1, args.jobs or os.cpu_count() or 1)
        profile = args.profile
        if profile != "auto":  # named first: a newcomer knows at once what this build will be
            default = " (the default; --profile full or quick chooses another)" if profile == DEFAULT_PROFILE else ""
            print(f"[book] profile {profile}{default}: {PROFILES[profile]}", flush=True)
        # a dataset folder goes to the chapters by its label (the pages show it, never this machine's path); every
        # name and folder checked before any work
        added = {"descriptors": args.descriptor, "datasets": labelled(args.dataset)}
        overrides = {key: labelled(value) if key in DATASET_LISTS and isinstance(value, list) else value
                     for key, value in parse_overrides(args.param).items()}
        with_overrides(chapters_of(spec, args.only, "full" if profile == "auto" else profile, **added), overrides, book_root())
        if args.scheduler:  # the workers' version and folders, before any work
            os.environ[SCHEDULER_ENV] = args.scheduler  # the chapters' kernels inherit it: their runners send tasks there
            facts = check_cluster(args.scheduler)
        if not args.plan:  # fetch first, so that the plan (and the auto profile) counts what will be computed
            names, used = inputs_of(chapters_of(spec, args.only, "full" if profile == "auto" else profile, **added))
            fetch_inputs(names, used, unavailable_record())
        if profile == "auto":  # on a cluster the work spreads over its worker threads
            slots = max(jobs, facts["threads"]) if args.scheduler else jobs
            profile, estimates = choose_profile(spec, args.only, slots, args.budget, **added)
            print("[plan] estimates: " + ", ".join(f"{p} {m:.0f} min" for p, m in estimates.items()) +
                  f"; budget {args.budget:g} min on {slots} {'worker threads' if args.scheduler else 'chapters at a time'}"
                  f" -> profile {profile}", flush=True)
        chapters = with_overrides(chapters_of(spec, args.only, profile, **added), overrides, book_root())
        if overrides:
            print(f"[book] parameters overridden: {', '.join(f'{k}={v!r}' for k, v in overrides.items())}", flush=True)
        if args.profile == "auto":
            print(f"[book] profile {profile}: {PROFILES[profile]}", flush=True)
        if args.scheduler:  # and what the chapters need on every worker (weights, GenWarp), once fetched
            facts = check_cluster(args.scheduler, chapters)
            print(f"[cluster] scheduler {args.scheduler}: {facts['workers']} workers, {facts['threads']} threads, "
                  f"{facts['gpus']} GPUs; each has nvslib {__version__}, this machine's data and cache folders and what the "
                  "chapters need", flush=True)
        side_by_side = min(jobs, len(chapters) or 1)  # chapters at a time
        measured = measured_seconds()
        lines = plan_lines(chapters, side_by_side, measured)
        if not args.no_html:
            lines.append(plan.html_line(plan.toc_pages(book_root() / "_toc.yml")))
        print(plan.format_plan(lines, side_by_side, wall_seconds(lines, side_by_side)), flush=True)
        first_build_order = after_bases(lines)  # what orders the chapters without a measured time
        order = launch_order({c["name"]: slots_of(c, side_by_side) for c in chapters}, measured, first_build_order)
        print("[plan] launch order (longest first, by the last build's times where recorded, else the plan's; a chapter "
              "that shares work with a running one waits while another can start): " + ", ".join(order), flush=True)
        if args.scheduler:
            print(cluster_plan_line(args.scheduler, chapters, facts, lines, side_by_side), flush=True)
        if profile == "paper":  # what a newcomer's default leaves out, and its cost here
            full = with_overrides(chapters_of(spec, args.only, "full", **added), overrides, book_root())
            print(full_profile_line(full, chapters, min(jobs, len(full) or 1), wall_seconds(lines, side_by_side), measured),
                  flush=True)
        if args.plan:
            print(not_counted(chapters), flush=True)
    except NvslibError as exc:
        print(f"[book] error: {exc}", file=sys.stderr)
        return 2
    if args.plan:
        return 0
    os.environ[PROFILE_ENV] = profile  # the chapters' provenance boxes name it
    if args.scheduler:
        from ..cluster import disconnect

        disconnect()  # the chapters' kernels connect themselves; no live client across the fork
    start = time.perf_counter()
    steps_planned, steps_measured = {}, {}  # the build's steps beside the chapters, against the plan
    try:
        if not args.scheduler:  # the bases several chapters need, first, on every slot (on a cluster: its workers')
            bases = [line for line in lines if line.chapter == SHARED_BASES]
            if bases:
                print(f"[book] {SHARED_BASES}: {len(bases)} bases (dataset x descriptor) that several chapters need, "
                      f"on {side_by_side} processes", flush=True)
                steps_planned[SHARED_BASES] = scheduling.packed_seconds(bases, side_by_side)
                steps_measured[SHARED_BASES] = compute_shared_bases(lines, side_by_side)
                print(f"[book] {SHARED_BASES}: done in {steps_measured[SHARED_BASES]:.1f} s "
                      f"(plan {steps_planned[SHARED_BASES]:.0f} s on {side_by_side} processes)", flush=True)
        timings = run_chapters(chapters, args.jobs, args.force, scheduling.chapter_seconds(lines), fetch=False,
                               order_by=first_build_order, shares=sharing(lines))
    except NvslibError as exc:
        print(f"[book] error: {exc}", file=sys.stderr)
        return 2
    executed = [t for t in timings if not t.get("skipped")]
    chapters_time = time.perf_counter() - start
    if executed:
        total = sum(t["seconds"] for t in executed)
        print(f"[book] {len(executed)} chapters executed: {total:.1f} s of chapter time in {chapters_time:.1f} s "
              f"({total / max(chapters_time, 1e-9):.2f}x)")
    write_build_summary(chapters, profile, book_root() / "book" / "results" / "build.md")
    if not args.no_html:  # the first page's generated parts: the registries' tables, the rendered town's strip
        write_registry_tables(book_root() / "book" / "results" / "registry.md")
        write_town_strip(book_root() / "book" / "results" / "town.png")
        jb = Path(sys.executable).parent / "jupyter-book"
        t0 = time.perf_counter()
        subprocess.run([str(jb), "build", str(book_root()), "--quiet"], check=True)
        html = next(line for line in lines if line.chapter == plan.html_line(0).chapter)
        steps_planned[html.chapter], steps_measured[html.chapter] = html.seconds, time.perf_counter() - t0
        print(f"[book] jupyter-book {steps_measured[html.chapter]:.1f} s; HTML: {book_root() / '_build' / 'html' / 'index.html'}")
    if steps_measured:
        print("[book] the build's other steps against the plan (wall seconds):\n"
              + plan.against_measured(steps_planned, steps_measured, total=False), flush=True)
    print(f"[book] total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
