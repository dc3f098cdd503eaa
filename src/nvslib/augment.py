"""Novel views as extra views of a place: database augmentation against an oracle and controls.

The paper counts every injected view as a new place with its source's ground
truth and asks whether the AUC moves. A user of novel view synthesis for place
recognition asks something else: if every reference place gets synthetic views
from viewpoints it was never seen from, is a query taken from somewhere else
recognised more often? Here each reference place keeps its image and gains
views (:func:`draw_motions`: lateral and forward moves and turns of its camera,
or the paper's orbits); a place scores a query by the best of its images
(``max``) or the mean of its best two (``top2``), and recall@K and the paper's
AUC are computed over places, with the queries and the ground truth unchanged.

Arms (:class:`ViewSource` implementations, one interface):

* :class:`Synthesized`: any registered synthesizer, with its own depth (a
  dataset's prior, a learned depth) or, on the rendered street, the true depth;
  the controls are registered synthesizers too (:func:`controls`): ``identity``
  (the reference image itself: what pooling alone does) and ``far-place`` (a real
  image of a far place: distractors);
* :class:`Exact`: on the rendered street, the exact image from the same pose
  (the oracle: what a perfect synthesizer would give).

Views are made once, in the one view cache of :mod:`nvslib.views` (keyed by what
made them, the source image's content, the motion and, for a stochastic
synthesizer, the seed), so their features are cached too. Scores are the grid's
(:func:`nvslib.experiment.scores`), computed over places.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Protocol, Sequence

import numpy as np
import pandas as pd

from . import metrics, stats
from .cache import stable_hash
from .datasets import Dataset
from .descriptors.base import Descriptor
from .determinism import fixed_threads
from .errors import ConfigError
from .experiment import scores
from .features import describe_paths
from .synthesis import Motion, Synthesizer
from .views import cached_view, maker_key, synthesize_cached, view_path

POOLING = ("max", "top2")


# ---------------------------------------------------------------------- which views


@dataclass(frozen=True)
class MotionSpec:
    """How the views of one place are drawn: ``per_place`` moves, each ``lateral`` metres (a magnitude
    drawn uniformly from the range, to the left or right at random), ``forward`` metres (uniform in
    ``[-forward, forward]``) and a turn of up to ``yaw`` degrees either way."""

    per_place: int = 4
    lateral: tuple[float, float] = (0.25, 2.0)
    forward: float = 0.5
    yaw: float = 5.0

    def __post_init__(self) -> None:
        if self.per_place < 1:
            raise ConfigError(f"per_place must be at least 1, got {self.per_place}")
        low, high = self.lateral
        if not 0 <= low <= high:
            raise ConfigError(f"lateral must be a range 0 <= low <= high in metres, got {self.lateral}")
        if self.forward < 0 or not 0 <= self.yaw <= 180:
            raise ConfigError(f"forward must be >= 0 m and yaw in [0, 180] deg, got {self.forward}, {self.yaw}")


def draw_motions(n_places: int, spec: MotionSpec, seed: int) -> list[list[Motion]]:
    """The motions of every place's views, drawn from ``(seed, place)`` alone (a subset of places gets the
    same views as in the full set)."""
    out = []
    for place in range(n_places):
        rng = np.random.default_rng([seed, place])
        side = rng.choice([-1.0, 1.0], spec.per_place)
        lateral = rng.uniform(*spec.lateral, spec.per_place) * side
        forward = rng.uniform(-spec.forward, spec.forward, spec.per_place)
        yaw = rng.uniform(-spec.yaw, spec.yaw, spec.per_place)
        out.append([Motion(round(float(r), 3), round(float(f), 3), round(float(y), 2))
                    for r, f, y in zip(lateral, forward, yaw)])
    return out


# ---------------------------------------------------------------------- where views come from


class ViewSource(Protocol):
    """Makes (and caches, :mod:`nvslib.views`) the view of reference place ``index`` of ``dataset`` moved by ``motion``."""

    label: str

    def bind(self, dataset: Dataset) -> "ViewSource":
        """This source configured for ``dataset`` (its synthesizer bound to it)."""

    def view_file(self, dataset: Dataset, index: int, motion: Motion, seed: int, make: bool = True) -> Path:
        """The view's image file, made on first use unless ``make`` is False."""


def motion_slot(motion: Motion, n_places: int) -> int:
    """A view's slot among a place's views, from its motion alone (the far-place control spreads a place's views
    over different far places by it)."""
    return int(stable_hash(motion.as_dict(), length=8), 16) % max(n_places // 4, 1)


@dataclass
class Synthesized:
    """Views from a registered synthesizer, bound to the dataset (its prior and frame): a novel view synthesizer,
    or one of the controls, ``identity`` (the reference image itself: duplicates) and ``far-place`` (a real image
    of another place: distractors). ``depth`` gives the source image's depth from its path (the rendered street's
    true depth, :func:`nvslib.scenes.true_depth`); ``None``: the synthesizer's own depth source."""

    synthesizer: Synthesizer
    label: str = ""
    depth: Callable[[Path], np.ndarray] | None = None
    depth_label: str = ""

    def bind(self, dataset: Dataset) -> "Synthesized":
        return replace(self, synthesizer=self.synthesizer.bind(dataset))

    def view_file(self, dataset, index, motion, seed, make=True):
        paths = dataset.reference_paths
        real = self.synthesizer.real_view(paths, index, motion_slot(motion, len(paths)))
        if real is not None:  # a control that uses a real image of the dataset
            return Path(real)
        self.synthesizer.check_bound(dataset, "nvslib.augment")
        source = paths[index]
        if not make:
            return view_path(maker_key(self.synthesizer, self.depth_label), source, motion,
                             seed if self.synthesizer.stochastic else None)
        depth = self.depth(source) if self.depth is not None else None
        return synthesize_cached(self.synthesizer, source, motion, seed, depth=depth, depth_label=self.depth_label)


@dataclass
class Exact:
    """The exact image from the moved camera (the rendered street's oracle): ``render(index, motion)``."""

    render: Callable[[int, Motion], np.ndarray]
    label: str = "oracle"

    def bind(self, dataset: Dataset) -> "Exact":
        return self

    def view_file(self, dataset, index, motion, seed, make=True):
        path = view_path("exact", dataset.reference_paths[index], motion)
        return cached_view(path, lambda: self.render(index, motion)) if make else path


# ---------------------------------------------------------------------- the augmented database


@dataclass(frozen=True)
class Augmented:
    """A dataset's references plus views: ``view_paths[j]`` is a view of reference place ``view_places[j]``."""

    dataset: Dataset
    view_paths: tuple[Path, ...] = ()
    view_places: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    motions: tuple[Motion, ...] = ()


def augment(dataset: Dataset, source: ViewSource, motions: Sequence[Sequence[Motion]], seed: int = 0,
            n_jobs: int = 1, progress: bool = False) -> Augmented:
    """Every reference place's views from ``source`` (bound to ``dataset`` here; ``motions[i]``: those of place
    ``i``), the missing ones made in ``n_jobs`` processes (joblib)."""
    from joblib import Parallel, delayed

    from .progress import tqdm

    if len(motions) != dataset.n_reference:
        raise ConfigError(f"motions are given for {len(motions)} places, {dataset.name} has {dataset.n_reference}")
    source = source.bind(dataset)
    jobs = [(i, m) for i, place in enumerate(motions) for m in place]
    todo = [(i, m) for i, m in jobs if not source.view_file(dataset, i, m, seed, make=False).is_file()]
    if todo:
        runs = tqdm(todo, desc=f"views: {source.label}", disable=not progress)
        if n_jobs == 1:
            for i, m in runs:
                source.view_file(dataset, i, m, seed)
        else:
            Parallel(n_jobs=n_jobs)(delayed(source.view_file)(dataset, i, m, seed) for i, m in runs)
    paths = [source.view_file(dataset, i, m, seed, make=False) for i, m in jobs]
    return Augmented(dataset, tuple(paths), np.array([i for i, _ in jobs], dtype=int), tuple(m for _, m in jobs))


def pool(S_views: np.ndarray, view_places: np.ndarray, S_places: np.ndarray, rule: str = "max") -> np.ndarray:
    """Place-by-query scores: each place's own score ``S_places`` and its views' rows of ``S_views`` pooled
    by ``rule``: ``max`` (the best image of the place) or ``top2`` (the mean of its best two images)."""
    if rule not in POOLING:
        raise ConfigError(f"pooling must be one of {', '.join(POOLING)}, got {rule!r}")
    n_places, n_query = S_places.shape
    counts = np.bincount(view_places, minlength=n_places)
    if len(np.unique(counts)) > 1:
        raise ConfigError("every place needs the same number of views")
    per_place = int(counts[0]) if n_places else 0
    order = np.argsort(view_places, kind="stable")
    stacked = np.concatenate([S_places[:, None, :], S_views[order].reshape(n_places, per_place, n_query)], axis=1)
    if rule == "max":
        return stacked.max(axis=1)
    best_two = -np.partition(-stacked, 1, axis=1)[:, :2] if stacked.shape[1] > 1 else stacked
    return best_two.mean(axis=1)


def pairwise_parts(augmented: Augmented, descriptor: Descriptor,
                   progress: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """The descriptor's pairwise scores of the references and of the views against the queries
    (``None`` without views); ``descriptor`` bound to the dataset (checked).

    Scored one image against all queries at a time: a matrix product's last bits depend on where a
    row falls in the BLAS kernel's tiles, so scoring the views as one block would give a view with
    a reference's features a score a rounding away from the reference's own."""
    dataset = augmented.dataset
    descriptor.check_bound(dataset, "nvslib.augment")
    ref = describe_paths(descriptor, dataset.reference_paths, progress=progress, label="reference")
    qry = describe_paths(descriptor, dataset.query_paths, progress=progress, label="query")
    with fixed_threads():
        S = rowwise_similarity(descriptor, ref, qry)
        if not augmented.view_paths:
            return S, None
        views = describe_paths(descriptor, list(augmented.view_paths), progress=progress, label="views")
        return S, rowwise_similarity(descriptor, views, qry)


def rowwise_similarity(descriptor: Descriptor, features: np.ndarray, query_features: np.ndarray) -> np.ndarray:
    """``descriptor.pairwise_similarity`` of each image's features against all queries, one image at a time
    (float64): an image's row is the same bits whichever other images are scored with it."""
    return np.concatenate([np.asarray(descriptor.pairwise_similarity(f[None], query_features), dtype=np.float64)
                           for f in features])


def pooled_similarity(augmented: Augmented, descriptor: Descriptor, parts: tuple[np.ndarray, np.ndarray | None],
                      rule: str = "max") -> np.ndarray:
    """:func:`place_similarity` from :func:`pairwise_parts` (one scoring serves every pooling rule)."""
    S, S_views = parts
    if S_views is not None:
        S = pool(S_views, augmented.view_places, S, rule)
    return np.asarray(descriptor.finalize_similarity(S), dtype=np.float64)


def place_similarity(augmented: Augmented, descriptor: Descriptor, rule: str = "max",
                     progress: bool = False) -> np.ndarray:
    """``(n_places, n_query)`` similarity of the augmented database (``Augmented(dataset)``: no views).

    Pairwise scores are pooled per place first and the descriptor's whole-matrix
    step (Patch-NetVLAD's per-query z-score) is applied to the pooled matrix, so
    duplicate views leave every score as it was.
    """
    d = descriptor.bind(augmented.dataset)
    return pooled_similarity(augmented, d, pairwise_parts(augmented, d, progress), rule)


def top1_correct(S: np.ndarray, dataset: Dataset) -> np.ndarray:
    """Per query with a true match: is its answer a true match (the paper's recall@1: hard ground truth only)?"""
    return metrics.hits_at_k(S, dataset.gt_hard, 1)


def top1(S: np.ndarray, dataset: Dataset) -> np.ndarray:
    """Per query, the place recall@1 takes as its answer."""
    return metrics.best_match(S, dataset.gt_hard)


# ---------------------------------------------------------------------- the experiment


def run_arms(dataset: Dataset, descriptors: Sequence[Descriptor], sources: Sequence[ViewSource],
             spec: MotionSpec = MotionSpec(), seeds: Sequence[int] = (0,), rules: Sequence[str] = POOLING,
             n_jobs: int = 1, progress: bool = False) -> pd.DataFrame:
    """One row per (descriptor, arm, pooling rule, seed) with AUC and recall@1/5/10 over places, and the
    per-query top-1 outcome (``correct``: a boolean array; ``top1``: the best place) for the per-query analysis. The arm
    ``base`` (no views) has one row per descriptor and seed. Scores are the grid's (:func:`nvslib.experiment.scores`),
    over places; the descriptors and the arms are bound to ``dataset`` once, here."""
    rows = []
    sources = [source.bind(dataset) for source in sources]
    for d in descriptors:
        bound = d.bind(dataset)
        base_S = place_similarity(Augmented(dataset), bound)
        base = {"descriptor": d.name, "arm": "base", "rule": "none", **scores(base_S, dataset),
                "correct": top1_correct(base_S, dataset), "top1": top1(base_S, dataset)}
        for seed in seeds:
            rows.append({**base, "seed": seed})
            motions = draw_motions(dataset.n_reference, spec, seed)
            for source in sources:
                augmented = augment(dataset, source, motions, seed, n_jobs=n_jobs, progress=progress)
                parts = pairwise_parts(augmented, bound)  # scored once, pooled by every rule
                for rule in rules:
                    S = pooled_similarity(augmented, bound, parts, rule)
                    rows.append({"descriptor": d.name, "arm": source.label, "rule": rule, "seed": seed,
                                 **scores(S, dataset), "correct": top1_correct(S, dataset), "top1": top1(S, dataset)})
    return pd.DataFrame(rows)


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


def street_sources(learned_depth: Sequence[str] = (), genwarp: bool = False) -> list[ViewSource]:
    """The arms on the rendered street: synthetic views with the street's prior and with its true depth
    (and each learned depth source, GenWarp), the oracle, duplicates and far places."""
    from . import scenes, synthesis

    sources: list[ViewSource] = [Synthesized(synthesis.get("warp"), "synthetic, prior depth"),
                                 Synthesized(synthesis.get("warp"), "synthetic, true depth", depth=scenes.true_depth,
                                             depth_label="true")]
    sources += [Synthesized(synthesis.get("warp", depth=name), f"synthetic, {name}") for name in learned_depth]
    if genwarp:
        sources.append(Synthesized(synthesis.get("genwarp"), "synthetic, GenWarp"))
    return [*sources, Exact(scenes.exact_view), *controls()]


def controls() -> list[ViewSource]:
    """The two controls, as registered synthesizers: ``identity`` (duplicates: the reference image itself, what
    pooling alone does) and ``far-place`` (distractors: real images of other places)."""
    from . import synthesis

    return [Synthesized(synthesis.get("identity"), "duplicates"), Synthesized(synthesis.get("far-place"), "far places")]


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
            rows.append({**dict(zip(keys, key)), "arm": arm, "base": base.mean(), "with views": base.mean() + per_query.mean(),
                         "delta": per_query.mean(), "ci_low": low, "ci_high": high, "effect": effect, "seeds": len(runs)})
    return pd.DataFrame(rows)


def verdict_lines(change: pd.DataFrame, dataset_label: str) -> list[str]:
    """The changes of :func:`changes` in plain words, one line per (offset, descriptor): which arms help
    or hurt recall@1, with their intervals, and how close the synthetic arms come to the oracle."""
    from .tables import descriptor_label

    lines = []
    keys = [k for k in ("query_lateral", "descriptor") if k in change.columns]
    for key, part in change.groupby(keys, sort=False):
        key = dict(zip(keys, key if isinstance(key, tuple) else (key,)))
        where = f"{dataset_label}" + (f", queries {key['query_lateral']:g} m to the side" if "query_lateral" in key else "")
        said = "; ".join(f"{row.arm} {row.effect} ({row.delta:+.3f} [{row.ci_low:+.3f}, {row.ci_high:+.3f}])"
                         for row in part.itertuples())
        line = f"* **{descriptor_label(key['descriptor'])}**, {where} (base recall@1 {part.base.iloc[0]:.3f}): {said}."
        oracle = part[part.arm.str.startswith("oracle")]
        synthetic = part[part.arm.str.startswith("synthetic")]
        if len(oracle) and len(synthetic) and oracle.delta.iloc[0] > 0:
            share = ", ".join(f"{row.arm.removeprefix('synthetic, ')} {row.delta / oracle.delta.iloc[0]:.0%}"
                              for row in synthetic.itertuples())
            line += f" Share of the oracle's gain reached: {share}."
        lines.append(line)
    return lines
