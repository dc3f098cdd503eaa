"""Build the book: run every chapter notebook with papermill, then Jupyter Book.

``python -m nvslib.book`` (what ``make book`` runs) reads ``book/chapters.yml``,
executes each chapter's source notebook from ``notebooks/`` with the chapter's
parameters into ``book/results/``, hides the injected-parameters cell, and
builds the HTML with ``jupyter-book build .`` (``execute_notebooks: "off"``).

The helpers below are what the chapters call to load what is present and to say
what is missing, so a missing dataset or checkpoint is a marked gap, not a
failed build.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml

from . import datasets as datasets_module
from . import descriptors as descriptors_module
from .errors import NvslibError

ROOT_ENV = "NVSLIB_BOOK_ROOT"  # the book folder (``_toc.yml``, ``book/``, ``notebooks/``); chapters' kernels inherit it
PROFILE_ENV = "NVSLIB_PROFILE"
BUDGET_ENV = "NVSLIB_BUDGET_MIN"
DEFAULT_BUDGET_MIN = 120.0


def book_root() -> Path:
    """The book folder: ``$NVSLIB_BOOK_ROOT`` (``--root``), else this source checkout, else the working directory."""
    if os.environ.get(ROOT_ENV):
        return Path(os.environ[ROOT_ENV]).expanduser().resolve()
    checkout = Path(__file__).resolve().parents[2]
    return checkout if (checkout / "_toc.yml").is_file() else Path.cwd()


# ------------------------------------------------------------------ profiles

PROFILES = {
    "full": "every chapter with every registered descriptor whose weights are present",
    "paper": "the paper's tables and figures with the paper's descriptors and the weight-free ones; "
             "the beyond-the-paper chapters with the weight-free descriptors",
    "quick": "a first look: the fast weight-free descriptors (SAD, HOG, HDC-SIFT), two seeds, smaller sweeps",
}
PROFILE_ORDER = ("full", "paper", "quick")  # largest first: the default is the first whose estimate fits the budget
QUICK_DESCRIPTORS = ("sad", "hog", "hdc-sift")
QUICK_LIMITS = {"seeds": 2, "positions": 2, "query_offsets": 2}  # list parameters cut to their first values
QUICK_VALUES = {"places": 60, "per_place": 2}


def weight_free() -> list[str]:
    """The registered descriptors that need no downloaded weights."""
    return [n for n in descriptors_module.available() if not descriptors_module.get(n).weights]


def apply_profile(chapters: list[dict], profile: str) -> list[dict]:
    """The chapters with their descriptor lists (and, for ``quick``, sizes) set by ``profile``."""
    import copy

    from .tables import PAPER_DESCRIPTORS

    if profile not in PROFILES:
        raise NvslibError(f"unknown profile {profile!r}; choose one of {', '.join(PROFILES)}")
    out = copy.deepcopy(chapters)
    free = weight_free()
    for chapter in out:
        p = chapter.setdefault("parameters", {})
        if "descriptors_used" not in p:
            continue
        if profile == "full":
            p["descriptors_used"] = descriptors_module.available()
        elif profile == "paper":
            keep = set(free) | (set(PAPER_DESCRIPTORS) if chapter.get("part") == "paper" else set())
            p["descriptors_used"] = [n for n in p["descriptors_used"] if n in keep]
        else:
            p["descriptors_used"] = [n for n in p["descriptors_used"] if n in QUICK_DESCRIPTORS] or list(QUICK_DESCRIPTORS[:1])
    if profile == "quick":
        for chapter in out:
            p = chapter["parameters"]
            for key, n in QUICK_LIMITS.items():
                if isinstance(p.get(key), list):
                    p[key] = p[key][:n]
            p.update({k: v for k, v in QUICK_VALUES.items() if k in p})
    return out


def chapters_of(spec: Path, only: list[str] | None = None, profile: str | None = None) -> list[dict]:
    """The chapters of ``spec`` (all, or those named in ``only``) under ``profile`` (``None``: as written)."""
    chapters = yaml.safe_load(spec.read_text())["chapters"]
    if only:
        unknown = set(only) - {c["name"] for c in chapters}
        if unknown:
            raise NvslibError(f"no chapter named {', '.join(sorted(unknown))} in {spec}; chapters: {', '.join(c['name'] for c in chapters)}")
        chapters = [c for c in chapters if c["name"] in only]
    return chapters if profile is None else apply_profile(chapters, profile)


def inputs_of(chapters: list[dict]) -> tuple[list[str], list[str]]:
    """The datasets and descriptors the chapters ask for."""
    names = sorted({n for c in chapters for n in c.get("parameters", {}).get("datasets", [])} |
                   {c["parameters"]["dataset"] for c in chapters if "dataset" in c.get("parameters", {})})
    used = sorted({n for c in chapters for n in c.get("parameters", {}).get("descriptors_used", [])} |
                  {c["parameters"]["descriptor_name"] for c in chapters if "descriptor_name" in c.get("parameters", {})})
    return names, used


def reproducible_output() -> None:
    """Make the chapter's HTML tables byte-identical between runs.

    pandas gives every ``Styler`` a random CSS id, and its text form shows a
    memory address; both would make two runs of the same numbers differ. The
    chapter's kernel shows Stylers through IPython's display-formatter registry
    instead (pandas itself is left as it is): ids are a counter of the tables
    shown (``T_nvs000``, ...), the text form the table's shape. Outside IPython
    nothing is displayed, so nothing is done.
    """
    import itertools

    from IPython import get_ipython
    from pandas.io.formats.style import Styler

    shell = get_ipython()
    if shell is None:
        return
    counter = itertools.count()
    formatters = shell.display_formatter.formatters
    formatters["text/html"].for_type(Styler, lambda styler: styler.set_uuid(f"nvs{next(counter):03d}")._repr_html_())
    formatters["text/plain"].for_type(
        Styler, lambda styler, printer, cycle: printer.text(f"<Styler {styler.data.shape[0]} x {styler.data.shape[1]}>"))


def setup_chapter() -> None:
    """What every chapter runs first: quiet, reproducible output.

    Progress bars are off; pandas shows three decimals; Styler tables are
    byte-stable. In a book build (``$NVSLIB_BUILD_LOG`` set by ``make book``),
    Python warnings, library logs (pooch's download messages among them) and
    whatever C libraries write to stderr go to the chapter's log file, not the page.
    """
    import logging
    import os
    import warnings

    import pandas as pd

    os.environ["TQDM_DISABLE"] = "1"  # tqdm >= 4.66 reads it for every new bar
    log_path = os.environ.get("NVSLIB_BUILD_LOG")
    if log_path:  # a book build: everything that is not the chapter's content goes to the chapter's log file
        build_log = open(log_path, "a", buffering=1)
        os.dup2(build_log.fileno(), 2)  # C libraries' own writes to stderr too (the kernel would show them)

        def to_build_log(message, category, filename, lineno, file=None, line=None):
            build_log.write(warnings.formatwarning(message, category, filename, lineno, line))

        warnings.showwarning = to_build_log
        handler = logging.StreamHandler(build_log)
        handler.setFormatter(logging.Formatter("[%(name)s] %(message)s"))
        import pooch

        loggers = [logging.getLogger(name) for name in ("", "nvslib", "transformers", "urllib3")]
        loggers.append(pooch.get_logger())  # pooch's own Logger, not in logging's registry
        for logger in loggers:
            logger.handlers[:] = [handler]
            logger.propagate = logger is loggers[0]
    pd.set_option("display.precision", 3)
    reproducible_output()


UNAVAILABLE_ENV = "NVSLIB_BOOK_UNAVAILABLE"  # a JSON file: {dataset or checkpoint: why}, written once per book build


def _unavailable() -> dict[str, str]:
    """What the book build already tried to fetch and could not (so a chapter does not try again)."""
    path = os.environ.get(UNAVAILABLE_ENV)
    return json.loads(Path(path).read_text()) if path and Path(path).is_file() else {}


def load_datasets(names, download: bool = True):
    """Load the named datasets that can be had; returns ``(loaded, {name: reason})``.

    In a book build a dataset whose download already failed once is not tried again.
    """
    for name in names:
        datasets_module.spec(name)  # every name is checked before anything is loaded or downloaded
    loaded, missing = [], {}
    failed = _unavailable()
    for name in names:
        key = f"dataset:{datasets_module.spec(name).name}"
        try:
            loaded.append(datasets_module.load(name, download=download and key not in failed))
        except NvslibError as exc:
            missing[name] = failed.get(key, str(exc))
    return loaded, missing


def load_descriptors(names):
    """Build the named descriptors whose weights are present; returns ``(usable, {name: reason})``."""
    usable, missing = [], {}
    built = [descriptors_module.get(name) for name in names]  # unknown names fail here, before any work
    failed = _unavailable()
    for d in built:
        if d.weights and not d.weights_present():
            from .descriptors.weights import WEIGHTS, path_of

            reasons = [failed[f"weights:{k}"] for k in d.weights if f"weights:{k}" in failed]
            files = ", ".join(f"{WEIGHTS[k].filename} ({WEIGHTS[k].url})" for k in d.weights)
            missing[d.name] = reasons[0] if reasons else (
                f"weights not on disk: {files}; put them in {path_of(d.weights[0]).parent} (or set NVSLIB_WEIGHTS)")
            continue
        usable.append(d)
    return usable, missing


def fetch_inputs(dataset_names, descriptor_names, record: Path) -> dict[str, str]:
    """Fetch each missing dataset and checkpoint once, before chapters run side by side.

    Prints one line per thing that could not be had and writes ``{what: why}`` to
    ``record``, which the chapters read (:data:`UNAVAILABLE_ENV`) instead of trying again.
    """
    from .descriptors.weights import fetch
    from .paths import offline

    failed: dict[str, str] = {}
    for name in dataset_names:
        try:
            datasets_module.load(name)
        except NvslibError as exc:
            failed[f"dataset:{name}"] = str(exc)
            reason = str(exc).split(";")[0]
            print(f"[book] dataset {name}: not available, its chapters say so ({reason[:137] + '...' if len(reason) > 140 else reason})",
                  flush=True)
    keys = dict.fromkeys(k for n in descriptor_names for k in descriptors_module.get(n).weights)
    for key in keys:
        try:
            fetch(key)
        except NvslibError as exc:
            failed[f"weights:{key}"] = str(exc)
    weights_missing = [k.split(":", 1)[1] for k in failed if k.startswith("weights:")]
    if weights_missing:
        why = "offline (NVSLIB_OFFLINE is set)" if offline() else "download failed; see the chapters' provenance boxes"
        print(f"[book] weights not available ({why}): {', '.join(weights_missing)}; those descriptors are n/a", flush=True)
    record.parent.mkdir(parents=True, exist_ok=True)
    record.write_text(json.dumps(failed, indent=1, sort_keys=True))
    return failed


def scene_of(name: str):
    """The registry :class:`~nvslib.datasets.Scene` of a dataset (its depth prior), without loading it."""
    return datasets_module.spec(name).scene


def load_depth_sources(names):
    """The learned depth sources whose weights are on disk; returns ``(present, {name: reason})``."""
    from .synthesis import depth

    for name in names:
        depth.check_source(name)
    present, missing = [], {}
    for name in names:
        if depth.weights_present(name):
            present.append(name)
        else:
            model = depth.default_model(name)
            missing[name] = (f"its weights ({model}) are not on disk; they download from https://huggingface.co/{model} "
                             "on first use with network access (pip install 'nvslib[torch,depth]')")
    return present, missing


def _short_reason(name: str, why: str) -> str:
    spec = datasets_module.DATASETS.get(name)
    if spec is not None and ("not present" in why or "could not download" in why):
        url = getattr(spec.source, "url", None) or getattr(spec.source, "base_url", "")
        return (f"not on this machine; <code>nvslib.datasets.load(\"{name}\")</code> downloads it from "
                f"<a href=\"{url}\">its official source</a> into <code>{spec.path()}</code>")
    return why


def _synthesizer_detail(synthesizer) -> str:
    from html import escape

    c = synthesizer.config
    if synthesizer.name != "warp":
        return ""
    depth = "each dataset's scene prior" if c["depth"] == "scene" else f"<code>{escape(str(c['depth']))}</code>"
    frame = {"scene": "kept where the dataset's camera has one", "none": "none", "detect": "detected per image"}.get(c["frame"], "given")
    return f" ({escape(c['renderer'])} renderer; depth: {depth}; frame: {frame})"


def what_made_this(loaded, missing_datasets, used_descriptors, missing_descriptors, synthesizer=None, note: str = "",
                   missing_other: dict[str, str] | None = None):
    """The chapter's provenance as one compact admonition (the same on every chapter): what ran,
    and a collapsed list of what was missing and how to get it. Returns an ``IPython.display.HTML``."""
    from html import escape

    from IPython.display import HTML

    def names(items):
        return ", ".join(f"<code>{escape(i)}</code>" for i in items) or "none"

    parts = [f"<b>Datasets:</b> {names(f'{d.name} ({d.n_reference}x{d.n_query})' for d in loaded)}"]
    if used_descriptors is not None:
        parts.append(f"<b>Descriptors:</b> {names(d.name for d in used_descriptors)}")
    if synthesizer is not None:
        parts.append(f"<b>Synthesizer:</b> <code>{escape(synthesizer.name)}</code>" + _synthesizer_detail(synthesizer))
    body = "; ".join(parts) + "."
    if note:
        body += f" {note}"
    from .datasets import DATASETS

    for d in loaded:
        spec = DATASETS.get(d.name)
        if spec is not None and not spec.in_paper:
            body += (f" <i>{escape(spec.title)}</i> is not a paper dataset ({escape(spec.citation)}); it stays out of "
                     "every comparison with the paper.")
    profile = os.environ.get(PROFILE_ENV)
    if profile in PROFILES:
        body += f" <b>Profile:</b> <code>{escape(profile)}</code>"
        body += (" (every registered descriptor whose weights are present)." if profile == "full" else
                 f": this chapter runs fewer descriptors than the <code>full</code> profile ({escape(PROFILES[profile])}); "
                 "<code>make book BOOK_ARGS=\"--profile full\"</code> runs them all.")
    missing = [f"<li>dataset <code>{escape(n)}</code> (shown as n/a): {_short_reason(n, why)}</li>" for n, why in missing_datasets.items()]
    missing += [f"<li>descriptor <code>{escape(n)}</code> (shown as n/a): {escape(why)}</li>" for n, why in missing_descriptors.items()]
    missing += [f"<li>{escape(n)} (not run): {escape(why)}</li>" for n, why in (missing_other or {}).items()]
    details = ""
    if missing:
        counts = [f"{len(missing_datasets)} datasets", f"{len(missing_descriptors)} descriptors"]
        if missing_other:
            counts.append(f"{len(missing_other)} other")
        details = (f"<details><summary>Not in this build: {', '.join(counts)} (click for how to get them)</summary>"
                   f"<ul>{''.join(missing)}</ul></details>")
    return HTML(f'<div class="admonition note nvslib-provenance"><p class="admonition-title">What made this chapter</p>'
                f"<p>{body}</p>{details}</div>")


def _tag_cells(path: Path) -> None:
    """Hide papermill's injected-parameters cell and all code (one click shows it);
    drop the notebook's default-parameters cell (the injected cell says what ran)."""
    nb = json.loads(path.read_text())
    for cell in nb["cells"]:
        tags = cell.setdefault("metadata", {}).setdefault("tags", [])
        if cell["cell_type"] == "code" and "hide-input" not in tags:
            tags.append("hide-input")
        if "injected-parameters" in tags and "hide-cell" not in tags:
            tags.append("hide-cell")
        if "parameters" in tags and "remove-cell" not in tags:
            tags.append("remove-cell")
        for output in cell.get("outputs", []):  # a rich output's placeholder text ("<IPython.core.display.HTML object>")
            data = output.get("data", {})
            plain = data.get("text/plain", "")
            plain = "".join(plain) if isinstance(plain, list) else str(plain)
            if len(data) > 1 and plain.startswith(("<IPython.core.display", "<Figure", "<Styler")):
                del data["text/plain"]
    path.write_text(json.dumps(nb, indent=1))


def source_fingerprint() -> str:
    """Hash of the library's code and package data: a chapter is re-run when nvslib changes."""
    import hashlib

    from . import __version__

    digest = hashlib.sha256(__version__.encode())
    package = Path(__file__).resolve().parent
    for path in sorted(package.rglob("*")):
        if path.is_file() and path.suffix in (".py", ".csv", ".txt", ".yml") and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(package)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def data_fingerprint(names) -> dict[str, str]:
    """Per dataset: the listing (names, sizes, modification times) of its folder, or 'absent'."""
    import hashlib

    out = {}
    for name in names:
        spec = datasets_module.spec(name)
        folder = spec.path()
        if not spec.is_present():
            out[spec.name] = "absent"
            continue
        digest = hashlib.sha256()
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                stat = path.stat()
                digest.update(f"{path.relative_to(folder)} {stat.st_size} {stat.st_mtime_ns}".encode())
        out[spec.name] = digest.hexdigest()
    return out


def chapter_fingerprint(chapter: dict, code: str, data: dict[str, str], weights: dict[str, bool]) -> str:
    """What a chapter's output depends on: its notebook, parameters, the library, data and weights present."""
    import hashlib

    payload = {"notebook": hashlib.sha256((book_root() / chapter["notebook"]).read_bytes()).hexdigest(),
               "parameters": chapter.get("parameters", {}), "code": code, "data": data, "weights": weights,
               "env": {k: os.environ.get(k, "") for k in ("NVSLIB_GENWARP", "NVSLIB_OFFLINE")}}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def _run_one(chapter: dict, log_dir: str, threads: int) -> dict:
    """Execute one chapter with papermill (in a worker process); its log goes to a file."""
    import papermill

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)  # chapters run side by side: no oversubscription
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"  # figures into the page, whatever the shell set
    log = Path(log_dir) / f"{chapter['name']}.log"
    log.write_text("")
    os.environ["NVSLIB_BUILD_LOG"] = str(log)
    with open(log, "a") as stream:  # the kernel's own stderr chatter goes to the chapter's log, not the console
        os.dup2(stream.fileno(), 2)
    source, output = book_root() / chapter["notebook"], book_root() / chapter["output"]
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = output.with_name(f".{output.stem}.running.ipynb")
    start = time.perf_counter()
    try:
        papermill.execute_notebook(str(source), str(tmp), parameters=chapter.get("parameters", {}), kernel_name="python3",
                                   progress_bar=False, log_output=False, cwd=str(book_root()))
    except papermill.PapermillExecutionError as exc:
        return {"chapter": chapter["name"], "ok": False, "seconds": time.perf_counter() - start,
                "error": f"{exc.ename}: {exc.evalue} (cell {exc.exec_count})", "log": str(log)}
    _tag_cells(tmp)
    os.replace(tmp, output)
    return {"chapter": chapter["name"], "ok": True, "seconds": time.perf_counter() - start, "log": str(log)}


def unavailable_record() -> Path:
    """Where :func:`fetch_inputs` writes what could not be had (read by the chapters' kernels)."""
    return book_root() / "_build" / "logs" / "unavailable.json"


def run_chapters(chapters: list[dict], jobs: int | None = None, force: bool = False,
                 estimates: dict[str, float] | None = None, fetch: bool = True) -> list[dict]:
    """Execute the chapters (from :func:`chapters_of`) that changed since the last build, ``jobs`` at a time.

    A chapter is skipped when its notebook, parameters, the library's code, the
    datasets and weights present are those of its last successful run (recorded
    in ``book/results/.build.json``). Pending chapters run longest first (by the
    last build's times), each in its own process and kernel. With ``estimates``
    (the plan's seconds per chapter, :func:`nvslib.plan.chapter_seconds`), each
    finished chapter's line says how much is left (:func:`nvslib.plan.time_left`). ``fetch=False``: the
    caller has already fetched the inputs (:func:`fetch_inputs`, as :func:`main` does before planning).
    """
    from . import plan
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from .descriptors.weights import WEIGHTS, is_present

    record_path = book_root() / "book" / "results" / ".build.json"
    record = json.loads(record_path.read_text()) if record_path.is_file() else {}
    names, descriptor_names = inputs_of(chapters)
    unavailable = unavailable_record()
    if fetch or not unavailable.is_file():
        fetch_inputs(names, descriptor_names, unavailable)
    os.environ[UNAVAILABLE_ENV] = str(unavailable)  # the chapters' kernels inherit it: nothing is tried twice
    code, data = source_fingerprint(), data_fingerprint(names)
    weights = {k: is_present(k) for k in WEIGHTS}
    pending, done = [], []
    for chapter in chapters:
        fingerprint = chapter_fingerprint(chapter, code, data, weights)
        previous = record.get(chapter["name"], {})
        if not force and previous.get("fingerprint") == fingerprint and (book_root() / chapter["output"]).is_file():
            print(f"[book] {chapter['name']}: unchanged, kept", flush=True)
            done.append({"chapter": chapter["name"], "ok": True, "seconds": 0.0, "skipped": True})
        else:
            pending.append((chapter, fingerprint))
    pending.sort(key=lambda cf: -record.get(cf[0]["name"], {}).get("seconds", 0.0))
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(pending) or 1))
    threads = max(1, (os.cpu_count() or 1) // jobs)
    log_dir = book_root() / "_build" / "logs"
    log_dir.mkdir(parents=True, exist_ok=True)
    failures = []
    if pending:
        print(f"[book] running {len(pending)} chapters, {jobs} at a time (logs in {log_dir})", flush=True)
        # a chapter the plan has no line for (nothing to describe: inclusion, novel views, fidelity) counts its start
        planned = {c["name"]: estimates.get(c["name"], plan.CHAPTER_OVERHEAD_S) for c, _ in pending} if estimates else {}
        finished: dict[str, float] = {}
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = {pool.submit(_run_one, chapter, str(log_dir), threads): (chapter, fp) for chapter, fp in pending}
            for future in as_completed(futures):
                chapter, fingerprint = futures[future]
                result = future.result()
                done.append(result)
                if result["ok"]:
                    record[chapter["name"]] = {"fingerprint": fingerprint, "seconds": round(result["seconds"], 1)}
                    record_path.parent.mkdir(parents=True, exist_ok=True)
                    record_path.write_text(json.dumps(record, indent=1, sort_keys=True))
                    finished[chapter["name"]] = result["seconds"]
                    eta = f"; {plan.time_left(planned, finished, jobs)}" if planned else ""
                    print(f"[book] {chapter['name']}: done in {result['seconds']:.1f} s{eta}", flush=True)
                else:
                    failures.append(result)
                    print(f"[book] {chapter['name']}: FAILED after {result['seconds']:.1f} s: {result['error']}", flush=True)
                    tail = Path(result["log"]).read_text().splitlines()[-15:]
                    if tail:
                        print("\n".join(f"    {line}" for line in tail), flush=True)
    if failures:
        raise NvslibError(f"{len(failures)} chapter(s) failed: {', '.join(f['chapter'] for f in failures)}; "
                          f"see the messages above and the logs in {log_dir}")
    return done


def plan_lines(chapters: list[dict]):
    """The cost plan's lines (:func:`nvslib.plan.build_plan`) of ``chapters``, calibrating descriptors as needed;
    nothing is downloaded (the rendered street is made, once, as the build would)."""
    from . import plan

    names, used = inputs_of(chapters)
    loaded, _ = load_datasets([n for n in names if n != "rendered"], download=False)
    if "rendered" in names or any("query_offsets" in c.get("parameters", {}) for c in chapters):  # the street part
        loaded += load_datasets(["rendered"])[0]
    usable, _ = load_descriptors(used)
    return plan.build_plan(chapters, {d.name: d for d in loaded}, {d.name: d for d in usable})


def not_counted(chapters: list[dict]) -> str:
    """The plan's closing line with ``--plan`` (which downloads nothing): the datasets and descriptors it could not
    count because their files are not on disk, which ``make book`` downloads before it plans."""
    names, used = inputs_of(chapters)
    datasets_missing = [n for n in names if n != "rendered" and not datasets_module.spec(n).is_present()]
    weights_missing = list(load_descriptors(used)[1])
    if not datasets_missing and not weights_missing:
        return "[plan] every dataset and weights file is on disk: nothing is left out"
    parts = ([f"datasets {', '.join(datasets_missing)}"] if datasets_missing else []) + (
        [f"descriptors {', '.join(weights_missing)} (weights not on disk)"] if weights_missing else [])
    return (f"[plan] not counted: {'; '.join(parts)}. `make book` downloads them first (where the network allows) "
            "and counts them in its plan before any chapter runs")


def choose_profile(spec: Path, only: list[str] | None, jobs: int, budget_min: float) -> tuple[str, dict[str, float]]:
    """The largest profile whose estimated chapter time (on ``jobs`` chapters at a time) fits ``budget_min``
    minutes, and every profile's estimate; ``quick`` when none fits."""
    from . import plan

    estimates = {}
    for profile in PROFILE_ORDER:
        lines = plan_lines(chapters_of(spec, only, profile))
        estimates[profile] = plan.wall_minutes(lines, jobs)
        if estimates[profile] <= budget_min:
            return profile, estimates
    return PROFILE_ORDER[-1], estimates


def write_build_summary(chapters: list[dict], profile: str, out: Path) -> None:
    """``book/results/build.md``, included by the first page: the profile, and which datasets and descriptors
    this build computed."""
    names, used = (set(x) for x in inputs_of(chapters))
    rows = []
    for name, ds in datasets_module.DATASETS.items():
        if name not in names:
            continue
        if not ds.is_present():
            where = "**not on this machine**: `n/a` in every table (downloaded on first use with network access)"
        elif ds.is_bundled_copy():
            where = "bundled with nvslib"
        elif isinstance(ds.source, datasets_module.RenderedSource):
            where = f"rendered by nvslib ({ds.source.n} places), not in the paper"
        else:
            where = f"from `{ds.path()}`"
        rows.append(f"| {ds.title} | {where} |")
    order = [n for n in descriptors_module.available() if n in used]
    computed = [n for n in order if descriptors_module.get(n).weights_present()]
    absent = [n for n in order if n not in computed]
    text = [f"Profile: **{profile}** ({PROFILES[profile]}); `make book BOOK_ARGS=\"--profile full\"` chooses another.", "",
            "Datasets in this build:", "", "| dataset | this build |", "|---|---|", *rows, "",
            f"Descriptors computed: {', '.join(f'`{n}`' for n in computed) or 'none'}."]
    if absent:
        text.append(f"Descriptors not computed (their published weights are not on this machine; `n/a` cells): "
                    f"{', '.join(f'`{n}`' for n in absent)}.")
    text += ["", "Whether Corridor with SAD reproduced the paper's 0.293 is stated at the top of "
             "[Table I](results/01_baseline.ipynb)."]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(text) + "\n")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Execute the chapters and build the HTML book")
    parser.add_argument("--root", default=None, help="the book folder (default: this checkout, else the working directory)")
    parser.add_argument("--spec", default=None, help="the chapter list (default: <root>/book/chapters.yml)")
    parser.add_argument("--only", nargs="*", help="run only these chapters (by name)")
    parser.add_argument("--jobs", type=int, default=None, help="chapters at a time (default: one per core)")
    parser.add_argument("--profile", choices=[*PROFILES, "auto"], default=os.environ.get(PROFILE_ENV, "auto"),
                        help="what to compute (default auto: the largest profile whose estimate fits the budget)")
    parser.add_argument("--budget", type=float, default=float(os.environ.get(BUDGET_ENV, DEFAULT_BUDGET_MIN)),
                        help=f"minutes of chapter time the auto profile may plan for (default {DEFAULT_BUDGET_MIN:g})")
    parser.add_argument("--force", action="store_true", help="re-execute chapters even when unchanged")
    parser.add_argument("--no-html", action="store_true", help="execute the chapters but skip jupyter-book")
    parser.add_argument("--plan", action="store_true",
                        help="print what the build will describe and an estimated time on this machine, then stop")
    args = parser.parse_args(argv)
    if args.root:
        os.environ[ROOT_ENV] = str(Path(args.root).expanduser().resolve())
    spec = Path(args.spec) if args.spec else book_root() / "book" / "chapters.yml"
    if not spec.is_file():
        print(f"[book] error: no chapter list at {spec}; pass --root with the book folder (the one holding _toc.yml)",
              file=sys.stderr)
        return 2
    present = datasets_module.available()
    print("[book] datasets present: " + ", ".join(f"{n}={'yes' if p else 'no'}" for n, p in present.items()), flush=True)
    print(f"[book] data root: {datasets_module.data_root()}", flush=True)
    try:
        from . import plan

        jobs = max(1, args.jobs or os.cpu_count() or 1)
        profile = args.profile
        if not args.plan:  # fetch first, so that the plan (and the auto profile) counts what will be computed
            names, used = inputs_of(chapters_of(spec, args.only, "full" if profile == "auto" else profile))
            fetch_inputs(names, used, unavailable_record())
        if profile == "auto":
            profile, estimates = choose_profile(spec, args.only, jobs, args.budget)
            print("[plan] estimates: " + ", ".join(f"{p} {m:.0f} min" for p, m in estimates.items()) +
                  f"; budget {args.budget:g} min on {jobs} chapters at a time -> profile {profile}", flush=True)
        chapters = chapters_of(spec, args.only, profile)
        print(f"[book] profile {profile}: {PROFILES[profile]}", flush=True)
        lines = plan_lines(chapters)
        print(plan.format_plan(lines, min(jobs, len(chapters) or 1)), flush=True)
        if args.plan:
            print(not_counted(chapters), flush=True)
    except NvslibError as exc:
        print(f"[book] error: {exc}", file=sys.stderr)
        return 2
    if args.plan:
        return 0
    os.environ[PROFILE_ENV] = profile  # the chapters' provenance boxes name it
    start = time.perf_counter()
    try:
        timings = run_chapters(chapters, args.jobs, args.force, plan.chapter_seconds(lines), fetch=False)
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
    if not args.no_html:
        jb = Path(sys.executable).parent / "jupyter-book"
        t0 = time.perf_counter()
        subprocess.run([str(jb), "build", str(book_root()), "--quiet"], check=True)
        print(f"[book] jupyter-book {time.perf_counter() - t0:.1f} s; HTML: {book_root() / '_build' / 'html' / 'index.html'}")
    print(f"[book] total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
