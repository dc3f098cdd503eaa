"""Scenes the project renders itself, so every novel view has its exact truth.

* The street canyon (textured ground, two walls, a far backdrop) in the source
  camera's frame (OpenCV axes), so raised or orbiting cameras still see a
  closed world. :func:`render` ray-casts it for any camera pose, so a
  synthesised novel view can be compared with the exact view from the same
  pose (chapter "Fidelity"). :func:`write_canyon_dataset` writes a
  two-traverse dataset of it (reference path and a laterally offset query path)
  that needs no download.
* The ground plane: a textured flat ground below a level camera and a
  backdrop beyond ``far`` (:func:`ground_scene`). Its true novel view on the
  ground is an exact homography of the source image (:func:`ground_truth_view`),
  so a renderer can be checked against it to the grey level.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from .datasets import Dataset, dilate_rows


@dataclass(frozen=True)
class Box:
    """An open street canyon: ground ``floor`` metres below the camera, walls at
    ``+/-half_width`` up to ``wall_top`` above it, a backdrop at depth ``far``."""

    half_width: float = 3.0
    floor: float = 1.6
    wall_top: float = 3.0
    far: float = 60.0


def _texture(u: np.ndarray, v: np.ndarray, surface: int) -> np.ndarray:
    """Smooth colour pattern on a surface's 2-D coordinates in metres (0-255), with
    dark door frames at irregular spacing (about 6 m) along the walls; periods of 2 m and more."""
    phase = 1.7 * surface
    r = 120 + 50 * np.sin(1.3 * u + phase) * np.cos(1.1 * v) + 30 * np.sin(0.45 * u + 2.1 * v)
    g = 120 + 45 * np.cos(0.9 * u - 1.4 * v + phase) + 20 * np.sin(2.7 * u)
    b = 110 + 40 * np.sin(1.9 * v + 0.3 * u + phase) + 25 * np.cos(2.1 * u + 1.0)
    frames = 70 * (np.cos(2 * np.pi * u / 6.0 + 2.0 * np.sin(0.23 * u)) > 0.97)  # irregular spacing
    return np.clip(np.stack([r - frames, g - frames, b - frames], -1), 0, 255)


def render(pose: np.ndarray, K: np.ndarray, shape: tuple[int, int], box: Box = Box(),
           supersample: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Image (uint8) and z-depth seen by a camera with world-to-camera ``pose`` (4x4).

    Colours are averaged over ``supersample`` x ``supersample`` rays per pixel
    (anti-aliasing); the depth is that of the pixel-centre ray.
    """
    if supersample > 1:
        import cv2

        k = supersample
        K_fine = np.diag([k, k, 1.0]) @ K
        K_fine[0, 2], K_fine[1, 2] = k * K[0, 2] + (k - 1) / 2, k * K[1, 2] + (k - 1) / 2
        fine, _ = render(pose, K_fine, (shape[0] * k, shape[1] * k), box, supersample=1)
        _, depth = render(pose, K, shape, box, supersample=1)
        image = cv2.resize(fine, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
        return image, depth
    h, w = shape
    R, t = pose[:3, :3], pose[:3, 3]
    center = -R.T @ t
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays_cam = np.linalg.solve(K, np.stack([u.ravel(), v.ravel(), np.ones(h * w)]))
    rays = R.T @ rays_cam
    best = np.full(h * w, np.inf)
    colour = np.zeros((h * w, 3))
    planes = [  # (axis, value, surface id, texture coordinates, extent check)
        (0, -box.half_width, 0, (2, 1), "wall"), (0, box.half_width, 1, (2, 1), "wall"),
        (1, box.floor, 2, (0, 2), "ground"), (2, box.far, 4, (0, 1), "backdrop"),
    ]
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, value, sid, (a, b), kind in planes:
            s = (value - center[axis]) / rays[axis]
            p = center[:, None] + s * rays
            ok = (s > 1e-6) & (s < best)
            if kind == "wall":
                ok &= (p[1] <= box.floor + 1e-6) & (p[1] >= -box.wall_top) & (p[2] <= box.far)
            elif kind == "ground":
                ok &= p[2] <= box.far
            best[ok] = s[ok]
            colour[ok] = _texture(p[a, ok], p[b, ok], sid)
    depth = (best * rays_cam[2]).reshape(h, w)
    return np.round(colour).astype(np.uint8).reshape(h, w, 3), depth


def traverse_pose(z: float, x: float = 0.0, yaw_deg: float = 0.0) -> np.ndarray:
    """World-to-camera pose of a camera at ``(x, 0, z)`` looking down the corridor, turned by ``yaw``."""
    a = np.radians(yaw_deg)
    R = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ np.array([x, 0.0, z])
    return T


def write_canyon_dataset(folder: str | Path, n: int = 200, step: float = 0.3, lateral: float = 0.25,
                     yaw_deg: float = 2.0, shape: tuple[int, int] = (120, 160), fovy_deg: float = 64.6) -> Dataset:
    """Write and load a two-traverse dataset of the rendered street canyon.

    Reference image ``i`` is taken at ``z = i * step`` on the centre line; query
    ``i`` at the same ``z``, ``lateral`` metres to the right and turned by ``yaw_deg``.
    Ground truth: ``gt_hard`` = same index, ``gt_soft`` = +/-8 (the rule used for
    the real datasets).
    """
    from .synthesis import intrinsics

    folder = Path(folder)
    K = intrinsics(shape[1], shape[0], fovy_deg)
    paths = {"reference": [], "query": []}
    for side, (x, yaw) in {"reference": (0.0, 0.0), "query": (lateral, yaw_deg)}.items():
        (folder / side).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            path = folder / side / f"{i:04d}.png"
            if not path.exists():
                Image.fromarray(render(traverse_pose(i * step, x, yaw), K, shape)[0]).save(path)
            paths[side].append(path)
    hard = np.eye(n, dtype=bool)
    return Dataset("rendered", paths["reference"], paths["query"], hard, dilate_rows(hard))


# ---------------------------------------------------------------------- the ground plane


def _ground_texture(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A smooth colour texture on plane coordinates in metres (periods 1-5 m)."""
    r = 128 + 60 * np.sin(2.1 * a + 0.3) * np.cos(1.7 * b) + 40 * np.sin(5.3 * a + 3.1 * b)
    g = 128 + 70 * np.cos(1.3 * a - 2.2 * b + 1.0)
    bl = 128 + 50 * np.sin(3.7 * b + 0.5) + 30 * np.cos(4.1 * a)
    return np.clip(np.stack([r, g, bl], -1), 0, 255)


def ground_scene(shape: tuple[int, int] = (240, 320), fovy_deg: float = 60.0, camera_height: float = 1.6,
                 far: float = 30.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A level camera ``camera_height`` above textured ground, a textured backdrop at depth ``far``.

    Returns the image (uint8), its exact depth, and the mask of ground pixels.
    """
    from .synthesis import intrinsics

    h, w = shape
    K = intrinsics(w, h, fovy_deg)
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rx, ry = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    with np.errstate(divide="ignore"):
        ground_z = np.where(ry > 0, camera_height / ry, np.inf)
    ground = ground_z < far
    depth = np.where(ground, ground_z, far)
    colour = np.where(ground[..., None], _ground_texture(rx * depth, depth), _ground_texture(rx * far / 3, ry * far / 3))
    return np.round(colour).astype(np.uint8), depth, ground


def ground_truth_view(image: np.ndarray, ground: np.ndarray, pose: np.ndarray, K: np.ndarray,
                      camera_height: float = 1.6) -> tuple[np.ndarray, np.ndarray]:
    """The exact view of the ground from ``pose``: the plane-induced homography ``K (R + t n^T / d) K^-1``.

    Returns the image and the mask of target pixels that see the ground,
    eroded by one pixel (off the horizon and the image border, where a
    bilinear sample mixes in what is not ground).
    """
    import cv2

    h, w = ground.shape
    normal = np.array([0.0, 1.0, 0.0])  # OpenCV axes: the ground is y = camera_height
    H = K @ (pose[:3, :3] + np.outer(pose[:3, 3], normal) / camera_height) @ np.linalg.inv(K)
    truth = cv2.warpPerspective(image, H, (w, h), flags=cv2.INTER_LINEAR)
    seen = cv2.warpPerspective(ground.astype(np.uint8), H, (w, h), flags=cv2.INTER_NEAREST)
    return truth, cv2.erode(seen, np.ones((3, 3), np.uint8)) > 0
