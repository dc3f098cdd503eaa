"""Figures for the book: example novel views (the paper's Fig. 3) and PR curves."""

from __future__ import annotations

from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np

from . import metrics
from .datasets import Dataset
from .synthesis import Synthesizer, Viewpoint, sample_viewpoints


def novel_view_panel(dataset: Dataset, synthesizer: Synthesizer, query_index: int = 0, seed: int = 0,
                     levels: Sequence[str] = ("small", "medium", "large"), preset: str = "paper"):
    """The paper's Fig. 3 and what made it: query, its ground-truth reference and a novel view of
    the query at each level (top row); the picture area of a framed camera and the depth map each
    view used, in metres (bottom row).

    The synthesizer is configured for ``dataset`` first (its depth prior and frame). Returns the figure.
    """
    synthesizer = synthesizer.for_dataset(dataset)
    query = dataset.query_image(query_index)
    matches = np.flatnonzero(dataset.gt_hard[:, query_index])
    reference = dataset.reference_image(int(matches[0]) if matches.size else query_index)
    rng = np.random.default_rng(seed)
    views = []
    for level in levels:
        vp: Viewpoint = sample_viewpoints(level, 1, rng, preset)[0]
        views.append((level, vp, synthesizer.synthesize(query, vp, seed=seed)))
    n = 2 + len(views)
    fig, axes = plt.subplots(2, n, figsize=(2.9 * n, 4.9), constrained_layout=True,
                             gridspec_kw={"height_ratios": [1, 1]})
    top = [(query, f"query {query_index}"), (reference, f"reference {int(matches[0]) if matches.size else query_index} (match)")]
    top += [(v.image, f"{level}: az {vp.azimuth:g}°, el {vp.elevation:g}°, r {vp.radius:g}") for level, vp, v in views]
    for ax, (img, title) in zip(axes[0], top):
        ax.imshow(img)
        ax.set_title(title, fontsize=8)
    frame = synthesizer.frame_mask
    if frame is not None:
        axes[1, 0].imshow(frame, cmap="gray", vmin=0, vmax=1)
        axes[1, 0].set_title("picture area (detected frame)", fontsize=8)
    depths = [v.depth for _, _, v in views if v.depth is not None]
    if depths:
        vmax = float(np.percentile(np.concatenate([d.ravel() for d in depths]), 99))
        for ax, (level, vp, v) in zip(axes[1, 2:], views):
            if v.depth is None:
                continue
            shown = np.where(frame, v.depth, np.nan) if frame is not None else v.depth
            im = ax.imshow(shown, cmap="magma_r", vmin=0, vmax=vmax)
            warped = v.mask[frame].mean() if frame is not None else v.mask.mean()
            ax.set_title(f"depth used (mean {np.nanmean(shown):.1f} m); {warped:.0%} warped", fontsize=8)
        fig.colorbar(im, ax=axes[1, 2:].tolist(), shrink=0.8, label="depth (m)")
    for ax in axes.ravel():
        ax.axis("off")
    depth_name = synthesizer.config.get("depth", "")
    fig.suptitle(f"{dataset.name}: novel views by '{synthesizer.name}'" + (f", depth '{depth_name}'" if depth_name else ""),
                 fontsize=10)
    return fig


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
