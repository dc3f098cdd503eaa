"""How the build runs one chapter: its notebook through papermill in a process of its own, its cells tagged for
the page (:func:`_run_one`); and what a chapter's start costs when run that way (:func:`seconds_of_chapter_start`,
the plan's start of every chapter)."""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from pathlib import Path

from .. import __version__
from ..calibration import calibrated, threads_calibrated_for
from ..errors import NvslibError
from ..stopping import process_pool
from .chapter import OVERRIDES_ENV

ROOT_ENV = "NVSLIB_BOOK_ROOT"  # the book folder (``_toc.yml``, ``book/``, ``notebooks/``); chapters' kernels inherit it


def book_root() -> Path:
    """The book folder: ``$NVSLIB_BOOK_ROOT`` (``--root``), else this source checkout, else the working directory."""
    if os.environ.get(ROOT_ENV):
        return Path(os.environ[ROOT_ENV]).expanduser().resolve()
    checkout = Path(__file__).resolve().parents[3]
    return checkout if (checkout / "_toc.yml").is_file() else Path.cwd()


def _tag_cells(path: Path, title: str | None = None) -> None:
    """Hide papermill's injected-parameters cell and all code (one click shows it); papermill's record of the
    notebook's paths made relative to the book's root;
    drop the notebook's default-parameters cell (the injected cell says what ran); with ``title`` (the
    chapter's ``title`` in ``book/chapters.yml``: one notebook serving two pages), make it the page's heading."""
    nb = json.loads(path.read_text())
    record = nb.get("metadata", {}).get("papermill", {})
    for key in ("input_path", "output_path"):  # the book's own paths, not the builder's file system (pages can be published)
        if record.get(key):
            record[key] = os.path.relpath(record[key], book_root()) if Path(record[key]).is_absolute() else record[key]
    if title:
        first = next(c for c in nb["cells"] if c["cell_type"] == "markdown")
        lines = "".join(first["source"]).split("\n")
        first["source"] = "\n".join([f"# {title}"] + (lines[1:] if lines[0].startswith("# ") else lines))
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


def _run_one(chapter: dict, log_dir: str, threads: int) -> dict:
    """Execute one chapter with papermill (in a worker process); its log goes to a file."""
    import papermill

    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(threads)  # chapters run side by side: no oversubscription
    os.environ["MPLBACKEND"] = "module://matplotlib_inline.backend_inline"  # figures into the page, whatever the shell set
    log = Path(log_dir) / f"{chapter['name']}.log"
    log.write_text("")
    os.environ["NVSLIB_BUILD_LOG"] = str(log)
    os.environ[OVERRIDES_ENV] = json.dumps(chapter.get("overrides", {}))  # the provenance box names them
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
    _tag_cells(tmp, chapter.get("title"))
    os.replace(tmp, output)
    return {"chapter": chapter["name"], "ok": True, "seconds": time.perf_counter() - start, "log": str(log)}


CHAPTER_START_VERSION = 1  # the stub chapter below; a change of it re-measures
CHAPTER_START_CODE = (  # what every chapter opens with: the imports and open_chapter's provenance box, and a table
    "import pandas as pd\n\nfrom nvslib import book, experiment, tables\n\n"
    "chapter = book.open_chapter(datasets, download=False)\npd.DataFrame({'chapter': ['start']})")


def seconds_of_chapter_start(side_by_side: int = 1) -> float:
    """Seconds a chapter that computes nothing takes in a build: ``side_by_side`` copies of a stub chapter (a
    parameters cell and :data:`CHAPTER_START_CODE`) run at once, each as the build runs a chapter
    (:func:`_run_one`: its own process, papermill, a fresh kernel, the chapters' thread count), as chapters start
    beside each other; the mean of their times in a second round (the first warms the files up), measured once
    and cached (:mod:`nvslib.calibration`). The plan adds it to every chapter (:func:`nvslib.plan.build_plan`)."""
    import multiprocessing

    import nbformat
    import papermill

    if multiprocessing.current_process().daemon:
        raise NvslibError("a chapter's start is measured by the machine that runs the chapters (it starts stub chapters' "
                          "processes), not in a daemonic process such as a dask worker under its nanny: pass the "
                          "building machine's measure (nvslib.book.inputs.plan_lines(..., start_s=...))")
    copies = max(1, int(side_by_side))
    threads = threads_calibrated_for() or max(1, (os.cpu_count() or 1) // copies)

    def measure() -> float:
        with tempfile.TemporaryDirectory() as folder:
            stub = Path(folder) / "chapter_start.ipynb"
            parameters = nbformat.v4.new_code_cell("datasets = []")
            parameters.metadata["tags"] = ["parameters"]
            nbformat.write(nbformat.v4.new_notebook(cells=[parameters, nbformat.v4.new_code_cell(CHAPTER_START_CODE)],
                                                    metadata={"kernelspec": {"name": "python3", "language": "python",
                                                                             "display_name": "Python 3"}}), stub)
            chapters = [{"name": f"chapter-start-{i}", "notebook": str(stub), "output": str(Path(folder) / f"out{i}.ipynb"),
                         "parameters": {"datasets": []}} for i in range(copies)]
            with process_pool(copies) as pool:
                for _ in range(2):  # the first round untimed, as every calibration: a first kernel reads cold files
                    results = list(pool.map(_run_one, chapters, [folder] * copies, [threads] * copies))
            failed = [r for r in results if not r["ok"]]
            if failed:
                tail = " | ".join(Path(failed[0]["log"]).read_text().splitlines()[-3:])
                raise NvslibError(f"the plan's stub chapter (a kernel's start and the chapters' imports) failed: "
                                  f"{failed[0]['error']} ({tail or 'its log is empty'}); check that `make setup` has "
                                  "run (it installs the python3 kernel this environment's chapters run in)")
        return sum(r["seconds"] for r in results) / copies

    fields = {"version": CHAPTER_START_VERSION, "side_by_side": copies, "nvslib": __version__,
              "python": platform.python_version(), "papermill": papermill.__version__}
    return calibrated("chapter-start", fields, "seconds", measure)
