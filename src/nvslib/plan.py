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
from dataclasses import dataclass, replace

from .calibration import (
    seconds_of_fidelity_fixed_studies,
    seconds_per_exact_view,
    seconds_per_feature_read,
    seconds_per_figure_panel,
    seconds_per_grid_row,
    seconds_per_image,
    seconds_per_row_pair,
    seconds_per_view,
    seconds_per_view_check,
)
from .chapter_work import CONTROL_ARMS, FEATURES_READ_BACK, FIGURE_PANELS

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


def injected_views(chapter: str, parameters: dict, n_query: int) -> int:
    """Views one chapter injects into one dataset (the largest k of each draw; nested draws share views)."""
    k = min(max(parameters.get("ks") or [0]), n_query)
    if not k:
        return 0
    seeds = len(parameters.get("seeds", [0]))
    variants = len(parameters["levels"]) if "levels" in parameters else len(parameters.get("angles", [None]))
    return seeds * variants * len(parameters.get("targets", [parameters.get("target", "query")])) * k


def injection_draws(chapter: str, parameters: dict, sizes: dict[str, int]) -> list[tuple[str, str, int, list[int]]]:
    """``(target, level, seed, ks)`` of every draw a grid-like chapter injects (``sizes``: images per target set;
    each k at most that): the draws that :func:`nvslib.experiment.injection_plan` makes, nested in k."""
    ks = parameters.get("ks", [])
    if not ks or not max(ks):
        return []
    targets = parameters.get("targets", [parameters.get("target", "query")])
    levels = (parameters["levels"] if "levels" in parameters
              else [f"angle {a}" for a in parameters["angles"]] if "angles" in parameters else [""])
    seeds = parameters.get("seeds", [0])
    return [(t, str(level), int(seed), sorted({min(k, sizes[t]) for k in ks if k}))
            for t in targets for level in levels for seed in seeds]


STREET_ARMS_RENDERED = 2  # the extra-views chapter's street arms that synthesise: prior depth, true depth
STREET_CONTROLS = 2  # and its controls: duplicates, far places


def street_lines(chapter: str, parameters: dict, street, usable: dict) -> list[Line]:
    """The extra-views chapter's rendered-street part (``query_offsets``): per query traverse the first
    ``places`` places, ``per_place`` views per place and seed for each arm; views by the warp synthesizer
    (prior and true depth, and each learned depth source present), exact renders for the oracle and for the
    query traverses other than the registered dataset's; the controls' images (a duplicate's file per place, the
    held-out places drawn), described once each; every image scored on its own against each traverse's queries."""
    from . import synthesis
    from .augment.arms import MotionSpec
    from .street import QUERY_LATERAL
    from .synthesis import depth as depth_sources

    places = min(parameters.get("places", street.n_reference), street.n_reference)
    views = places * parameters.get("per_place", 1) * len(parameters.get("seeds", [0]))
    offsets = len(parameters.get("query_offsets", [0.0]))
    # the traverse at the registered offset, all places, is the rendered dataset itself (made when it is loaded)
    registered = places == street.n_reference and any(abs(o - QUERY_LATERAL) < 1e-9 for o in parameters.get("query_offsets", [0.0]))
    traverses = (offsets - registered) * places  # the other query traverses, rendered by the chapter
    learned = [n for n in parameters.get("learned_depth", []) if depth_sources.weights_present(n)]
    synthesising = STREET_ARMS_RENDERED + len(learned)  # the arms whose views are synthesised
    synthesised = synthesising * views
    warp = synthesis.get("warp")
    lines = [Line(chapter, "rendered street", "(views: warp)", synthesised, 0, seconds_per_view(warp, street)),
             Line(chapter, "rendered street", "(views: exact)", views, 0, seconds_per_exact_view("moved"))]
    if traverses:
        lines.append(Line(chapter, "rendered street", "(traverses: exact)", traverses, 0, seconds_per_exact_view("traverse")))
    shape = street.reference_image(0).shape[:2]
    base = list(street.reference_paths[:places])
    seeds = parameters.get("seeds", [0])
    far = far_places_drawn(street.subset(range(places), range(places)), MotionSpec(per_place=parameters.get("per_place", 1)), seeds)
    controls = places + len(set().union(*far))  # a duplicate's file per place; the held-out places drawn
    scored = offsets * places * augment_rows(places, synthesised + views, seeds, far)  # the oracle's views too
    # every synthesised arm's and control's view is looked up at each offset, before the missing ones are made and
    # again as each arm's images are listed, in the chapter's own process
    looked_up = 2 * offsets * (synthesising + STREET_CONTROLS) * views
    lines.append(Line(chapter, "rendered street", "(view look-ups)", looked_up, 0, seconds_per_view_check(street),
                      serial=True))
    arms = synthesising + 1 + STREET_CONTROLS  # the synthesised arms, the oracle, the controls
    for name in parameters.get("descriptors_used", []):
        if name in usable:
            d = usable[name].bind(street)  # as the chapter uses it (DenseVLAD learns its vocabulary, cached)
            cached = cached_count(d, base)
            # the registered traverse (its references and queries) is the rendered dataset the grid chapters describe
            work = ((("base", street.name, d.config_hash), 2 * places - cached),) if registered else ()
            described = places + offsets * places + synthesised + views + controls
            lines.append(Line(chapter, "rendered street", name, described,
                              cached, seconds_per_image(d, shape, sample=street.reference_paths), scored,
                              seconds_per_row_pair(d, shape, places, sample=street.reference_paths), image_work=work))
            # at each offset every (arm, seed) reads its queries' and its images' features back, and the base its
            # references' and queries': all but the ones described there and then
            read = offsets * (arms * len(seeds) * places + arms * views + 2 * places) - described
            lines.append(Line(chapter, "rendered street", "(features read back)", max(read, 0), 0,
                              seconds_per_feature_read(d, shape)))
    return lines


def augment_rows(places: int, views: int, seeds: list, far: list[set]) -> int:
    """Images the extra-views study scores, each on its own, against one query traverse: the references once,
    then per seed each arm's distinct images (``views``: every synthesised or rendered view of all seeds; the far
    places that seed draws), and a duplicate per place once (every seed's duplicates are the same files' contents,
    so their scored block is the scores cache's after the first seed, :func:`nvslib.experiment.pairwise_scores`)."""
    return places + views + places + sum(len(f) for f in far)


def far_places_drawn(dataset, spec, seeds) -> list[set]:
    """Per seed, the distinct images the far-place control gives ``dataset``'s views (drawn as the study draws
    them, :func:`nvslib.augment.arms.draw_motions`): each is described and scored once."""
    from .augment.arms import controls, draw_motions

    far = controls()[1].bind(dataset)
    return [{far.view_file(dataset, i, m, seed, make=False) for i, place in enumerate(draw_motions(dataset.n_reference, spec, seed))
             for m in place} for seed in seeds]


def augment_lines(chapter: str, parameters: dict, name: str, ds, usable: dict) -> list[Line]:
    """The extra-views chapter on a real dataset (:func:`nvslib.augment.study.real_dataset_changes`): the places
    and queries kept (:func:`nvslib.augment.study.study_pair`; the places held out, described as the dataset's
    base, are the far places), ``per_place`` views per kept place and seed by the warp synthesizer with the
    dataset's prior and each learned depth source present, a duplicate's file per kept place; per (arm, seed) the
    kept references and the arm's views scored on their own against the kept queries."""
    from . import synthesis
    from .augment.arms import MotionSpec
    from .augment.study import study_pair
    from .datasets import DATASETS
    from .images import load_image
    from .synthesis import depth as depth_sources

    pair = study_pair(ds)
    if pair is None:
        return []
    kept, queries = pair.n_reference, pair.n_query
    seeds = parameters.get("seeds", [0])
    views = kept * parameters.get("per_place", 1) * len(seeds)
    learned = [n for n in parameters.get("learned_depth", []) if depth_sources.weights_present(n)]
    synthesised = (1 + len(learned)) * views
    warp = synthesis.get("warp")
    lines = [Line(chapter, name, "(views: warp)", synthesised, 0, seconds_per_view(warp, ds))]
    shape = load_image(ds.query_paths[0]).shape[:2]
    base = [*ds.reference_paths, *ds.query_paths]
    spec = DATASETS.get(ds.name)
    moves = MotionSpec(per_place=parameters.get("per_place", 1), **(spec.extra_view_moves if spec is not None else {}))
    far = far_places_drawn(pair, moves, seeds)
    scored = queries * augment_rows(kept, synthesised, seeds, far)
    for d in parameters.get("descriptors_used", []):
        if d in usable:
            descriptor = usable[d].bind(ds)
            cached = cached_count(descriptor, base)
            lines.append(Line(chapter, name, d, len(base) + synthesised + kept, cached,
                              seconds_per_image(descriptor, shape, sample=ds.query_paths), scored,
                              seconds_per_row_pair(descriptor, shape, queries, sample=ds.query_paths),
                              image_work=((("base", name, descriptor.config_hash), len(base) - cached),)))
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
    lines = [Line(chapter, "rendered street", "(views: exact)", truths, 0, seconds_per_exact_view("orbit")),
             Line(chapter, "rendered street", "(views: warp)", views, 0, seconds_per_view(synthesis.get("warp"), town))]
    for name in parameters.get("descriptors_used", []):
        if name in usable:
            described = 2 * views + 2 * positions * viewpoints * FIDELITY_PIVOTS
            lines.append(Line(chapter, "rendered street", name, described, 0,
                              seconds_per_image(usable[name].bind(town), FIDELITY_SHAPE, sample=town.reference_paths)))
    used = [usable[name] for name in parameters.get("descriptors_used", []) if name in usable]
    lines.append(Line(chapter, "motorcycle pair", "(ground, stereo, edge studies)", 1, 0,
                      seconds_of_fidelity_fixed_studies(used, parameters.get("angles", []))))
    return lines




def grid_lines(chapter: str, p: dict, name: str, ds, shape, draws: list, synth, used: list, usable: dict) -> list[Line]:
    """A grid-like chapter's lines on one dataset with one synthesizer (``None``: no views): its views, and per
    descriptor the base, the views' features and scored blocks, and every grid row's own work (its metrics and
    the views' features read back), each keyed for :func:`nvslib.scheduling.shared_once`. A control that gives
    a real image of the dataset (far places) makes no file and describes nothing new."""
    views = sum(max(ks) for *_, ks in draws) if draws else injected_views(chapter, p, ds.n_query)
    lines = []
    real = synth is not None and synth.bind(ds).real_view(ds.query_paths, 0) is not None
    sizes = {"query": ds.n_query, "reference": ds.n_reference}
    # a view of its source alone (the identity control): one file content per source, described once
    source_only = synth is not None and synth.source_only and bool(draws)
    distinct = distinct_sources(draws, sizes) if source_only else views
    if views and synth is not None and not real:
        made = tuple((("views", name, synth.name, synth.config_hash, *draw[:3]), max(draw[3])) for draw in draws)
        lines.append(Line(chapter, name, f"(views: {synth.name})", views, 0, seconds_per_view(synth, ds), image_work=made))
    base = [*ds.reference_paths, *ds.query_paths]
    for d in used:
        if d not in usable:
            continue
        descriptor = usable[d].bind(ds)  # as the chapters use it (DenseVLAD learns its vocabulary, cached)
        cached = cached_count(descriptor, base)
        other = {"query": ds.n_reference, "reference": ds.n_query}  # a view's new column or row
        view_key = (name, synth.name, synth.config_hash) if synth is not None else (chapter, name)
        view_features = (((("features", *view_key, descriptor.config_hash, "sources"), distinct),) if source_only else
                         ((("features", *view_key, descriptor.config_hash, *draw[:3]), max(draw[3])) for draw in draws))
        image_work = ((("base", name, descriptor.config_hash), len(base) - cached), *(() if real else view_features))
        pair_work = ((("base", name, descriptor.config_hash), ds.n_reference * ds.n_query),
                     *((("block", *view_key, descriptor.config_hash, *draw[:3], k), k * other[draw[0]])
                       for draw in draws for k in draw[3]))
        pairs = (sum(n for _, n in pair_work) if draws
                 else ds.n_reference * ds.n_query + views * max(ds.n_reference, ds.n_query))
        lines.append(Line(chapter, name, d, len(base) + (0 if real else distinct), cached,
                          seconds_per_image(descriptor, shape, sample=ds.query_paths), pairs,
                          seconds_per_row_pair(descriptor, shape, ds.n_query, sample=ds.query_paths), image_work=image_work,
                          pair_work=pair_work))
        if chapter in FEATURES_READ_BACK or not draws:  # its matrices from the features: each image's read back
            lines.append(Line(chapter, name, "(features read back)", len(base) + (0 if real else distinct), 0,
                              seconds_per_feature_read(descriptor, shape)))
            continue
        rows = [(("row", *view_key, descriptor.config_hash, *draw[:3], k), k) for draw in draws for k in draw[3]]
        if rows:  # a row cached by an earlier chapter (the same cell) costs nothing
            lines.append(Line(chapter, name, "(grid rows)", sum(k for _, k in rows), 0, seconds_per_feature_read(descriptor, shape),
                              len(rows), seconds_per_grid_row(ds), image_work=tuple((("read", *key[1:]), k) for key, k in rows),
                              pair_work=tuple((key, 1) for key, _ in rows)))
    return lines


def distinct_sources(draws: list, sizes: dict[str, int]) -> int:
    """The distinct source images of ``draws`` (``(target, level, seed, ks)``, :func:`injection_draws`): the
    sources of each draw's largest k (:func:`nvslib.experiment.injection_plan`'s, which no viewpoint changes), per
    target set."""
    from .experiment import injection_plan
    from .synthesis import Viewpoint

    sources = lambda n, k, seed: injection_plan(n, k, Viewpoint(0, 0, 0), seed)[0].tolist()
    return sum(len(set().union(*(sources(sizes[t], max(ks), seed) for target, _, seed, ks in draws if target == t)))
               for t in {draw[0] for draw in draws})


def cached_count(descriptor, paths) -> int:
    """How many of ``paths`` the feature cache already holds for ``descriptor``."""
    from .cache import file_hash
    from .features import feature_cache

    store = feature_cache(descriptor)
    return sum(store.path(file_hash(p)).is_file() for p in paths)


def build_plan(chapters: list[dict], loaded: dict, usable: dict, start_s: float = 0.0) -> list[Line]:
    """One :class:`Line` per (chapter, dataset present, descriptor usable), and each chapter's start, ``start_s``
    seconds in its own process (the build's is a stub chapter's, :func:`nvslib.book.runner.seconds_of_chapter_start`)."""
    from .images import load_image

    lines = []
    for chapter in chapters:
        p = chapter.get("parameters", {})
        lines.append(Line(chapter["name"], "-", CHAPTER_START, 1, 0, start_s, serial=True))
        if "query_offsets" in p and "rendered" in loaded:
            lines += street_lines(chapter["name"], p, loaded["rendered"], usable)
        if "positions" in p and "angles" in p:
            lines += fidelity_lines(chapter["name"], p, usable)
        names = p.get("datasets") or ([p["dataset"]] if "dataset" in p else [])  # a list, or the one case studied
        used = p.get("descriptors_used") or ([p["descriptor"]] if "descriptor" in p else [])
        for name in names:
            ds = loaded.get(name)
            if ds is None:
                continue
            if "per_place" in p:
                lines += augment_lines(chapter["name"], p, name, ds, usable)
                continue
            shape = load_image(ds.query_paths[0]).shape[:2]
            sizes = {"query": ds.n_query, "reference": ds.n_reference}
            draws = injection_draws(chapter["name"], p, sizes)
            synths = [None]
            if "synthesizer_name" in p:
                from . import synthesis

                synths = [synthesis.get(p["synthesizer_name"], **p.get("synthesizer_options", {})),
                          *(synthesis.get(arm) for arm in CONTROL_ARMS.get(chapter["name"], ()))]
            for synth in synths:
                lines += grid_lines(chapter["name"], p, name, ds, shape, draws, synth, used, usable)
        if "query_index" in p and "synthesizer_name" in p:  # the novel-views chapter: one view per level and dataset
            from . import synthesis

            synth = synthesis.get(p["synthesizer_name"], **p.get("synthesizer_options", {}))
            for name in (n for n in names if n in loaded):
                lines.append(Line(chapter["name"], name, f"(views: {synth.name})", len(p.get("levels", [])), 0,
                                  seconds_per_view(synth, loaded[name])))
        panels = FIGURE_PANELS.get(chapter["name"], lambda *_: 0)(
            p, sum(n in loaded for n in names), sum(d in usable for d in used))
        if panels:
            lines.append(Line(chapter["name"], "-", "(figures)", panels, 0, seconds_per_figure_panel()))
    # a chapter with its own worker processes makes, describes and scores on all of them (the extra-views study)
    processes = {c["name"]: max(1, int(c.get("parameters", {}).get("n_jobs", 1) or 1)) for c in chapters}
    return [replace(line, processes=processes.get(line.chapter, 1)) if processes.get(line.chapter, 1) > 1 else line
            for line in lines]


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


def chapter_seconds(lines: list[Line]) -> dict[str, float]:
    """The plan's estimate per chapter: the sum of its lines, its start included."""
    out: dict[str, float] = {}
    for line in lines:
        out[line.chapter] = out.get(line.chapter, 0.0) + line.seconds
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


def packed_seconds(lines: list[Line], slots: int) -> float:
    """Wall seconds of ``lines`` run ``slots`` at a time, each on the least loaded slot, longest first (the
    build's first step: its shared bases on every slot)."""
    loads = [0.0] * max(1, slots)
    for seconds in sorted((line.seconds for line in lines), reverse=True):
        loads[loads.index(min(loads))] += seconds
    return max(loads)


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
