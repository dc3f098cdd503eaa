"""How long a piece of a book build's work takes on this machine: each measured once, with the thread count the
chapters run with, on the machine (:func:`where_measured`) that will do it, and cached in ``<cache>/calibration/``.

Describing is timed on a dataset's own files as :func:`nvslib.features.describe_paths` does it (hash, decode,
describe, write the feature); views as the view cache makes them (synthesise or render, write the PNG); matching
per pair on a block (a grid's blocks) or row by row (the extra-views study); a grid row's metrics and its views'
features read back. :mod:`nvslib.plan` multiplies them by what each chapter computes.
"""

from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager

import numpy as np

CALIBRATION_IMAGES = 3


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
    import cv2
    from threadpoolctl import threadpool_limits

    before = cv2.getNumThreads()
    _chapter_threads.append(threads)
    try:
        cv2.setNumThreads(threads)
        with threadpool_limits(limits=threads):
            yield
    finally:
        _chapter_threads.pop()
        cv2.setNumThreads(before)


def threads_calibrated_for() -> int | None:
    """The thread count set by :func:`chapter_threads` (the chapters'), or ``None`` outside it."""
    return _chapter_threads[-1] if _chapter_threads else None


def calibrated(stem: str, fields: dict, quantity: str, measure) -> float:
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


def seconds_per_image(descriptor, shape: tuple[int, int], sample=None) -> float:
    """Seconds to describe one image of ``shape`` (H, W) with ``descriptor``, measured once and cached.

    With ``sample`` (a dataset's image files) it is what :func:`nvslib.features.describe_paths` does per image:
    hash and decode the file, describe it, write its feature file, on the first few of those files (a descriptor's
    time depends on what the image shows: SIFT finds more keypoints in a street than in noise); without, the
    describing alone of synthetic images."""
    import tempfile
    from pathlib import Path

    from .cache import atomic_write, file_hash
    from .images import load_image

    files = [Path(f) for f in (sample or [])][: CALIBRATION_IMAGES + 1]

    def measure() -> float:
        if files:
            descriptor.describe([load_image(files[0])])  # warm-up: lazy model loading, first-call allocation
            with tempfile.TemporaryDirectory() as folder:
                start = time.perf_counter()
                for i, path in enumerate(files[1:] or files):
                    file_hash(path)
                    feature = descriptor.describe([load_image(path)])[0]
                    atomic_write(Path(folder) / f"{i}.npy", lambda tmp, feature=feature: np.save(tmp, feature, allow_pickle=False))
                return (time.perf_counter() - start) / len(files[1:] or files)
        rng = np.random.default_rng(0)
        images = [rng.integers(0, 256, (*shape, 3), dtype=np.uint8) for _ in range(CALIBRATION_IMAGES + 1)]
        descriptor.describe(images[:1])  # warm-up: lazy model loading, first-call allocation
        start = time.perf_counter()
        descriptor.describe(images[1:])
        return (time.perf_counter() - start) / CALIBRATION_IMAGES

    fields = {"descriptor": descriptor.name, "config": descriptor.config_hash, "shape": list(shape),
              "code": _code_of(descriptor), **({"sample": [file_hash(f) for f in files]} if files else {})}
    return calibrated(descriptor.name, fields, "seconds_per_image", measure)


def _code_of(descriptor) -> str:
    """The hash of the file that defines ``descriptor``'s class: a faster (or slower) version of its code is
    measured again, though its features (and its cache key) stay the same."""
    import inspect

    from .cache import file_hash

    try:
        return file_hash(inspect.getsourcefile(type(descriptor)))[:16]
    except (TypeError, OSError):  # defined where no source file is (an interactive session)
        return ""


MATCH_BLOCK = 24  # calibration features tiled to a 24 x 24 block: per-pair cost without per-call overhead


def _median_call(call, budget_s: float = 0.5, rounds: int = 5) -> float:
    """The median seconds of ``call()`` after one untimed call (first-call allocations, a BLAS kernel's first use
    at this size): timed ``rounds`` times, fewer when they pass ``budget_s`` (at least once). One timed call of a
    few milliseconds moves by a factor of several with the machine's other work; the median of five does not."""
    call()
    times = []
    while len(times) < rounds and (not times or sum(times) < budget_s):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def seconds_per_row_pair(descriptor, shape: tuple[int, int], n_query: int, sample=None) -> float:
    """Seconds per (image, query) pair when each image is scored on its own against ``n_query`` queries
    (:func:`nvslib.scoring.score_rows`, the one scoring path: one call per image, the queries'
    part made once; each distinct image once, so the calibration's tiled rows are each scored, :func:`~nvslib.scoring.score_each_row`),
    measured once per query count (:func:`_median_call`) and cached. With ``sample`` (a dataset's image files) the
    features are those of its first few images: a region or patch matcher's time depends on what the images show
    (CoHOG matched Corridor's pairs in 0.81x the time of noise images' here); without, of synthetic images."""
    from .cache import file_hash
    from .images import load_image
    from .scoring import score_each_row

    files = list(sample or [])[:CALIBRATION_IMAGES]

    def measure() -> float:
        rng = np.random.default_rng(1)
        images = ([load_image(f) for f in files] if files else
                  [rng.integers(0, 256, (*shape, 3), dtype=np.uint8) for _ in range(CALIBRATION_IMAGES)])
        features = descriptor.describe(images)
        queries = np.concatenate([features] * -(-n_query // len(features)))[:n_query]
        rows = np.concatenate([features] * -(-MATCH_BLOCK // len(features)))[:MATCH_BLOCK]
        return _median_call(lambda: score_each_row(descriptor, rows, queries)) / (MATCH_BLOCK * n_query)

    fields = {"descriptor": descriptor.name, "config": descriptor.config_hash, "shape": list(shape), "rows": MATCH_BLOCK,
              "queries": int(n_query), "timing": "median", **({"sample": [file_hash(f) for f in files]} if files else {})}
    return calibrated(f"rows-{descriptor.name}", fields, "seconds_per_pair", measure)


def seconds_per_grid_row(dataset) -> float:
    """Seconds for the metrics of one grid row (:func:`nvslib.experiment.scores`: PR curve, AUC, recall@K) on a
    matrix of ``dataset``'s size, measured once and cached: what every row costs even when its views, features and
    block are another chapter's."""
    from .experiment import scores

    def measure() -> float:
        S = np.random.default_rng(2).random((dataset.n_reference, dataset.n_query))
        scores(S, dataset)  # warm-up
        start = time.perf_counter()
        for _ in range(CALIBRATION_IMAGES):
            scores(S, dataset)
        return (time.perf_counter() - start) / CALIBRATION_IMAGES

    return calibrated("grid-row", {"dataset": dataset.name, "shape": [dataset.n_reference, dataset.n_query]},
                      "seconds_per_pair", measure)


def seconds_per_feature_read(descriptor, shape: tuple[int, int]) -> float:
    """Seconds to read one image's cached feature back (a grid row reads every view's, cached or not), with the
    view's cache path: measured once per descriptor configuration and cached."""
    import tempfile
    from pathlib import Path

    from .cache import ArrayCache
    from .paths import using_cache
    from .synthesis import Viewpoint
    from .views import view_path

    def measure() -> float:
        rng = np.random.default_rng(3)
        features = descriptor.describe([rng.integers(0, 256, (*shape, 3), dtype=np.uint8) for _ in range(CALIBRATION_IMAGES)])
        with tempfile.TemporaryDirectory() as folder, using_cache(folder):
            image = Path(folder) / "image.png"
            image.write_bytes(b"calibration")
            store = ArrayCache("features")
            for i, feature in enumerate(features):
                store.put(str(i), feature)
            start = time.perf_counter()
            for i in range(len(features)):
                view_path("calibration", image, Viewpoint(5.0 + i, 5.0, 0.1), seed=i)
                store.get(str(i))
            return (time.perf_counter() - start) / len(features)

    fields = {"descriptor": descriptor.name, "config": descriptor.config_hash, "shape": list(shape)}
    return calibrated(f"read-{descriptor.name}", fields, "seconds_per_image", measure)


@contextmanager
def _view_files():
    """A function that writes a view (an image or a :class:`~nvslib.synthesis.View`) as the view cache does
    (:func:`nvslib.views.cached_view`: PNG, atomically), into a folder removed afterwards."""
    import tempfile
    from pathlib import Path

    from .synthesis import View, save_view

    with tempfile.TemporaryDirectory() as folder:
        count = iter(range(1 << 30))
        yield lambda made: save_view(made if isinstance(made, View) else View(np.asarray(made), None, None, None),
                                     Path(folder) / f"{next(count)}.png")


def seconds_per_view(synthesizer, dataset) -> float:
    """Seconds to synthesise one view of ``dataset`` (a medium-level viewpoint) and write it, measured once and cached."""
    from .synthesis import Viewpoint

    def measure() -> float:
        bound = synthesizer.bind(dataset)
        image = dataset.query_image(0)
        bound.synthesize(image, Viewpoint(5.0, 5.0, 0.1), seed=0)  # warm-up: compilation, priors
        with _view_files() as save:
            start = time.perf_counter()
            for i in range(CALIBRATION_IMAGES):
                save(bound.synthesize(image, Viewpoint(6.0 + i, 7.0, 0.15), seed=i))
            return (time.perf_counter() - start) / CALIBRATION_IMAGES

    fields = {"synthesizer": synthesizer.config_hash, "dataset": dataset.name, "n": dataset.n_query, "written": "png"}
    return calibrated(f"view-{synthesizer.name}", fields, "seconds_per_view", measure)


def seconds_per_view_check(dataset) -> float:
    """Seconds to find a synthesised view's cache path without making it (``view_file(..., make=False)``), as the
    extra-views study does for every view of every arm at each query offset, in its own process (before it makes
    the missing ones and again as it lists each arm's images): the median of timed rounds over 100 views of
    ``dataset``, measured once and cached."""
    from .augment.arms import MotionSpec, Synthesized, draw_motions
    from .synthesis import get

    def measure() -> float:
        source = Synthesized(get("warp")).bind(dataset)
        motions = draw_motions(dataset.n_reference, MotionSpec(per_place=1), 0)
        calls = [(i % dataset.n_reference, motions[i % dataset.n_reference][0]) for i in range(100)]
        return _median_call(lambda: [source.view_file(dataset, i, m, 0, make=False) for i, m in calls]) / len(calls)

    return calibrated("view-check", {"dataset": dataset.name, "n_reference": dataset.n_reference}, "seconds_per_call",
                      measure)


EXACT_VIEW_USES = ("moved", "traverse", "orbit", "aerial")


def seconds_per_exact_view(use: str = "moved") -> float:
    """Seconds to ray-cast one exact image of the rendered street as a chapter uses it, measured once and cached:

    * ``moved``: from a place's camera moved by a :class:`~nvslib.synthesis.Motion`, the image alone, written (the
      extra-views chapter's oracle);
    * ``traverse``: a query traverse's image and its true depth at another offset, both written
      (:func:`nvslib.street.write_images`, the extra-views chapter's other traverses);
    * ``orbit``: the image and depth from a camera orbiting about the town's first places at the fidelity
      chapter's angles, not written (:func:`nvslib.fidelity.rendered_study`'s truths);
    * ``aerial``: from a place's camera raised to 6, 12 and 25 m (:func:`nvslib.street.climb`), the image alone,
      written (the ground-to-air chapter's database and oracle).

    What a view shows moves its time (the ground's texture, the sky, the shadow rays): an orbit's image took
    1.4-1.8x a moved one's here, so each use is timed on its own poses."""
    import tempfile

    from . import street
    from .synthesis import Motion, Viewpoint, intrinsics, relative_pose

    if use not in EXACT_VIEW_USES:
        from .errors import ConfigError

        raise ConfigError(f"use must be one of {', '.join(EXACT_VIEW_USES)}, got {use!r}")

    def moved() -> float:
        street.exact_view(0, Motion(0.3, 0.0, 1.0))  # warm-up: compilation, textures
        with _view_files() as save:
            start = time.perf_counter()
            for i in range(CALIBRATION_IMAGES):
                save(street.exact_view(i + 1, Motion(0.2 + 0.1 * i, 0.0, 2.0)))
            return (time.perf_counter() - start) / CALIBRATION_IMAGES

    def traverse() -> float:
        street.exact_view(0, Motion(0.3, 0.0, 1.0))  # warm-up
        with tempfile.TemporaryDirectory() as folder:
            start = time.perf_counter()
            street.write_images(folder, n=CALIBRATION_IMAGES, lateral=0.5, sides=("query",))
            return (time.perf_counter() - start) / CALIBRATION_IMAGES

    def orbit() -> float:
        shape = street.SHAPE
        K = intrinsics(shape[1], shape[0])
        poses = []
        for z, viewpoint in ((0.0, Viewpoint(0, 20, 0.1)), (12.0, Viewpoint(30, 0, 0.1)), (24.0, Viewpoint(0, 45, 0.1))):
            source = street.traverse_pose(street.along(0) + z)
            pivot = float(street.render(source, K, shape)[1].mean())  # and the warm-up
            poses.append(relative_pose(viewpoint, pivot) @ source)
        start = time.perf_counter()
        for pose in poses[:CALIBRATION_IMAGES]:
            street.render(pose, K, shape)
        return (time.perf_counter() - start) / min(len(poses), CALIBRATION_IMAGES)

    def aerial() -> float:
        street.exact_view(0, street.climb(12.0))  # warm-up
        with _view_files() as save:
            start = time.perf_counter()
            for i, altitude in zip(range(CALIBRATION_IMAGES), (6.0, 12.0, 25.0)):
                save(street.exact_view(i + 1, street.climb(altitude)))
            return (time.perf_counter() - start) / CALIBRATION_IMAGES

    fields = {"shape": list(street.SHAPE), "street": street.VERSION, "written": "png"}
    if use != "moved":  # the oracle's calibration kept its key
        fields["use"] = use
    return calibrated("view-exact", fields, "seconds_per_view", {"moved": moved, "traverse": traverse, "orbit": orbit,
                                                                      "aerial": aerial}[use])


FIGURE_PANEL_VERSION = 2  # the calibration figure below; a change of it re-measures


def seconds_per_figure_panel() -> float:
    """Seconds to draw one panel of a book figure and render it as the notebook's inline backend does (a PNG at
    the figure's dpi, ``bbox_inches="tight"``): a row of the PR-curve figure's panels (a precision-recall panel of
    two 2,000-point curves, recall@N and precision@N panels of two 25-point curves with markers; titles, grid,
    legends), constrained layout; the median of timed rounds, measured once and cached. The book's curve panels
    cost this (a row or a column more is linear in panels); an image panel about half of it, here."""
    import io

    import matplotlib
    from matplotlib.figure import Figure  # no pyplot: the caller's backend and figures are left alone

    rng = np.random.default_rng(0)
    recall = np.sort(rng.random((2, 2000)), axis=1)
    precision = 1 - recall ** 2 * rng.uniform(0.5, 1, (2, 1))
    n = np.arange(1, 26)

    def draw() -> None:
        fig = Figure(figsize=(9, 2.9), layout="constrained")
        axes = fig.subplots(1, 3)
        for curve in range(2):
            axes[0].plot(recall[curve], precision[curve], label=f"curve {curve} (AUC 0.5)")
            for ax in axes[1:]:
                ax.plot(n, 1 - 0.5 / n ** (curve + 1), marker=".", label=f"curve {curve}")
        for ax, title in zip(axes, ("dataset / descriptor: PR", "recall@N", "precision@N")):
            ax.set(xlabel="N", ylabel=title, ylim=(0, 1.02), title=title)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.savefig(io.BytesIO(), format="png", bbox_inches="tight")

    return calibrated("figure-panel", {"version": FIGURE_PANEL_VERSION, "matplotlib": matplotlib.__version__},
                      "seconds_per_panel", lambda: _median_call(draw, budget_s=2.0, rounds=3) / 3)

