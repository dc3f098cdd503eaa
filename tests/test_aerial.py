"""The ground-to-air study (:mod:`nvslib.aerial`): the climb's camera, what the aerial camera sees, the lifted view
against the exact one, the consistency with the town's base, the oracle against the ground image, and the study's
stated work against what its run writes."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from nvslib import aerial, descriptors, plan, street, synthesis
from nvslib.images import load_image
from nvslib.street import layout, raycast, renderer, surfaces
from nvslib.synthesis import Lift
from nvslib.work import work_of


def test_a_lift_raises_the_camera_and_pitches_it_down_and_climb_states_its_rule():
    pose = Lift(2.0, 30.0).pose()
    centre = -pose[:3, :3].T @ pose[:3, 3]
    np.testing.assert_allclose(centre, [0.0, -2.0, 0.0], atol=1e-12)  # y down: up is -y
    np.testing.assert_allclose(pose[2, :3], [0.0, math.sin(math.radians(30)), math.cos(math.radians(30))], atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(pose[:3, :3]), 1.0)
    assert Lift().is_zero and street.climb(street.GROUND_Y).is_zero  # level at the ground camera's own height
    lift = street.climb(25.0)
    assert lift.up == pytest.approx(25.0 - street.GROUND_Y)
    assert math.tan(math.radians(lift.pitch)) == pytest.approx(lift.up / street.AIM_AHEAD, rel=1e-3)
    with pytest.raises(Exception, match="below the ground camera"):
        street.climb(1.0)
    with pytest.raises(Exception, match="pitch"):
        Lift(1.0, -5.0)


def test_an_aerial_camera_at_the_highest_altitude_sees_the_road_and_the_roofs():
    """At 25 m the view holds no sky, much road and the roofs' top faces (by the primitives the true depth's rays hit)."""
    K, shape = street.intrinsics_of(), street.SHAPE
    town, scene = renderer.scene_of(layout.TownSpec())
    roofs, ground, sky = [], [], []
    for index in (10, 60, 110, 160):
        centre, dirs, _ = renderer.camera_rays(street.aerial_pose(index, max(aerial.ALTITUDES)), K, shape)
        _, prim, face = raycast.trace(scene, np.broadcast_to(centre, dirs.shape), dirs)
        hit = prim >= 0
        materials = town.primitives.material[np.where(hit, prim, 0)]
        roofs.append(np.mean(hit & (face == 4) & np.isin(materials, [layout.FACADE, layout.BACKDROP])))
        ground.append(np.mean(prim == raycast.GROUND))
        sky.append(np.mean(prim == raycast.SKY))
    assert max(sky) == 0.0, sky
    assert min(ground) > 0.2, ground  # the road and sidewalks ahead
    assert np.mean(roofs) > 0.05 and max(roofs) > 0.1, roofs
    assert surfaces.ROOF != surfaces.FRONT  # roofs are shaded as roofs (gravel), not as a facade


def test_a_true_depth_lift_of_half_a_metre_matches_the_exact_render_where_the_ground_camera_saw(town):
    warp = synthesis.get("warp").bind(town)
    lift = street.climb(street.GROUND_Y + 0.5)
    light = street.condition(street.QUERY_STRENGTH)
    for index in (20, 90, 150):
        source = town.query_paths[index]
        view = warp.synthesize(load_image(source), lift, depth=street.true_depth(source))
        exact = street.exact_view(index, lift, street.QUERY_LATERAL, street.query_yaw(index), light)
        error = (view.image.astype(float) - exact.astype(float))[view.mask]
        assert view.mask.mean() > 0.85
        assert 10 * np.log10(255.0 ** 2 / np.mean(error ** 2)) > 25.0, index


def test_at_the_ground_cameras_height_every_arm_is_the_towns_base_of_table_one(town):
    """The aerial database at 1.6 m is the reference traverse: the raw arm (and every other, and the reverse) gives the
    town's base recall@1 of Table I."""
    used = [descriptors.get(n) for n in ("sad", "hog", "hdc-sift")]
    study = aerial.ground_to_air([street.GROUND_Y], used, n_jobs=2)
    table = aerial.by_altitude(study.results).loc[street.GROUND_Y]
    expected = {"sad": 0.450, "hog": 0.565, "hdc-sift": 0.455}
    for name, value in expected.items():
        assert (table[name].round(3) == value).all(), table[name]
    assert study.databases[street.GROUND_Y] == town.reference_paths


def test_the_oracle_is_at_least_as_good_as_the_ground_image_at_every_altitude_and_the_work_is_what_the_run_writes(
        town, tmp_path):
    """On the first 40 places, SAD and HOG: the exact lifted view finds its place at least as often as the ground
    image at every altitude; the study's stated work is what its run writes to an empty cache (features, views)."""
    from nvslib.paths import cache_dir

    parameters = {"descriptors_used": ["sad", "hog"], "altitudes": [1.6, 6.0, 25.0], "places": 40, "learned_depth": []}
    used = {n: descriptors.get(n) for n in parameters["descriptors_used"]}
    root = cache_dir()
    before = Counter(p.relative_to(root).parts[0] for p in root.rglob("*.*") if p.is_file())
    works = work_of("ground to air", parameters, {"rendered": town}, used)
    study = aerial.ground_to_air(parameters["altitudes"], list(used.values()), parameters["places"], n_jobs=2)
    made = Counter(p.relative_to(root).parts[0] for p in root.rglob("*.*") if p.is_file()) - before
    recall = aerial.by_altitude(study.results)
    for altitude in study.altitudes:
        for name in used:
            assert recall.loc[(altitude, "oracle"), name] >= recall.loc[(altitude, "ground image"), name], (altitude, name)
    lines = {w.label: plan.line_of("ground to air", w) for w in works}
    written = sum(w.count for w in works if w.kind == "exact") + sum(
        w.count for w in works if w.kind == "view" and w.label != aerial.HOLE_VIEWS)
    assert written == made["views"]
    assert sum(lines[n].images - lines[n].cached for n in used) == made["descriptors"]
    assert len(study.results) == len(parameters["altitudes"]) * (len(study.arms) + 1) * len(used)
    assert set(study.holes.arm) == {"lifted, prior depth", "lifted, true depth"}
    assert (study.holes.sort_values("altitude").groupby("arm").holes.diff().dropna() > 0).all()  # higher: more unseen
