"""What a book build will cost, before it starts: images to describe per chapter and descriptor, how many the
cache already holds, and an estimated time on this machine from a short calibration of each descriptor.

``python -m nvslib.book --plan`` prints the plan and stops; ``make book`` prints it first. Counts follow each
chapter's parameters in ``book/chapters.yml``: the base images of every dataset present, and the injected views
(seeds x levels or angles x injected sets x the largest k, nested samples share their views). Chapters share work
through the caches (a dataset's base features and matrix per descriptor configuration, the views of one draw and
their features and scored blocks): :func:`nvslib.scheduling.shared_once` counts each piece once, for the first
chapter in the build's launch order that computes it, and shows the later ones' part as ``shared``; a grid row's
own work (its metrics, its views' features read back) is each chapter's unless an earlier one computed the same
row. The time of each piece is :mod:`nvslib.calibration`'s, measured on this machine.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from . import calibration
from .work import Work, chapter_inputs, panel_work, work_of

CHAPTER_START = "(chapter start)"  # a chapter's own line for its kernel's start and imports (calibrated)


@dataclass(frozen=True)
class Line:
    chapter: str
    dataset: str
    descriptor: str
    images: int
    cached: int
    seconds_per_image: float
    pairs: int = 0  # (reference, query) pairs scored: the base matrix and every view's new row or column
    seconds_per_pair: float = 0.0
    # what of this line other chapters may compute too, as (key, count): images, a prefix of a key's list (a smaller
    # draw is the start of a larger one), and pairs, one block per key; read by shared_once()
    image_work: tuple = ()
    pair_work: tuple = ()
    shared_images: int = 0  # of images - cached: made or described by an earlier chapter (shared_once)
    shared_pairs: int = 0
    processes: int = 1  # the chapter's own worker processes (n_jobs) that share this line's work
    serial: bool = False  # done in the chapter's own process, not shared out over its worker processes

    @property
    def seconds(self) -> float:
        """The line's time in this build: what no earlier chapter in the launch order computes, over its processes."""
        return ((self.images - self.cached - self.shared_images) * self.seconds_per_image
                + (self.pairs - self.shared_pairs) * self.seconds_per_pair) / (1 if self.serial else self.processes)


COSTS = {  # seconds per unit of each kind of work (nvslib.work.KINDS), and per pair or row where it has them
    "describe": lambda w: (calibration.seconds_per_image(w.by, w.shape, sample=w.sample),
                           calibration.seconds_per_row_pair(w.by, w.shape, w.queries, sample=w.sample) if w.pairs else 0.0),
    "view": lambda w: (calibration.seconds_per_view(w.by, w.on), 0.0),
    "exact": lambda w: (calibration.seconds_per_exact_view(w.by), 0.0),
    "lookup": lambda w: (calibration.seconds_per_view_check(w.on), 0.0),
    "read": lambda w: (calibration.seconds_per_feature_read(w.by, w.shape), 0.0),
    "row": lambda w: (calibration.seconds_per_feature_read(w.by, w.shape), calibration.seconds_per_grid_row(w.on)),
    "panel": lambda w: (calibration.seconds_per_figure_panel(), 0.0),
    "measured": lambda w: (w.by(), 0.0),
}


def line_of(chapter: str, work: Work, processes: int = 1) -> Line:
    """A chapter's unit of work as a plan line: its counts, timed by the calibration of its kind (:data:`COSTS`)."""
    per_unit, per_pair = COSTS[work.kind](work)
    return Line(chapter, work.dataset, work.label, work.count, work.cached, per_unit, work.pairs, per_pair,
                work.image_work, work.pair_work, processes=processes, serial=work.serial)


def build_plan(chapters: list[dict], loaded: dict, usable: dict, start_s: float = 0.0) -> list[Line]:
    """One :class:`Line` per unit of work of each chapter's ``study`` (:func:`nvslib.work.work_of`, with the chapter's
    parameters, the datasets present ``loaded`` and the descriptors ``usable``, by name), its ``figures``' panels,
    and its start, ``start_s`` seconds in its own process (the build's is a stub chapter's,
    :func:`nvslib.book.runner.seconds_of_chapter_start`). A chapter with its own worker processes (``n_jobs``) shares
    its work out over them."""
    lines = []
    for chapter in chapters:
        p = chapter.get("parameters", {})
        processes = max(1, int(p.get("n_jobs", 1) or 1))
        datasets, descriptors = chapter_inputs(p, loaded, usable)
        works = [*work_of(chapter.get("study"), p, loaded, usable),
                 *panel_work(chapter.get("figures", []), p, len(datasets), len(descriptors))]
        lines += [Line(chapter["name"], "-", CHAPTER_START, 1, 0, start_s, serial=True, processes=processes),
                  *(line_of(chapter["name"], w, processes) for w in works)]
    return lines


JUPYTER_BOOK_S_PER_PAGE = 0.45  # jupyter-book build of the executed book: 16.2-21.0 s for its 42 pages (the API pages import
# the library for autodoc) in cold builds here; 3.5 and 4.2 s for the 17 pages before the guide and the API reference


def html_line(pages: int) -> Line:
    """Jupyter Book's own build of ``pages`` pages, after the chapters (its own line in the plan)."""
    return Line("(jupyter-book)", "-", "(html)", pages, 0, JUPYTER_BOOK_S_PER_PAGE)


def toc_pages(toc) -> int:
    """The pages of a Jupyter Book table of contents (``_toc.yml``): its root and every ``file`` entry."""
    import yaml

    text = yaml.safe_load(open(toc).read()) if os.path.isfile(toc) else {}
    count = lambda node: (1 if isinstance(node, dict) and "file" in node else 0) + sum(
        count(v) for v in (node.values() if isinstance(node, dict) else node if isinstance(node, list) else []))
    return (1 if text.get("root") else 0) + count(text)


def total_seconds(lines: list[Line]) -> float:
    """Describing, views and matching of every line, and each chapter's start (its own line)."""
    return sum(line.seconds for line in lines)


def time_left(estimates: dict[str, float], finished: dict[str, float], jobs: int) -> str:
    """One line for the build log after a chapter: the chapters left and their estimated minutes, the
    plan's estimate scaled by how long the finished chapters took against theirs (``finished``: seconds)."""
    left = [c for c in estimates if c not in finished]
    planned = sum(estimates[c] for c in finished if c in estimates)
    taken = sum(s for c, s in finished.items() if c in estimates)
    ratio = taken / planned if planned > 0 and taken > 0 else 1.0
    minutes = sum(estimates[c] for c in left) * ratio / 60 / max(1, min(jobs, len(left) or 1))
    if not left:
        return "no chapter left"
    return (f"{len(left)} chapter(s) left, about {minutes:.0f} min on {max(1, min(jobs, len(left)))} at a time "
            f"(the plan x {ratio:.2f}, as the chapters so far compared with it)")


def against_measured(estimates: dict[str, float], finished: dict[str, float], total: bool = True) -> str:
    """The build log's last table: each chapter run, its plan and its measured seconds and their ratio (longest
    plan first), and (``total``) the totals; the plan is held to 30% a chapter and 20% in all."""
    import pandas as pd

    names = sorted((c for c in finished if c in estimates), key=lambda c: -estimates[c])
    table = pd.DataFrame({"plan (s)": [estimates[c] for c in names], "measured (s)": [finished[c] for c in names]},
                         index=pd.Index(names, name="chapter" if total else "step"))
    if total:
        table.loc["(all)"] = table.sum()
    table["x plan"] = table["measured (s)"] / table["plan (s)"]
    return table.round({"plan (s)": 1, "measured (s)": 1, "x plan": 2}).to_string()


def _duration(minutes: float) -> str:
    """``"25 min"``, or seconds under a minute (a small build is not "0 min")."""
    return f"{minutes:.0f} min" if minutes >= 1 else f"{minutes * 60:.0f} s"


def format_plan(lines: list[Line], jobs: int, wall_s: float | None = None) -> str:
    """The plan as the table ``make book`` prints, with the total and (``wall_s``: the schedule's,
    :func:`nvslib.scheduling.wall_seconds`) the wall-clock estimate."""
    import pandas as pd

    if not lines:
        return "[plan] nothing to describe (no dataset present)"
    frame = pd.DataFrame([{"chapter": l.chapter, "dataset": l.dataset, "descriptor": l.descriptor, "images": l.images,
                           "cached": l.cached, "shared": l.shared_images, "s/image": l.seconds_per_image,
                           "pairs": l.pairs - l.shared_pairs, "match (min)": (l.pairs - l.shared_pairs) * l.seconds_per_pair / l.processes / 60,
                           "estimate (min)": l.seconds / 60} for l in lines])
    frame.loc[frame.descriptor == CHAPTER_START, "images"] = 0  # a start is no image: its line shows its seconds only
    # a descriptor's line describes; a "(views: ...)" or "(traverses: ...)" line makes images; the other lines in
    # parentheses are their own work (feature read-backs, look-ups, grid rows, a chapter's start or fixed studies)
    described = frame[~frame.descriptor.str.startswith("(")]
    made = frame[frame.descriptor.str.startswith(("(views", "(traverses"))]
    by_chapter = frame.groupby("chapter", sort=False)[["images", "cached", "shared", "pairs", "estimate (min)"]].sum()
    total = total_seconds(lines) / 60
    text = [by_chapter.to_string(float_format=lambda v: f"{v:.1f}"), "",
            frame.groupby("descriptor", sort=False)[["images", "cached", "shared", "s/image", "match (min)", "estimate (min)"]]
            .agg({"images": "sum", "cached": "sum", "shared": "sum", "s/image": "mean", "match (min)": "sum", "estimate (min)": "sum"})
            .to_string(float_format=lambda v: f"{v:.3f}"), "",
            f"[plan] at most {described['images'].sum():,} images to describe ({described['cached'].sum():,} of them cached, "
            f"{described['shared'].sum():,} described by an earlier chapter), {made['images'].sum():,} views to make "
            f"({made['shared'].sum():,} made by an earlier chapter) and "
            f"{frame['pairs'].sum():,} pairs to score: about {_duration(total)} of chapter time"
            + (", Jupyter Book's build included" if any(l.chapter == html_line(0).chapter for l in lines) else "")
            + (f"; {_duration(wall_s / 60)} of wall time on {jobs} chapters at a time (the shared bases first, "
               "then the chapters longest first, each on its own processes' slots)" if wall_s is not None else "")]
    return "\n".join(text)
