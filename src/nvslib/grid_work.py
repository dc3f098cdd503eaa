"""What the injection grid (:func:`nvslib.experiment.run_grid`) and the base matrices (:func:`nvslib.experiment.evaluate`)
will compute, stated before they run from the same arguments: the grid's :class:`~nvslib.experiment.GridSpec` and the
draws of :func:`~nvslib.experiment.injection_plan` (the sources and viewpoints the grid injects), so the two cannot
drift apart (``tests/test_study_work.py`` holds each stated count against the caches a small run fills). The grid's
studies register here: ``base matrices``, ``injection grid``, ``pr curves`` (:mod:`nvslib.work`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

from .cache import file_hash
from .datasets import Dataset
from .descriptors.base import Descriptor
from .experiment import GridSpec, grid_spec, injection_plan, level_label, view_seed
from .synthesis import Synthesizer, Viewpoint
from .work import Work, chapter_inputs, chapter_synthesizer, study


def cached_count(descriptor: Descriptor, paths) -> int:
    """How many of ``paths`` the feature cache already holds for ``descriptor``."""
    from .features import feature_cache

    store = feature_cache(descriptor)
    return sum(store.path(file_hash(p)).is_file() for p in paths)


def image_shape(dataset: Dataset) -> tuple[int, int]:
    """The (H, W) of ``dataset``'s images (its first query's), what the calibration times a unit of work at."""
    from .images import load_image

    return load_image(dataset.query_paths[0]).shape[:2]


def base_work(datasets: Sequence[Dataset], descriptors: Sequence[Descriptor]) -> list[Work]:
    """What :func:`evaluate` (or :func:`similarity_matrix`) of every dataset with every descriptor computes: each
    image described (those the cache lacks), every (reference, query) pair scored, and every feature read back to
    build the matrix."""
    out = []
    for ds in datasets:
        shape, base = image_shape(ds), [*ds.reference_paths, *ds.query_paths]
        for d in descriptors:
            descriptor = d.bind(ds)  # as the chapters use it (DenseVLAD learns its vocabulary, cached)
            cached = cached_count(descriptor, base)
            key = ("base", ds.name, descriptor.config_hash)
            out += [Work("describe", ds.name, d.name, len(base), cached, ds.n_reference * ds.n_query, descriptor, ds,
                         shape, ds.query_paths, ds.n_query, image_work=((key, len(base) - cached),),
                         pair_work=((key, ds.n_reference * ds.n_query),)),
                    Work("read", ds.name, "(features read back)", len(base), by=descriptor, shape=shape)]
    return out


def injection_draws(dataset: Dataset, spec: GridSpec) -> list[tuple[str, str | Viewpoint, int, list[int]]]:
    """``(target, level, seed, ks)`` of every draw of ``spec`` on ``dataset`` (its cells' views, nested in k: a
    smaller k uses the first views of the largest, :func:`injection_plan`), each k at most the target set's size."""
    return [(t, level, seed, sorted({min(k, len(dataset.paths(t))) for k in spec.ks if k}))
            for t in spec.targets for level in spec.levels for seed in spec.seeds if max(spec.ks)]


def grid_work(datasets: Sequence[Dataset], descriptors: Sequence[Descriptor], synthesizer: Synthesizer,
              spec: GridSpec | None = None, *, read_back: bool = False, **fields) -> list[Work]:
    """What :func:`run_grid` with the same arguments will compute, before it runs: per dataset the views of each
    draw (:func:`injection_draws`; none for a control that injects real images), and per descriptor the base, the
    views' features and scored blocks, and each grid row's own work (its metrics, its views' features read back),
    keyed so that chapters sharing a piece count it once (:func:`nvslib.scheduling.shared_once`). ``read_back``: the
    chapter builds each injected matrix from the features instead (:func:`similarity_matrix`, the PR curves), so
    every image's feature is read back and there are no rows. A view of its source alone (the identity control)
    is one file content per source, described once."""
    spec = grid_spec(spec, fields)
    out = []
    for ds in datasets:
        draws, shape = injection_draws(ds, spec), image_shape(ds)
        real = synthesizer.bind(ds).real_view(ds.query_paths, 0) is not None
        made, new_content = _distinct_views(ds, draws, synthesizer, spec.preset)
        tag = lambda draw: (draw[0], level_label(draw[1]), draw[2])
        view_key = (ds.name, synthesizer.name, synthesizer.config_hash)
        if sum(made.values()) and not real:
            out.append(Work("view", ds.name, f"(views: {synthesizer.name})", sum(made.values()), by=synthesizer, on=ds,
                            image_work=tuple((("views", *view_key, *tag(d)), made[i]) for i, d in enumerate(draws))))
        added = 0 if real else sum(new_content.values())
        for d in descriptors:
            base, features = base_work([ds], [d])
            descriptor = base.by
            other = {"query": ds.n_reference, "reference": ds.n_query}  # a view's new column or row
            view_features = () if real else tuple((("features", *view_key, descriptor.config_hash, *tag(draw)), new_content[i])
                                                  for i, draw in enumerate(draws))
            blocks = tuple((("block", *view_key, descriptor.config_hash, *tag(draw), k), k * other[draw[0]])
                           for draw in draws for k in draw[3])
            out.append(replace(base, count=base.count + added, pairs=base.pairs + sum(n for _, n in blocks),
                               image_work=base.image_work + view_features, pair_work=base.pair_work + blocks))
            if read_back:
                out.append(replace(features, count=features.count + added))
                continue
            rows = [(("row", *view_key, descriptor.config_hash, *tag(draw), k), k) for draw in draws for k in draw[3]]
            if rows:  # a row cached by an earlier chapter (the same cell) costs nothing
                out.append(Work("row", ds.name, "(grid rows)", sum(k for _, k in rows), 0, len(rows), descriptor, ds, shape,
                                image_work=tuple((("read", *key[1:]), k) for key, k in rows),
                                pair_work=tuple((key, 1) for key, _ in rows)))
    return out


def _distinct_views(ds: Dataset, draws: list, synthesizer: Synthesizer, preset: str) -> tuple[dict, dict]:
    """Per draw (by index), the views it makes that no earlier draw made, and the images among them of new content:
    from the draws' own sources and viewpoints (:func:`injection_plan`). A view is a file per source, viewpoint and,
    for a stochastic synthesizer, seed (:func:`nvslib.views.view_path`), so a fixed viewpoint's draws of two seeds
    share the sources both drew; a view of its source alone (the identity) has that source's content, described
    once whatever its viewpoint (features are cached by content)."""
    seen_views, seen_content, made, new_content = set(), set(), {}, {}
    for i, (target, level, seed, ks) in enumerate(draws):
        sources, viewpoints = injection_plan(len(ds.paths(target)), max(ks), level, seed, preset)
        keys = [(target, int(s), tuple(sorted(vp.as_dict().items())), view_seed(seed, slot) if synthesizer.stochastic else None)
                for slot, (s, vp) in enumerate(zip(sources, viewpoints))]
        new = [key for key in dict.fromkeys(keys) if key not in seen_views]
        seen_views.update(new)
        content = {key[:2] if synthesizer.source_only else key for key in new} - seen_content
        made[i], new_content[i] = len(new), len(content)
        seen_content |= content
    return made, new_content


def spec_of(parameters: dict) -> GridSpec:
    """The :class:`GridSpec` a chapter's parameters give (``targets``, ``ks``, ``levels``, ``seeds``, ``preset``),
    as its notebook passes them to :func:`run_grid`."""
    return GridSpec(**{f: parameters[f] for f in GridSpec.__dataclass_fields__ if f in parameters})


@study("base matrices")
def _base_matrices(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    return base_work(*chapter_inputs(parameters, datasets, descriptors))


@study("injection grid")
def _injection_grid(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    return grid_work(*chapter_inputs(parameters, datasets, descriptors), chapter_synthesizer(parameters), spec_of(parameters))


@study("pr curves")
def _pr_curves(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    """The injected dataset's matrix of every descriptor from the features (:func:`similarity_matrix`)."""
    return grid_work(*chapter_inputs(parameters, datasets, descriptors), chapter_synthesizer(parameters), spec_of(parameters),
                     read_back=True)
