"""What a book build will cost, before it starts: images to describe per chapter and descriptor, how many the
cache already holds, and an estimated time on this machine from a short calibration of each descriptor.

``python -m nvslib.book --plan`` prints the plan and stops; ``make book`` prints it first. Counts follow each
chapter's parameters in ``book/chapters.yml``: the base images of every dataset present, and the injected views
(seeds x levels or angles x injected sets x the largest k, nested samples share their views). Chapters share work
through the caches (a dataset's base features and matrix per descriptor configuration, the views of one draw and
their features and scored blocks): :func:`nvslib.scheduling.shared_once` counts each piece once, for the first
chapter in the build's launch order that computes it, and shows the later ones' part as ``shared``. The
calibration describes a few synthetic images at the dataset's image size with each descriptor whose weights are
present, once per (descriptor configuration, size, thread count), cached in
``<cache>/calibration/``.
"""

from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

CALIBRATION_IMAGES = 3
INJECTED_SETS = {"query_vs_reference": 2}  # chapters that inject into both the query and the reference set


CHAPTER_OVERHEAD_S = 3.0  # a kernel's start and imports: a chapter with nothing to compute took 2.8-2.9 s here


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

    @property
    def seconds(self) -> float:
        """The line's time in this build: what no earlier chapter in the launch order computes."""
        return ((self.images - self.cached - self.shared_images) * self.seconds_per_image
                + (self.pairs - self.shared_pairs) * self.seconds_per_pair)

    @property
    def alone_seconds(self) -> float:
        """The line's time were its chapter the only one (what orders the chapters before sharing is known)."""
        return (self.images - self.cached) * self.seconds_per_image + self.pairs * self.seconds_per_pair


AUGMENT_ARMS = 3  # the extra-views chapter's arms on a real dataset: synthetic (prior), duplicates, far places


def injected_views(chapter: str, parameters: dict, n_query: int) -> int:
    """Views one chapter injects into one dataset (the largest k of each draw; nested draws share views),
    or, for the extra-views chapter (``per_place``), the views it adds to the references."""
    if "per_place" in parameters:
        places = min(parameters.get("places", n_query), n_query)
        arms = AUGMENT_ARMS + len(parameters.get("learned_depth", []))
        return places * parameters["per_place"] * len(parameters.get("seeds", [0])) * arms
    ks = parameters.get("ks", parameters.get("grid_ks", [parameters.get("k", 0)]))
    k = min(max(ks or [0]), n_query)
    if not k:
        return 0
    seeds = len(parameters.get("seeds", [parameters.get("seed", 0)]))
    variants = (len(parameters["levels"]) if "levels" in parameters else len(parameters["grid_levels"]) if "grid_levels" in parameters
                else len(parameters["angles"]) if "angles" in parameters else 1)
    return seeds * variants * INJECTED_SETS.get(chapter, 1) * k


def injection_draws(chapter: str, parameters: dict, sizes: dict[str, int]) -> list[tuple[str, str, int, list[int]]]:
    """``(target, level, seed, ks)`` of every draw a grid-like chapter injects (``sizes``: images per target set;
    each k at most that): the draws that :func:`nvslib.experiment.injection_plan` makes, nested in k."""
    ks = parameters.get("grid_ks", parameters.get("ks", [parameters.get("k", 0)]))
    if not ks or not max(ks):
        return []
    targets = parameters.get("targets") or (["query", "reference"] if INJECTED_SETS.get(chapter, 1) == 2 else
                                            [parameters.get("target", "query")])
    levels = (parameters["grid_levels"] if "grid_levels" in parameters else parameters["levels"] if "levels" in parameters
              else [f"angle {a}" for a in parameters["angles"]] if "angles" in parameters else [parameters.get("level", "")])
    seeds = parameters.get("seeds", [parameters.get("seed", 0)])
    return [(t, str(level), int(seed), sorted({min(k, sizes[t]) for k in ks if k}))
            for t in targets for level in levels for seed in seeds]


def where_measured() -> str:
    """The machine a calibration describes: this host, and whether it runs as a dask worker (a cluster's plan
    calibrates on a worker, :func:`nvslib.book.inputs.cluster_plan_line`)."""
    import socket

    try:
        from distributed import get_worker

        get_worker()
        return f"{socket.gethostname()} (dask worker)"
    except (ImportError, ValueError):
        return socket.gethostname()


_chapter_threads: list[int] = []  # set by chapter_threads(): the thread count the chapters will run with


@contextmanager
def chapter_threads(threads: int):
    """Calibrate as the chapters will run: ``threads`` threads for BLAS/OpenMP, OpenCV and torch (the book runs
    ``jobs`` chapters side by side, each with cores / jobs threads). The calibration cache is keyed by it."""
    from threadpoolctl import threadpool_limits

    import cv2

    before = cv2.getNumThreads()
    _chapter_threads.append(threads)
    try:
        cv2.setNumThreads(threads)
        with threadpool_limits(limits=threads):
            yield
    finally:
        _chapter_threads.pop()
        cv2.setNumThreads(before)


def _calibrated(stem: str, fields: dict, quantity: str, measure) -> float:
    """``measure()`` once per (``fields``, thread count, :func:`where_measured`), cached in
    ``<cache>/calibration/<stem>-<key>.json``."""
    from .cache import atomic_write, stable_hash
    from .paths import cache_dir

    threads = str(_chapter_threads[-1]) if _chapter_threads else os.environ.get("OMP_NUM_THREADS") or str(os.cpu_count())
    key = stable_hash({**fields, "threads": threads, "where": where_measured()})
    path = cache_dir() / "calibration" / f"{stem}-{key}.json"
    if path.is_file():
        return json.loads(path.read_text())[quantity]
    value = measure()
    atomic_write(path, lambda tmp: tmp.write_text(json.dumps({quantity: value})))
    return value


def seconds_per_image(descriptor, shape: tuple[int, int]) -> float:
    """Seconds to describe one image of ``shape`` (H, W) with ``descriptor``, measured once and cached."""

    def measure() -> float:
        rng = np.random.default_rng(0)
        images = [rng.integers(0, 256, (*shape, 3), dtype=np.uint8) for _ in range(CALIBRATION_IMAGES + 1)]
        descriptor.describe(images[:1])  # warm-up: lazy model loading, first-call allocation
        start = time.perf_counter()
        descriptor.describe(images[1:])
        return (time.perf_counter() - start) / CALIBRATION_IMAGES

    fields = {"descriptor": descriptor.name, "config": descriptor.config_hash, "shape": list(shape)}
    return _calibrated(descriptor.name, fields, "seconds_per_image", measure)


MATCH_BLOCK = 24  # calibration features tiled to a 24 x 24 block: per-pair cost without per-call overhead


def seconds_per_pair(descriptor, shape: tuple[int, int]) -> float:
    """Seconds to score one (reference, query) pair with ``descriptor``'s own matching (a cosine for a holistic
    descriptor, region or patch matching for CoHOG and Patch-NetVLAD), measured once on a block of
    calibration features and cached."""

    def measure() -> float:
        rng = np.random.default_rng(1)
        features = descriptor.describe([rng.integers(0, 256, (*shape, 3), dtype=np.uint8) for _ in range(CALIBRATION_IMAGES)])
        block = np.concatenate([features] * -(-MATCH_BLOCK // len(features)))[:MATCH_BLOCK]
        descriptor.pairwise_similarity(block[:2], block[:2])  # warm-up
        start = time.perf_counter()
        descriptor.pairwise_similarity(block, block)
        return (time.perf_counter() - start) / MATCH_BLOCK**2

    fields = {"descriptor": descriptor.name, "config": descriptor.config_hash, "shape": list(shape), "block": MATCH_BLOCK}
    return _calibrated(f"match-{descriptor.name}", fields, "seconds_per_pair", measure)


def seconds_per_view(synthesizer, dataset) -> float:
    """Seconds to synthesise one view of ``dataset`` (a medium-level viewpoint), measured once and cached."""
    from .synthesis import Viewpoint

    def measure() -> float:
        bound = synthesizer.bind(dataset)
        image = dataset.query_image(0)
        bound.synthesize(image, Viewpoint(5.0, 5.0, 0.1), seed=0)  # warm-up: compilation, priors
        start = time.perf_counter()
        for i in range(CALIBRATION_IMAGES):
            bound.synthesize(image, Viewpoint(6.0 + i, 7.0, 0.15), seed=i)
        return (time.perf_counter() - start) / CALIBRATION_IMAGES

    fields = {"synthesizer": synthesizer.config_hash, "dataset": dataset.name, "n": dataset.n_query}
    return _calibrated(f"view-{synthesizer.name}", fields, "seconds_per_view", measure)


def seconds_per_exact_view() -> float:
    """Seconds to ray-cast one exact view of the rendered street from a moved camera (the extra-views
    chapter's oracle), measured once and cached."""
    from . import street
    from .synthesis import Motion

    def measure() -> float:
        street.exact_view(0, Motion(0.3, 0.0, 1.0))  # warm-up: compilation, textures
        start = time.perf_counter()
        for i in range(CALIBRATION_IMAGES):
            street.exact_view(i + 1, Motion(0.2 + 0.1 * i, 0.0, 2.0))
        return (time.perf_counter() - start) / CALIBRATION_IMAGES

    return _calibrated("view-exact", {"shape": list(street.SHAPE), "street": street.VERSION}, "seconds_per_view", measure)


STREET_ARMS_RENDERED = 2  # the extra-views chapter's street arms that synthesise: prior depth, true depth
STREET_ARMS_COPIED = 2  # duplicates and far places: existing images (their features are cached by content)


def street_lines(chapter: str, parameters: dict, street, usable: dict) -> list[Line]:
    """The extra-views chapter's rendered-street part (``query_offsets``): per query traverse the first
    ``places`` places, ``per_place`` views per place and seed for each arm; views by the warp synthesizer
    (prior and true depth, and each learned depth source present), exact renders for the oracle and for the
    query traverses other than the registered dataset's."""
    from . import synthesis
    from .street import QUERY_LATERAL
    from .synthesis import depth as depth_sources

    places = min(parameters.get("places", street.n_reference), street.n_reference)
    views = places * parameters.get("per_place", 1) * len(parameters.get("seeds", [0]))
    offsets = len(parameters.get("query_offsets", [0.0]))
    # the traverse at the registered offset, all places, is the rendered dataset itself (made when it is loaded)
    registered = places == street.n_reference and any(abs(o - QUERY_LATERAL) < 1e-9 for o in parameters.get("query_offsets", [0.0]))
    traverses = (offsets - registered) * places  # the other query traverses, rendered by the chapter
    learned = [n for n in parameters.get("learned_depth", []) if depth_sources.weights_present(n)]
    synthesised = (STREET_ARMS_RENDERED + len(learned)) * views
    warp = synthesis.get("warp")
    lines = [Line(chapter, "rendered street", "(views: warp)", synthesised, 0, seconds_per_view(warp, street)),
             Line(chapter, "rendered street", "(views: exact)", views + traverses, 0, seconds_per_exact_view())]
    shape = street.reference_image(0).shape[:2]
    base = list(street.reference_paths[:places])
    arms, seeds = STREET_ARMS_RENDERED + len(learned) + 1 + STREET_ARMS_COPIED, len(parameters.get("seeds", [0]))
    # per query traverse, each (arm, seed) scores the references and that arm's views against the queries
    scored = offsets * places * (arms * seeds * places + synthesised + views + STREET_ARMS_COPIED * views)
    for name in parameters.get("descriptors_used", []):
        if name in usable:
            d = usable[name].bind(street)  # as the chapter uses it (DenseVLAD learns its vocabulary, cached)
            cached = cached_count(d, base)
            # the registered traverse (its references and queries) is the rendered dataset the grid chapters describe
            work = ((("base", street.name, d.config_hash), 2 * places - cached),) if registered else ()
            lines.append(Line(chapter, "rendered street", name, places + offsets * places + synthesised + views,
                              cached, seconds_per_image(d, shape), scored, seconds_per_pair(d, shape), image_work=work))
    return lines


FIDELITY_PIVOTS = 4  # the street study's distinct true views per viewpoint: one per depth its synthesizers orbit about
FIDELITY_SHAPE = (120, 160)  # nvslib.fidelity.rendered_study's image size


def fidelity_lines(chapter: str, parameters: dict, usable: dict) -> list[Line]:
    """The fidelity chapter's street study (:func:`nvslib.fidelity.rendered_study`): per position one source render;
    per position and viewpoint (each angle in azimuth and in elevation) every synthesizer's view and a true render
    per orbit pivot; each descriptor describes every (view, truth) pair and each (source, truth) once."""
    from . import fidelity, synthesis
    from .datasets import load
    from .synthesis import depth as depth_sources

    positions, viewpoints = len(parameters.get("positions", [])), 2 * len(parameters.get("angles", []))
    learned = [n for n in parameters.get("learned_depth", []) if depth_sources.weights_present(n)]
    views = positions * viewpoints * len(fidelity.street_synthesizers(learned))
    truths = positions * (1 + viewpoints * FIDELITY_PIVOTS)
    town = load("rendered")
    lines = [Line(chapter, "rendered street", "(views: exact)", truths, 0, seconds_per_exact_view()),
             Line(chapter, "rendered street", "(views: warp)", views, 0, seconds_per_view(synthesis.get("warp"), town))]
    for name in parameters.get("descriptors_used", []):
        if name in usable:
            described = 2 * views + 2 * positions * viewpoints * FIDELITY_PIVOTS
            lines.append(Line(chapter, "rendered street", name, described, 0, seconds_per_image(usable[name].bind(town), FIDELITY_SHAPE)))
    return lines


def cached_count(descriptor, paths) -> int:
    """How many of ``paths`` the feature cache already holds for ``descriptor``."""
    from .cache import file_hash
    from .features import feature_cache

    store = feature_cache(descriptor)
    return sum(store.path(file_hash(p)).is_file() for p in paths)


def build_plan(chapters: list[dict], loaded: dict, usable: dict) -> list[Line]:
    """One :class:`Line` per (chapter, dataset present, descriptor usable)."""
    from .images import load_image

    lines = []
    for chapter in chapters:
        p = chapter.get("parameters", {})
        if "query_offsets" in p and "rendered" in loaded:
            lines += street_lines(chapter["name"], p, loaded["rendered"], usable)
        if "positions" in p and "angles" in p:
            lines += fidelity_lines(chapter["name"], p, usable)
        names = p.get("datasets") or ([p["dataset"]] if "dataset" in p else [])
        used = p.get("descriptors_used") or ([p["descriptor_name"]] if "descriptor_name" in p else [])
        for name in names:
            ds = loaded.get(name)
            if ds is None:
                continue
            shape = load_image(ds.query_paths[0]).shape[:2]
            base = [*ds.reference_paths, *ds.query_paths]
            sizes = {"query": ds.n_query, "reference": ds.n_reference}
            draws = [] if "per_place" in p else injection_draws(chapter["name"], p, sizes)
            views = sum(max(ks) for *_, ks in draws) if draws else injected_views(chapter["name"], p, ds.n_query)
            synth = None
            if views and "synthesizer_name" in p:
                from . import synthesis

                synth = synthesis.get(p["synthesizer_name"], **p.get("synthesizer_options", {}))
                made = tuple((("views", name, synth.name, synth.config_hash, *draw[:3]), max(draw[3])) for draw in draws)
                lines.append(Line(chapter["name"], name, f"(views: {synth.name})", views, 0, seconds_per_view(synth, ds),
                                  image_work=made))
            for d in used:
                if d not in usable:
                    continue
                descriptor = usable[d].bind(ds)  # as the chapters use it (DenseVLAD learns its vocabulary, cached)
                cached = cached_count(descriptor, base)
                other = {"query": ds.n_reference, "reference": ds.n_query}  # a view's new column or row
                view_key = (name, synth.name, synth.config_hash) if synth is not None else (chapter["name"], name)
                image_work = ((("base", name, descriptor.config_hash), len(base) - cached),
                              *((("features", *view_key, descriptor.config_hash, *draw[:3]), max(draw[3])) for draw in draws))
                pair_work = ((("base", name, descriptor.config_hash), ds.n_reference * ds.n_query),
                             *((("block", *view_key, descriptor.config_hash, *draw[:3], k), k * other[draw[0]])
                               for draw in draws for k in draw[3]))
                pairs = (sum(n for _, n in pair_work) if draws
                         else ds.n_reference * ds.n_query + views * max(ds.n_reference, ds.n_query))
                lines.append(Line(chapter["name"], name, d, len(base) + views, cached, seconds_per_image(descriptor, shape),
                                  pairs, seconds_per_pair(descriptor, shape), image_work=image_work,
                                  pair_work=() if "per_place" in p else pair_work))  # extra views: scored row by row, uncached
        if "query_index" in p and "synthesizer_name" in p:  # the novel-views chapter: one view per level and dataset
            from . import synthesis

            synth = synthesis.get(p["synthesizer_name"], **p.get("synthesizer_options", {}))
            for name in (n for n in names if n in loaded):
                lines.append(Line(chapter["name"], name, f"(views: {synth.name})", len(p.get("levels", [])), 0,
                                  seconds_per_view(synth, loaded[name])))
        if not any(line.chapter == chapter["name"] for line in lines):  # nothing to describe: its start only
            lines.append(Line(chapter["name"], "-", "(chapter start)", 0, 0, 0.0))
    return lines


JUPYTER_BOOK_S_PER_PAGE = 1.0  # jupyter-book build of the executed book: 14 s for its 15 chapters and 5 pages here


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
    """Describing, views and matching of every line, and each chapter's start."""
    return sum(line.seconds for line in lines) + CHAPTER_OVERHEAD_S * len({line.chapter for line in lines})


def chapter_seconds(lines: list[Line], alone: bool = False) -> dict[str, float]:
    """The plan's estimate per chapter: its lines and its start (``alone``: each chapter as if no other shared
    its work, :attr:`Line.alone_seconds`)."""
    out: dict[str, float] = {}
    for line in lines:
        out[line.chapter] = out.get(line.chapter, CHAPTER_OVERHEAD_S) + (line.alone_seconds if alone else line.seconds)
    return out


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


def wall_minutes(lines: list[Line], jobs: int) -> float:
    """Estimated minutes of chapter time, spread over ``jobs`` chapters at a time."""
    return total_seconds(lines) / 60 / max(jobs, 1)


def _duration(minutes: float) -> str:
    """``"25 min"``, or seconds under a minute (a small build is not "0 min")."""
    return f"{minutes:.0f} min" if minutes >= 1 else f"{minutes * 60:.0f} s"


def format_plan(lines: list[Line], jobs: int) -> str:
    """The plan as the table ``make book`` prints, with the total and the wall-clock estimate."""
    import pandas as pd

    if not lines:
        return "[plan] nothing to describe (no dataset present)"
    frame = pd.DataFrame([{"chapter": l.chapter, "dataset": l.dataset, "descriptor": l.descriptor, "images": l.images,
                           "cached": l.cached, "shared": l.shared_images, "s/image": l.seconds_per_image,
                           "pairs": l.pairs - l.shared_pairs, "match (min)": (l.pairs - l.shared_pairs) * l.seconds_per_pair / 60,
                           "estimate (min)": l.seconds / 60} for l in lines])
    by_chapter = frame.groupby("chapter", sort=False)[["images", "cached", "shared", "pairs", "estimate (min)"]].sum()
    total = total_seconds(lines) / 60
    text = [by_chapter.to_string(float_format=lambda v: f"{v:.1f}"), "",
            frame.groupby("descriptor", sort=False)[["images", "cached", "shared", "s/image", "match (min)", "estimate (min)"]]
            .agg({"images": "sum", "cached": "sum", "shared": "sum", "s/image": "mean", "match (min)": "sum", "estimate (min)": "sum"})
            .to_string(float_format=lambda v: f"{v:.3f}"), "",
            f"[plan] at most {frame['images'].sum():,} images to describe ({frame['cached'].sum():,} of them cached, "
            f"{frame['shared'].sum():,} made by an earlier chapter) and "
            f"{frame['pairs'].sum():,} pairs to score: about {_duration(total)} of chapter time, {_duration(total / max(jobs, 1))} "
            f"on {jobs} chapters at a time" + (", Jupyter Book's build included" if any(l.chapter == html_line(0).chapter for l in lines)
                                                else "")]
    return "\n".join(text)
