"""The one scoring path (:mod:`nvslib.scoring`): a pair's score is the same bits wherever it is scored: in a block
of any other rows, in the grid's base matrix and in the extra-views study's, and a view injected into the grid's
references scored as the same view in the extra-views study."""

from __future__ import annotations

import numpy as np
import pytest

from nvslib import augment, descriptors, experiment, synthesis
from nvslib.features import describe_paths
from nvslib.scoring import score_rows


@pytest.mark.parametrize("name", ["sad", "hog", "cohog"])
def test_a_rows_score_does_not_depend_on_the_rows_beside_it(name, corridor):
    """Any subset of rows, in any order, in any number of processes, gives each row's scores bit for bit."""
    d = descriptors.get(name)
    features = describe_paths(d, corridor.reference_paths[:30], progress=False)
    queries = describe_paths(d, corridor.query_paths[:25], progress=False)
    whole = score_rows(d, features, queries)
    assert whole.shape == (30, 25) and whole.dtype == np.float64
    picked = [17, 3, 29, 3]
    assert np.array_equal(score_rows(d, features[picked], queries), whole[picked])
    assert np.array_equal(score_rows(d, features, queries, n_jobs=2), whole)
    # the scores are the descriptor's own pairwise similarity, to the features' precision (HOG's are float32: a
    # block product rounds otherwise, up to 4e-7 measured here)
    tolerance = 1e-12 if features.dtype == np.float64 else 2e-6
    np.testing.assert_allclose(whole, d.pairwise_similarity(features, queries), rtol=tolerance, atol=tolerance)


def test_the_grid_and_the_extra_views_study_give_a_pair_the_same_bits(corridor):
    """HOG on Corridor: the grid's base matrix is the extra-views study's reference scores, bit for bit (scored
    apart: no cache shared); views injected into the grid's references score, row for row, as the same files
    scored as a place's views in the study."""
    d = descriptors.get("hog").bind(corridor)
    grid_base, ref, qry = experiment.base_similarity(corridor, d, use_cache=False, progress=False)
    study_base, _ = augment.pairwise_parts(augment.Augmented(corridor), d)
    assert np.array_equal(grid_base, study_base)
    injected = experiment.inject(corridor, "reference", 4, "small", 0, synthesis.get("warp").bind(corridor), progress=False)
    grid = experiment._extend_similarity(grid_base, (ref, qry), injected, d, progress=False, use_cache=False)
    views = tuple(injected.reference_paths[-4:])
    _, study_views = augment.pairwise_parts(augment.Augmented(corridor, views, np.array(injected.injected_sources)), d,
                                            reference_scores=study_base)
    assert np.array_equal(grid[-4:], study_views)
