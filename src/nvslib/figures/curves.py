"""Figures made of curves: PR curves, recall@N, AUC changes against k and angle, controls, the extra views."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from .. import metrics
from ..datasets import Dataset
from ..work import draws_panels


def pr_curves(curves: dict[str, tuple[np.ndarray, Dataset]], title: str = "", ax=None):
    """Precision-recall curves, one line per label: ``{label: (S, dataset)}`` -> axis."""
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 4.0), constrained_layout=True)
    for label, (S, dataset) in curves.items():
        precision, recall = metrics.pr_curve(S, dataset.gt_hard, dataset.gt_soft)
        ax.plot(recall, precision, label=f"{label} (AUC {np.trapezoid(precision, recall):.3f})")
    ax.set(xlim=(0, 1), ylim=(0, 1.02), xlabel="recall", ylabel="precision", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return ax


@draws_panels(lambda p, datasets, descriptors: 2)  # panels: recall@N and precision@N
def rank_curves(curves: dict[str, tuple[np.ndarray, Dataset]], n_max: int = 25, title: str = "", axes=None,
                rule: str = metrics.DEFAULT_RECALL_RULE):
    """recall@N and precision@N, N = 1..n_max, one line per label: ``{label: (S, dataset)}``, under the recall
    ``rule`` (:data:`nvslib.metrics.RECALL_RULES`; default the paper's, hard ground truth only), named on the axes."""
    if axes is None:
        _, axes = plt.subplots(1, 2, figsize=(8.4, 3.4), constrained_layout=True)
    n = np.arange(1, n_max + 1)
    for label, (S, dataset) in curves.items():
        tolerated = metrics.tolerated_for(rule, dataset.gt_soft)
        axes[0].plot(n, metrics.recall_at_n(S, dataset.gt_hard, n_max, tolerated=tolerated), marker=".", label=label)
        axes[1].plot(n, metrics.precision_at_n(S, dataset.gt_hard, n_max, tolerated=tolerated), marker=".", label=label)
    which = "hard GT, the paper's rule" if rule == "paper" else "tolerant rule"
    axes[0].set(xlabel="N", ylabel=f"recall@N ({which})", ylim=(0, 1.02), title=f"{title} recall@N".strip())
    axes[1].set(xlabel="N", ylabel=f"precision@N ({which})", ylim=(0, 1.02), title=f"{title} precision@N".strip())
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return axes


@draws_panels(lambda p, datasets, descriptors: 3 * descriptors * datasets)  # panels: PR, recall@N, precision@N per row
def curve_rows(dataset: Dataset, injected: Dataset, descriptors, label: str):
    """One row per descriptor: the PR curve, recall@N and precision@N of ``dataset`` unaltered and injected."""
    from ..experiment import similarity_matrix

    fig, axes = plt.subplots(len(descriptors), 3, figsize=(9, 2.9 * len(descriptors)), constrained_layout=True, squeeze=False)
    for row, d in enumerate(descriptors):
        curves = {"unaltered": (similarity_matrix(dataset, d, progress=False), dataset),
                  label: (similarity_matrix(injected, d, progress=False), injected)}
        pr_curves(curves, title=f"{dataset.name} / {d.name}: PR", ax=axes[row, 0])
        rank_curves(curves, title=f"{d.name}:", axes=axes[row, 1:])
    return fig


# by an arm's role (nvslib.augment.ARM_ROLES); the controls take theirs in turn
ARM_COLOURS = {"base": "#57606a", "oracle": "#1a7f37", "synthetic": "#0969da", "control": ("#bf8700", "#cf222e", "#8250df")}


def arm_colours(change) -> dict[str, str]:
    """A colour per arm of ``change`` (its ``arm`` and ``role`` columns): by role, each control its own."""
    controls = iter(ARM_COLOURS["control"] * 3)
    roles = dict(zip(change.arm, change.role))
    return {arm: next(controls) if role == "control" else ARM_COLOURS[role] for arm, role in roles.items()}


@draws_panels(lambda p, datasets, descriptors: descriptors)  # panels: a panel per descriptor
def augmentation_curves(change, title: str = ""):
    """Recall@1 against the query traverse's lateral offset, per arm (one panel per descriptor), from
    :func:`nvslib.augment.changes`: the base as a grey line, each arm with its 95% interval over queries."""
    from ..tables import descriptor_label

    names = list(dict.fromkeys(change.descriptor))
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.3), constrained_layout=True, squeeze=False,
                             sharey=True)
    synthetic_styles = iter(["-", "--", "-.", ":"] * 3)
    roles = dict(zip(change.arm, change.role))
    styles = {arm: next(synthetic_styles) if role == "synthetic" else "-" for arm, role in roles.items()}
    colours = arm_colours(change)
    for ax, name in zip(axes[0], names):
        part = change[change.descriptor == name].sort_values("query_lateral")
        base = part.drop_duplicates("query_lateral")
        ax.plot(base.query_lateral, base.base, color=ARM_COLOURS["base"], lw=3, marker="s", ms=5, zorder=4,
                label="base (no views; duplicates lie on it)")
        for arm, line in part.groupby("arm", sort=False):
            colour = colours[arm]
            ax.plot(line.query_lateral, line["with views"], color=colour, ls=styles[arm], marker="o", ms=3.5, label=arm)
            ax.fill_between(line.query_lateral, line.base + line.ci_low, line.base + line.ci_high, color=colour, alpha=0.12)
        ax.set(title=descriptor_label(name), xlabel="query traverse offset (m)", ylim=(0, 1.02))
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("recall@1 over places")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


@draws_panels(lambda p, datasets, descriptors: len(p.get("targets", ["query"])))  # panels: called once per target set
def delta_against_k(grid, ks: Sequence[int], levels: Sequence[str], title: str = "AUC change against injection size"):
    """Mean AUC change against the number of injected views: colour per descriptor, line style per level."""
    fig, ax = plt.subplots(figsize=(7, 3.4), constrained_layout=True)
    names = list(dict.fromkeys(grid.descriptor))
    colours = dict(zip(names, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 3))
    styles = dict(zip(levels, ["-", "--", ":"]))
    for (name, level), part in grid.groupby(["descriptor", "level"], sort=False):
        curve = part.groupby("k")["delta_auc"].mean()
        ax.plot(curve.index, curve.values, marker="o", color=colours[name], ls=styles.get(level, "-"), label=f"{name}, {level}")
    ax.axhline(0, color="grey", lw=0.8)
    ax.set(xlabel="injected views k", ylabel="AUC change vs base", title=title, xticks=list(ks))
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig


@draws_panels(lambda p, datasets, descriptors: descriptors * datasets)
def interval_panels(cells, levels: Sequence[str], ylabel: str):
    """One figure per dataset of :func:`nvslib.stats.summarize` cells (dataset, descriptor, k, level): per
    descriptor a panel of the mean change with its 95% interval against k, one marker series per level."""
    figs = []
    for ds in cells.dataset.unique():
        part = cells[cells.dataset == ds]
        names = list(part.descriptor.unique())
        fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.2), constrained_layout=True, squeeze=False, sharey=True)
        for ax, name in zip(axes[0], names):
            for i, level in enumerate(levels):
                c = part[(part.descriptor == name) & (part.level == level)].sort_values("k")
                ax.errorbar(np.arange(len(c)) + 0.12 * (i - 1), c["mean"], yerr=[c["mean"] - c.ci_low, c.ci_high - c["mean"]],
                            fmt="o", capsize=3, label=level)
                ax.set_xticks(np.arange(len(c)), [str(k) for k in c.k])
            ax.axhline(0, color="grey", lw=0.8)
            ax.set(title=f"{ds} / {name}", xlabel="injected views k")
            ax.legend(fontsize=7, title="viewpoint", title_fontsize=7)
        axes[0][0].set_ylabel(ylabel)
        figs.append(fig)
    return figs


CONTROL_COLOURS = ["#1a7f37", "#0969da", "#cf222e"]


@draws_panels(lambda p, datasets, descriptors: descriptors * datasets)
def control_bands(summary, arms: Sequence[str]):
    """One figure per dataset: per descriptor, each control arm's mean AUC change against k with its 95% band."""
    figs = []
    for ds in summary.dataset.unique():
        part = summary[summary.dataset == ds]
        names = list(part.descriptor.unique())
        fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.2), constrained_layout=True, squeeze=False)
        for ax, name in zip(axes[0], names):
            for arm, colour in zip(arms, CONTROL_COLOURS):
                a = part[(part.descriptor == name) & (part.arm == arm)].sort_values("k")
                ax.plot(a.k, a["mean"], marker="o", color=colour, label=arm)
                ax.fill_between(a.k, a.ci_low, a.ci_high, color=colour, alpha=0.15)
            ax.axhline(0, color="grey", lw=0.8)
            ax.set(title=f"{ds} / {name}", xlabel="injected views k", ylabel="AUC change")
            ax.legend(fontsize=8)
        figs.append(fig)
    return figs


@draws_panels(lambda p, datasets, descriptors: 2 * datasets)  # panels: AUC and recall@1
def sweep_curves(sweep, k: int):
    """One figure per dataset of a fixed-viewpoint sweep (:func:`nvslib.studies.viewpoint_sweep`): AUC and recall@1
    against the angle, per descriptor and axis, with 95% bands over seeds and the base case dashed."""
    from .. import stats

    figs = []
    for ds in sweep.dataset.unique():
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
        for ax, metric in zip(axes, ["auc", "recall@1"]):
            for (name, axis), part in sweep[sweep.dataset == ds].groupby(["descriptor", "axis"]):
                s = stats.summarize(part, metric, ["angle"]).sort_values("angle")
                line, = ax.plot(s.angle, s["mean"], marker="o", label=f"{name}, {axis}")
                ax.fill_between(s.angle, s.ci_low, s.ci_high, color=line.get_color(), alpha=0.15)
            for value in sweep[sweep.dataset == ds].groupby("descriptor")[f"base_{metric}"].first():
                ax.axhline(value, color="grey", lw=0.8, ls="--")
            ax.set(xlabel="angle (degrees)", ylabel=metric, title=f"{ds}: {metric}, k = {k} (dashed: base)")
            ax.legend(fontsize=7)
        figs.append(fig)
    return figs


@draws_panels(lambda p, datasets, descriptors: 1)
def fp_share_figure(share, new_share: float):
    """The share of false positives above each threshold that are new pairs, against recall (:func:`nvslib.diagnostics.fp_share`)."""
    fig, ax = plt.subplots(figsize=(5.2, 3.2), constrained_layout=True)
    ax.plot(share.recall, share.fp_share_new, marker=".", label="false positives from new pairs")
    ax.axhline(new_share, color="grey", ls="--", lw=0.8, label="share of pairs that are new")
    ax.set(xlabel="recall at the threshold", ylabel="share", ylim=(0, 1.02), title="false positives above each threshold")
    ax.legend(fontsize=7)
    return fig


DEPTH_COLOURS = {"true depth": "#1a7f37", "ground prior": "#8250df", "corridor box prior": "#cf222e"}


@draws_panels(lambda p, datasets, descriptors: 2)  # panels: the elevation and the azimuth sweep
def ground_psnr_figure(ground):
    """PSNR on the ground plane against the angle, per sweep: colour for the depth used, line for the renderer
    (mesh solid, splat dashed); the ground prior, this scene's exact geometry, with open markers."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True, sharey=True)
    for ax, (sweep, part) in zip(axes, ground.groupby("sweep")):
        for label, line in part.groupby("synthesizer"):
            renderer, depth_used = label.split(", ")
            exact = depth_used == "ground prior"
            ax.plot(line.angle, line.psnr, ls="-" if renderer == "mesh" else "--", color=DEPTH_COLOURS[depth_used],
                    marker="o", mfc="none" if exact else DEPTH_COLOURS[depth_used], ms=7 if exact else 4, label=label)
        ax.axhline(30, color="grey", lw=0.8, ls=":")
        ax.set(title=f"ground plane, {sweep} sweep", xlabel="angle (degrees)", ylabel="PSNR on the ground (dB)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=8)
    return fig


@draws_panels(lambda p, datasets, descriptors: descriptors)  # panels: a panel per descriptor
def altitude_curves(results, value: str = "recall@1", title: str = ""):
    """``value`` against the aerial database's altitude, one line per arm with its 95% interval over queries (one
    panel per descriptor), from :func:`nvslib.aerial.ground_to_air`'s results: the ground image grey, the oracle
    green, the lifted views blue (a line style each), the reverse dotted."""
    from ..tables import descriptor_label

    names = list(dict.fromkeys(results.descriptor))
    fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.4), constrained_layout=True, squeeze=False,
                             sharey=True)
    styles = iter(["-", "--", "-.", (0, (5, 1, 1, 1))] * 3)
    look = {}
    for arm, role in dict(zip(results.arm, results.role)).items():
        look[arm] = ({"color": ARM_COLOURS["control"][2], "ls": ":"} if role == "reverse" else
                     {"color": ARM_COLOURS[role], "ls": next(styles) if role == "synthetic" else "-"})
    for ax, name in zip(axes[0], names):
        for arm, line in results[results.descriptor == name].groupby("arm", sort=False):
            line = line.sort_values("altitude")
            ax.plot(line.altitude, line[value], marker="o", ms=3.5, label=arm, lw=2.5 if arm == "ground image" else 1.6,
                    **look[arm])
            if f"{value} low" in line:
                ax.fill_between(line.altitude, line[f"{value} low"], line[f"{value} high"], color=look[arm]["color"],
                                alpha=0.1)
        ax.set(title=descriptor_label(name), xlabel="altitude above the road (m)", xscale="log", ylim=(0, 1.02))
        ax.set_xticks(sorted(results.altitude.unique()), [f"{a:g}" for a in sorted(results.altitude.unique())])
        ax.minorticks_off()  # the log axis's own minor labels would overlap the altitudes
        ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel(value)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
