"""The extra-views study: every arm's views added to a dataset's places, scored against the base, per query and
seed; the rendered street's sweep over the query traverse's offset; real datasets; the verdict in words."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .. import stats
from ..datasets import Dataset
from ..descriptors.base import Descriptor
from ..determinism import fixed_threads
from ..experiment import scores
from ..features import describe_paths
from ..synthesis import Motion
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
    from dataclasses import replace

    return replace(kept, held_out_paths=dataset.reference_paths[keep:])


def real_dataset_changes(loaded: Sequence[Dataset], descriptors: Sequence[Descriptor], learned_depth: Sequence[str],
                         per_place: int, seeds: Sequence[int], n_jobs: int = 1) -> dict[str, pd.DataFrame]:
    """The extra-views study on real datasets (no oracle): per dataset its second traverse as the queries where its
    registry entry declares one (GardensPoint's ``day_left`` against ``day_right``), else the dataset itself, with the
    second half of its places held out (:func:`hold_out`: the far-place control's distractors, in no database); the
    moves its registry entry declares (``extra_view_moves``); the warp synthesizer with the dataset's prior and each
    learned depth source, and the controls. Returns the recall@1 changes (:func:`changes`) by dataset name."""
    from .. import synthesis
    from ..datasets import DATASETS

    arms = [Synthesized(synthesis.get("warp"), "synthetic, prior depth"),
            *[Synthesized(synthesis.get("warp", depth=name), f"synthetic, {name}") for name in learned_depth], *controls()]
    out = {}
    for ds in loaded:
        pair = study_pair(ds)
        if pair is None:
            continue
        spec = DATASETS.get(ds.name)
        moves = MotionSpec(per_place=per_place, **(spec.extra_view_moves if spec is not None else {}))
        out[ds.name] = changes(run_arms(pair, descriptors, arms, moves, seeds, n_jobs=n_jobs))
    return out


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
