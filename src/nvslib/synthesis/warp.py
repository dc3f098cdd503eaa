"""Geometric novel views: depth-based forward warping with a z-buffer, then hole filling.

Algorithm (vectorised numpy/OpenCV, no per-pixel Python loop):

1. Back-project every source pixel with its depth, move it into the new camera
   (:func:`~nvslib.synthesis.camera.relative_pose`) and project it.
2. Splat the new depths into the target image with a z-buffer (each point
   writes the 2x2 pixels around its sub-pixel position, so that magnified
   surfaces leave no cracks; the nearest surface wins).
3. For every target pixel with a depth, back-project it into the source and
   sample the source colour bilinearly (``cv2.remap``); a sample whose depth
   lies outside the source depths around it (3x3 min/max, widened by
   ``depth_tolerance``, relative) is an occlusion and becomes a hole.
4. Fill the holes: pull-push interpolation (default, linear time), OpenCV's
   ``cv2.inpaint`` (``telea`` or ``ns``), or not at all (``none``).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from ..errors import ConfigError
from . import depth as depth_sources
from .base import SYNTHESIZERS, Synthesizer, View, check_depth, check_image
from .camera import DEFAULT_FOVY_DEG, Viewpoint, intrinsics, relative_pose

INPAINT = {"telea": cv2.INPAINT_TELEA, "ns": cv2.INPAINT_NS}
HOLE_FILLING = ("pushpull", *INPAINT, "none")


@lru_cache(maxsize=16)
def _pixel_rays(width: int, height: int, K_bytes: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``K^-1 [u, v, 1]`` for every pixel (row-major), and the pixel grids."""
    K = np.frombuffer(K_bytes).reshape(3, 3)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    rays = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(height * width)])
    return rays, u, v


def push_pull_fill(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Fill pixels outside ``mask`` by pull-push interpolation (Gortler et al., The Lumigraph, 1996).

    Colours are averaged down an image pyramid with their validity as weight
    ("pull"), then every hole takes the colour of the next coarser level ("push").
    Linear in the number of pixels; holes become smooth blends of their borders.
    """
    colours = [image.astype(np.float32) * mask[..., None]]
    weights = [mask.astype(np.float32)]
    while min(weights[-1].shape) > 1:
        h, w = weights[-1].shape
        size = (max(1, (w + 1) // 2), max(1, (h + 1) // 2))
        colours.append(cv2.resize(colours[-1], size, interpolation=cv2.INTER_AREA))
        weights.append(cv2.resize(weights[-1], size, interpolation=cv2.INTER_AREA))
    filled = colours[-1] / np.maximum(weights[-1], 1e-6)[..., None]
    for colour, weight in zip(reversed(colours[:-1]), reversed(weights[:-1])):
        h, w = weight.shape
        coarse = cv2.resize(filled, (w, h), interpolation=cv2.INTER_LINEAR).reshape(h, w, -1)
        alpha = np.minimum(weight, 1.0)[..., None]
        own = colour / np.maximum(weight, 1e-6)[..., None]
        filled = alpha * own + (1 - alpha) * coarse
    out = np.where(mask[..., None], image, np.clip(np.round(filled), 0, 255).astype(np.uint8))
    return out


def forward_warp(
    image: np.ndarray, depth: np.ndarray, K: np.ndarray, pose: np.ndarray, depth_tolerance: float = 0.05
) -> tuple[np.ndarray, np.ndarray]:
    """Warp ``image`` with per-pixel ``depth`` by the 4x4 ``pose``; returns ``(image, mask)``."""
    h, w = depth.shape
    R, t = pose[:3, :3], pose[:3, 3]
    rays, u, v = _pixel_rays(w, h, np.ascontiguousarray(K, dtype=np.float64).tobytes())
    points = R @ (rays * depth.ravel()) + t[:, None]
    z = points[2]
    ahead = z > 1e-9
    ut = np.where(ahead, K[0, 0] * points[0] / np.where(ahead, z, 1) + K[0, 2], -1e9)
    vt = np.where(ahead, K[1, 1] * points[1] / np.where(ahead, z, 1) + K[1, 2], -1e9)

    zbuffer = np.full(h * w, np.inf)
    u0, v0 = np.floor(ut).astype(np.int64), np.floor(vt).astype(np.int64)
    for du in (0, 1):
        for dv in (0, 1):
            uu, vv = u0 + du, v0 + dv
            inside = ahead & (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
            np.minimum.at(zbuffer, vv[inside] * w + uu[inside], z[inside])
    target_depth = zbuffer.reshape(h, w)
    has_depth = np.isfinite(target_depth)

    # Back-project target pixels to the source and sample colours there.
    zt = np.where(has_depth, target_depth, 1.0).ravel()
    source_points = R.T @ (rays * zt - t[:, None])
    zs = source_points[2]
    front = zs > 1e-9
    us = np.where(front, K[0, 0] * source_points[0] / np.where(front, zs, 1) + K[0, 2], -1.0)
    vs = np.where(front, K[1, 1] * source_points[1] / np.where(front, zs, 1) + K[1, 2], -1.0)
    map_u = us.reshape(h, w).astype(np.float32)
    map_v = vs.reshape(h, w).astype(np.float32)
    colours = cv2.remap(image, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    # Occlusion test against the source depth around the sample (3x3 min/max, so that
    # surfaces seen at grazing angles, whose depth changes fast across pixels, pass).
    kernel = np.ones((3, 3), np.uint8)
    depth32 = depth.astype(np.float32)
    near = cv2.remap(cv2.erode(depth32, kernel), map_u, map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    far = cv2.remap(cv2.dilate(depth32, kernel), map_u, map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    inside = (map_u >= -0.5) & (map_u <= w - 0.5) & (map_v >= -0.5) & (map_v <= h - 0.5)
    zs_img = zs.reshape(h, w)
    consistent = (zs_img >= near * (1 - depth_tolerance)) & (zs_img <= far * (1 + depth_tolerance))
    mask = has_depth & front.reshape(h, w) & inside & consistent
    colours[~mask] = 0
    return colours, mask


@SYNTHESIZERS.register
class Warp(Synthesizer):
    """Depth-based forward warp with z-buffer and hole filling (runs anywhere).

    Options
    -------
    depth
        Depth source when ``synthesize`` gets no ``depth=``: ``plane``,
        ``prior`` or ``depth-anything`` (see :mod:`nvslib.synthesis.depth`).
    depth_options
        Keyword options of the depth source, e.g. ``{"camera_height": 1.2}``.
    fovy_deg
        Vertical field of view; default from the paper's script (19 mm lens on a
        24 mm sensor, about 64.6 degrees).
    inpaint
        ``pushpull`` (default), ``telea``, ``ns`` or ``none`` (holes stay black).
    depth_tolerance
        Relative depth disagreement treated as occlusion.
    """

    name = "warp"
    summary = "depth-based forward warp with z-buffer, pull-push hole filling"
    defaults = {"depth": "prior", "depth_options": {}, "fovy_deg": DEFAULT_FOVY_DEG, "inpaint": "pushpull", "inpaint_radius": 3, "depth_tolerance": 0.05}

    def __init__(self, **options):
        super().__init__(**options)
        if self.config["inpaint"] not in HOLE_FILLING:
            raise ConfigError(f"inpaint must be one of {', '.join(HOLE_FILLING)}, got {self.config['inpaint']!r}")
        if self.config["depth"] not in depth_sources.DEPTH_SOURCES:
            raise ConfigError(f"unknown depth source {self.config['depth']!r}; choose one of {', '.join(depth_sources.DEPTH_SOURCES)}")
        intrinsics(2, 2, self.config["fovy_deg"])  # validates the field of view

    def synthesize(self, image: np.ndarray, viewpoint: Viewpoint, depth: np.ndarray | None = None) -> View:
        image = check_image(image)
        h, w = image.shape[:2]
        K = intrinsics(w, h, self.config["fovy_deg"])
        if depth is None:
            depth = depth_sources.estimate(self.config["depth"], image, K, **self.config["depth_options"])
        depth = check_depth(depth, (h, w))
        if viewpoint.is_zero:
            return View(image.copy(), np.ones((h, w), bool), depth, viewpoint)
        pose = relative_pose(viewpoint, float(depth.mean()))
        warped, mask = forward_warp(image, depth, K, pose, self.config["depth_tolerance"])
        method = self.config["inpaint"]
        if method != "none" and not mask.all():
            if not mask.any():
                warped[:] = image.reshape(-1, 3).mean(axis=0).astype(np.uint8)
            elif method == "pushpull":
                warped = push_pull_fill(warped, mask)
            else:
                warped = cv2.inpaint(warped, (~mask).astype(np.uint8), self.config["inpaint_radius"], INPAINT[method])
        return View(warped, mask, depth, viewpoint)
