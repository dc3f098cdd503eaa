"""Figures for the book, drawn with matplotlib from what the library computed.

One file per kind: :mod:`~nvslib.figures.images` (novel views, matches, the similarity matrix, the stereo pair, the
rendered street, the aerial examples) and :mod:`~nvslib.figures.curves` (PR and recall@N curves, AUC changes,
controls, extra views, recall against altitude).
"""

from .curves import (
                     ARM_COLOURS,
                     CONTROL_COLOURS,
                     DEPTH_COLOURS,
                     altitude_curves,
                     augmentation_curves,
                     control_bands,
                     curve_rows,
                     delta_against_k,
                     fp_share_figure,
                     ground_psnr_figure,
                     interval_panels,
                     pr_curves,
                     rank_curves,
                     sweep_curves,
)
from .images import (
                     MATCH_COLOURS,
                     aerial_examples,
                     edge_rule_figure,
                     framed,
                     image_grid,
                     match_examples,
                     novel_view_panel,
                     query_change_examples,
                     similarity_image,
                     stereo_figure,
                     street_view_panel,
                     view_matches,
)

__all__ = ["ARM_COLOURS", "CONTROL_COLOURS", "DEPTH_COLOURS", "MATCH_COLOURS", "aerial_examples", "altitude_curves", "augmentation_curves", "control_bands",
           "curve_rows", "delta_against_k", "edge_rule_figure", "fp_share_figure", "framed", "ground_psnr_figure",
           "image_grid", "interval_panels", "match_examples", "novel_view_panel", "pr_curves", "query_change_examples",
           "rank_curves", "similarity_image", "stereo_figure", "street_view_panel", "sweep_curves", "view_matches"]
