"""The extra-views study: every arm's views added to a dataset's places, scored against the base, per query and
seed; the rendered street's sweep over the query traverse's offset; real datasets; the verdict in words."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import pandas as pd

from .. import stats
from ..datasets import Dataset
from ..descriptors.base import Descriptor
from ..determinism import fixed_threads
from ..experiment import scores
from ..features import describe_paths
from ..synthesis import Motion
from ..work import Work, chapter_inputs, study
from .arms import MotionSpec, Synthesized, ViewSource, controls, draw_motions, street_sources
from .database import (
    POOLING,
    Augmented,
    augment,
    augmented_with,
    make_views,
    pairwise_parts,
    pooled_similarity,
    top1,
    top1_correct,
)

# ---------------------------------------------------------------------- the experiment


def run_arms(dataset: Dataset, descriptors: Sequence[Descriptor], sources: Sequence[ViewSource],
             spec: MotionSpec = MotionSpec(), seeds: Sequence[int] = (0,), rules: Sequence[str] = POOLING,
             n_jobs: int = 1, progress: bool = False) -> pd.DataFrame:
    """One row per (descriptor, arm, pooling rule, seed) with AUC and recall@1/5/10 over places, and the
    per-query top-1 outcome (``correct``: a boolean array; ``top1``: the best place) for the per-query analysis. The arm
    ``base`` (no views) has one row per descriptor and seed. Scores are the grid's (:func:`nvslib.experiment.scores`),
    over places; the descriptors and the arms are bound to ``dataset`` once, here. Every arm's views are made first,
    each view a task of its own (:func:`~nvslib.augment.database.make_views`: ``n_jobs`` processes, or the dask
    cluster of ``$NVSLIB_SCHEDULER``); then each (descriptor, arm, seed) is a task of its own, all in one pool of
    ``n_jobs`` processes (described and scored in one process: a whole arm's work, not each call's small parts, is
    what is shared out; one pool, so no process waits for a descriptor's last arm). The rows are the same, in the
    same order, whatever ``n_jobs``."""
    from joblib import Parallel, delayed

    from ..progress import tqdm

    sources = [source.bind(dataset) for source in sources]
    motions = {seed: draw_motions(dataset.n_reference, spec, seed) for seed in seeds}
    tasks = [(seed, source) for seed in seeds for source in sources]
    make_views(dataset, [(source, motions[seed], seed) for seed, source in tasks], n_jobs, progress)
    arms = [augmented_with(dataset, source, motions[seed], seed) for seed, source in tasks]
    bound = [d.bind(dataset) for d in descriptors]
    bases = [_base_row(dataset, b, n_jobs) for b in bound]  # the references' rows, for every arm; the base's row
    work = [(j, t) for j in range(len(bound)) for t in range(len(tasks))]  # one pool for all: no wait per descriptor
    runs = Parallel(n_jobs=n_jobs, return_as="generator")(
        delayed(_arm_rows)(arms[t], bound[j], tasks[t][1], tasks[t][0], rules, bases[j][0]) for j, t in work)
    done = dict(zip(work, tqdm(runs, total=len(work), desc="arms", unit="arm", disable=not progress)))
    rows = []
    for j in range(len(bound)):
        for seed in seeds:
            rows.append({**bases[j][1], "seed": seed})
            rows += [row for t, (s, _) in enumerate(tasks) if s == seed for row in done[(j, t)]]
    return pd.DataFrame(rows)


def _base_row(dataset: Dataset, bound: Descriptor, n_jobs: int) -> tuple[np.ndarray, dict]:
    """:func:`run_arms`' references scored against the queries (every arm's first rows) and its ``base`` row."""
    parts = pairwise_parts(Augmented(dataset), bound, n_jobs=n_jobs)
    S = pooled_similarity(Augmented(dataset), bound, parts)
    return parts[0], {"descriptor": bound.name, "arm": "base", "role": "base", "rule": "none", **scores(S, dataset),
                      "correct": top1_correct(S, dataset), "top1": top1(S, dataset)}


def _arm_rows(augmented: Augmented, bound: Descriptor, arm: ViewSource, seed: int, rules: Sequence[str],
              reference_scores: np.ndarray) -> list[dict]:
    """:func:`run_arms`' rows of one arm and seed: its views (made already) described and scored, pooled by every
    rule."""
    dataset = augmented.dataset
    parts = pairwise_parts(augmented, bound, reference_scores=reference_scores)
    rows = []
    for rule in rules:
        S = pooled_similarity(augmented, bound, parts, rule)
        rows.append({"descriptor": bound.name, "arm": arm.label, "role": arm.role, "rule": rule, "seed": seed,
                     **scores(S, dataset), "correct": top1_correct(S, dataset), "top1": top1(S, dataset)})
    return rows


def summarize(results: pd.DataFrame, value: str = "recall@1") -> pd.DataFrame:
    """Mean over seeds of ``value`` per (descriptor, arm, rule), its 95% bootstrap interval over seeds and,
    from the first seed, the interval over queries (bootstrap of the per-query top-1 outcomes)."""
    out = stats.summarize(results, value, ["descriptor", "arm", "rule"])
    first = results[results.seed == results.seed.min()].set_index(["descriptor", "arm", "rule"])["correct"]
    lows, highs = [], []
    for key in zip(out.descriptor, out.arm, out.rule):
        low, high = stats.bootstrap_ci(np.asarray(first.loc[key], dtype=float)) if value == "recall@1" else (np.nan, np.nan)
        lows.append(low)
        highs.append(high)
    return out.assign(query_ci_low=lows, query_ci_high=highs)


def query_changes(results: pd.DataFrame, descriptor: str, arm: str, rule: str = "max", seed: int | None = None) -> dict[str, np.ndarray]:
    """Queries the arm turned right (wrong at base, right with views) and turned wrong, for one seed."""
    seed = results.seed.min() if seed is None else seed
    part = results[(results.descriptor == descriptor) & (results.seed == seed)]
    base = part[part.arm == "base"].correct.iloc[0]
    with_views = part[(part.arm == arm) & (part.rule == rule)].correct.iloc[0]
    return {"turned right": np.flatnonzero(~base & with_views), "turned wrong": np.flatnonzero(base & ~with_views)}


def consistency(dataset: Dataset, source: ViewSource, exact: ViewSource, descriptor: Descriptor,
                motions: Sequence[Sequence[Motion]], seed: int = 0) -> pd.DataFrame:
    """Is a synthetic view closer, in ``descriptor``'s own similarity, to the exact image from its pose than
    its source image is? One row per view: ``gain`` = sim(view, exact) - sim(source, exact)."""
    synthetic = augment(dataset, source, motions, seed)
    truth = augment(dataset, exact, motions, seed)
    d = descriptor.bind(dataset)
    sources = [dataset.reference_paths[i] for i in synthetic.view_places]
    feats = [describe_paths(d, list(paths)) for paths in (synthetic.view_paths, truth.view_paths, sources)]
    with fixed_threads():  # the descriptor's pairwise score (its whole-matrix step needs a whole matrix)
        to_truth, from_source = (np.array([float(d.pairwise_similarity(feats[1][j:j + 1], other[j:j + 1])[0, 0])
                                           for j in range(len(sources))]) for other in (feats[0], feats[2]))
    return pd.DataFrame({"descriptor": d.name, "arm": source.label, "place": synthetic.view_places,
                         "lateral": [m.right for m in synthetic.motions], "gain": to_truth - from_source})


def sweep(datasets_by_offset: dict[float, Dataset], descriptors: Sequence[Descriptor], sources: Sequence[ViewSource],
          spec: MotionSpec = MotionSpec(), seeds: Sequence[int] = (0,), rules: Sequence[str] = POOLING,
          n_jobs: int = 1, progress: bool = False) -> pd.DataFrame:
    """:func:`run_arms` for each query traverse of ``datasets_by_offset`` (the same references: their
    views are made once), with the offset in the column ``query_lateral``."""
    return pd.concat([run_arms(ds, descriptors, sources, spec, seeds, rules, n_jobs, progress).assign(query_lateral=offset)
                      for offset, ds in datasets_by_offset.items()], ignore_index=True)


@dataclass(frozen=True)
class StreetStudy:
    """The rendered-street part of the extra-views study: the query traverses by offset, the arms, every run."""

    street: dict
    sources: list
    results: pd.DataFrame
    change: pd.DataFrame


def street_study(query_offsets: Sequence[float], places: int, descriptors: Sequence[Descriptor], spec: MotionSpec,
                 seeds: Sequence[int], learned_depth: Sequence[str] = (), genwarp: bool = False, n_jobs: int = 1) -> StreetStudy:
    """:func:`sweep` over the rendered town's query traverses at ``query_offsets`` (the first ``places`` places; each
    traverse rendered once into the cache),
    with every arm of :func:`street_sources`, and the paired recall@1 changes (:func:`changes`)."""
    from ..datasets import street_dataset

    street = {offset: street_dataset(offset, n=places, n_jobs=n_jobs).subset(range(places), range(places))
              for offset in query_offsets}
    sources = street_sources(learned_depth, genwarp=genwarp)
    results = sweep(street, descriptors, sources, spec, seeds, n_jobs=n_jobs)
    return StreetStudy(street, sources, results, changes(results))


def by_arm(results: pd.DataFrame, value: str = "recall@1", rules=("none", "max"), columns=("descriptor",)) -> pd.DataFrame:
    """``value`` (mean over seeds) per query offset and arm, the base and the ``rules`` pooled, ``columns`` across."""
    part = results[results.rule.isin(rules)]
    return part.groupby(["query_lateral", "arm", *columns], sort=False)[value].mean().unstack(list(columns))


def hold_out(dataset: Dataset, fraction: float = 0.5) -> Dataset:
    """``dataset`` without the last ``fraction`` of its places (references and the queries that match them), whose
    reference images become its ``held_out_paths``: images of the same kind in no database, for the far-place
    control. A dataset that already has held-out images (the rendered town) is returned as it is."""
    if dataset.held_out_paths:
        return dataset
    keep = int(round(dataset.n_reference * (1 - fraction)))
    queries = np.flatnonzero(dataset.gt_hard[:keep].any(axis=0) & ~dataset.gt_hard[keep:].any(axis=0))
    kept = dataset.subset(range(keep), queries)
    return replace(kept, held_out_paths=dataset.reference_paths[keep:])


def real_dataset_changes(loaded: Sequence[Dataset], descriptors: Sequence[Descriptor], learned_depth: Sequence[str],
                         per_place: int, seeds: Sequence[int], n_jobs: int = 1) -> dict[str, pd.DataFrame]:
    """The extra-views study on real datasets (no oracle): per dataset its second traverse as the queries where its
    registry entry declares one (GardensPoint's ``day_left`` against ``day_right``), else the dataset itself, with the
    second half of its places held out (:func:`hold_out`: the far-place control's distractors, in no database); the
    moves its registry entry declares (``extra_view_moves``); the warp synthesizer with the dataset's prior and each
    learned depth source, and the controls. Returns the recall@1 changes (:func:`changes`) by dataset name."""
    arms = real_dataset_arms(learned_depth)
    out = {}
    for ds in loaded:
        pair = study_pair(ds)
        if pair is None:
            continue
        out[ds.name] = changes(run_arms(pair, descriptors, arms, real_dataset_moves(ds, per_place), seeds, n_jobs=n_jobs))
    return out


def real_dataset_arms(learned_depth: Sequence[str]) -> list[ViewSource]:
    """:func:`real_dataset_changes`'s arms: the warp synthesizer with the dataset's prior and with each learned depth
    source, and the two controls."""
    from .. import synthesis

    return [Synthesized(synthesis.get("warp"), "synthetic, prior depth"),
            *[Synthesized(synthesis.get("warp", depth=name), f"synthetic, {name}") for name in learned_depth], *controls()]


def real_dataset_moves(ds: Dataset, per_place: int) -> MotionSpec:
    """The moves :func:`real_dataset_changes` draws on ``ds``: ``per_place`` views, as its registry entry declares."""
    from ..datasets import DATASETS

    spec = DATASETS.get(ds.name)
    return MotionSpec(per_place=per_place, **(spec.extra_view_moves if spec is not None else {}))


def study_pair(ds: Dataset) -> Dataset | None:
    """The dataset :func:`real_dataset_changes` studies: its second traverse as the queries where its registry
    entry declares one, its second half held out (:func:`hold_out`); ``None`` when the second traverse is missing."""
    from .. import fidelity
    from ..datasets import DATASETS

    spec = DATASETS.get(ds.name)
    pair = fidelity.offset_traverse(ds) if spec is not None and spec.second_traverse else ds
    return None if pair is None else hold_out(pair)


def changes(results: pd.DataFrame, rule: str = "max") -> pd.DataFrame:
    """Recall@1 of every arm against the base, paired per query.

    Per query, its top-1 outcome with views (averaged over seeds) minus its
    outcome at base; ``delta`` is the mean over queries (the recall@1 change),
    ``ci_low``/``ci_high`` its 95% bootstrap interval over queries, ``effect``
    ``helps`` / ``hurts`` when the interval excludes zero, ``no measurable change``
    otherwise. One row per (query offset, if swept), descriptor and arm.
    """
    keys = [k for k in ("query_lateral", "descriptor") if k in results.columns]
    rows = []
    for key, part in results.groupby(keys, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        base = np.asarray(part[part.arm == "base"].correct.iloc[0], dtype=float)
        for arm, runs in part[(part.arm != "base") & (part.rule == rule)].groupby("arm", sort=False):
            per_query = np.mean([np.asarray(c, dtype=float) for c in runs.correct], axis=0) - base
            low, high = stats.bootstrap_ci(per_query)
            effect = "helps" if low > 0 else "hurts" if high < 0 else "no measurable change"
            rows.append({**dict(zip(keys, key)), "arm": arm, "role": runs.role.iloc[0], "base": base.mean(), "with views": base.mean() + per_query.mean(),
                         "delta": per_query.mean(), "ci_low": low, "ci_high": high, "effect": effect, "seeds": len(runs)})
    return pd.DataFrame(rows)


def verdict_lines(change: pd.DataFrame, dataset_label: str) -> list[str]:
    """The changes of :func:`changes` in plain words, one line per (offset, descriptor): which arms help
    or hurt recall@1, with their intervals, and how close the synthetic arms come to the oracle."""
    from ..tables import descriptor_label

    lines = []
    keys = [k for k in ("query_lateral", "descriptor") if k in change.columns]
    for key, part in change.groupby(keys, sort=False):
        key = dict(zip(keys, key if isinstance(key, tuple) else (key,)))
        where = f"{dataset_label}" + (f", queries {key['query_lateral']:g} m to the side" if "query_lateral" in key else "")
        said = "; ".join(f"{row.arm} {row.effect} ({row.delta:+.3f} [{row.ci_low:+.3f}, {row.ci_high:+.3f}])"
                         for row in part.itertuples())
        line = f"* **{descriptor_label(key['descriptor'])}**, {where} (base recall@1 {part.base.iloc[0]:.3f}): {said}."
        oracle = part[part.role == "oracle"]
        synthetic = part[part.role == "synthetic"]
        if len(oracle) and len(synthetic) and oracle.delta.iloc[0] > 0:
            share = ", ".join(f"{row.arm.removeprefix('synthetic, ')} {row.delta / oracle.delta.iloc[0]:.0%}"
                              for row in synthetic.itertuples())
            line += f" Share of the oracle's gain reached: {share}."
        lines.append(line)
    return lines


# ---------------------------------------------------------------------- the work it will do, before it runs


def scored_images(places: int, views: int, seeds: Sequence[int], far: list[set]) -> int:
    """Images the study scores, each on its own, against one query traverse: the references once, then per seed each
    arm's distinct images (``views``: every synthesised or rendered view of all seeds; the far places that seed
    draws), and a duplicate per place once (every seed's duplicates are the same files' contents, so their scored
    block is the scores cache's after the first seed, :func:`nvslib.experiment.pairwise_scores`)."""
    return places + views + places + sum(len(f) for f in far)


def far_places_drawn(dataset: Dataset, spec: MotionSpec, seeds: Sequence[int]) -> list[set]:
    """Per seed, the distinct images the far-place control gives ``dataset``'s views (drawn as :func:`run_arms` draws
    them, :func:`~nvslib.augment.arms.draw_motions`): each is described and scored once."""
    far = controls()[1].bind(dataset)
    return [{far.view_file(dataset, i, m, seed, make=False) for i, place in enumerate(draw_motions(dataset.n_reference, spec, seed))
             for m in place} for seed in seeds]


def real_dataset_work(ds: Dataset, descriptors: Sequence[Descriptor], learned_depth: Sequence[str], per_place: int,
                      seeds: Sequence[int]) -> list[Work]:
    """What :func:`real_dataset_changes` computes on ``ds``: the places and queries kept (:func:`study_pair`; the held-out
    places are described as the dataset's base and are the far places), ``per_place`` views per kept place and seed for
    each synthesising arm (:func:`real_dataset_arms`), a duplicate's file per kept place; per (arm, seed) the kept
    references and the arm's views scored on their own against the kept queries."""
    from ..grid_work import cached_count, image_shape

    pair = study_pair(ds)
    if pair is None:
        return []
    arms = real_dataset_arms(learned_depth)
    synthesising = [a for a in arms if a.role == "synthetic"]
    views = pair.n_reference * per_place * len(seeds)
    far = far_places_drawn(pair, real_dataset_moves(ds, per_place), seeds)
    scored = pair.n_query * scored_images(pair.n_reference, len(synthesising) * views, seeds, far)
    base, shape = [*ds.reference_paths, *ds.query_paths], image_shape(ds)
    out = [Work("view", ds.name, "(views: warp)", len(synthesising) * views, by=synthesising[0].synthesizer, on=ds)]
    for d in descriptors:
        descriptor = d.bind(ds)
        cached = cached_count(descriptor, base)
        out.append(Work("describe", ds.name, d.name, len(base) + len(synthesising) * views + pair.n_reference, cached, scored,
                        descriptor, ds, shape, ds.query_paths, pair.n_query,
                        image_work=((("base", ds.name, descriptor.config_hash), len(base) - cached),)))
    return out


def street_work(street, query_offsets: Sequence[float], places: int, descriptors: Sequence[Descriptor], per_place: int,
                seeds: Sequence[int], learned_depth: Sequence[str] = (), genwarp: bool = False) -> list[Work]:
    """What :func:`street_study` computes (``street``: the registered rendered town): per query traverse the first
    ``places`` places, ``per_place`` views per place and seed for each arm of :func:`street_sources` (views by the
    synthesising arms, exact renders for the oracle), the query traverses other than the registered one rendered;
    the controls' images (a duplicate's file per place, the held-out places drawn), described once each; every image
    scored on its own against each traverse's queries; every arm's views looked up at each offset (before the
    missing ones are made and again as each arm's images are listed, in the study's own process)."""
    from ..grid_work import cached_count
    from ..street import QUERY_LATERAL

    places = min(places, street.n_reference)
    views = places * per_place * len(seeds)
    offsets = len(query_offsets)
    sources = street_sources(learned_depth, genwarp=genwarp)
    synthesising = [s for s in sources if s.role == "synthetic"]
    n_controls = sum(s.role == "control" for s in sources)
    # the traverse at the registered offset, all places, is the rendered dataset itself (made when it is loaded)
    registered = places == street.n_reference and any(abs(o - QUERY_LATERAL) < 1e-9 for o in query_offsets)
    traverses = (offsets - registered) * places
    out = [Work("view", "rendered street", f"(views: {s.synthesizer.name})", views, by=s.synthesizer, on=street)
           for s in synthesising]
    out = [*_merged_views(out), Work("exact", "rendered street", "(views: exact)", views, by="moved")]
    if traverses:
        out.append(Work("exact", "rendered street", "(traverses: exact)", traverses, by="traverse"))
    shape, base = street.reference_image(0).shape[:2], list(street.reference_paths[:places])
    far = far_places_drawn(street.subset(range(places), range(places)), MotionSpec(per_place=per_place), seeds)
    controls_described = places + len(set().union(*far))  # a duplicate's file per place; the held-out places drawn
    synthesised = len(synthesising) * views
    scored = offsets * places * scored_images(places, synthesised + views, seeds, far)  # the oracle's views too
    out.append(Work("lookup", "rendered street", "(view look-ups)", 2 * offsets * (len(synthesising) + n_controls) * views,
                    on=street, serial=True))
    arms = len(sources)
    for d in descriptors:
        descriptor = d.bind(street)  # as the study uses it (DenseVLAD learns its vocabulary, cached)
        cached = cached_count(descriptor, base)
        # the registered traverse (its references and queries) is the rendered dataset the grid chapters describe
        shared = ((("base", street.name, descriptor.config_hash), 2 * places - cached),) if registered else ()
        described = places + offsets * places + synthesised + views + controls_described
        out.append(Work("describe", "rendered street", d.name, described, cached, scored, descriptor, street, shape,
                        street.reference_paths, places, image_work=shared))
        # at each offset every (arm, seed) reads its queries' and its images' features back, and the base its
        # references' and queries': all but the ones described there and then
        read = offsets * (arms * len(seeds) * places + arms * views + 2 * places) - described
        out.append(Work("read", "rendered street", "(features read back)", max(read, 0), by=descriptor, shape=shape))
    return out


def _merged_views(works: list[Work]) -> list[Work]:
    """Views of one synthesizer (by name) in one unit: the warp arms with the prior, true and learned depths."""
    merged: dict[str, Work] = {}
    for w in works:
        merged[w.label] = replace(merged[w.label], count=merged[w.label].count + w.count) if w.label in merged else w
    return list(merged.values())


@study("extra views")
def _extra_views(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    """:func:`street_study` on the rendered town (``query_offsets``, ``places``) and :func:`real_dataset_changes` on the
    chapter's ``datasets``, with ``per_place`` views, ``seeds`` and the ``learned_depth`` sources whose weights are on
    disk (GenWarp where it is set up), as the chapter runs them."""
    from .. import synthesis
    from ..datasets import load
    from ..synthesis import depth as depth_sources

    real, used = chapter_inputs(parameters, datasets, descriptors)
    learned = [n for n in parameters.get("learned_depth", []) if depth_sources.weights_present(n)]
    per_place, seeds = parameters.get("per_place", 1), parameters.get("seeds", [0])
    out = []
    if parameters.get("query_offsets"):
        street = datasets.get("rendered") or load("rendered")
        out += street_work(street, parameters["query_offsets"], parameters.get("places", street.n_reference), used,
                           per_place, seeds, learned, genwarp=synthesis.get("genwarp").unavailable_reason() is None)
    for ds in real:
        out += real_dataset_work(ds, used, learned, per_place, seeds)
    return out
