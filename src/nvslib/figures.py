"""Figures for the book: example novel views (the paper's Fig. 3) and PR curves."""

from __future__ import annotations

from typing import Sequence

import matplotlib.pyplot as plt
import numpy as np

from . import metrics
from .datasets import Dataset
from .synthesis import Synthesizer, Viewpoint, sample_viewpoints


def novel_view_panel(dataset: Dataset, synthesizer: Synthesizer, query_index: int = 0, seed: int = 0,
                     levels: Sequence[str] = ("medium", "large"), preset: str = "paper"):
    """Query, its matching reference, and novel views of the query at each level (paper Fig. 3).

    Returns the matplotlib figure; the viewpoints drawn are in the panel titles.
    """
    query = dataset.query_image(query_index)
    matches = np.flatnonzero(dataset.gt_hard[:, query_index])
    reference = dataset.reference_image(int(matches[0]) if matches.size else query_index)
    rng = np.random.default_rng(seed)
    panels = [(query, f"query {query_index}"), (reference, "reference (ground-truth match)")]
    for level in levels:
        vp: Viewpoint = sample_viewpoints(level, 1, rng, preset)[0]
        view = synthesizer.synthesize(query, vp)
        panels.append((view.image, f"{level}: az {vp.azimuth:g}°, el {vp.elevation:g}°, r {vp.radius:g}"))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 3.0), constrained_layout=True)
    for ax, (img, title) in zip(axes, panels):
        ax.imshow(img)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.suptitle(f"{dataset.name}: novel views by '{synthesizer.name}'", fontsize=10)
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
