"""From the ground to the air: can a ground robot's image, lifted by a synthesised view to a drone's height, find its
place among a drone's images? The paper's motivating use (its Conclusions: "a novel overhead view generated from a
scene taken by a ground robot could be used to guide an aerial robot to that location"), measured on nvslib's
rendered town, where every pose renders exactly (not the paper's data).

* **The aerial database** (:func:`aerial_database`): the town's places seen from above the reference camera (the
  centre line) at each altitude above the road, pitched down by :func:`nvslib.street.climb`'s rule (to look at the
  point :data:`nvslib.street.AIM_AHEAD` m ahead at the ground camera's eye height), in the reference traverse's light,
  rendered exactly. At the ground camera's own height (1.6 m) it is the reference traverse itself.
* **The ground robot's queries**: the town's query traverse as it is (a lane to the right, towards dusk, yaw jitter).
* **Arms** (:func:`arms`), the queries each altitude is searched with: the ground image as it is; the warp
  synthesizer lifting it by the same climb (up by the altitude, pitched as the database) with the town's scene prior,
  and with its true depth; each learned depth source and GenWarp where their weights are present; the oracle, the
  exact image from the lifted pose in the query's light (what a perfect synthesizer would give). The reverse, the
  aerial images as queries against the ground database, costs no image more and is a row of its own.

Views go through the one view cache (:mod:`nvslib.views`), scores through :func:`nvslib.experiment.scores` (the
paper's AUC, recall@K by its rule); the plan counts the study's work from :func:`_ground_to_air`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from . import metrics, stats
from .datasets import Dataset
from .descriptors.base import Descriptor
from .experiment import scores, similarity_matrix
from .synthesis import Lift
from .views import cached_view, maker_key, synthesize_cached, view_path
from .work import Work, chapter_inputs, study

ALTITUDES = (1.6, 3.0, 6.0, 12.0, 25.0)  # metres above the road: the ground camera's own height, then a drone's
AUC_RESAMPLES = 100  # query resamples of each AUC's bootstrap interval (each a full PR curve; recall's take 9,999)
HOLE_VIEWS = "(hole shares: the warps again, not written)"
REVERSE = "reverse: aerial queries"  # the oracle's views against the ground references


@dataclass(frozen=True)
class Arm:
    """The queries of one arm: ``role`` ``"base"`` (the ground image as it is), ``"synthetic"`` (the registered
    synthesizer ``synthesizer`` with ``options``, bound to the town; with ``true_depth`` given the image's exact
    depth) or ``"oracle"`` (the exact image from the lifted pose)."""

    label: str
    role: str
    synthesizer: str = ""
    options: dict = field(default_factory=dict)
    true_depth: bool = False

    def bound(self, town: Dataset):
        """This arm's synthesizer bound to ``town`` (``None`` for the ground image and the oracle)."""
        from . import synthesis

        return synthesis.get(self.synthesizer, **self.options).bind(town) if self.synthesizer else None

    def query_file(self, town: Dataset, maker, index: int, lift: Lift, make: bool = True) -> Path:
        """The file of query ``index`` lifted by ``lift`` (``maker``: :meth:`bound`), made on first use unless
        ``make`` is False; the query image itself for the base arm and for no lift."""
        from . import street

        source = town.query_paths[index]
        if self.role == "base" or lift.is_zero:
            return source
        if self.role == "oracle":
            path = view_path("exact", source, lift)
            if not make:
                return path
            light = street.condition(street.QUERY_STRENGTH)
            return cached_view(path, lambda: street.exact_view(index, lift, street.QUERY_LATERAL, street.query_yaw(index),
                                                               light))
        label = "true" if self.true_depth else ""
        if not make:
            return view_path(maker_key(maker, label), source, lift, 0 if maker.stochastic else None)
        depth = street.true_depth(source) if self.true_depth else None
        return synthesize_cached(maker, source, lift, seed=0, depth=depth, depth_label=label)


def arms(learned_depth: Sequence[str] = (), genwarp: bool = False) -> list[Arm]:
    """The study's arms: the ground image, the warp with the town's prior and with its true depth, each learned depth
    source (names of :mod:`nvslib.synthesis.depth`), GenWarp when ``genwarp``, and the oracle."""
    out = [Arm("ground image", "base"), Arm("lifted, prior depth", "synthetic", "warp"),
           Arm("lifted, true depth", "synthetic", "warp", true_depth=True)]
    out += [Arm(f"lifted, {name}", "synthetic", "warp", {"depth": name}) for name in learned_depth]
    if genwarp:
        out.append(Arm("lifted, GenWarp", "synthetic", "genwarp"))
    return [*out, Arm("oracle", "oracle")]


def database_file(town: Dataset, index: int, altitude: float, make: bool = True) -> Path:
    """Place ``index``'s aerial image at ``altitude``, rendered exactly in the reference light on first use (the
    reference image itself at the ground camera's height)."""
    from . import street

    lift = street.climb(altitude)
    source = town.reference_paths[index]
    if lift.is_zero:
        return source
    path = view_path("exact", source, lift)
    return cached_view(path, lambda: street.exact_view(index, lift)) if make else path


def aerial_database(town: Dataset, altitude: float, files: Sequence[Path] | None = None) -> Dataset:
    """``town`` with its references the aerial images at ``altitude`` (``files``: made already), queries and
    ground truth unchanged."""
    files = [database_file(town, i, altitude) for i in range(town.n_reference)] if files is None else list(files)
    return replace(town, reference_paths=files)


def reverse_dataset(town: Dataset, aerial_files: Sequence[Path]) -> Dataset:
    """Aerial images as queries against the town's ground references: ``aerial_files`` are the oracle's views (the
    query cameras lifted, in the query's light), so at the ground camera's height this is the town itself."""
    return replace(town, query_paths=list(aerial_files))


def _make(task):
    kind, args = task
    return database_file(*args) if kind == "database" else args[0].query_file(*args[1:])


def make_files(town: Dataset, altitudes: Sequence[float], study_arms: Sequence[Arm], makers: Sequence,
               n_jobs: int = 1, progress: bool = False) -> tuple[dict, dict]:
    """Every aerial image and lifted query the study reads, missing ones made in ``n_jobs`` processes, or as tasks of
    the dask cluster of ``$NVSLIB_SCHEDULER`` (each a task of its own: the same bits as one process), each under this
    process's cache (a worker process of an earlier start may hold another in its environment); returns
    ``{altitude: files}`` and ``{(arm, altitude): files}``."""
    from joblib import Parallel, delayed

    from . import street
    from .cluster import _in_cache, map_in_cache, scheduler_address
    from .paths import cache_dir
    from .progress import tqdm

    n = town.n_reference
    tasks = [("database", (town, i, a)) for a in altitudes for i in range(n) if not database_file(town, i, a, False).is_file()]
    tasks += [("query", (arm, town, maker, i, street.climb(a))) for a in altitudes for arm, maker in zip(study_arms, makers)
              for i in range(town.n_query) if not arm.query_file(town, maker, i, street.climb(a), make=False).is_file()]
    if tasks and scheduler_address():  # the cluster's workers, as the extra-views study's views
        map_in_cache(_make, [(t,) for t in tasks], str(cache_dir()), "aerial views", progress)
    elif n_jobs != 1 and len(tasks) > 1:
        jobs = tqdm(tasks, desc="aerial views", unit="view", disable=not progress)
        Parallel(n_jobs=n_jobs)(delayed(_in_cache)(str(cache_dir()), _make, t) for t in jobs)
    else:
        for t in tqdm(tasks, desc="aerial views", unit="view", disable=not progress):
            _make(t)
    databases = {a: [database_file(town, i, a) for i in range(n)] for a in altitudes}
    queries = {(arm.label, a): [arm.query_file(town, maker, i, street.climb(a)) for i in range(town.n_query)]
               for arm, maker in zip(study_arms, makers) for a in altitudes}
    return databases, queries


def score_row(S: np.ndarray, dataset: Dataset, resamples: int = AUC_RESAMPLES) -> dict:
    """The paper's metrics of ``S`` (:func:`nvslib.experiment.scores`), the per-query recall@1 and @5 outcomes
    (``correct``, ``correct@5``) with their 95% bootstrap intervals over queries, and the AUC's interval from
    ``resamples`` resamples of the queries (seed 0)."""
    values = scores(S, dataset)
    hits = {k: metrics.hits_at_k(S, dataset.gt_hard, k) for k in (1, 5)}
    row = {**values, "correct": hits[1], "correct@5": hits[5]}
    for k, outcome in hits.items():
        row[f"recall@{k} low"], row[f"recall@{k} high"] = stats.bootstrap_ci(outcome.astype(float))
    rng = np.random.default_rng(0)
    draws = [rng.integers(0, dataset.n_query, dataset.n_query) for _ in range(resamples)]
    aucs = [metrics.auc(S[:, q], dataset.gt_hard[:, q], dataset.gt_soft[:, q]) for q in draws]
    row["auc low"], row["auc high"] = (float(np.percentile(aucs, 2.5)), float(np.percentile(aucs, 97.5))) if aucs else (
        np.nan, np.nan)
    return row


def _altitude_rows(town: Dataset, descriptor: Descriptor, altitude: float, database: list, queries: dict,
                   study_arms: Sequence[Arm]) -> list[dict]:
    """One descriptor's rows at one altitude: every arm's queries against the aerial database, and the reverse."""
    aerial = aerial_database(town, altitude, database)
    rows = []
    for arm in study_arms:
        searched = replace(aerial, query_paths=queries[(arm.label, altitude)])
        S = similarity_matrix(searched, descriptor, progress=False)
        rows.append({"descriptor": descriptor.name, "altitude": altitude, "arm": arm.label, "role": arm.role,
                     **score_row(S, searched)})
    reverse = reverse_dataset(town, queries[("oracle", altitude)])
    rows.append({"descriptor": descriptor.name, "altitude": altitude, "arm": REVERSE, "role": "reverse",
                 **score_row(similarity_matrix(reverse, descriptor, progress=False), reverse)})
    return rows


@dataclass(frozen=True)
class GroundToAir:
    """The study's inputs and results: the town's places used, the altitudes, the arms, the files (aerial database per
    altitude, each arm's queries per altitude), one row per (descriptor, altitude, arm) and the hole shares."""

    town: Dataset
    altitudes: tuple
    arms: list
    databases: dict
    queries: dict
    results: pd.DataFrame
    holes: pd.DataFrame


def town_places(places: int | None = None, n_jobs: int = 1) -> Dataset:
    """The rendered town's first ``places`` places (references and queries; all of them for ``None``)."""
    from .datasets import load

    town = load("rendered")
    n = town.n_reference if places is None else min(int(places), town.n_reference)
    return town.subset(range(n), range(n))


def ground_to_air(altitudes: Sequence[float], descriptors: Sequence[Descriptor], places: int | None = None,
                  learned_depth: Sequence[str] = (), genwarp: bool = False, n_jobs: int = 1,
                  progress: bool = False) -> GroundToAir:
    """The study: the aerial database at each of ``altitudes`` (metres above the road), every arm of :func:`arms`
    searching it with the town's query traverse, the first ``places`` places; per (descriptor, altitude) a task of
    its own in a pool of ``n_jobs`` processes (the rows are the same, in the same order, whatever ``n_jobs``)."""
    from joblib import Parallel, delayed

    from .cluster import _in_cache
    from .paths import cache_dir
    from .progress import tqdm

    altitudes = tuple(float(a) for a in altitudes)
    town = town_places(places)
    study_arms = arms(learned_depth, genwarp)
    makers = [arm.bound(town) for arm in study_arms]
    databases, queries = make_files(town, altitudes, study_arms, makers, n_jobs, progress)
    bound = [d.bind(town) for d in descriptors]  # DenseVLAD: the town's vocabulary at every altitude
    tasks = [(d, a) for d in bound for a in altitudes]
    runs = Parallel(n_jobs=n_jobs, return_as="generator")(
        delayed(_in_cache)(str(cache_dir()), _altitude_rows, town, d, a, databases[a], queries, study_arms) for d, a in tasks)
    rows = [row for run in tqdm(runs, total=len(tasks), desc="altitudes", unit="task", disable=not progress) for row in run]
    holes = hole_shares(town, altitudes, study_arms, makers)
    return GroundToAir(town, altitudes, study_arms, databases, queries, pd.DataFrame(rows), holes)


def hole_shares(town: Dataset, altitudes: Sequence[float], study_arms: Sequence[Arm], makers: Sequence) -> pd.DataFrame:
    """Per warp arm and altitude: the mean share of each lifted view's pixels that the ground camera never saw
    (the warp's holes, before its fill), from the same warps as the views (recomputed: the cache keeps the image)."""
    from . import street
    from .images import load_image

    rows = []
    for arm, maker in zip(study_arms, makers):
        if arm.synthesizer != "warp":  # GenWarp's fill is its own: no holes to count
            continue
        for a in altitudes:
            lift = street.climb(a)
            shares = []
            for source in town.query_paths:
                depth = street.true_depth(source) if arm.true_depth else None
                mask = maker.synthesize(load_image(source), lift, depth=depth, seed=0).mask
                shares.append(np.nan if mask is None else 1.0 - float(np.mean(mask)))
            rows.append({"arm": arm.label, "altitude": a, "holes": float(np.mean(shares)), "worst": float(np.max(shares))})
    return pd.DataFrame(rows)


def by_altitude(results: pd.DataFrame, value: str = "recall@1") -> pd.DataFrame:
    """``value`` with rows (altitude, arm) and a column per descriptor."""
    return results.pivot_table(index=["altitude", "arm"], columns="descriptor", values=value, sort=False)


def verdict_lines(results: pd.DataFrame, value: str = "recall@1") -> list[str]:
    """Per descriptor and synthetic arm, in words: the highest altitude at which the lifted view recovers at least
    half of the oracle's gain in ``value`` over the ground image (at altitudes where the oracle gains at all)."""
    from .tables import descriptor_label

    lines = []
    for name, part in results.groupby("descriptor", sort=False):
        table = part.pivot_table(index="altitude", columns="arm", values=value, sort=False)
        base, oracle = table["ground image"], table["oracle"]
        gain = oracle - base
        said = []
        for arm in part[part.role == "synthetic"].arm.unique():
            enough = table.index[(gain > 0) & (table[arm] - base >= 0.5 * gain)]
            said.append(f"{arm.removeprefix('lifted, ')} up to **{max(enough):g} m**" if len(enough)
                        else f"{arm.removeprefix('lifted, ')} at no altitude")
        gains = ", ".join(f"{a:g} m {g:+.3f}" for a, g in gain.items())
        lines.append(f"* **{descriptor_label(name)}**: the lifted view recovers at least half of the oracle's {value} gain "
                     f"with {'; '.join(said)} (oracle's gain over the ground image: {gains}).")
    return lines


def altitude_table(results: pd.DataFrame, value: str = "recall@1", caption: str = ""):
    """``value`` in bold over its 95% interval over queries (HTML line break), rows (altitude, arm), a column per
    descriptor, each arm's cell coloured by the paper's rule against the ground image at the same altitude (green: better or equal within 0.009;
    black: within 0.09; red: worse; bold black: the same)."""
    from .tables import CSS, change_class, descriptor_label

    shown = results.assign(cell=[f"<b>{m:.3f}</b><br>[{lo:.3f}, {hi:.3f}]" for m, lo, hi in
                                 zip(results[value], results[f"{value} low"], results[f"{value} high"])])
    text = shown.pivot_table(index=["altitude", "arm"], columns="descriptor", values="cell", aggfunc="first", sort=False)
    means = by_altitude(results, value)
    base = means.xs("ground image", level="arm")
    classes = pd.DataFrame([[CSS[change_class(means.loc[(a, arm), d], base.loc[a, d])] if arm != "ground image" else ""
                             for d in text.columns] for a, arm in text.index], index=text.index, columns=text.columns)
    return (text.style.apply(lambda _: classes, axis=None).format_index(lambda a: f"{a:g} m" if isinstance(a, float) else a)
            .format_index(descriptor_label, axis=1).set_caption(caption))


# ---------------------------------------------------------------------- the work it will do, before it runs


@study("ground to air")
def _ground_to_air(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    """What :func:`ground_to_air` computes from the chapter's ``altitudes``, ``places`` and ``learned_depth`` (those with
    weights on disk; GenWarp where it is set up): per altitude above the ground camera's the aerial database and the
    oracle's views rendered, each synthetic arm's views made (and made again for the hole shares); each descriptor
    describes every image once and scores each (altitude, arm) and the reverse; each of those rows' metrics and its AUC's
    resamples."""
    from . import street, synthesis
    from .grid_work import cached_count
    from .synthesis import depth as depth_sources

    _, used = chapter_inputs(parameters, datasets, descriptors)
    learned = [n for n in parameters.get("learned_depth", []) if depth_sources.weights_present(n)]
    study_arms = arms(learned, genwarp=synthesis.get("genwarp").unavailable_reason() is None)
    town = town_places(parameters.get("places"))
    altitudes = [float(a) for a in parameters.get("altitudes", ALTITUDES)]
    lifted = sum(not street.climb(a).is_zero for a in altitudes)
    n = town.n_reference
    synthetic = [a for a in study_arms if a.role == "synthetic"]
    warp = synthetic[0].bound(town)
    out = [Work("exact", "rendered street", "(aerial database and oracle: exact)", 2 * n * lifted, by="aerial"),
           Work("view", "rendered street", "(views: warp)", len(synthetic) * n * lifted, by=warp, on=town),
           Work("view", "rendered street", HOLE_VIEWS, sum(a.synthesizer == "warp" for a in synthetic) * n * lifted,
                by=warp, on=town)]
    base = [*town.reference_paths, *town.query_paths]
    images = 2 * n + n * lifted * len(study_arms)  # the base's; per lifted altitude its database and the arms' views
    rows = len(altitudes) * (len(study_arms) + 1)  # every arm and the reverse at every altitude
    blocks = lifted * (len(study_arms) + 1) + (len(altitudes) - lifted)  # at 1.6 m every row is the base's matrix
    for d in used:
        descriptor = d.bind(town)
        cached = cached_count(descriptor, base)
        out.append(Work("describe", "rendered street", d.name, images, cached, blocks * n * n, descriptor, town,
                        tuple(street.SHAPE), town.query_paths, n,
                        image_work=((("base", town.name, descriptor.config_hash), len(base) - cached),)))
        out.append(Work("row", "rendered street", "(metrics and AUC resamples)", 0, pairs=rows * (1 + AUC_RESAMPLES),
                        by=descriptor, on=town, shape=tuple(street.SHAPE)))
    return out
