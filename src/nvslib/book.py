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
import subprocess
import sys
import time
from pathlib import Path

import yaml

from . import datasets as datasets_module
from . import descriptors as descriptors_module
from .errors import NvslibError

REPO = Path(__file__).resolve().parents[2]


def reproducible_output() -> None:
    """Make pandas' HTML tables byte-identical between runs.

    ``Styler`` gives every table a random CSS id and its plain-text form shows a
    memory address; both would make two builds of the same numbers differ. The
    chapters call this once: ids become a per-notebook counter, the text form a
    shape.
    """
    import itertools

    from pandas.io.formats.style import Styler

    if getattr(Styler, "_nvslib_reproducible", False):
        return
    counter = itertools.count()
    original = Styler.__init__

    def __init__(self, *args, uuid=None, **kwargs):
        original(self, *args, uuid=uuid or f"nvs{next(counter):03d}", **kwargs)

    Styler.__init__ = __init__
    Styler.__repr__ = lambda self: f"<Styler {self.data.shape[0]} x {self.data.shape[1]}>"
    Styler._nvslib_reproducible = True


def load_datasets(names, download: bool = True):
    """Load the named datasets that can be had; returns ``(loaded, {name: reason})``."""
    loaded, missing = [], {}
    for name in names:
        try:
            loaded.append(datasets_module.load(name, download=download))
        except NvslibError as exc:
            missing[name] = str(exc)
    return loaded, missing


def load_descriptors(names):
    """Build the named descriptors whose weights are present; returns ``(usable, {name: reason})``."""
    usable, missing = [], {}
    for name in names:
        try:
            d = descriptors_module.get(name)
        except NvslibError as exc:
            missing[name] = str(exc)
            continue
        if d.weights and not d.weights_present():
            missing[name] = f"published weights not present ({', '.join(d.weights)}); see the Descriptors page"
            continue
        usable.append(d)
    return usable, missing


def scene_of(name: str):
    """The registry :class:`~nvslib.datasets.Scene` of a dataset (its depth prior), without loading it."""
    return datasets_module.spec(name).scene


def load_depth_sources(names):
    """The learned depth sources whose weights are on disk; returns ``(present, {name: reason})``."""
    from .synthesis import depth

    present, missing = [], {}
    for name in names:
        try:
            ok = depth.weights_present(name)
        except NvslibError as exc:
            missing[name] = str(exc)
            continue
        if ok:
            present.append(name)
        else:
            missing[name] = (f"its weights ({depth.default_model(name)}) are not on disk; they download from "
                             f"https://huggingface.co/{depth.default_model(name)} on first use with network access "
                             "(`pip install 'nvslib[torch,depth]'`)")
    return present, missing


def provenance(loaded, missing_datasets, used_descriptors, missing_descriptors, synthesizer=None) -> str:
    """A Markdown paragraph saying what made this chapter."""
    lines = [
        f"**Datasets present:** {', '.join(d.name for d in loaded) or 'none'}.",
        f"**Descriptors:** {', '.join(d.name for d in used_descriptors) or 'none'}.",
    ]
    if synthesizer is not None:
        lines.append(f"**Synthesizer:** `{synthesizer!r}`.")
    for name, why in missing_datasets.items():
        short = why.split(": put the")[0] if ": put the" in why else why
        if short.startswith("could not download"):
            short = short.split(" (")[0] + " (no network access, or the server refused)"
        lines.append(f"- *Dataset `{name}` missing* (shown as n/a): {short}. "
                     f"`nvslib.datasets.load('{name}')` downloads it, or see `nvslib datasets`.")
    for name, why in missing_descriptors.items():
        lines.append(f"- *Descriptor `{name}` not run* (shown as n/a): {why}")
    return "\n\n".join(lines)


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
    path.write_text(json.dumps(nb, indent=1))


def run_chapters(spec: Path, only: list[str] | None = None) -> list[dict]:
    import papermill

    chapters = yaml.safe_load(spec.read_text())["chapters"]
    done = []
    for chapter in chapters:
        if only and chapter["name"] not in only:
            continue
        source, output = REPO / chapter["notebook"], REPO / chapter["output"]
        output.parent.mkdir(parents=True, exist_ok=True)
        start = time.perf_counter()
        print(f"[book] {chapter['name']}: {source.name} -> {output.relative_to(REPO)}", flush=True)
        papermill.execute_notebook(str(source), str(output), parameters=chapter.get("parameters", {}),
                                   kernel_name="python3", progress_bar=False, cwd=str(REPO))
        _tag_cells(output)
        done.append({"chapter": chapter["name"], "seconds": round(time.perf_counter() - start, 1)})
    return done


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Execute the chapters and build the HTML book")
    parser.add_argument("--spec", default=str(REPO / "book" / "chapters.yml"))
    parser.add_argument("--only", nargs="*", help="run only these chapters (by name)")
    parser.add_argument("--no-html", action="store_true", help="execute the chapters but skip jupyter-book")
    args = parser.parse_args(argv)
    present = datasets_module.available()
    print("[book] datasets present: " + ", ".join(f"{n}={'yes' if p else 'no'}" for n, p in present.items()), flush=True)
    print(f"[book] data root: {datasets_module.data_root()}", flush=True)
    start = time.perf_counter()
    timings = run_chapters(Path(args.spec), args.only)
    for t in timings:
        print(f"[book] {t['chapter']}: {t['seconds']} s")
    if not args.no_html:
        jb = Path(sys.executable).parent / "jupyter-book"
        subprocess.run([str(jb), "build", str(REPO), "--quiet"], check=True)
        print(f"[book] HTML: {REPO / '_build' / 'html' / 'index.html'}")
    print(f"[book] total {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
