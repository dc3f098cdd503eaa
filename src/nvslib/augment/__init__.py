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

from ..experiment import scores
from .arms import ARM_ROLES, Exact, MotionSpec, Synthesized, ViewSource, controls, draw_motions, street_sources, view_slot
from .database import POOLING, Augmented, augment, pairwise_parts, place_similarity, pool, pooled_similarity, top1, top1_correct
from .study import (
                    StreetStudy,
                    by_arm,
                    changes,
                    consistency,
                    hold_out,
                    query_changes,
                    real_dataset_changes,
                    run_arms,
                    street_study,
                    summarize,
                    sweep,
                    verdict_lines,
)

__all__ = ["ARM_ROLES", "Augmented", "Exact", "MotionSpec", "POOLING", "StreetStudy", "Synthesized", "ViewSource", "augment", "by_arm",
           "changes", "consistency", "controls", "draw_motions", "hold_out", "pairwise_parts", "place_similarity", "pool",
           "pooled_similarity", "query_changes", "real_dataset_changes", "run_arms", "scores",
           "street_sources", "street_study", "summarize", "sweep", "top1", "top1_correct", "verdict_lines", "view_slot"]
