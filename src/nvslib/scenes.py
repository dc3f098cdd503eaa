"""A corridor the project renders itself: every pose has its true image and depth.

The scene is an open street canyon (textured ground, two walls, a far
backdrop) in the source camera's frame (OpenCV axes), so raised or orbiting
cameras still see a closed world. :func:`render` ray-casts it for any camera
pose, so a synthesised novel view can be compared with the exact view from the
same pose (:mod:`nvslib` chapter "Fidelity"). :func:`corridor_dataset` writes a
small two-traverse dataset of it (reference path and a laterally offset query
path) that needs no download.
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


def corridor_dataset(folder: str | Path, n: int = 120, step: float = 0.3, lateral: float = 0.25,
                     yaw_deg: float = 2.0, shape: tuple[int, int] = (120, 160), fovy_deg: float = 64.6) -> Dataset:
    """Write and load a two-traverse dataset of the rendered corridor.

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
