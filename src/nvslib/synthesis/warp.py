"""Geometric novel views: the source depth map rendered as a triangle mesh, then hole filling.

Renderers (``Warp(renderer=...)``):

``mesh`` (default)
    Every source pixel centre is a vertex at its depth; every 2x2 block of
    pixels is a quad of two triangles. The vertices are moved into the new
    camera (:func:`~nvslib.synthesis.camera.relative_pose`) and projected; each
    triangle is rasterised: every target pixel centre inside it gets the
    perspective-correct (screen-linear ``1/z``) depth and source position of that
    point of the triangle, and a z-buffer keeps the nearest. Colours are then
    sampled bilinearly from the source at those positions (``cv2.remap``), so a
    magnified surface is interpolated smoothly, without cracks or stair steps.
    A quad that straddles a depth discontinuity (:func:`~nvslib.synthesis.raster.depth_edges`) and that
    the new view stretches over more than ``max_stretch`` pixels is dropped, so
    disoccluded background becomes a hole instead of a rubber sheet; quads with
    a corner behind the camera or outside the camera's frame are dropped too.
    A triangle seen from behind (a wall the camera has passed) still hides what
    lies beyond it, but its colour is unknown: its pixels are holes. Projection
    and colour sampling are numpy/OpenCV; the per-quad loops are compiled
    (:mod:`~nvslib.synthesis.raster`, numba).
``splat``
    nvslib 0.1's renderer, kept for comparison: a 2x2 z-buffered splat of the
    target depth, then a backward colour lookup through that (blocky) depth.

Holes are filled afterwards: pull-push interpolation (default, linear time),
OpenCV's ``cv2.inpaint`` (``telea`` or ``ns``), or not at all (``none``).
A framed camera (:mod:`~nvslib.synthesis.frame`) keeps its frame: pixels
outside the picture area are never warped, never used to fill holes, and the
new view shows the source's own frame there.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from functools import lru_cache

import cv2
import numpy as np

from ..errors import ConfigError
from . import depth as depth_sources
from . import raster
from .base import SYNTHESIZERS, Synthesizer, View, check_depth, check_image, dataset_frame_mask
from .camera import DEFAULT_FOVY_DEG, Viewpoint, intrinsics, relative_pose
from .frame import detect_frame, mask_hash

INPAINT = {"telea": cv2.INPAINT_TELEA, "ns": cv2.INPAINT_NS}
HOLE_FILLING = ("pushpull", *INPAINT, "none")


@lru_cache(maxsize=16)
def _pixel_rays(width: int, height: int, K_bytes: bytes) -> np.ndarray:
    """``K^-1 [u, v, 1]`` for every pixel centre, row-major, shape ``(3, H*W)``."""
    K = np.frombuffer(K_bytes).reshape(3, 3)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(height * width)])


def project(depth: np.ndarray, K: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Target pixel coordinates ``(x, y)`` and depth ``z`` of every source pixel, each ``(H, W)`` float64."""
    h, w = depth.shape
    rays = _pixel_rays(w, h, np.ascontiguousarray(K, dtype=np.float64).tobytes())
    points = pose[:3, :3] @ (rays * depth.ravel()) + pose[:3, 3:4]
    z = points[2].reshape(h, w)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (K[0, 0] * points[0] / points[2] + K[0, 2]).reshape(h, w)
        y = (K[1, 1] * points[1] / points[2] + K[1, 2]).reshape(h, w)
    return x, y, z


@lru_cache(maxsize=16)
def _rays32(width: int, height: int, K_bytes: bytes) -> np.ndarray:
    return _pixel_rays(width, height, K_bytes).astype(np.float32)


def _project32(depth: np.ndarray, K: np.ndarray, pose: np.ndarray, K_target: np.ndarray | None = None):
    """:func:`project` in float32 (what the mesh renderer needs: sub-pixel precision up to 10^4 pixels).

    ``K_target``: the new camera's intrinsics when they differ from the source's ``K``
    (a stereo pair's second camera); default ``K``.
    """
    h, w = depth.shape
    rays = _rays32(w, h, np.ascontiguousarray(K, dtype=np.float64).tobytes())
    R, t = pose[:3, :3].astype(np.float32), pose[:3, 3].astype(np.float32)
    d = depth.astype(np.float32).ravel()
    # Written out rather than ``R[i] @ rays``: the same float32 sums (tested equal), without a
    # multi-threaded BLAS call that stalls for a scheduler tick when the cores are busy.
    X, Y, Z = ((R[i] @ rays) * d + float(t[i]) for i in range(3))
    Kt = K if K_target is None else K_target
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = 1 / Z
        x = (float(Kt[0, 0]) * X * inv_z + float(Kt[0, 2])).reshape(h, w)  # Python floats keep float32
        y = (float(Kt[1, 1]) * Y * inv_z + float(Kt[1, 2])).reshape(h, w)
    return x, y, Z.reshape(h, w), inv_z.reshape(h, w)


# ------------------------------------------------------------------ the mesh renderer


_SHARED_EDGES: dict[tuple[int, float, int], tuple[weakref.ref, np.ndarray]] = {}


def depth_edges_of(depth: np.ndarray, discontinuity: float, ramp: int = raster.RAMP) -> np.ndarray:
    """:func:`~nvslib.synthesis.raster.depth_edges` of ``depth``, remembered for a read-only depth map
    (a prior, shared by every image of a dataset: :func:`nvslib.synthesis.depth.estimate`) while it lives."""
    if depth.flags.writeable:
        return raster.depth_edges(depth, discontinuity, ramp=ramp)
    key = (id(depth), float(discontinuity), int(ramp))
    known = _SHARED_EDGES.get(key)
    if known is not None and known[0]() is depth:
        return known[1]
    edges = raster.depth_edges(depth, discontinuity, ramp=ramp)
    edges.setflags(write=False)
    _SHARED_EDGES[key] = (weakref.ref(depth, lambda _, key=key: _SHARED_EDGES.pop(key, None)), edges)
    return edges


def forward_warp(image: np.ndarray, depth: np.ndarray, K: np.ndarray, pose: np.ndarray,
                 valid: np.ndarray | None = None, discontinuity: float = 0.2,
                 max_stretch: float = 2.0, K_target: np.ndarray | None = None,
                 ramp: int = raster.RAMP) -> tuple[np.ndarray, np.ndarray]:
    """Render ``image`` with per-pixel ``depth`` as a mesh from the camera ``pose``; returns ``(image, mask)``.

    ``valid`` (``(H, W)`` bool) marks the source pixels that are scene (the
    camera's picture area); ``mask`` marks the target pixels where the mesh shows
    a surface that faces the camera. ``K_target`` is the new camera's intrinsics
    when they are not the source's (default ``K``); ``ramp``: the widest depth
    step, in pixels, that still counts as an edge (:func:`~nvslib.synthesis.raster.depth_edges`;
    1: the warp synthesizer's version 2). The loops are in :mod:`~nvslib.synthesis.raster`.
    """
    x, y, z, inv_z = _project32(depth, K, pose, K_target)
    # A vertex is drawn when it lies in front of the camera by more than a millionth of the median
    # depth. The median costs as much as the rasterising; it is needed only when some vertex comes
    # within a millionth of the largest depth (the same test otherwise: no vertex is that near).
    near = 1e-6 * float(depth.max())
    if z.min() <= near:
        near = 1e-6 * float(np.median(depth))
    ok = z > near
    ok &= np.abs(x) < 1e6
    ok &= np.abs(y) < 1e6
    if valid is not None:
        ok &= valid
    box = raster.quad_boxes(x, y, ok, depth_edges_of(depth, discontinuity, ramp), max_stretch)
    map_u, map_v, mask = raster.rasterise(x, y, inv_z, box)
    # Colours sampled bilinearly at the source positions. Where nothing is seen (-1) the maps point at
    # pixel (0, 0) instead, which OpenCV samples twice as fast as its border, and the holes are set to
    # black after (the same image as sampling the black border at -1).
    np.maximum(map_u, 0, out=map_u)
    np.maximum(map_v, 0, out=map_v)
    warped = cv2.remap(image, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    return cv2.bitwise_and(warped, warped, mask=mask.view(np.uint8)), mask


# ------------------------------------------------------------------ nvslib 0.1's renderer


def splat_warp(image: np.ndarray, depth: np.ndarray, K: np.ndarray, pose: np.ndarray,
               valid: np.ndarray | None = None, depth_tolerance: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """2x2 z-buffered depth splat, then backward colour lookup (nvslib 0.1; stair-steps where magnified)."""
    h, w = depth.shape
    rays = _pixel_rays(w, h, np.ascontiguousarray(K, dtype=np.float64).tobytes())
    R, t = pose[:3, :3], pose[:3, 3]
    ut, vt, z = (a.ravel() for a in project(depth, K, pose))
    ahead = (z > 1e-9) & (valid.ravel() if valid is not None else True)
    ut, vt = np.where(ahead, ut, -1e9), np.where(ahead, vt, -1e9)
    zbuffer = np.full(h * w, np.inf)
    u0, v0 = np.floor(ut).astype(np.int64), np.floor(vt).astype(np.int64)
    for du in (0, 1):
        for dv in (0, 1):
            uu, vv = u0 + du, v0 + dv
            inside = ahead & (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
            np.minimum.at(zbuffer, vv[inside] * w + uu[inside], z[inside])
    target_depth = zbuffer.reshape(h, w)
    has_depth = np.isfinite(target_depth)
    zt = np.where(has_depth, target_depth, 1.0).ravel()
    source_points = R.T @ (rays * zt - t[:, None])
    zs = source_points[2]
    front = zs > 1e-9
    us = np.where(front, K[0, 0] * source_points[0] / np.where(front, zs, 1) + K[0, 2], -1.0)
    vs = np.where(front, K[1, 1] * source_points[1] / np.where(front, zs, 1) + K[1, 2], -1.0)
    map_u, map_v = us.reshape(h, w).astype(np.float32), vs.reshape(h, w).astype(np.float32)
    colours = cv2.remap(image, map_u, map_v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    kernel = np.ones((3, 3), np.uint8)
    depth32 = depth.astype(np.float32)
    near = cv2.remap(cv2.erode(depth32, kernel), map_u, map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    far = cv2.remap(cv2.dilate(depth32, kernel), map_u, map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    inside = (map_u >= -0.5) & (map_u <= w - 0.5) & (map_v >= -0.5) & (map_v <= h - 0.5)
    zs_img = zs.reshape(h, w)
    consistent = (zs_img >= near * (1 - depth_tolerance)) & (zs_img <= far * (1 + depth_tolerance))
    mask = has_depth & front.reshape(h, w) & inside & consistent
    if valid is not None:  # the colour must come from the picture area
        ok = cv2.remap(valid.astype(np.uint8), map_u, map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT) > 0
        mask &= ok
    colours[~mask] = 0
    return colours, mask


RENDERERS: dict[str, Callable[..., tuple[np.ndarray, np.ndarray]]] = {"mesh": forward_warp, "splat": splat_warp}


# ------------------------------------------------------------------ hole filling


def premultiplied(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``(H, W, 4)`` float32: the colours where ``mask`` (0 elsewhere) and the mask itself as weight.

    Equal to ``dstack([image * mask, mask])`` in float32, built in uint8 by OpenCV (3x faster).
    """
    weight = np.ascontiguousarray(mask, dtype=np.uint8)
    rgba = cv2.merge([*cv2.split(np.ascontiguousarray(image)), weight])
    return cv2.bitwise_and(rgba, rgba, mask=weight).astype(np.float32)


def push_pull_fill(image: np.ndarray, mask: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """Fill pixels outside ``mask`` by pull-push interpolation (Gortler et al., The Lumigraph, 1996).

    Colours are averaged down an image pyramid with their validity as weight
    ("pull"), then every hole takes the colour of the next coarser level ("push").
    Linear in the number of pixels; holes become smooth blends of their borders.
    Only pixels inside ``region`` (default: all) are filled; the rest are left as they are.
    """
    levels = [premultiplied(image, mask)]
    while min(levels[-1].shape[:2]) > 1:
        lh, lw = levels[-1].shape[:2]
        levels.append(cv2.resize(levels[-1], (max(1, (lw + 1) // 2), max(1, (lh + 1) // 2)), interpolation=cv2.INTER_AREA))
    filled = levels[-1][..., :3] / np.maximum(levels[-1][..., 3:], 1e-6)
    for level in reversed(levels[1:-1]):
        lh, lw = level.shape[:2]
        coarse = cv2.resize(filled, (lw, lh), interpolation=cv2.INTER_LINEAR).reshape(lh, lw, 3)
        filled = raster.pull_push_blend(level, coarse)
    holes = ~mask if region is None else (~mask & region)
    h, w = mask.shape  # full resolution: weights are 0 or 1, so the push is a paste into the holes
    coarse = cv2.resize(filled, (w, h), interpolation=cv2.INTER_LINEAR).reshape(h, w, 3)
    out = image.copy()
    cv2.copyTo(cv2.convertScaleAbs(coarse), holes.astype(np.uint8), out)  # rounds and saturates to 0-255
    return out


# ------------------------------------------------------------------ the synthesizer

FRAME_CHOICES = ("scene", "none", "detect")


@SYNTHESIZERS.register
class Warp(Synthesizer):
    """Depth-based novel views: a mesh of the source depth rendered from the new camera, holes filled.

    Options
    -------
    depth
        Depth source when ``synthesize`` gets no ``depth=``: ``scene`` (default:
        the dataset's scene prior, see :func:`for_dataset`; ``ground`` for a lone
        image), ``plane``, ``ground`` (``prior``), ``box``, ``zoedepth`` or
        ``depth-anything`` (see :mod:`nvslib.synthesis.depth`).
    depth_options
        Keyword options of the depth source, e.g. ``{"camera_height": 1.2}``.
    frame
        ``scene`` (default: the dataset's frame, if its registry entry declares
        one; none for a lone image), ``none``, or ``detect`` (detect it in each image).
    renderer
        ``mesh`` (default) or ``splat`` (nvslib 0.1, for comparison).
    fovy_deg
        Vertical field of view; default GenWarp's example notebook's (a 19 mm lens, 35 mm-equivalent, on
        its 24 mm sensor height: about 64.6 degrees; see :data:`~nvslib.synthesis.DEFAULT_FOVY_DEG`).
    inpaint
        ``pushpull`` (default), ``telea``, ``ns`` or ``none`` (holes stay black).
    discontinuity, max_stretch
        Mesh renderer: a quad whose inverse-depth jump exceeds ``discontinuity``
        (relative) and is much larger than its neighbours' (:func:`~nvslib.synthesis.raster.depth_edges`),
        and that spans more than ``max_stretch`` target pixels, is dropped (a
        depth edge, not a surface).
    depth_tolerance
        Splat renderer: relative depth disagreement treated as occlusion.
    """

    name = "warp"
    summary = "depth mesh rendered from the new camera, pull-push hole filling"
    version = 3  # 2: mesh renderer, scene priors, frames; 3: depth steps spread over two pixels are edges
    defaults = {"depth": "scene", "depth_options": {}, "frame": "scene", "renderer": "mesh",
                "fovy_deg": DEFAULT_FOVY_DEG, "inpaint": "pushpull", "inpaint_radius": 3,
                "discontinuity": 0.2, "max_stretch": 2.0, "depth_tolerance": 0.05}
    choices = {"inpaint": HOLE_FILLING, "renderer": tuple(RENDERERS)}

    def __init__(self, **options):
        super().__init__(**options)
        c = self.config
        if c["depth"] != "scene":
            depth_sources.check_source(c["depth"])
        if not (c["frame"] in FRAME_CHOICES or str(c["frame"]).startswith("mask:")):
            raise ConfigError(f"frame must be one of {', '.join(FRAME_CHOICES)}, got {c['frame']!r}")
        if not isinstance(c["depth_options"], dict):
            raise ConfigError(f"depth_options must be a dict of depth-source options, got {c['depth_options']!r}")
        intrinsics(2, 2, c["fovy_deg"])  # validates the field of view
        self._frame_mask: np.ndarray | None = None

    def for_dataset(self, dataset) -> Warp:
        """This synthesizer with ``depth="scene"`` and ``frame="scene"`` resolved for ``dataset``.

        The depth prior and its parameters come from ``dataset.scene`` (the
        registry entry of each paper dataset states them); the frame mask is
        detected once over the dataset's images when the scene declares a frame.
        The resolved values enter the configuration (and so every cache key).
        """
        scene = getattr(dataset, "scene", None)
        options = {}
        if self.config["depth"] == "scene" and scene is not None:
            options["depth"] = scene.depth
            options["depth_options"] = {**scene.depth_options, **self.config["depth_options"]}
        mask = None
        if self.config["frame"] == "scene":
            mask = dataset_frame_mask(dataset)
            options["frame"] = "none" if mask is None else f"mask:{mask_hash(mask)}"
        return self.with_frame(mask, **options)

    def provenance(self) -> str:
        c = self.config
        depth = "each dataset's scene prior" if c["depth"] == "scene" else str(c["depth"])
        frame = {"scene": "kept where the dataset's camera has one", "none": "none", "detect": "detected per image"}.get(
            c["frame"], "given")
        return f"{self.name} ({c['renderer']} renderer; depth: {depth}; frame: {frame})"

    def _frame(self, image: np.ndarray) -> np.ndarray | None:
        frame = self.config["frame"]
        if frame == "detect":
            mask = detect_frame([image])
            return None if mask.all() else mask
        if str(frame).startswith("mask:"):
            if self._frame_mask is None or self._frame_mask.shape != image.shape[:2]:
                raise ConfigError(f"this synthesizer is bound to a frame mask of another camera ({frame}); "
                                  "bind it to the dataset (synthesizer.bind(dataset)) or use frame='detect'")
            return self._frame_mask
        return None

    def depth_of(self, image: np.ndarray) -> np.ndarray:
        """The depth map this synthesizer uses for ``image`` (its configured source)."""
        h, w = image.shape[:2]
        K = intrinsics(w, h, self.config["fovy_deg"])
        source = "ground" if self.config["depth"] == "scene" else self.config["depth"]
        depth = depth_sources.estimate(source, image, K, **self.config["depth_options"])
        if depth_sources.DEPTH_SOURCES[source].from_geometry:
            return depth  # a prior: computed and checked once per image size (depth_sources.estimate)
        return check_depth(depth, (h, w))

    def synthesize(self, image: np.ndarray, viewpoint: Viewpoint, depth: np.ndarray | None = None,
                   seed: int | None = None) -> View:
        image = check_image(image)
        h, w = image.shape[:2]
        K = intrinsics(w, h, self.config["fovy_deg"])
        depth = self.depth_of(image) if depth is None else check_depth(depth, (h, w))
        frame = self._frame(image)
        if viewpoint.is_zero:
            return View(image.copy(), np.ones((h, w), bool) if frame is None else frame.copy(), depth, viewpoint)
        scene_depth = depth[frame] if frame is not None else depth
        pose = relative_pose(viewpoint, float(scene_depth.mean()))
        c = self.config
        if c["renderer"] == "mesh":
            warped, mask = forward_warp(image, depth, K, pose, frame, c["discontinuity"], c["max_stretch"])
        else:
            warped, mask = splat_warp(image, depth, K, pose, frame, c["depth_tolerance"])
        if frame is not None:
            mask &= frame
        warped = self._fill(image, warped, mask, frame)
        if frame is not None:  # the camera's frame moves with the camera: the same pixels in every view
            warped[~frame] = image[~frame]
        return View(warped, mask, depth, viewpoint)

    def _fill(self, image: np.ndarray, warped: np.ndarray, mask: np.ndarray, region: np.ndarray | None) -> np.ndarray:
        method = self.config["inpaint"]
        holes = ~mask if region is None else (~mask & region)
        if method == "none" or not holes.any():
            return warped
        if not mask.any():
            warped = warped.copy()
            warped[holes] = image.reshape(-1, 3).mean(axis=0).astype(np.uint8)
            return warped
        if method == "pushpull":
            return push_pull_fill(warped, mask, region)
        filled = cv2.inpaint(warped, holes.astype(np.uint8), self.config["inpaint_radius"], INPAINT[method])
        return np.where(holes[..., None], filled, warped)
