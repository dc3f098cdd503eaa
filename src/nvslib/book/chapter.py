"""What a chapter's notebook calls: its opening (quiet, reproducible output; the inputs that can be had) and the
provenance box that says what made the page and what was missing.

A missing dataset or checkpoint is a marked gap, not a failed chapter. This module never imports the build driver
(:mod:`nvslib.book.build`): a chapter's kernel needs only what it displays.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from html import escape
from pathlib import Path

from .. import datasets as datasets_module
from .. import descriptors as descriptors_module
from ..cluster import CLUSTER_ENV
from ..errors import NvslibError
from .parameters import read_back, read_back_namespace
from .profiles import PROFILE_ENV, PROFILES

UNAVAILABLE_ENV = "NVSLIB_BOOK_UNAVAILABLE"  # a JSON file: {dataset or checkpoint: why}, written once per book build
OVERRIDES_ENV = "NVSLIB_BOOK_OVERRIDES"  # a JSON object: the parameters this chapter's build overrode (--param)
_SET_UP = False  # setup_chapter has run in this kernel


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
    Calling it again in the same kernel does nothing.
    """
    import logging
    import warnings

    import pandas as pd

    global _SET_UP
    if _SET_UP:
        return
    _SET_UP = True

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
    from IPython import get_ipython

    shell = get_ipython()
    if shell is not None:  # papermill's -p strings that are lists (ks '[10, 50]') read back as lists
        read_back_namespace(shell.user_ns)


def unavailable() -> dict[str, str]:
    """What the book build already tried to fetch and could not (so a chapter does not try again)."""
    path = os.environ.get(UNAVAILABLE_ENV)
    return json.loads(Path(path).read_text()) if path and Path(path).is_file() else {}


def load_datasets(names: Sequence[str], download: bool = True):
    """Load the named datasets (registered names or folders) that can be had; returns ``(loaded, {name: reason})``.

    Every name is checked before anything is loaded; in a book build a dataset whose download already
    failed once is not tried again.
    """
    keys = {name: datasets_module.key_of(name) for name in names}  # unknown names fail here, before any work
    loaded, missing = [], {}
    failed = unavailable()
    for name in names:
        key = f"dataset:{keys[name]}"
        try:
            loaded.append(datasets_module.load(name, download=download and key not in failed))
        except NvslibError as exc:
            missing[name] = failed.get(key, str(exc))
    return loaded, missing


def load_descriptors(names: Sequence[str]):
    """Build the named descriptors whose weights are present; returns ``(usable, {name: reason})``."""
    usable, missing = [], {}
    built = [descriptors_module.get(name) for name in names]  # unknown names fail here, before any work
    failed = unavailable()
    for d in built:
        if d.weights and not d.weights_present():
            from ..descriptors.weights import WEIGHTS, path_of

            reasons = [failed[f"weights:{k}"] for k in d.weights if f"weights:{k}" in failed]
            files = ", ".join(f"{WEIGHTS[k].filename} ({WEIGHTS[k].url})" for k in d.weights)
            missing[d.name] = reasons[0] if reasons else (
                f"weights not on disk: {files}; put them in {path_of(d.weights[0]).parent} (or set NVSLIB_WEIGHTS)")
            continue
        usable.append(d)
    return usable, missing


def scene_of(name: str):
    """The registry :class:`~nvslib.datasets.Scene` of a dataset (its depth prior), without loading it."""
    return datasets_module.spec(name).scene


def load_depth_sources(names: Sequence[str]):
    """The learned depth sources whose weights are on disk; returns ``(present, {name: reason})``."""
    from ..synthesis import depth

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
        return (f"not on this machine; <code>nvslib.datasets.load(\"{name}\")</code> downloads it from "
                f"<a href=\"{spec.url}\">its official source</a> into <code>{spec.path()}</code>")
    return escape(why)


def _names(items) -> str:
    return ", ".join(f"<code>{escape(i)}</code>" for i in items) or "none"


def what_made_this(loaded, missing_datasets, used_descriptors, missing_descriptors, synthesizer=None, note: str = "",
                   missing_other: dict[str, str] | None = None):
    """The chapter's provenance as one compact admonition (the same on every chapter): what ran (each dataset,
    descriptor and synthesizer says what it is: its ``provenance()``), and a collapsed list of what was missing and how to get it.
    Returns an ``IPython.display.HTML``."""
    from IPython.display import HTML

    parts = [f"<b>Datasets:</b> {_names(d.provenance() for d in loaded)}"]
    if used_descriptors is not None:
        parts.append(f"<b>Descriptors:</b> {_names(d.provenance() for d in used_descriptors)}")
    if synthesizer is not None:
        parts.append(f"<b>Synthesizer:</b> <code>{escape(synthesizer.provenance())}</code>")
    body = "; ".join(parts) + "."
    if note:
        body += f" {note}"
    for d in loaded:
        spec = datasets_module.DATASETS.get(d.name)
        if spec is not None and not spec.in_paper:
            body += (f" <i>{escape(spec.title)}</i> is not a paper dataset ({escape(spec.citation)}); it stays out of "
                     "every comparison with the paper.")
        elif spec is None:  # a dataset folder
            body += (f" <i>{escape(d.name)}</i> is your dataset folder, not in the paper; it stays out of the paper's "
                     "averages and of every comparison with the paper.")
    overrides = json.loads(os.environ.get(OVERRIDES_ENV) or "{}")
    if overrides:
        body += (" <b>Parameters overridden for this build</b> (<code>--param</code>): "
                 + ", ".join(f"<code>{escape(k)} = {escape(json.dumps(v))}</code>" for k, v in overrides.items())
                 + "; the book's own values are in <code>book/chapters.yml</code>.")
    cluster = json.loads(os.environ.get(CLUSTER_ENV) or "{}")
    if cluster:  # python -m nvslib.book --scheduler: the heavy work ran as that cluster's tasks
        body += (f" <b>Cluster:</b> the grid cells and views ran as tasks of the dask scheduler "
                 f"<code>{escape(cluster['scheduler'])}</code> ({cluster['workers']} workers, {cluster['threads']} threads, "
                 f"{cluster['gpus']} GPUs); the tables do not depend on where a task ran.")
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


@dataclass
class Chapter:
    """A chapter's inputs, as :func:`open_chapter` found them."""

    datasets: list = field(default_factory=list)
    missing_datasets: dict = field(default_factory=dict)
    descriptors: list | None = None
    missing_descriptors: dict = field(default_factory=dict)
    synthesizer: object = None

    def provenance(self, note: str = "", missing_other: dict[str, str] | None = None, datasets=None):
        """The provenance box of these inputs (``datasets``: another list to show, e.g. a subset)."""
        return what_made_this(self.datasets if datasets is None else datasets, self.missing_datasets, self.descriptors,
                              self.missing_descriptors, self.synthesizer, note, missing_other)


def open_chapter(datasets: Sequence[str] = (), descriptors: Sequence[str] | None = None, synthesizer: str | None = None,
                 synthesizer_options: dict | None = None, download: bool = True, show: bool = True, note: str = "",
                 missing_other: dict[str, str] | None = None) -> Chapter:
    """A chapter's opening, one call: quiet, reproducible output (:func:`setup_chapter`); the datasets and
    descriptors that can be had (every name checked first); the synthesizer; and, with ``show``, the
    provenance box displayed."""
    setup_chapter()
    from ..synthesis import get as get_synthesizer

    datasets, descriptors, synthesizer_options = (read_back(v) for v in (datasets, descriptors, synthesizer_options))

    synth = get_synthesizer(synthesizer, **(synthesizer_options or {})) if synthesizer else None
    if descriptors is not None:
        [descriptors_module.get(n) for n in descriptors]  # names checked before any dataset loads
    loaded, missing = load_datasets(list(datasets), download=download)
    used, unusable = load_descriptors(list(descriptors)) if descriptors is not None else (None, {})
    chapter = Chapter(loaded, missing, used, unusable, synth)
    if show:
        from IPython.display import display

        display(chapter.provenance(note, missing_other))
    return chapter
