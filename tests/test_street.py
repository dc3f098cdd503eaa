"""The rendered town as a place-recognition benchmark: no weight-free descriptor at its floor or ceiling, no query
traverse offset from its places, distractors that are in no database."""

from __future__ import annotations

import numpy as np
import pytest

from nvslib import descriptors, experiment, metrics, street

BAND = (0.1, 0.95)  # AUC: clear of both ends (benchmarks/street.py prints every weight-free descriptor's)


@pytest.mark.parametrize("name", ["sad", "hog", "hdc-sift"])
def test_the_town_tells_descriptors_apart_and_no_query_is_systematically_offset(town, name):
    """AUC inside the band and recall@1 (the paper's rule) far above chance; the queries' best matches are not
    piled at one fixed offset from their places (a traverse that is offset, not recognised)."""
    S = experiment.similarity_matrix(town, descriptors.get(name), progress=False)
    result = metrics.summary(S, town.gt_hard, town.gt_soft)
    chance = 1 / town.n_reference
    assert BAND[0] <= result["auc"] <= BAND[1], result
    assert result["recall@1"] >= 20 * chance, result
    offsets = metrics.best_match(S, town.gt_hard) - np.arange(town.n_query)
    values, counts = np.unique(offsets[offsets != 0], return_counts=True)
    assert counts.max(initial=0) / town.n_query < 0.25, dict(zip(values, counts))


def test_the_towns_ground_truth_and_held_out_places(town):
    """gt_hard is the place itself, gt_soft the places within 24 m; the held-out places are beyond the traverses
    (in no database) and are images of other places."""
    assert town.n_reference == town.n_query == street.PLACES and len(town.held_out_paths) == street.HELD_OUT
    np.testing.assert_array_equal(town.gt_hard, np.eye(street.PLACES, dtype=bool))
    assert town.gt_soft[:, 100].sum() == 2 * 8 + 1 and street.SOFT_ROWS * street.SPACING == 24
    held = set(town.held_out_paths)
    assert not held & set(town.reference_paths) and not held & set(town.query_paths)
    centre = lambda index: np.linalg.inv(street.place_pose(index))[:3, 3]
    assert all(np.linalg.norm(centre(street.PLACES + i) - centre(street.PLACES - 1)) > 2 for i in range(street.HELD_OUT))


def test_the_registered_scene_prior_is_the_towns():
    """The box prior the registry states for the rendered town is what its spec's means give (declared once)."""
    from nvslib import datasets

    assert datasets.spec("rendered").scene.depth_options == street.scene_prior()


def test_traverses_rendered_in_two_processes_are_the_same_files_as_in_one(tmp_path):
    from nvslib import street

    one = street.write_images(tmp_path / "one", n=2, held_out=1)
    two = street.write_images(tmp_path / "two", n=2, held_out=1, n_jobs=2)
    for side in one:
        assert [p.read_bytes() for p in one[side]] == [p.read_bytes() for p in two[side]], side
