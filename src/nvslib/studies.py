"""The beyond-the-paper studies built from the injection grid: controls, fixed-viewpoint sweeps, and the AUC
decomposition over a grid. Each returns a tidy table the chapters show."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from . import diagnostics, experiment, grid_work, stats
from .datasets import Dataset
from .descriptors.base import Descriptor
from .synthesis import Synthesizer, Viewpoint, get
from .work import Work, chapter_inputs, chapter_synthesizer, study

CONTROL_ARMS = ("duplicate", "synthetic", "different place")


def control_grid(datasets: Sequence[Dataset], descriptors: Sequence[Descriptor], synthesizer: Synthesizer,
                 ks: Sequence[int], level: str, seeds: Sequence[int], n_jobs: int = 1) -> pd.DataFrame:
    """The query-injection grid three times with the same sources and seeds (column ``arm``): ``duplicate`` (the
    source itself, the registered ``identity``), ``synthetic`` (``synthesizer``'s view) and ``different place``
    (a real image half the route away, the registered ``far-place``, given the source's ground truth)."""
    arms = control_arms(synthesizer)
    frames = [experiment.run_grid(datasets, descriptors, s, targets=["query"], ks=ks, levels=[level], seeds=seeds,
                                  n_jobs=n_jobs, progress=False).assign(arm=arm) for arm, s in arms.items()]
    return pd.concat(frames, ignore_index=True)


def control_arms(synthesizer: Synthesizer) -> dict[str, Synthesizer]:
    """The three arms of :func:`control_grid` by name: the identity, ``synthesizer`` and the far-place control."""
    return dict(zip(CONTROL_ARMS, (get("identity"), synthesizer, get("far-place"))))


@study("control grid")
def _control_grid(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    """:func:`control_grid`'s three grids at the chapter's first level (``levels[0]``)."""
    chosen = chapter_inputs(parameters, datasets, descriptors)
    return [w for arm in control_arms(chapter_synthesizer(parameters)).values()
            for w in grid_work.grid_work(*chosen, arm, targets=["query"], ks=parameters["ks"], levels=parameters["levels"][:1],
                                          seeds=parameters["seeds"])]


def control_positions(summary: pd.DataFrame) -> pd.DataFrame:
    """Mean AUC change per arm of :func:`control_grid`'s summary, and where the synthetic views sit between the
    controls (``synthetic position``: 0 = like a duplicate, 1 = like a different place)."""
    means = summary.pivot_table(index=["dataset", "descriptor", "k"], columns="arm", values="mean")[list(CONTROL_ARMS)]
    means["synthetic position"] = (means["synthetic"] - means["duplicate"]) / (means["different place"] - means["duplicate"])
    return means


def viewpoint_sweep(datasets: Sequence[Dataset], descriptors: Sequence[Descriptor], synthesizer: Synthesizer, k: int,
                    angles: Sequence[float], seeds: Sequence[int], n_jobs: int = 1) -> pd.DataFrame:
    """Query injections of ``k`` views from one fixed viewpoint each, swept in elevation (azimuth 0) and in azimuth
    (elevation 0) over ``angles``, radius 0: the grid's rows with ``axis``, ``angle`` and ``delta_recall@1``."""
    frames = []
    for axis, viewpoints in sweep_viewpoints(angles).items():
        g = experiment.run_grid(datasets, descriptors, synthesizer, targets=["query"], ks=[k], levels=viewpoints,
                                seeds=seeds, n_jobs=n_jobs, progress=False)
        angle = {experiment.level_label(vp): a for vp, a in zip(viewpoints, angles)}
        frames.append(g.assign(axis=axis, angle=g.level.map(angle)))
    sweep = pd.concat(frames, ignore_index=True)
    sweep["delta_recall@1"] = sweep["recall@1"] - sweep["base_recall@1"]
    return sweep


def sweep_viewpoints(angles: Sequence[float]) -> dict[str, list[Viewpoint]]:
    """:func:`viewpoint_sweep`'s fixed viewpoints per axis: elevation (azimuth 0) and azimuth (elevation 0), radius 0."""
    return {"elevation": [Viewpoint(0, a, 0) for a in angles], "azimuth": [Viewpoint(a, 0, 0) for a in angles]}


@study("viewpoint sweep")
def _viewpoint_sweep(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    """:func:`viewpoint_sweep` with ``k = max(ks)`` over the chapter's ``angles``: one grid per axis (the two axes
    meet at angle 0, one view file and one row, counted once)."""
    chosen, synth = chapter_inputs(parameters, datasets, descriptors), chapter_synthesizer(parameters)
    return [w for viewpoints in sweep_viewpoints(parameters["angles"]).values()
            for w in grid_work.grid_work(*chosen, synth, targets=["query"], ks=[max(parameters["ks"])], levels=viewpoints,
                                          seeds=parameters["seeds"])]


def sweep_changes(sweep: pd.DataFrame) -> pd.DataFrame:
    """The mean AUC change of :func:`viewpoint_sweep` per (dataset, descriptor, axis, angle), with intervals."""
    ordered = sweep.sort_values(["dataset", "descriptor", "axis", "angle"])
    return stats.summarize(ordered, "delta_auc", ["dataset", "descriptor", "axis", "angle"])


def decomposition_grid(dataset: Dataset, descriptor: Descriptor, synthesizer: Synthesizer, target: str,
                       ks: Sequence[int], levels: Sequence[str], seed: int) -> pd.DataFrame:
    """:func:`nvslib.diagnostics.decompose_auc` for every (level, k) of an injection grid of one dataset and
    descriptor, with the larger of the two effects named (``driver``)."""
    S_base = experiment.similarity_matrix(dataset, descriptor, progress=False)
    rows = []
    for level in levels:
        for k in ks:
            injected = experiment.inject(dataset, target, min(k, len(dataset.paths(target))), level, seed, synthesizer,
                                         progress=False)
            part = diagnostics.decompose_auc(experiment.similarity_matrix(injected, descriptor, progress=False), injected,
                                             S_base, dataset)
            driver = "threshold placement" if abs(part["threshold_effect"]) > abs(part["new_pairs_effect"]) else "new pairs"
            rows.append({"level": level, "k": k, **part, "driver": driver})
    return pd.DataFrame(rows)


@study("auc decomposition")
def _decomposition(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    """:func:`decomposition_grid` of the chapter's one case (``dataset``, ``descriptor``, ``target``) over its ``ks``
    and ``levels`` with its first seed, whose draws :func:`injection_case` opens up again (the largest k): each
    injected matrix from the features (:func:`nvslib.experiment.similarity_matrix`), no grid rows."""
    return grid_work.grid_work(*chapter_inputs(parameters, datasets, descriptors), chapter_synthesizer(parameters),
                                targets=[parameters["target"]], ks=parameters["ks"], levels=parameters["levels"],
                                seeds=parameters["seeds"][:1], read_back=True)


@study("novel views")
def _novel_views(parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    """Per dataset one view per level (:func:`nvslib.figures.novel_view_panel`) and :func:`warped_share`'s views."""
    synth, levels = chapter_synthesizer(parameters), parameters.get("levels", [])
    chosen, _ = chapter_inputs(parameters, datasets, descriptors)
    return [Work("view", ds.name, f"(views: {synth.name})", len(levels) * (1 + min(WARPED_SHARE_QUERIES, ds.n_query)),
                 by=synth, on=ds) for ds in chosen]


WARPED_SHARE_QUERIES = 20


def warped_share(datasets: Sequence[Dataset], synthesizer: Synthesizer, levels: Sequence[str], seed: int = 0,
                 n: int = WARPED_SHARE_QUERIES) -> pd.DataFrame:
    """The share of each view's picture area warped from the source rather than filled, per dataset and level, over
    ``n`` random queries (one viewpoint of the level each): datasets x levels."""
    from .synthesis import sample_viewpoints

    rows = []
    for ds in datasets:
        bound = synthesizer.bind(ds)
        frame = bound.frame_mask
        rng = np.random.default_rng(seed)
        for level in levels:
            for i in rng.choice(ds.n_query, min(n, ds.n_query), replace=False):
                mask = bound.synthesize(ds.query_image(int(i)), sample_viewpoints(level, 1, rng)[0], seed=seed).mask
                rows.append({"dataset": ds.name, "level": level, "warped pixels": mask[frame].mean() if frame is not None else mask.mean()})
    frame = pd.DataFrame(rows, columns=["dataset", "level", "warped pixels"])
    return frame.groupby(["dataset", "level"], sort=False)["warped pixels"].mean().unstack()


def vprbench_comparison(datasets: Sequence[Dataset], names: Sequence[str]) -> pd.DataFrame:
    """For each descriptor of ``names`` that VPR-Bench ran (its ``vprbench_method``), this build's AUC on each
    dataset beside the AUC of VPR-Bench's own precomputed score matrix with the same metric and ground truth
    (``NaN`` where the benchmark published no matrix for that dataset), and their difference."""
    from . import descriptors, metrics
    from .datasets import vprbench_matrix
    from .errors import NvslibError

    rows = []
    for ds in datasets:
        for name in names:
            method = getattr(type(descriptors.get(name)), "vprbench_method", None)
            if method is None:
                continue
            row = {"dataset": ds.name, "descriptor": name,
                   "this build": experiment.evaluate(ds, descriptors.get(name), progress=False)["auc"]}
            try:
                row["VPR-Bench's matrix"] = metrics.auc(vprbench_matrix(method), ds.gt_hard, ds.gt_soft)
            except NvslibError:  # no matrix on disk, or not this dataset's shape
                row["VPR-Bench's matrix"] = np.nan
            rows.append(row)
    table = pd.DataFrame(rows, columns=["dataset", "descriptor", "this build", "VPR-Bench's matrix"])
    return table.assign(difference=table["this build"] - table["VPR-Bench's matrix"])


@dataclass(frozen=True)
class InjectionCase:
    """One injection opened up: the dataset, the injected copy, both similarity matrices and every view's report."""

    dataset: Dataset
    injected: Dataset
    S_base: np.ndarray
    S: np.ndarray
    report: pd.DataFrame


def injection_case(dataset: Dataset, descriptor: Descriptor, synthesizer: Synthesizer, target: str, k: int, level: str,
                   seed: int) -> InjectionCase:
    """Inject ``k`` views (at most the target set's size) and score both datasets (:func:`nvslib.diagnostics.view_report`)."""
    injected = experiment.inject(dataset, target, min(k, len(dataset.paths(target))), level, seed, synthesizer, progress=False)
    S_base = experiment.similarity_matrix(dataset, descriptor, progress=False)
    S = experiment.similarity_matrix(injected, descriptor, progress=False)
    return InjectionCase(dataset, injected, S_base, S, diagnostics.view_report(injected, S))
