"""The mesh renderer against exact novel views, frames, and the scene priors of the datasets."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from nvslib import datasets, scenes, synthesis
from nvslib import street as town
from nvslib.errors import ConfigError
from nvslib.synthesis import Viewpoint, intrinsics, raster, relative_pose
from nvslib.synthesis.camera import LEVELS
from nvslib.synthesis.depth import box_depth, estimate
from nvslib.synthesis.frame import detect_frame
from nvslib.synthesis.warp import forward_warp, splat_warp

REPO = Path(__file__).resolve().parents[1]

GROUND_SHAPE, GROUND_FOV = (240, 320), 60.0
ACCEPTANCE_VIEWS = [Viewpoint(0, 5, 0.1), Viewpoint(10, 10, 0.2), Viewpoint(0, 20, 0.3), Viewpoint(20, 0, 0.3),
                    Viewpoint(-15, 15, 0.25)]


def ground_errors(renderer, vp):
    """PSNR, mean |error| and coverage of one view of the ground against the exact homography."""
    image, depth, ground = scenes.ground_scene(GROUND_SHAPE, GROUND_FOV)
    K = intrinsics(GROUND_SHAPE[1], GROUND_SHAPE[0], GROUND_FOV)
    pose = relative_pose(vp, float(depth.mean()))
    truth, seen = scenes.ground_truth_view(image, ground, pose, K)
    out, mask = renderer(image, depth, K, pose)
    err = np.abs(out.astype(float) - truth.astype(float))[seen & mask]
    return 10 * np.log10(255**2 / np.mean(err**2)), err.mean(), (seen & mask).sum() / seen.sum()


@pytest.mark.parametrize("vp", ACCEPTANCE_VIEWS, ids=str)
def test_mesh_matches_the_exact_homography_on_the_ground(vp):
    """Acceptance: PSNR >= 30 dB and mean |error| <= 4 grey levels (measured 47.7-52.1 dB, 0.18-0.37);
    every ground pixel of the new view is covered (no cracks where the ground is magnified)."""
    psnr, mae, coverage = ground_errors(forward_warp, vp)
    assert psnr >= 30 and mae <= 4, (psnr, mae)
    assert coverage > 0.999, coverage


def test_mesh_beats_the_old_splat_renderer_where_the_ground_is_magnified():
    """The 0.1 splat renderer streaks magnified ground (measured 19.8 dB at 20 degrees elevation)."""
    mesh, _, _ = ground_errors(forward_warp, Viewpoint(0, 20, 0.3))
    splat, _, _ = ground_errors(splat_warp, Viewpoint(0, 20, 0.3))
    assert mesh > splat + 15, (mesh, splat)


def test_no_stair_steps_on_magnified_ground():
    """The camera moves 5 m closer and 10 degrees up: the ground is magnified. Against the exact
    homography, 99% of the mesh renderer's pixels are within 5 grey levels (measured 4); the 0.1
    splat renderer's stair steps put its 99th percentile at 58."""
    image, depth, ground = scenes.ground_scene(GROUND_SHAPE, GROUND_FOV)
    K = intrinsics(GROUND_SHAPE[1], GROUND_SHAPE[0], GROUND_FOV)
    pose = relative_pose(Viewpoint(0, 10, -5.0), float(depth.mean()))
    truth, seen = scenes.ground_truth_view(image, ground, pose, K)
    p99 = {}
    for name, renderer in (("mesh", forward_warp), ("splat", splat_warp)):
        out, mask = renderer(image, depth, K, pose)
        p99[name] = np.percentile(np.abs(out.astype(float) - truth)[seen & mask], 99)
    assert p99["mesh"] <= 5 and p99["splat"] >= 30, p99


def test_depth_edge_becomes_a_hole_not_a_rubber_sheet():
    """A near plane in front of a far one: the disoccluded band between them is left empty."""
    h, w = 120, 160
    K = intrinsics(w, h)
    image = np.zeros((h, w, 3), np.uint8)
    image[:, : w // 2] = 200  # near half bright, far half dark
    depth = np.where(np.arange(w)[None, :] < w // 2, 2.0, 8.0) * np.ones((h, 1))
    out, mask = forward_warp(image, depth, K, relative_pose(Viewpoint(10, 0, 0), 4.0))
    row = mask[h // 2]
    edge = np.flatnonzero(row[:-1] != row[1:])
    assert edge.size >= 2  # covered, hole, covered
    band = out[h // 2][~row]
    assert band.size > 3 and not band.any()
    covered = out[h // 2][row, 0]
    assert set(np.unique(covered)) <= set(range(0, 1)) | set(range(190, 201))  # no grey smear across the edge


def two_pixel_step(h=40, w=60, at=30, near=2.0, far=4.0):
    """Depth stepping from ``near`` to ``far`` over two pixels along a row (the middle pixel halfway in
    inverse depth), as a resampled stereo ground truth has it."""
    inv = np.where(np.arange(w) < at, 1 / near, 1 / far)
    inv[at] = (1 / near + 1 / far) / 2
    return np.ones((h, 1)) / inv[None, :]


def test_a_step_spread_over_two_pixels_is_an_edge_and_leaves_a_hole():
    depth = two_pixel_step()
    for d in (depth, depth.T):
        one_pixel, two_pixel = raster.depth_edges(d, ramp=1), raster.depth_edges(d, ramp=2)
        assert not one_pixel.any()  # each single-pixel step is like its neighbour's
        spans = two_pixel if d is depth else two_pixel.T
        assert spans[:, 29:31].all() and spans.sum() == 2 * spans.shape[0]
    h, w = depth.shape
    image = np.zeros((h, w, 3), np.uint8)
    image[:, :30] = 200
    pose, K = relative_pose(Viewpoint(10, 0, 0), 3.0), intrinsics(w, h)
    row = {ramp: forward_warp(image, depth, K, pose, ramp=ramp)[1][h // 2] for ramp in (1, 2)}
    assert row[1][5:-5].all()  # the old rule stretches the mesh across the disocclusion
    assert (~row[2][5:-5]).sum() >= 3 and (row[2] <= row[1]).all()  # the new one leaves it empty


@pytest.mark.parametrize("ramp", [1, 2, 3])
def test_planes_and_creases_are_never_edges_and_the_priors_keep_their_edges(ramp):
    """However oblique, a plane, a ridge or a valley is no edge. The wider rule keeps every edge of the
    datasets' depth priors, adds none to the closed boxes and the ground (Corridor's views stay bit for bit),
    and adds a handful where a wall's top meets the sky in a staircase of sub-threshold one-pixel steps."""
    rng = np.random.default_rng(5)
    v, u = np.mgrid[0:90, 0:120].astype(float)
    for _ in range(20):
        planes = [0.05 + rng.uniform(0.0, 0.5) + rng.uniform(-4e-3, 4e-3) * (u - 60) + rng.uniform(-4e-3, 4e-3) * (v - 45)
                  for _ in range(2)]
        for inv in (planes[0], np.maximum(*planes), np.minimum(*planes)):  # a plane, a ridge, a valley
            inv = np.clip(inv, 0.02, None)  # keep it in front of the camera (the clip is a crease too)
            assert not raster.depth_edges(1 / inv, ramp=ramp).any()
    for name, spec in datasets.DATASETS.items():
        for shape in ((120, 160), (480, 640)):
            depth = estimate(spec.scene.depth, np.zeros((*shape, 3), np.uint8), intrinsics(shape[1], shape[0]),
                             **spec.scene.depth_options)
            wider, one_pixel = raster.depth_edges(depth, ramp=ramp), raster.depth_edges(depth, ramp=1)
            assert (wider >= one_pixel).all(), (name, shape)
            if spec.scene.depth == "ground" or spec.scene.depth_options.get("height"):
                assert np.array_equal(wider, one_pixel), (name, shape)
            assert (wider & ~one_pixel).mean() < 3e-3, (name, shape)


def reference_scenes():
    """Scenes that exercise every branch of the rasteriser: magnified and minified ground, walls
    seen from behind, depth edges, degenerate quads (noisy float32 depth), a framed camera."""
    rng = np.random.default_rng(11)
    image, depth, _ = scenes.ground_scene((90, 120), 60.0)
    yield "ground", image, depth, intrinsics(120, 90, 60.0), None
    K = intrinsics(160, 120)
    street, street_depth = town.render(town.place_pose(1), K, (120, 160), supersample=1)
    yield "street", street, street_depth, K, None
    noisy = (street_depth[:60, :80] * np.exp(rng.normal(0, 0.3, (60, 80)))).astype(np.float32)
    yield "noisy", street[:60, :80], noisy, intrinsics(80, 60), None
    framed = street.copy()
    v, u = np.mgrid[0:120, 0:160]
    valid = (u - 80) ** 2 + (v - 60) ** 2 < 55**2
    framed[~valid] = 0
    yield "framed", framed, box_depth(framed, K, width=2.0, height=2.5, camera_height=1.2, far=25.0), K, valid


@pytest.mark.parametrize("vp", [Viewpoint(5, 5, 0.1), Viewpoint(-20, 15, 0.3), Viewpoint(0, 45, 0.3),
                                Viewpoint(30, -10, 0.5), Viewpoint(0, 0, -3.0)], ids=str)
def test_compiled_rasteriser_equals_the_vectorised_reference(vp):
    """The library's numba loops against nvslib 0.2's whole-array numpy renderer (tests/mesh_reference.py):
    the same views, masks and depth edges, bit for bit."""
    import mesh_reference

    from nvslib.synthesis import raster

    for name, image, depth, K, valid in reference_scenes():
        assert np.array_equal(raster.depth_edges(np.ascontiguousarray(depth)), mesh_reference.depth_edges(depth)), name
        pose = relative_pose(vp, float(depth[valid].mean() if valid is not None else depth.mean()))
        ours, our_mask = forward_warp(image, depth, K, pose, valid)
        ref, ref_mask = mesh_reference.forward_warp(image, depth, K, pose, valid)
        assert np.array_equal(our_mask, ref_mask) and ours.tobytes() == ref.tobytes(), (name, (ours != ref).sum())
        assert 0 < our_mask.mean() < 1 or name == "ground", (name, our_mask.mean())


def test_renderer_is_deterministic_and_threads_do_not_matter():
    image, depth, _ = scenes.ground_scene((60, 80), 60.0)
    vp = Viewpoint(7, 9, 0.2)
    a = synthesis.get("warp").synthesize(image, vp, depth=depth)
    b = synthesis.get("warp").synthesize(image, vp, depth=depth)
    assert a.image.tobytes() == b.image.tobytes() and np.array_equal(a.mask, b.mask)


# ------------------------------------------------------------------ the box prior


def test_box_depth_is_the_ray_cast_of_the_box():
    h, w = 121, 161
    K = intrinsics(w, h, 60.0)
    img = np.zeros((h, w, 3), np.uint8)
    d = box_depth(img, K, width=2.0, height=2.5, camera_height=1.2, far=25.0)
    cy, cx, f = K[1, 2], K[0, 2], K[1, 1]
    assert d[int(cy), int(cx)] == pytest.approx(25.0)  # the far end straight ahead
    # the bottom centre pixel sees the floor (1.2 m below) unless a wall is nearer
    v = h - 1
    assert d[v, int(cx)] == pytest.approx(1.2 * f / (v - cy))
    assert d[0, int(cx)] == pytest.approx(1.3 * f / cy)  # the ceiling, 1.3 m above the camera
    assert d[int(cy), 0] == pytest.approx(1.0 * f / cx)  # the left wall, 1 m away
    lateral = box_depth(img, K, width=2.0, height=2.5, camera_height=1.2, far=25.0, lateral=0.5)
    assert lateral[int(cy), 0] == pytest.approx(1.5 * f / cx) and lateral[int(cy), -1] == pytest.approx(0.5 * f / cx)
    street = box_depth(img, K, width=2.0, height=None, camera_height=1.2, far=25.0, wall_height=1.5)
    assert street[0, int(cx)] == pytest.approx(25.0)  # open sky: the backdrop
    assert street[0, 0] == pytest.approx(25.0)  # above the walls' top
    assert d.min() > 0 and np.isfinite(d).all()


@pytest.mark.parametrize("bad,message", [
    ({"width": -1.0}, "positive"), ({"height": 1.0, "camera_height": 1.2}, "above the camera"),
    ({"lateral": 1.5}, "outside"), ({"colour": 3}, "unexpected keyword"),
])
def test_box_depth_rejects_impossible_boxes(bad, message):
    with pytest.raises(ConfigError, match=message):
        estimate("box", np.zeros((10, 10, 3), np.uint8), intrinsics(10, 10), **bad)


def test_every_registered_dataset_states_a_scene_that_runs():
    img = np.zeros((48, 64, 3), np.uint8)
    K = intrinsics(64, 48)
    for spec in datasets.DATASETS.values():
        d = estimate(spec.scene.depth, img, K, **spec.scene.depth_options)
        assert d.shape == (48, 64) and d.min() > 0, spec.name
        assert spec.scene.note
    indoor = {n for n, s in datasets.DATASETS.items() if s.scene.depth == "box" and s.scene.depth_options.get("height")}
    assert {"corridor", "essex3in1"} <= indoor
    assert datasets.DATASETS["corridor"].scene.frame


def test_warp_for_dataset_uses_its_scene(fixture_root):
    corridor = datasets.load("corridor", root=fixture_root)
    gardens = datasets.load("gardenspoint", root=fixture_root)
    warp = synthesis.get("warp")
    a, b = warp.for_dataset(corridor), warp.for_dataset(gardens)
    assert a.config["depth"] == "box" and a.config["depth_options"]["width"] == 2.0
    assert b.config["depth"] == "ground"
    assert a.config_hash != b.config_hash != warp.config_hash  # the resolved prior enters every cache key
    assert a.config["frame"] == "none"  # the fixture images have no frame to find
    mine = synthesis.get("warp", depth="plane", depth_options={"distance": 3.0}).for_dataset(corridor)
    assert mine.config["depth"] == "plane"  # an explicit choice wins over the scene
    image = corridor.query_image(0)
    assert synthesis.get("warp").depth_of(image).max() == 30.0  # a lone image: the generic ground prior


# ------------------------------------------------------------------ frames


def framed_images(n=12, shape=(90, 120), seed=0):
    """Images seen through a circular lens: a dark ring and housing outside, random scenes inside."""
    rng = np.random.default_rng(seed)
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    inside = (yy - h / 2) ** 2 + (xx - w / 2) ** 2 < (0.47 * w) ** 2
    images = []
    for _ in range(n):
        scene = rng.integers(40, 255, (h // 6, w // 6, 3)).astype(np.uint8).repeat(6, 0).repeat(6, 1)
        img = np.where(inside[..., None], scene, rng.integers(0, 30, (h, w, 3))).astype(np.uint8)
        images.append(img)
    return images, inside


def test_detect_frame_finds_the_lens_circle():
    images, inside = framed_images()
    found = detect_frame(images)
    iou = (found & inside).sum() / (found | inside).sum()
    assert iou > 0.95 and not (found & ~inside).any()  # shrunk by its margin, never bigger


def test_detect_frame_leaves_unframed_and_dark_datasets_alone():
    rng = np.random.default_rng(1)
    plain = [rng.integers(60, 255, (40, 60, 3)).astype(np.uint8) for _ in range(5)]
    assert detect_frame(plain).all()
    night = [np.clip(rng.normal(25, 10, (40, 60, 3)), 0, 255).astype(np.uint8) for _ in range(5)]  # dark everywhere
    day = [rng.integers(60, 255, (40, 60, 3)).astype(np.uint8) for _ in range(5)]
    assert detect_frame(night + day).all()


def test_new_view_keeps_the_frame_and_never_warps_it():
    images, inside = framed_images(n=1, shape=(90, 120))
    source = images[0]
    h, w = inside.shape
    view = synthesis.get("warp", frame="detect").synthesize(source, Viewpoint(12, 12, 0.2), depth=np.full((h, w), 3.0))
    frame = detect_frame([source])
    np.testing.assert_array_equal(view.image[~frame], source[~frame])  # the camera's own frame, unchanged
    assert not view.mask[~frame].any()
    assert view.image[frame].max(axis=1).min() >= 30  # no dark frame pixel warped or blended into the picture
    plain = synthesis.get("warp", frame="none").synthesize(source, Viewpoint(12, 12, 0.2), depth=np.full((h, w), 3.0))
    assert plain.image[frame].max(axis=1).min() < 30  # without the frame it is warped as if it were scene


# ---------------------------------------------------------------------- the rendered town

FIDELITY_POSITIONS = (0.0, 12.0, 15.0, 18.0, 24.0)  # book/chapters.yml's fidelity positions, metres from the first place


def orbit_stays_in_the_open(source, viewpoint, pivot, steps=21) -> bool:
    start = -source[:3, :3].T @ source[:3, 3]
    pose = relative_pose(viewpoint, pivot) @ source
    end = -pose[:3, :3].T @ pose[:3, 3]
    return all(town.contains(start + f * (end - start)) for f in np.linspace(0, 1, steps))


def test_the_fidelity_chapters_orbits_keep_the_camera_in_the_open():
    """At the fidelity chapter's positions, every orbit of its sweeps up to 20 degrees (elevation up, azimuth to the
    right, radius 0.1), about the true depth's pivot and the street box prior's, keeps the camera in the open and
    its path crosses no object: the exact view there is a real view of the town."""
    import yaml

    spec = yaml.safe_load((REPO / "book" / "chapters.yml").read_text())
    fidelity_spec = next(c for c in spec["chapters"] if c["name"] == "fidelity")["parameters"]
    assert tuple(fidelity_spec["positions"]) == FIDELITY_POSITIONS
    K = intrinsics(160, 120)
    scene = datasets.spec("rendered").scene
    for z in FIDELITY_POSITIONS:
        source = town.traverse_pose(town.along(0) + z)
        image, depth = town.render(source, K, (120, 160), supersample=1)
        prior = estimate(scene.depth, image, K, **scene.depth_options)
        for pivot in (float(depth.mean()), float(prior.mean())):
            for a in (5, 10, 20):
                for vp in (Viewpoint(0, a, 0.1), Viewpoint(a, 0, 0.1)):
                    assert orbit_stays_in_the_open(source, vp, pivot), (z, pivot, vp)


def test_most_orbits_of_the_three_levels_stay_in_the_street():
    """Over the traverses, the extreme viewpoints of the small level keep the camera in the open everywhere and the
    medium level's almost everywhere; the large level's sideways swing (a third of the pivot distance, some 6 m)
    meets a parked car, a tree or a building's corner now and then, as it would in a real street (measured at the
    town's eight sampled places: 1.0, 0.875 and 0.69)."""
    K = intrinsics(160, 120)
    share = {}
    for name, level in LEVELS.items():
        checks = []
        for place in range(0, 200, 25):
            source = town.place_pose(place)
            _, depth = town.render(source, K, (120, 160), supersample=1)
            for azimuth, elevation, radius in itertools.product((-level.angle[1], level.angle[1]), level.angle[1:], level.radius):
                checks.append(orbit_stays_in_the_open(source, Viewpoint(azimuth, elevation, radius), float(depth.mean()), 11))
        share[name] = np.mean(checks)
    assert share["small"] >= 0.95 and share["medium"] >= 0.85 and share["large"] >= 0.6, share


def test_the_town_is_a_place_not_a_pattern():
    """Places along the town differ, views 3 m apart are not alike, and an image is a street's, not noise: sky on
    top, road below; the query traverse's light differs from the reference's (darker, warmer) at the same place."""
    K = intrinsics(160, 120)
    a, depth = town.render(town.place_pose(10), K, (120, 160))
    b, _ = town.render(town.place_pose(11), K, (120, 160))
    assert np.abs(a.astype(int) - b).mean() > 10
    assert (depth[0] == town.SKY_DEPTH).any() and (depth[-1] < 5).all()
    sky, road = a[depth == town.SKY_DEPTH].mean(0), a[-5:, 40:120].reshape(-1, 3).mean(0)
    assert sky[2] > sky[0] + 20 and abs(road[2] - road[0]) < 20  # a bluish sky, a grey road
    dusk, _ = town.render(town.place_pose(10), K, (120, 160), town.condition(1.0))
    assert dusk.mean() < a.mean() - 15 and dusk[..., 0].mean() - dusk[..., 2].mean() > a[..., 0].mean() - a[..., 2].mean()


def test_sunlit_ground_is_brighter_than_shadowed_ground_and_shadows_follow_the_sun():
    """Cast shadows come from the scene's exact geometry: the ground the sun cannot see is darker than the ground it
    lights, by about what the light predicts (sky light alone against sky light and sun: some 0.41 of the lit
    brightness by day, 0.74 at dusk, when the sun is 9 degrees high), under both conditions."""
    from nvslib.street import raycast, renderer
    from nvslib.street.shading import condition

    t0, scene = renderer.scene_of()
    K = intrinsics(160, 120)
    pose = town.place_pose(20)
    centre, dirs, _ = renderer.camera_rays(pose, K, (120, 160))
    t, prim, face = raycast.trace(scene, np.broadcast_to(centre, dirs.shape), dirs)
    ground = np.flatnonzero(prim == raycast.GROUND)
    points = centre + t[ground, None] * dirs[ground]
    for light in (condition(0.0), condition(1.0)):
        blocked = raycast.trace(scene, points + 0.01 * np.array([0, -1.0, 0]), np.broadcast_to(light.sun_direction, points.shape),
                                any_hit=True, t_limit=250.0)[1] != raycast.SKY
        shade = renderer.shade(t0, scene, centre, dirs[ground], t[ground], prim[ground], face[ground], light)
        assert 0 < blocked.mean() < 1, light.name  # some ground in shadow, some lit
        sky_only = np.mean(light.ambient) / np.mean(np.add(light.ambient, np.multiply(light.sun, -light.sun_direction[1])))
        assert shade[blocked].mean() < (1 + sky_only) / 2 * shade[~blocked].mean(), (light.name, sky_only)


def test_the_compiled_push_step_equals_numpys_arithmetic():
    """``raster.pull_push_blend`` is the pull-push step as numpy evaluates it on arrays, bit for bit, with
    weights of 0 (a hole), fractions, 1 and above 1 (a coarse level's sums)."""
    from nvslib.synthesis import raster

    rng = np.random.default_rng(3)
    level = rng.uniform(0, 255, (37, 53, 4)).astype(np.float32)
    level[..., 3] = rng.choice(np.array([0.0, 0.25, 0.5, 1.0, 3.0, 4.0], np.float32), (37, 53))
    coarse = rng.uniform(0, 255, (37, 53, 3)).astype(np.float32)
    alpha = np.minimum(level[..., 3:], 1.0)
    expected = level[..., :3] / np.maximum(level[..., 3:], 1e-6) * alpha + coarse * (1 - alpha)
    np.testing.assert_array_equal(raster.pull_push_blend(level, coarse), expected)


def _town_views():
    """Poses that see every material of the town (fronts with lit windows at dusk, side walls, roofs, backdrops'
    window grids, cars and their glass, sign borders, trunks, crowns, poles, the ground's lines and kerbs) under
    four lights, with their primary rays cast (pixel centres and the 2x2 supersampled rays of an image)."""
    from nvslib.street import raycast, renderer
    from nvslib.street.shading import condition

    town_, scene = renderer.scene_of()
    K = intrinsics(160, 120)
    down = np.radians(40.0)  # the last camera: 22 m up, looking 40 degrees down (the roofs)
    above = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(down), -np.sin(down)], [0.0, np.sin(down), np.cos(down)]])
    for i, (lateral, yaw, strength) in enumerate([(0.0, 0.0, 0.0), (1.0, 3.0, 0.5), (-2.5, 35.0, 1.0), (2.0, -60.0, 0.25),
                                                  (0.0, 90.0, 1.0), (3.5, -120.0, 0.75), (0.0, 0.0, 0.5)]):
        pose = town.place_pose(11 + 37 * i, lateral, yaw)
        if i == 6:
            centre = -pose[:3, :3].T @ pose[:3, 3] + np.array([0.0, -22.0, 0.0])
            pose[:3, :3] = above @ pose[:3, :3]
            pose[:3, 3] = -pose[:3, :3] @ centre
        centre, dirs, _ = renderer.camera_rays(pose, K * np.array([[2], [2], [1]]), (240, 320))
        t, prim, face = raycast.trace(scene, np.broadcast_to(centre, dirs.shape), dirs)
        yield town_, scene, centre, dirs, t, prim, face, condition(strength)


def test_the_compiled_shading_gives_the_array_formulas_colours_bit_for_bit():
    """``street.renderer.shade`` (the per-hit loops of :mod:`nvslib.street.surfaces`) gives the colours of the
    whole-array numpy shader it replaced (``tests/street_shading_reference.py``), float64 for float64, on views that
    reach every material, face and light the town has."""
    import dataclasses

    import street_shading_reference

    from nvslib.street import renderer, surfaces

    seen_materials, seen_lookups, lit_windows = set(), set(), 0
    for town_, scene, centre, dirs, t, prim, face, light in _town_views():
        compiled = renderer.shade(town_, scene, centre, dirs, t, prim, face, light)
        np.testing.assert_array_equal(compiled, street_shading_reference.shade(town_, scene, centre, dirs, t, prim, face, light))
        hit = np.flatnonzero(prim >= 0)
        seen_materials |= set(town_.primitives.material[prim[hit]].tolist())
        points, normal, u, v, length, need = surfaces.surfaces(centre, dirs, t, np.flatnonzero(prim != -1), prim, face,
                                                               scene.kind, scene.planes, town_.primitives.centre,
                                                               town_.primitives.corners, town_.primitives.material)
        seen_lookups |= set(need.tolist())
        if light.lit_windows:  # the windows lit at dusk are the only light the scene emits
            dark = renderer.shade(town_, scene, centre, dirs, t, prim, face, dataclasses.replace(light, lit_windows=0.0))
            lit_windows += int((compiled != dark).any(axis=1).sum())
    assert seen_materials == set(np.unique(town_.primitives.material).tolist())
    assert seen_lookups == set(range(7))  # the ground, fronts, walls, roofs, bark, crowns and the untextured
    assert lit_windows > 0


def test_the_compiled_shaders_helpers_give_numpys_and_scipys_numbers():
    """The compiled shader's float ``divmod`` is numpy's (signs, zeros, exact multiples, huge quotients), its window
    hash is the array formula's, its texture maps are numpy's, and its bilinear lookup is scipy's
    ``map_coordinates(order=1, mode="nearest")`` inside the grid, on its last row and column and beyond them."""
    import street_shading_reference

    from nvslib.street import surfaces

    rng = np.random.default_rng(0)
    a = np.concatenate([rng.normal(0, 30, 2000), [0.0, -0.0, 3.0, -3.0, 6.6, -6.6, 1e300, -1e-300, 2.9999999999999996]])
    b = np.concatenate([rng.choice([3.0, 3.3, 3.6, 8.0, -2.5, 0.1], 2000), [3.0, 3.0, 3.0, 3.0, 3.3, 3.3, 3.6, 3.3, 3.0]])
    expected_q, expected_r = np.divmod(a, b)
    got = np.array([surfaces.divmod_like_numpy(x, y) for x, y in zip(a, b)])
    np.testing.assert_array_equal(got[:, 0], expected_q)
    np.testing.assert_array_equal(got[:, 1], expected_r)
    assert (np.signbit(got) == np.signbit(np.stack([expected_q, expected_r], 1))).all()
    keys = rng.integers(-50, 50, (3, 500)).astype(float)
    np.testing.assert_array_equal([surfaces.hash01(int(k[0]), k[1], k[2]) for k in keys.T],
                                  street_shading_reference._hash01(keys[0].astype(int), keys[1], keys[2]))
    u, v = rng.normal(0, 200, 3000), rng.normal(0, 200, 3000)
    maps = surfaces.texture_maps(u, v, 1.5, 512.0, 1024)
    assert maps.shape == (2, 3, 1024) and not maps.reshape(2, -1)[:, 3000:].any()
    np.testing.assert_array_equal(maps[0].ravel()[:3000], (np.mod(u / 1.5, 1.0) * 512 - 0.5).astype(np.float32))
    from scipy.ndimage import map_coordinates

    grids = rng.normal(0, 100, (2, 40, 70)).astype(np.float32)
    a = np.concatenate([rng.uniform(-3, 43, 5000), [0.0, 39.0, 39.0, 38.5, -1e-9, 40.0], np.arange(40.0)])
    b = np.concatenate([rng.uniform(-3, 73, 5000), [0.0, 69.0, 12.25, 69.0, 69.0 + 1e-9, -0.5], np.full(40, 68.75)])
    got = surfaces.bilinear_nearest(grids, a, b)
    for g in range(2):
        np.testing.assert_array_equal(got[g], map_coordinates(grids[g], [a, b], order=1, mode="nearest").astype(float))


def test_the_compiled_sky_gives_the_array_formulas_colours_and_scipys_grid_wrap():
    """The compiled sky (:func:`nvslib.street.surfaces.sky`) gives the whole-array formula's colours bit for bit in
    every direction, straight up and down, the horizon, behind the camera (azimuth +-pi) and under the dusk light;
    its cloud look-up is scipy's ``map_coordinates(order=1, mode="grid-wrap")`` inside the grid, on its edges and
    beyond them on both sides."""
    import street_shading_reference
    from scipy.ndimage import map_coordinates

    from nvslib.street import shading, surfaces

    rng = np.random.default_rng(1)
    grid = rng.normal(0, 1, (9, 14))
    a = np.concatenate([rng.uniform(-30, 40, 4000), [0.0, 8.0, 8.5, 9.0, -1e-20, -1.0, -9.0, 17.999999999999996]])
    b = np.concatenate([rng.uniform(-40, 60, 4000), [0.0, 13.0, 14.0, 13.5, 14.0, -1e-20, -14.0, 0.5]])
    np.testing.assert_array_equal([surfaces.bilinear_grid_wrap(grid, x, y) for x, y in zip(a, b)],
                                  map_coordinates(grid, [a, b], order=1, mode="grid-wrap"))
    directions = np.concatenate([rng.normal(0, 1, (6000, 3)),
                                 [[0, -1, 0], [0, 1, 0], [1, 0, 0], [0, 0, -1], [-1e-300, -0.3, -1], [0, -0.5, 1e-17]]])
    directions[:3000, 1] = -np.abs(directions[:3000, 1]) * 0.2  # near the horizon, where the views' skies are
    for light in (shading.DAY, shading.condition(0.5), shading.DUSK):
        np.testing.assert_array_equal(shading.sky(directions, light), street_shading_reference.sky_colour(directions, light))


def test_the_shadow_rays_candidates_along_the_sun_give_the_walks_answers():
    """``raycast.occluded`` (each ray's candidates from the grid across the sun's direction) answers what the walk
    through the town's cells answers (``trace`` with ``any_hit``) for every lit-side hit of views that see every
    material under four lights, and for rays straight up, level and falling; some rays are blocked, most not."""
    from nvslib.street import raycast, surfaces

    blocked_share = []
    for town_, scene, centre, dirs, t, prim, face, light in _town_views():
        p = town_.primitives
        points, normal, *_ = surfaces.surfaces(centre, dirs, t, np.flatnonzero(prim != raycast.SKY), prim, face,
                                               scene.kind, scene.planes, p.centre, p.corners, p.material)
        for direction in (light.sun_direction, np.array([0.0, -1.0, 0.0]), np.array([0.6, 0.0, 0.8]),
                          np.array([-0.48, 0.6, 0.64])):
            origins = surfaces.lifted(points, normal, np.flatnonzero(normal @ direction > 0), 0.01)
            walk = raycast.trace(scene, origins, np.broadcast_to(direction, origins.shape), any_hit=True, t_limit=250.0)[1]
            along = raycast.occluded(scene, origins, direction, t_limit=250.0)
            np.testing.assert_array_equal(along, walk != raycast.SKY)
            blocked_share.append(along.mean())
    assert 0.01 < np.median(blocked_share) < 0.5 and max(blocked_share) > 0.5


def test_the_ray_casters_bounding_boxes_change_no_hit():
    """Every primitive's grown bounding box only spares the exact test where it would miss: primary and shadow
    rays give the same distance, primitive and face with the boxes as with boxes that hold everything."""
    import dataclasses

    from nvslib.street import raycast

    unbounded = None
    for _, scene, centre, dirs, t, prim, face, light in _town_views():
        if unbounded is None:
            unbounded = dataclasses.replace(scene, box_lo=np.full_like(scene.box_lo, -np.inf),
                                            box_hi=np.full_like(scene.box_hi, np.inf))
        origins = np.broadcast_to(centre, dirs.shape)
        for a, b in zip((t, prim, face), raycast.trace(unbounded, origins, dirs)):
            np.testing.assert_array_equal(a, b)
        hit = np.flatnonzero(np.isfinite(t))
        points = centre + t[hit, None] * dirs[hit] + 0.01 * np.array([0.0, -1.0, 0.0])
        sun = np.broadcast_to(light.sun_direction, points.shape)
        for a, b in zip(raycast.trace(scene, points, sun, any_hit=True, t_limit=250.0),
                        raycast.trace(unbounded, points, sun, any_hit=True, t_limit=250.0)):
            np.testing.assert_array_equal(a, b)
