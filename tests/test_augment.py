"""Novel views as extra views of a place: pooling, the arms, and invariance to duplicate views."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from nvslib import augment, datasets, descriptors, experiment, fidelity, street, synthesis
from nvslib.errors import ConfigError
from nvslib.synthesis import Motion


def test_place_pooling_on_a_hand_computed_case():
    S_places = np.array([[0.2, 0.9], [0.5, 0.1]])  # 2 places x 2 queries
    S_views = np.array([[0.7, 0.3],   # a view of place 1
                        [0.4, 0.8],   # a view of place 0
                        [0.1, 0.2],   # a view of place 1
                        [0.6, 0.0]])  # a view of place 0
    places = np.array([1, 0, 1, 0])
    np.testing.assert_array_equal(augment.pool(S_views, places, S_places, "max"), [[0.6, 0.9], [0.7, 0.3]])
    np.testing.assert_allclose(augment.pool(S_views, places, S_places, "top2"), [[0.5, 0.85], [0.6, 0.25]])
    with pytest.raises(ConfigError, match="same number"):
        augment.pool(S_views[:3], places[:3], S_places)
    with pytest.raises(ConfigError, match="pooling"):
        augment.pool(S_views, places, S_places, "mean")


def test_motion_moves_the_camera_in_its_own_frame():
    point = np.array([1.0, 0.0, 5.0, 1.0])
    np.testing.assert_allclose(Motion(right=1.0).pose() @ point, [0, 0, 5, 1])
    np.testing.assert_allclose(Motion(forward=2.0).pose() @ point, [1, 0, 3, 1])
    turned = Motion(yaw=90).pose() @ np.array([1.0, 0, 0, 1])  # turned right: a point on the right is ahead
    np.testing.assert_allclose(turned, [0, 0, 1, 1], atol=1e-12)
    assert synthesis.relative_pose(Motion(0.5), 123.0).tolist() == Motion(0.5).pose().tolist()  # no pivot


def test_motions_are_drawn_per_place_and_seed():
    spec = augment.MotionSpec(per_place=3, lateral=(0.5, 1.0))
    a, b = augment.draw_motions(10, spec, 0), augment.draw_motions(4, spec, 0)
    assert a[:4] == b and a != augment.draw_motions(10, spec, 1)
    assert all(0.5 <= abs(m.right) <= 1.0 and abs(m.yaw) <= 5 for place in a for m in place)
    with pytest.raises(ConfigError, match="lateral"):
        augment.MotionSpec(lateral=(2.0, 1.0))


@pytest.mark.parametrize("name", ["sad", "hog"])
def test_duplicate_views_change_nothing_under_max_pooling(corridor, name):
    """A view of a place is not a new place: the reference itself as its views leaves S, recall@K and AUC
    exactly as they were (a view counted as a place would change the shape, the ranks or the AUC)."""
    d = descriptors.get(name)
    motions = augment.draw_motions(corridor.n_reference, augment.MotionSpec(per_place=2), 0)
    duplicates, _ = augment.controls()
    with_views = augment.augment(corridor, duplicates, motions)
    assert len(with_views.view_paths) == 2 * corridor.n_reference
    base = augment.place_similarity(augment.Augmented(corridor), d)
    for rule in augment.POOLING:
        S = augment.place_similarity(with_views, d, rule)
        assert S.shape == (corridor.n_reference, corridor.n_query)
        np.testing.assert_array_equal(S, base)
        assert experiment.scores(S, corridor) == experiment.scores(base, corridor)


def test_far_places_are_images_of_held_out_places_in_no_database(corridor):
    """The far-place arm's views are distractors, not another place's own image: images of the held-out half of
    the route, disjoint from the database and from every query's true matches."""
    held = augment.hold_out(corridor)
    assert held.n_reference == 56 and len(held.held_out_paths) == 55
    assert not set(held.held_out_paths) & set(held.reference_paths)
    motions = augment.draw_motions(held.n_reference, augment.MotionSpec(per_place=2), 0)
    _, far_places = augment.controls()
    views = augment.augment(held, far_places, motions)
    assert set(views.view_paths) <= set(held.held_out_paths) and len(set(views.view_paths)) > 20
    assert held.gt_hard.any(axis=0).all()  # every kept query has its true place in the database
    with pytest.raises(ConfigError, match="held-out"):
        augment.augment(corridor, far_places, augment.draw_motions(corridor.n_reference, augment.MotionSpec(per_place=1), 0))


def test_views_are_made_once(corridor, monkeypatch):
    motions = augment.draw_motions(corridor.n_reference, augment.MotionSpec(per_place=1), 3)
    first = augment.augment(corridor, augment.Synthesized(synthesis.get("warp"), "warp"), motions)
    calls = []
    monkeypatch.setattr(synthesis.get("warp").__class__, "synthesize", lambda *a, **k: calls.append(a))
    again = augment.augment(corridor, augment.Synthesized(synthesis.get("warp"), "warp"), motions)
    assert again.view_paths == first.view_paths and not calls


def test_the_street_oracle_and_true_depth(tmp_path):
    """On the rendered street a true-depth view of a lateral move is close to the exact view from there."""
    ds = datasets.write_street_dataset(tmp_path, n=3)
    motion = Motion(right=0.5, yaw=2.0)
    exact = street.exact_view(1, motion)
    true = augment.Synthesized(synthesis.get("warp", inpaint="none"), depth=street.true_depth, depth_label="true")
    view = synthesis.get("warp", inpaint="none").synthesize(ds.reference_image(1), motion, depth=street.true_depth(ds.reference_paths[1]))
    psnr, _ = fidelity.masked_psnr_ssim(view.image, exact, view.mask)
    assert psnr > 25 and view.mask.mean() > 0.85  # the turn right uncovers a strip at the right border
    np.testing.assert_array_equal(datasets.load_image(true.bind(ds).view_file(ds, 1, motion, 0)), view.image)
    exact_file = augment.Exact(lambda i, m: street.exact_view(i, m)).view_file(ds, 1, motion, 0)
    np.testing.assert_array_equal(datasets.load_image(exact_file), exact)


def test_the_views_of_both_runners_share_one_cache(corridor):
    """An extra view of a place and an injected view from the same synthesizer, source and pose are one file."""
    from nvslib import views

    warp = synthesis.get("warp").bind(corridor)
    motion = Motion(right=0.3)
    by_augment = augment.Synthesized(synthesis.get("warp"), "warp").bind(corridor).view_file(corridor, 5, motion, 0)
    assert by_augment == views.synthesize_cached(warp, corridor.reference_paths[5], motion)
    assert by_augment.is_relative_to(views.view_path(views.maker_key(warp), corridor.reference_paths[5], motion).parents[2])


def test_an_unbound_component_is_refused_where_a_bound_one_is_needed(corridor):
    """Binding happens in the runners, once; a function that needs a bound component checks it."""
    from nvslib import experiment as exp

    with pytest.raises(ConfigError, match="densevlad.*bind"):
        exp.base_similarity(corridor, descriptors.get("densevlad"))
    with pytest.raises(ConfigError, match="warp.*bind"):
        augment.Synthesized(synthesis.get("warp")).view_file(corridor, 0, Motion(0.2), 0)
    bound = descriptors.get("sad").bind(corridor)
    assert bound.bind(corridor) is bound  # binding twice is binding once


def test_the_arms_give_the_same_rows_in_one_process_and_in_two(corridor):
    """``run_arms`` shares its (arm, seed) tasks out over processes: every row, the per-query outcomes included,
    the same as in one process, in the same order (a task's views made in a worker, the second descriptor's read
    from the cache the first one filled)."""
    from nvslib.augment.study import run_arms

    held = augment.hold_out(corridor.subset(range(24), range(24)))
    arms = [augment.Synthesized(synthesis.get("warp"), "synthetic"), *augment.controls()]
    runs = [run_arms(held, [descriptors.get("sad"), descriptors.get("hog")], arms, augment.MotionSpec(per_place=2),
                     seeds=[0, 1], n_jobs=n) for n in (1, 2)]
    for frame in runs:
        frame["correct"], frame["top1"] = (frame[c].map(lambda a: np.asarray(a).tobytes()) for c in ("correct", "top1"))
    order = [(d, seed, arm, rule) for d in ("sad", "hog") for seed in (0, 1)
             for arm, rule in [("base", "none"), *[(a.label, r) for a in arms for r in augment.POOLING]]]
    assert list(zip(runs[1].descriptor, runs[1].seed, runs[1].arm, runs[1].rule)) == order
    pd.testing.assert_frame_equal(runs[0], runs[1])
    by_label = {arm.label: arm for arm in arms}
    for row in runs[1][runs[1].arm != "base"].to_dict("records"):  # each row is its own arm's, seed's and rule's
        motions = augment.draw_motions(held.n_reference, augment.MotionSpec(per_place=2), row["seed"])
        S = augment.place_similarity(augment.augment(held, by_label[row["arm"]], motions, row["seed"]),
                                     descriptors.get(row["descriptor"]), row["rule"])
        expected = experiment.scores(S, held)
        assert expected == {k: row[k] for k in expected}, row


def test_an_arms_role_not_its_label_drives_the_verdict_and_the_colours():
    """Arms labelled freely: the verdict finds the oracle and the synthetic arm by their ``role``, and the figure
    colours each by role (controls each their own colour); an unknown role is one clear error."""
    import matplotlib.colors as mcolors

    from nvslib import figures

    change = pd.DataFrame({"query_lateral": 0.5, "descriptor": "sad", "arm": ["exact view", "my warp", "copies", "decoys"],
                           "role": ["oracle", "synthetic", "control", "control"], "base": 0.4,
                           "with views": [0.8, 0.6, 0.4, 0.3], "delta": [0.4, 0.2, 0.0, -0.1], "ci_low": [0.3, 0.1, 0.0, -0.2],
                           "ci_high": [0.5, 0.3, 0.0, -0.01], "effect": ["helps", "helps", "no measurable change", "hurts"]})
    (line,) = augment.verdict_lines(change, "town")
    assert "Share of the oracle's gain reached: my warp 50%." in line
    fig = figures.augmentation_curves(change)
    drawn = {l.get_label(): mcolors.to_hex(l.get_color()) for l in fig.axes[0].get_lines()}
    assert drawn["exact view"] == figures.ARM_COLOURS["oracle"] and drawn["my warp"] == figures.ARM_COLOURS["synthetic"]
    assert drawn["copies"] != drawn["decoys"] and {drawn["copies"], drawn["decoys"]} <= set(figures.ARM_COLOURS["control"])
    with pytest.raises(ConfigError, match="role must be one of base, synthetic, oracle, control, got 'oracel'"):
        augment.Synthesized(synthesis.get("identity"), "x", role="oracel")
