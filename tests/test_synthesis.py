"""Geometric synthesis against exact views of scenes with known geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from nvslib import synthesis
from nvslib.errors import ConfigError
from nvslib.synthesis import Viewpoint, intrinsics, relative_pose
from nvslib.synthesis.genwarp import genwarp_inputs

W, H = 200, 150


def texture(x, y):
    """A smooth colour texture defined on world coordinates (grey levels 0-255)."""
    r = 128 + 60 * np.sin(2.1 * x + 0.3) * np.cos(1.7 * y) + 40 * np.sin(5.3 * x + 3.1 * y)
    g = 128 + 70 * np.cos(1.3 * x - 2.2 * y + 1.0)
    b = 128 + 50 * np.sin(3.7 * y + 0.5) + 30 * np.cos(4.1 * x)
    return np.clip(np.stack([r, g, b], -1), 0, 255)


def render(planes, pose, K, shape=(H, W)):
    """Ray-cast fronto-parallel rectangles ``(depth, xmin, xmax, ymin, ymax)`` (source frame).

    Returns the image (uint8) and the z-depth of each pixel in the rendering camera.
    """
    h, w = shape
    R, t = pose[:3, :3], pose[:3, 3]
    center = -R.T @ t
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays_cam = np.linalg.solve(K, np.stack([u.ravel(), v.ravel(), np.ones(h * w)]))
    rays = R.T @ rays_cam  # in the source frame
    best = np.full(h * w, np.inf)
    colour = np.zeros((h * w, 3))
    for depth, x0, x1, y0, y1 in planes:
        s = (depth - center[2]) / rays[2]  # ray parameter where it meets z = depth
        x, y = center[0] + s * rays[0], center[1] + s * rays[1]
        hit = (s > 0) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1) & (s < best)
        best[hit] = s[hit]
        colour[hit] = texture(x[hit], y[hit])
    zcam = best * rays_cam[2]
    return np.round(colour).astype(np.uint8).reshape(h, w, 3), zcam.reshape(h, w)


K = intrinsics(W, H)
IDENTITY = np.eye(4)
BACK = (8.0, -100, 100, -100, 100)


@pytest.fixture(scope="module")
def warp():
    return synthesis.get("warp", inpaint="none")


@pytest.mark.parametrize("vp", [Viewpoint(5, 3, 0.1), Viewpoint(-8, 6, 0.2), Viewpoint(12, -10, 0.3), Viewpoint(0, 15, 0.0)])
def test_plane_matches_homography(warp, vp):
    """Bound: mean |error| < 1 grey level on valid pixels (measured 0.07-0.35; the issue asked < 3).

    The exact view is the plane-induced homography K (R + t n^T / d) K^-1.
    """
    import cv2

    src, depth = render([BACK], IDENTITY, K)
    pose = relative_pose(vp, 8.0)
    n = np.array([0.0, 0.0, 1.0])
    Hmg = K @ (pose[:3, :3] + np.outer(pose[:3, 3], n) / 8.0) @ np.linalg.inv(K)
    exact = cv2.warpPerspective(src, Hmg, (W, H), flags=cv2.INTER_LINEAR)
    inside = cv2.warpPerspective(np.ones((H, W), np.uint8), Hmg, (W, H), flags=cv2.INTER_NEAREST) > 0
    inside = cv2.erode(inside.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    view = warp.synthesize(src, vp, depth=depth)
    valid = view.mask & inside
    assert valid.mean() > 0.5
    err = np.abs(view.image.astype(float) - exact.astype(float))[valid].mean()
    assert err < 1.0, err


def test_two_plane_scene_matches_rendered_view(warp):
    """A box in front of a wall; bound: mean |error| < 2 grey levels on valid pixels (measured 0.41)
    (occlusion edges are included in the average)."""
    planes = [BACK, (4.0, -0.8, 0.9, -0.6, 0.5)]
    src, depth = render(planes, IDENTITY, K)
    vp = Viewpoint(8, 5, 0.2)
    target, _ = render(planes, relative_pose(vp, float(depth.mean())), K)
    view = warp.synthesize(src, vp, depth=depth)
    err = np.abs(view.image.astype(float) - target.astype(float))[view.mask]
    assert view.mask.mean() > 0.7
    assert err.mean() < 2.0, err.mean()
    # disoccluded wall behind the box is a hole, not wrongly filled from the box
    assert (~view.mask).sum() > 50


def test_zero_viewpoint_returns_source():
    src, depth = render([BACK], IDENTITY, K)
    view = synthesis.get("warp").synthesize(src, Viewpoint(), depth=depth)
    np.testing.assert_array_equal(view.image, src)
    assert view.mask.all()


def test_same_input_same_bytes():
    src, depth = render([BACK, (4.0, -0.8, 0.9, -0.6, 0.5)], IDENTITY, K)
    a = synthesis.get("warp").synthesize(src, Viewpoint(10, 10, 0.2), depth=depth)
    b = synthesis.get("warp").synthesize(src, Viewpoint(10, 10, 0.2), depth=depth)
    assert a.image.tobytes() == b.image.tobytes() and np.array_equal(a.mask, b.mask)


def test_mask_marks_warped_pixels_and_inpainting_fills_holes():
    src, depth = render([BACK], IDENTITY, K)
    vp = Viewpoint(20, 0, 0.0)
    raw = synthesis.get("warp", inpaint="none").synthesize(src, vp, depth=depth)
    filled = synthesis.get("warp").synthesize(src, vp, depth=depth)
    telea = synthesis.get("warp", inpaint="telea").synthesize(src, vp, depth=depth)
    np.testing.assert_array_equal(telea.image[raw.mask], raw.image[raw.mask])
    assert 0.3 < raw.mask.mean() < 0.95  # a 20 degree orbit loses one side of the view
    assert not raw.image[~raw.mask].any()  # holes are black before filling
    np.testing.assert_array_equal(filled.mask, raw.mask)
    np.testing.assert_array_equal(filled.image[raw.mask], raw.image[raw.mask])
    assert filled.image[~raw.mask].mean() > 20  # holes were filled with image content


def test_premultiplied_pyramid_base_is_colour_times_mask():
    """The pull-push base built in uint8 by OpenCV equals the float32 product it replaces, bit for bit,
    also where the image has colour outside the mask (a framed view)."""
    from nvslib.synthesis.warp import premultiplied

    rng = np.random.default_rng(5)
    image = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    mask = rng.random((37, 53)) < 0.6
    expected = np.dstack([image.astype(np.float32) * mask[..., None].astype(np.float32), mask.astype(np.float32)])
    got = premultiplied(image, mask)
    assert got.dtype == np.float32 and got.tobytes() == expected.tobytes()
    assert premultiplied(image[:, ::2], mask[:, ::2]).tobytes() == expected[:, ::2].tobytes()  # strided input


def test_positive_azimuth_moves_camera_right():
    """Moving right and looking back at the pivot: the far wall beyond the pivot shifts right."""
    c = synthesis.camera_center(Viewpoint(10, 0, 0), 5.0)
    assert c[0] > 0 and abs(c[1]) < 1e-12
    c = synthesis.camera_center(Viewpoint(0, 10, 0), 5.0)
    assert c[1] < 0  # raised (OpenCV y points down)
    pose = relative_pose(Viewpoint(0, 10, 0), 5.0)
    pivot = pose @ np.array([0, 0, 5.0, 1])
    assert abs(pivot[0]) < 1e-9 and abs(pivot[1]) < 1e-9 and pivot[2] == pytest.approx(5.0)
    assert np.allclose(relative_pose(Viewpoint(0, 0, 0.5), 5.0)[:3, 3], [0, 0, 0.5])  # radius moves it back


def _genwarp_upstream(azi_deg, ele_deg, radius, mean_depth):
    """GenWarp's own construction (genwarp/ops.py and its demo), ported to numpy."""

    def normalize(v):
        return v / np.linalg.norm(v)

    def lookat(eye, target, up):
        f = normalize(eye - target)
        l = normalize(np.cross(up, f))
        u = normalize(np.cross(f, l))
        M_R, M_T = np.eye(4), np.eye(4)
        M_R[:3, :3] = np.stack([l, u, f])
        M_T[:3, 3] = -eye
        return M_R @ M_T

    z_up = np.array([0.0, 0.0, 1.0])
    src = lookat(np.zeros(3), np.array([-1.0, 0, 0]), z_up)
    a, e, r = math.radians(azi_deg), math.radians(ele_deg), mean_depth + radius
    eye = np.array([r * math.cos(e) * math.cos(a), r * math.cos(e) * math.sin(a), r * math.sin(e)])
    at = np.array([-mean_depth, 0.0, 0.0])
    tar = lookat(eye + at, at, z_up)
    return tar @ np.linalg.inv(src)


@pytest.mark.parametrize("vp", [Viewpoint(0, 5, 0.05), Viewpoint(7, 3, 0.2), Viewpoint(-15, 12, 0.3)])
def test_genwarp_matrix_equals_upstream_convention(vp):
    mats = genwarp_inputs(vp, 3.7, 640, 480)
    np.testing.assert_allclose(mats["rel_view_mtx"], _genwarp_upstream(vp.azimuth, vp.elevation, vp.radius, 3.7), atol=1e-5)
    P = mats["src_proj_mtx"]
    assert P[1, 1] < 0 and P[0, 0] == pytest.approx(-P[1, 1] * 480 / 640)  # aspect W/H, not H/W


def test_genwarp_without_install_says_what_to_do(monkeypatch):
    monkeypatch.delenv("NVSLIB_GENWARP", raising=False)
    src, depth = render([BACK], IDENTITY, K)
    with pytest.raises(ConfigError, match="clone https://github.com/sony/genwarp.*NVSLIB_GENWARP"):
        synthesis.get("genwarp").synthesize(src, Viewpoint(1, 1, 0.1), depth=depth)


def test_identity_returns_source():
    src, _ = render([BACK], IDENTITY, K)
    view = synthesis.get("identity").synthesize(src, Viewpoint(10, 10, 0.2))
    np.testing.assert_array_equal(view.image, src)


@pytest.mark.parametrize(
    "bad_depth,message",
    [
        (np.full((H, W), np.nan), "NaN"),
        (np.zeros((H, W)), "positive"),
        (-np.ones((H, W)), "positive"),
        (np.ones((H, W + 1)), "shape"),
    ],
)
def test_bad_depth(bad_depth, message):
    src, _ = render([BACK], IDENTITY, K)
    with pytest.raises(ConfigError, match=message):
        synthesis.get("warp").synthesize(src, Viewpoint(1, 1, 0.1), depth=bad_depth)


def test_bad_inputs():
    with pytest.raises(ConfigError, match="elevation"):
        Viewpoint(0, 95, 0)
    with pytest.raises(ConfigError, match="azimuth"):
        Viewpoint(400, 0, 0)
    with pytest.raises(ConfigError, match="finite"):
        Viewpoint(float("nan"), 0, 0)
    with pytest.raises(ConfigError, match="uint8"):
        synthesis.get("warp").synthesize(np.zeros((H, W, 3), float), Viewpoint(1, 1, 0.1))
    with pytest.raises(ConfigError, match=r"\(H, W, 3\)"):
        synthesis.get("warp").synthesize(np.zeros((H, W), np.uint8), Viewpoint(1, 1, 0.1))
    with pytest.raises(ConfigError, match="behind the pivot"):
        relative_pose(Viewpoint(0, 0, -6.0), 5.0)
    with pytest.raises(ConfigError, match="depth source"):
        synthesis.get("warp", depth="lidar")
    with pytest.raises(ConfigError, match="renderer"):
        synthesis.get("warp", renderer="raytrace")
    with pytest.raises(ConfigError, match="frame"):
        synthesis.get("warp", frame="auto")
    with pytest.raises(ConfigError, match="no option"):
        synthesis.get("warp", fov=60)


def test_level_sampling_and_presets():
    vps = synthesis.sample_viewpoints("medium", 200, 0)
    assert all(5 <= v.azimuth <= 10 and 5 <= v.elevation <= 10 and 0.11 <= v.radius <= 0.2 for v in vps)
    assert all(float(v.elevation).is_integer() and round(v.radius * 100) == pytest.approx(v.radius * 100) for v in vps)
    published = synthesis.sample_viewpoints("large", 50, 1, preset="elevation-only")
    assert all(v.azimuth == 0 and 10 <= v.elevation <= 20 for v in published)
    signed = synthesis.sample_viewpoints("small", 200, 2, preset="signed")
    assert min(v.azimuth for v in signed) < 0 < max(v.azimuth for v in signed)
    assert synthesis.viewpoint_for("small", 3, 7) == synthesis.viewpoint_for("small", 3, 7)
    with pytest.raises(ConfigError, match="unknown level"):
        synthesis.sample_viewpoints("huge", 1, 0)
    with pytest.raises(ConfigError, match="unknown preset"):
        synthesis.sample_viewpoints("small", 1, 0, preset="genwarp")


def test_ground_depth_is_ground_below_horizon():
    from nvslib.synthesis.depth import DEPTH_SOURCES, ground_depth

    d = ground_depth(np.zeros((H, W, 3), np.uint8), K, camera_height=1.6, far=30.0)
    assert np.all(d[: H // 2] == 30.0)
    assert d[-1, 0] == pytest.approx(1.6 * K[1, 1] / (H - 1 - K[1, 2]))
    assert np.all(np.diff(d[H // 2 + 5 :, 0]) <= 0)  # nearer towards the bottom
    assert DEPTH_SOURCES["prior"].estimate is ground_depth  # the 0.1 name still works


def test_cli_synthesize(tmp_path):
    from PIL import Image

    from nvslib import cli

    src, _ = render([BACK], IDENTITY, K)
    Image.fromarray(src).save(tmp_path / "in.png")
    out = tmp_path / "out.png"
    assert cli.main(["synthesize", str(tmp_path / "in.png"), "--azimuth", "5", "--elevation", "5", "--radius", "0.1",
                     "--depth", "plane", "-o", str(out)]) == 0
    img = np.asarray(Image.open(out))
    assert img.shape == src.shape and not np.array_equal(img, src)
    assert cli.main(["synthesize", str(tmp_path / "in.png"), "--elevation", "120", "-o", str(out)]) == 2
