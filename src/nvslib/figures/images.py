"""Figures made of images: novel views, matches, the similarity matrix, the stereo pair, the street."""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib.pyplot as plt
import numpy as np

from ..datasets import Dataset
from ..synthesis import Synthesizer, Viewpoint, sample_viewpoints
from ..work import draws_panels

MATCH_COLOURS = {"true": (119, 172, 48), "tolerated": (230, 159, 0), "false": (162, 20, 47)}  # VPR_Tutorial's green and red


def framed(image: np.ndarray, colour, width: int | None = None) -> np.ndarray:
    """``image`` inside a coloured frame (about 3% of its width)."""
    w = width or max(2, round(0.03 * image.shape[1]))
    out = np.empty((image.shape[0] + 2 * w, image.shape[1] + 2 * w, 3), np.uint8)
    out[:] = colour
    out[w:-w, w:-w] = image
    return out


def _side_by_side(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if a.shape != b.shape:
        import cv2

        b = cv2.resize(b, (a.shape[1], a.shape[0]), interpolation=cv2.INTER_AREA)
    gap = np.full((a.shape[0], max(2, a.shape[1] // 40), 3), 255, np.uint8)
    return np.concatenate([a, gap, b], axis=1)


@draws_panels(lambda p, datasets, descriptors: 3 * max(3, len(p.get("levels", []))) * datasets)  # panels: called per dataset
def novel_view_panel(dataset: Dataset, synthesizer: Synthesizer, query_index: int = 0, seed: int = 0,
                     levels: Sequence[str] = ("small", "medium", "large"), preset: str = "paper"):
    """The paper's Fig. 3 and what made it, in three rows: the query, its ground-truth reference and
    (for a framed camera) the picture area; a novel view of the query at each level; the depth
    map each view used, in metres.

    The synthesizer is configured for ``dataset`` first (its depth prior and frame). Returns the figure.
    """
    synthesizer = synthesizer.bind(dataset)
    query = dataset.query_image(query_index)
    matches = np.flatnonzero(dataset.gt_hard[:, query_index])
    ref_index = int(matches[0]) if matches.size else query_index
    rng = np.random.default_rng(seed)
    views = []
    for level in levels:
        vp: Viewpoint = sample_viewpoints(level, 1, rng, preset)[0]
        views.append((level, vp, synthesizer.synthesize(query, vp, seed=seed)))
    cols = max(3, len(views))
    aspect = query.shape[0] / query.shape[1]
    fig, axes = plt.subplots(3, cols, figsize=(3.3 * cols, 3.3 * cols * aspect + 1.2), constrained_layout=True, squeeze=False)
    frame = synthesizer.frame_mask
    axes[0, 0].imshow(query)
    axes[0, 0].set_title(f"query {query_index}", fontsize=10)
    axes[0, 1].imshow(dataset.reference_image(ref_index))
    axes[0, 1].set_title(f"reference {ref_index} (its match)", fontsize=10)
    if frame is not None:
        axes[0, 2].imshow(frame, cmap="gray", vmin=0, vmax=1)
        axes[0, 2].set_title("picture area (detected frame)", fontsize=10)
    depths = [v.depth for _, _, v in views if v.depth is not None]
    vmax = float(np.percentile(np.concatenate([d.ravel() for d in depths]), 99)) if depths else 1.0
    im = None
    for col, (level, vp, v) in enumerate(views):
        warped = v.mask[frame].mean() if frame is not None else v.mask.mean()
        axes[1, col].imshow(v.image)
        axes[1, col].set_title(f"{level}: az {vp.azimuth:g}°, el {vp.elevation:g}°, r {vp.radius:g}\n{warped:.0%} warped, rest filled",
                               fontsize=10)
        if v.depth is not None:
            shown = np.where(frame, v.depth, np.nan) if frame is not None else v.depth
            im = axes[2, col].imshow(shown, cmap="magma_r", vmin=0, vmax=vmax)
            axes[2, col].set_title(f"depth used (mean {np.nanmean(shown):.1f} m)", fontsize=10)
    if im is not None:
        fig.colorbar(im, ax=axes[2, :].tolist(), shrink=0.9, label="depth (m)")
    for ax in axes.ravel():
        ax.axis("off")
    depth_name = synthesizer.config.get("depth", "")
    fig.suptitle(f"{dataset.name}: novel views by '{synthesizer.name}'" + (f", depth '{depth_name}'" if depth_name else ""),
                 fontsize=11)
    return fig


@draws_panels(lambda p, datasets, descriptors: 6)  # panels: three true and three false matches
def match_examples(dataset: Dataset, S: np.ndarray, n: int = 3, seed: int = 0, threshold: float | None = None, title: str = ""):
    """True (green) and false (red) positives of ``S >= threshold`` (VPR_Tutorial's automatic
    threshold by default), ``n`` of each drawn with ``seed``: reference left, query right.

    Returns ``None`` (and draws nothing) when no pair reaches the threshold.
    """
    from ..diagnostics import auto_threshold, true_and_false_positives

    t = auto_threshold(S) if threshold is None else threshold
    tp, fp = true_and_false_positives(S, dataset, t)
    rng = np.random.default_rng(seed)
    picks = [("true", p) for p in (tp[rng.choice(len(tp), min(n, len(tp)), replace=False)] if len(tp) else [])]
    picks += [("false", p) for p in (fp[rng.choice(len(fp), min(n, len(fp)), replace=False)] if len(fp) else [])]
    if not picks:
        return None
    cols = min(2, len(picks))
    rows = -(-len(picks) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.5 * cols, 1.75 * rows + 0.4), constrained_layout=True, squeeze=False)
    for ax, (kind, (r, q)) in zip(axes.ravel(), picks):
        ax.imshow(framed(_side_by_side(dataset.reference_image(int(r)), dataset.query_image(int(q))), MATCH_COLOURS[kind]))
        ax.set_title(f"{kind} positive: ref {r}, query {q}, S {S[r, q]:.3f}", fontsize=7.5)
    for ax in axes.ravel():
        ax.axis("off")
    counts = f"{len(tp)} true, {len(fp)} false positives with S >= {t:.3g}"
    fig.suptitle(f"{title}: {counts}" if title else counts, fontsize=9)
    return fig


@draws_panels(lambda p, datasets, descriptors: 2 * -(-p.get("n_examples", 6) // 2))
def view_matches(dataset: Dataset, report, n: int = 6, title: str = ""):
    """Injected views next to their best match, framed by the match's class
    (green: true, amber: tolerated, red: false). ``report`` is :func:`nvslib.diagnostics.view_report`."""
    query_side = dataset.injected_target == "query"
    rows = report.iloc[np.linspace(0, len(report) - 1, min(n, len(report))).round().astype(int)] if len(report) else report
    cols = 2
    r = max(1, -(-len(rows) // cols))
    fig, axes = plt.subplots(r, cols, figsize=(3.5 * cols, 1.75 * r + 0.4), constrained_layout=True, squeeze=False)
    best_col = "best_reference" if query_side else "best_query"
    for ax, (_, row) in zip(axes.ravel(), rows.iterrows()):
        view = dataset.query_image(int(row.view)) if query_side else dataset.reference_image(int(row.view))
        match = dataset.reference_image(int(row[best_col])) if query_side else dataset.query_image(int(row[best_col]))
        ax.imshow(framed(_side_by_side(view, match), MATCH_COLOURS[row.best_match]))
        ax.set_title(f"view of {'query' if query_side else 'ref'} {row.source} (az {row.azimuth:g}, el {row.elevation:g}) -> "
                     f"{best_col.split('_')[1]} {row[best_col]}: {row.best_match}", fontsize=7.5)
    for ax in axes.ravel():
        ax.axis("off")
    counts = report.best_match.value_counts()
    fig.suptitle(title or "injected views and their best matches: " + ", ".join(f"{counts.get(k, 0)} {k}" for k in MATCH_COLOURS),
                 fontsize=9)
    return fig


@draws_panels(lambda p, datasets, descriptors: 1)
def similarity_image(S: np.ndarray, dataset: Dataset, ax=None, title: str = ""):
    """``S`` as an image (reference x query) with the true matches outlined (white) and the
    tolerated band (grey); injected views are beyond the dashed line."""
    if ax is None:
        _, ax = plt.subplots(figsize=(4.2, 4.0), constrained_layout=True)
    im = ax.imshow(S, cmap="viridis", interpolation="nearest", aspect="auto")
    ax.contour(dataset.gt_soft.astype(float), levels=[0.5], colors="0.75", linewidths=0.6)
    ax.contour(dataset.gt_hard.astype(float), levels=[0.5], colors="white", linewidths=0.8)
    n = len(dataset.injected_sources)
    if n and dataset.injected_target == "query":
        ax.axvline(dataset.n_query - n - 0.5, color="white", ls="--", lw=1)
    elif n:
        ax.axhline(dataset.n_reference - n - 0.5, color="white", ls="--", lw=1)
    ax.set(xlabel="query", ylabel="reference", title=title)
    plt.colorbar(im, ax=ax, shrink=0.8, label="S")
    return ax


def image_grid(panels: Sequence[tuple[np.ndarray, str]], columns: int = 3, width: float = 7.5):
    """Images with titles in a grid of ``columns``; returns the figure."""
    rows = -(-len(panels) // columns)
    h, w = panels[0][0].shape[:2]
    fig, axes = plt.subplots(rows, columns, figsize=(width, rows * width / columns * h / w + 0.35 * rows),
                             constrained_layout=True, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (image, title) in zip(axes.ravel(), panels):
        ax.imshow(image, cmap="magma" if image.ndim == 2 else None)
        ax.set_title(title, fontsize=9)
    return fig


@draws_panels(lambda p, datasets, descriptors: 8)
def stereo_figure(pair, depth: np.ndarray, label: str, fractions: Sequence[float] = (0.25, 0.5, 0.75)):
    """A stereo pair's left image, the right view synthesised with ``depth``, the real right image and the
    error map (grey-level difference where both views see; black where the synthesis left a hole), then
    views at ``fractions`` of the baseline."""
    from ..fidelity import stereo_view

    view, mask = stereo_view(pair, depth)
    error = np.clip(np.abs(view.astype(float) - pair.right).mean(axis=2), 0, 64)
    error[~mask] = 0
    error[0, 0] = 64  # a fixed colour scale: 0 (black) to 64 grey levels and more (white)
    panels = [(pair.left, "left image (source)"), (view, f"right view synthesised, {label}"),
              (pair.right, "real right image"), (error, "|synthesised - real|, 0-64 grey levels")]
    panels += [(stereo_view(pair, depth, f)[0], f"{f:g} of the baseline ({f * pair.baseline * 100:.0f} cm)")
               for f in fractions]
    panels.append((stereo_view(pair, depth, fill=True)[0], "right view, holes filled (pull-push)"))
    return image_grid(panels, columns=4, width=10)


@draws_panels(lambda p, datasets, descriptors: 3)  # panels: the two edge rules beside the real image
def edge_rule_figure(pair, rules: dict[str, int] | None = None, rows: slice = slice(150, 450), cols: slice = slice(330, None)):
    """The right view synthesised from the true depth under each depth-edge rule, beside the real right
    image, cropped to ``rows``/``cols`` (the front wheel and fork of the motorcycle pair); black: not drawn."""
    from ..fidelity import EDGE_RULES, stereo_view

    rules = EDGE_RULES if rules is None else rules
    panels = [(stereo_view(pair, pair.depth, ramp=ramp)[0][rows, cols], label) for label, ramp in rules.items()]
    panels.append((pair.right[rows, cols], "real right image"))
    return image_grid(panels, columns=len(panels), width=10)


@draws_panels(lambda p, datasets, descriptors: 18)  # panels: three queries gained and three lost, three images each
def query_change_examples(dataset: Dataset, results, descriptor: str, arm: str, rule: str = "max", n: int = 3):
    """Queries an arm turned right and turned wrong (first seed): the query, the base's answer and the
    arm's answer (the place recall@1 takes, shown by its reference image), framed green when it is the
    true place, red when not. Query indices are those of queries with a true match (all, on the datasets
    of the chapter)."""
    from ..augment import query_changes

    seed = results.seed.min()
    part = results[(results.descriptor == descriptor) & (results.seed == seed)]
    base_top = part[part.arm == "base"].top1.iloc[0]
    arm_top = part[(part.arm == arm) & (part.rule == rule)].top1.iloc[0]
    picks = [(kind, q) for kind, qs in query_changes(results, descriptor, arm, rule, seed).items() for q in qs[:n]]
    if not picks:
        return None
    fig, axes = plt.subplots(len(picks), 3, figsize=(7.2, 1.9 * len(picks) + 0.5), constrained_layout=True, squeeze=False)
    for row, (kind, q) in zip(axes, picks):
        for ax, (image, good, title) in zip(row, [
                (dataset.query_image(int(q)), None, f"{kind}: query {q}"),
                (dataset.reference_image(int(base_top[q])), bool(dataset.gt_hard[base_top[q], q]), f"base: place {base_top[q]}"),
                (dataset.reference_image(int(arm_top[q])), bool(dataset.gt_hard[arm_top[q], q]), f"with views: place {arm_top[q]}")]):
            ax.imshow(image if good is None else framed(image, MATCH_COLOURS["true" if good else "false"]))
            ax.set_title(title, fontsize=8)
            ax.axis("off")
    return fig


@draws_panels(lambda p, datasets, descriptors: 6)  # panels: the source, the truth, four synthesizers' views
def street_view_panel(synthesizers: dict, position: float, viewpoint, labels: Sequence[str], shape=(120, 160)):
    """The rendered street from ``position``: the source, the true view from ``viewpoint`` and the view of each of
    ``labels`` (keys of ``synthesizers``: ``(synthesizer, given the true depth)``)."""
    from .. import street
    from ..synthesis import intrinsics, relative_pose

    K = intrinsics(shape[1], shape[0])
    pose = street.traverse_pose(street.along(0) + position)
    src, depth = street.render(pose, K, shape)
    truth, _ = street.render(relative_pose(viewpoint, float(depth.mean())) @ pose, K, shape)
    panels = [(src, "source"), (truth, f"true view, elevation {viewpoint.elevation:g}°")]
    for label in labels:
        s, with_depth = synthesizers[label]
        panels.append((s.synthesize(src, viewpoint, depth=depth if with_depth else None).image, label))
    return image_grid(panels, columns=3)


@draws_panels(lambda p, datasets, descriptors: 5 * len(p.get("example_places", [0, 1])))  # panels: five per place
def aerial_examples(study, places: Sequence[int], altitude: float):
    """Per place of ``places``: the ground query, its lifted views with the prior and with the true depth, the
    oracle's exact view from the lifted pose and the aerial database's image of the place, at ``altitude``
    (from :func:`nvslib.aerial.ground_to_air`)."""
    from ..images import load_image

    columns = [("ground image", "ground query"), ("lifted, prior depth", "lifted, prior depth"),
               ("lifted, true depth", "lifted, true depth"), ("oracle", "oracle (exact, query light)")]
    fig, axes = plt.subplots(len(places), 5, figsize=(10, 1.75 * len(places) + 0.4), constrained_layout=True, squeeze=False)
    for row, place in zip(axes, places):
        panels = [(load_image(study.queries[(arm, altitude)][place]), label) for arm, label in columns]
        panels.append((load_image(study.databases[altitude][place]), "aerial database"))
        for ax, (image, label) in zip(row, panels):
            ax.imshow(image)
            ax.set_title(f"{label}, place {place}" if label == "ground query" else label, fontsize=8)
            ax.axis("off")
    fig.suptitle(f"At {altitude:g} m above the road", fontsize=10)
    return fig
