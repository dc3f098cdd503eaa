"""What the plan (:mod:`nvslib.plan`) knows of particular chapters by name, beside their parameters: the control
arms they run, those that read their features back, and the panels their figures draw.
"""

from __future__ import annotations

CONTROL_ARMS = {"controls": ("identity", "far-place")}  # chapters that run the grid again with the controls
# chapters that compute each similarity matrix from the features (nvslib.experiment.similarity_matrix, the PR
# curves of every descriptor) instead of reading grid rows: the features an earlier chapter described are read back
# (as in every chapter that injects nothing: nvslib.experiment.evaluate's base matrices)
FEATURES_READ_BACK = {"pr_curves"}

# the panels each chapter's figures draw (nvslib.figures), from its parameters, its datasets present and its
# descriptors usable: drawing and rendering them as PNGs took 2-6 s here in a chapter that computes nothing else
# (a panel: nvslib.calibration.seconds_per_figure_panel)
FIGURE_PANELS = {
    "grid": lambda p, datasets, descriptors: len(p.get("targets", ["query"])),  # delta_against_k, one per target
    "reference_grid": lambda p, datasets, descriptors: len(p.get("targets", ["query"])),
    # novel_view_panel: the query, its reference and frame; a view per level; the depth of each
    "novel_views": lambda p, datasets, descriptors: 3 * max(3, len(p.get("levels", []))) * datasets,
    # curve_rows: PR, recall@N and precision@N per descriptor and dataset
    "pr_curves": lambda p, datasets, descriptors: 3 * descriptors * datasets,
    "uncertainty": lambda p, datasets, descriptors: descriptors * datasets,  # interval_panels
    "controls": lambda p, datasets, descriptors: descriptors * datasets,  # control_bands
    "wide_viewpoints": lambda p, datasets, descriptors: 2 * datasets,  # sweep_curves: AUC and recall@1
    # the ground study's two sweeps; the street's source, truth and four synthesizers' views; the stereo pair's
    # eight images; the two edge rules beside the real image
    "fidelity": lambda p, datasets, descriptors: 2 + 6 + 8 + 3,
    # view_matches (n_examples), match_examples (three true and three false, before and after), the similarity
    # images, the false-positive share, recall@N and precision@N
    "why_auc_moves": lambda p, datasets, descriptors: 2 * -(-p.get("n_examples", 6) // 2) + 12 + 2 + 1 + 2,
    # augmentation_curves (a panel per descriptor) and query_change_examples (three queries gained and three
    # lost, each in three images)
    "extra_views": lambda p, datasets, descriptors: descriptors + 18,
}
