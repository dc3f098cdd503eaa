"""The ground plane: a scene whose every novel view is known exactly, so a renderer can be checked to the grey level.

A textured flat ground below a level camera and a backdrop beyond ``far`` (:func:`ground_scene`); the true novel
view of the ground from any pose is a homography of the source image (:func:`ground_truth_view`). The rendered
town, with its two traverses, is :mod:`nvslib.street`.
"""

from __future__ import annotations

import numpy as np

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
