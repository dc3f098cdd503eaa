"""The one scoring path: a descriptor's pairwise scores of database-side images (references, views, injected
references) against a set of queries, one image against all the queries at a time (float64, BLAS on one thread).

A matrix product's last bits depend on where a row falls in the BLAS kernel's tiles, so a block scored at once
would give the same (image, query) pair a score a rounding away from the same pair scored in another block. Here
an image's row is one call on the same inputs wherever it is scored (the grid's base matrix, its injected
references, the extra-views study's references and views), so a pair's score is the same bits everywhere, and in
whichever of ``n_jobs`` processes it is computed. :func:`nvslib.experiment.pairwise_scores` caches what this
scores by the images' contents.
"""

from __future__ import annotations

import numpy as np

from .cache import distinct
from .descriptors.base import Descriptor
from .determinism import fixed_threads


def score_rows(descriptor: Descriptor, features: np.ndarray, query_features: np.ndarray, n_jobs: int = 1) -> np.ndarray:
    """``descriptor.pairwise_similarity`` of each row of ``features`` against all of ``query_features``, one row at
    a time: ``(len(features), len(query_features))`` float64. Rows with the same features (a place's duplicates, a
    far place drawn twice) are scored once; ``n_jobs`` processes (joblib) take a contiguous share each."""
    firsts, positions = distinct([f.tobytes() for f in features])
    unique = features if len(firsts) == len(features) else features[firsts]
    return score_each_row(descriptor, unique, query_features, n_jobs)[positions]


def score_each_row(descriptor: Descriptor, features: np.ndarray, query_features: np.ndarray, n_jobs: int = 1) -> np.ndarray:
    """:func:`score_rows` of every row of ``features``, equal rows too: the work one distinct image costs (what
    :func:`nvslib.calibration.seconds_per_row_pair` times)."""
    if len(features) == 0:
        return np.zeros((0, len(query_features)))
    if n_jobs > 1 and len(features) >= 4 * n_jobs:
        from joblib import Parallel, delayed

        shares = np.array_split(np.arange(len(features)), n_jobs)
        return np.concatenate(Parallel(n_jobs=n_jobs)(delayed(score_each_row)(descriptor, features[share], query_features, 1)
                                                      for share in shares))
    with fixed_threads():
        score = descriptor.query_scorer(query_features)  # the queries' part of the scoring done once
        return np.concatenate([np.asarray(score(f[None]), dtype=np.float64) for f in features])
