"""Geometric novel views: the source depth map rendered as a triangle mesh, then hole filling.

Renderers (``Warp(renderer=...)``), vectorised numpy/OpenCV, no per-pixel loop:

``mesh`` (default)
    Every source pixel centre is a vertex at its depth; every 2x2 block of
    pixels is a quad of two triangles. The vertices are moved into the new
    camera (:func:`~nvslib.synthesis.camera.relative_pose`) and projected; each
    triangle is rasterised: every target pixel centre inside it gets the
    perspective-correct (screen-linear ``1/z``) depth and source position of that
    point of the triangle, and a z-buffer keeps the nearest. Colours are then
    sampled bilinearly from the source at those positions (``cv2.remap``), so a
    magnified surface is interpolated smoothly, without cracks or stair steps.
    A quad that straddles a depth discontinuity (:func:`depth_edges`) and that
    the new view stretches over more than ``max_stretch`` pixels is dropped, so
    disoccluded background becomes a hole instead of a rubber sheet; quads with
    a corner behind the camera or outside the camera's frame are dropped too.
    A triangle seen from behind (a wall the camera has passed) still hides what
    lies beyond it, but its colour is unknown: its pixels are holes.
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

from functools import lru_cache
from typing import Callable

import cv2
import numpy as np

from ..errors import ConfigError
from . import depth as depth_sources
from .base import SYNTHESIZERS, Synthesizer, View, check_depth, check_image
from .camera import DEFAULT_FOVY_DEG, Viewpoint, intrinsics, relative_pose
from .frame import detect_frame, mask_hash

INPAINT = {"telea": cv2.INPAINT_TELEA, "ns": cv2.INPAINT_NS}
HOLE_FILLING = ("pushpull", *INPAINT, "none")
MAX_QUAD_PIXELS = 4096  # a quad covering more target pixels is degenerate (it grazes the camera plane)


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


def _project32(depth: np.ndarray, K: np.ndarray, pose: np.ndarray):
    """:func:`project` in float32 (what the mesh renderer needs: sub-pixel precision up to 10^4 pixels)."""
    h, w = depth.shape
    rays = _rays32(w, h, np.ascontiguousarray(K, dtype=np.float64).tobytes())
    R, t = pose[:3, :3].astype(np.float32), pose[:3, 3].astype(np.float32)
    d = depth.astype(np.float32).ravel()
    X, Y, Z = ((R[i] @ rays) * d + float(t[i]) for i in range(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        inv_z = 1 / Z
        x = (float(K[0, 0]) * X * inv_z + float(K[0, 2])).reshape(h, w)  # Python floats keep float32
        y = (float(K[1, 1]) * Y * inv_z + float(K[1, 2])).reshape(h, w)
    return x, y, Z.reshape(h, w), inv_z.reshape(h, w)


# ------------------------------------------------------------------ the mesh renderer

STRIP_ROWS = 48  # quads are processed in strips of rows, so the temporaries stay in the CPU cache


def _triangle_hits(px: np.ndarray, py: np.ndarray, q: dict[str, np.ndarray]):
    """Which triangle of its quad each candidate pixel centre falls in, whether that triangle faces
    the camera, its inverse depth, and its position inside the quad (``sx``, ``sy`` in [0, 1],
    perspective-correct).

    Triangle a = (top-left, top-right, bottom-left), triangle b = (bottom-right, bottom-left,
    top-right); ``inv_a``/``inv_b`` are their signed inverse areas in the new view (negative: seen
    from behind; 0: degenerate).
    """
    rx, ry = px - q["x00"], py - q["y00"]
    la1 = (rx * q["a2y"] - ry * q["a2x"]) * q["inv_a"]  # weight of the top-right corner
    la2 = (ry * q["a1x"] - rx * q["a1y"]) * q["inv_a"]  # weight of the bottom-left corner
    in_a = (la1 >= 0) & (la2 >= 0) & (la1 + la2 <= 1) & (q["inv_a"] != 0)
    rx, ry = px - q["x11"], py - q["y11"]
    lb1 = (rx * q["b2y"] - ry * q["b2x"]) * q["inv_b"]  # weight of the bottom-left corner
    lb2 = (ry * q["b1x"] - rx * q["b1y"]) * q["inv_b"]  # weight of the top-right corner
    in_b = (lb1 >= 0) & (lb2 >= 0) & (lb1 + lb2 <= 1) & (q["inv_b"] != 0)
    w00, w01, w10, w11 = q["w00"], q["w01"], q["w10"], q["w11"]
    # Screen-linear inverse depth; perspective-correct position: weights times 1/z, renormalised.
    t1 = np.where(in_a, la1, lb2) * w01  # top-right corner: source offset (1, 0)
    t2 = np.where(in_a, la2, lb1) * w10  # bottom-left corner: source offset (0, 1)
    t0 = np.where(in_a, (1 - la1 - la2) * w00, (1 - lb1 - lb2) * w11)  # top-left (0, 0) or bottom-right (1, 1)
    inverse_depth = t0 + t1 + t2
    corner = np.where(in_a, 0, t0)
    front = np.where(in_a, q["inv_a"] > 0, q["inv_b"] > 0)
    return in_a | in_b, front, inverse_depth, (t1 + corner) / inverse_depth, (t2 + corner) / inverse_depth


def depth_edges(depth: np.ndarray, discontinuity: float = 0.2, contrast: float = 3.0) -> np.ndarray:
    """``(H-1, W-1)`` bool: the 2x2 pixel quads that straddle a depth discontinuity.

    Along each image axis, a quad's signed inverse-depth jump ``j`` (the larger
    of its two edges in that direction) is compared with the jumps ``j_before``
    and ``j_after`` of its two neighbours along that axis. It is an edge when

    * ``|j|`` exceeds ``discontinuity`` times the quad's largest inverse depth,
    * ``j`` does not lie between ``j_before`` and ``j_after``, and
    * ``|j|`` exceeds ``contrast`` times the smaller of ``|j_before|``, ``|j_after|``.

    A plane, however grazing, has inverse depth affine in the image: its jumps
    equal its neighbours', so it is never an edge. A crease (floor meeting wall,
    ground meeting backdrop) has a jump between its neighbours' and is not either.
    A step between two surfaces, or a thin object in front of a background
    (neighbours' jumps of opposite sign), is.
    """
    disparity = (1.0 / depth).astype(np.float32)
    q00, q01, q10, q11 = disparity[:-1, :-1], disparity[:-1, 1:], disparity[1:, :-1], disparity[1:, 1:]
    scale = discontinuity * np.maximum(np.maximum(q00, q01), np.maximum(q10, q11))
    edges = np.zeros(q00.shape, bool)
    for first, second, axis in (((q01 - q00), (q11 - q10), 1), ((q10 - q00), (q11 - q01), 0)):
        jump = np.where(np.abs(first) >= np.abs(second), first, second)
        padded = np.pad(jump, [(1, 1) if a == axis else (0, 0) for a in range(2)], mode="edge")
        before = padded[:-2] if axis == 0 else padded[:, :-2]
        after = padded[2:] if axis == 0 else padded[:, 2:]
        between = (jump >= np.minimum(before, after)) & (jump <= np.maximum(before, after))
        magnitude = np.abs(jump)
        edges |= (magnitude > scale) & ~between & (magnitude > contrast * np.minimum(np.abs(before), np.abs(after)))
    return edges


@lru_cache(maxsize=8)
def _quad_grid(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column of every quad's top-left pixel in a strip (float32, read-only)."""
    qi, qj = np.mgrid[0:rows, 0:cols].astype(np.float32)
    qi.flags.writeable = qj.flags.writeable = False
    return qi, qj


def _strip_candidates(x, y, inv_z, edges, ok, rows: slice, w: int, h: int, max_stretch: float):
    """Target pixels hit by the quads whose top rows are ``rows``:
    (pixel, faces the camera, inverse depth, source u, source v)."""
    r0, r1 = rows.start, rows.stop
    corners = {}
    for name, a in (("x", x), ("y", y), ("w", inv_z), ("ok", ok)):
        block = a[r0:r1 + 1]
        corners[name] = (block[:-1, :-1], block[:-1, 1:], block[1:, :-1], block[1:, 1:])
    (x00, x01, x10, x11), (y00, y01, y10, y11) = corners["x"], corners["y"]
    q = {"x00": x00, "y00": y00, "x11": x11, "y11": y11}
    q["w00"], q["w01"], q["w10"], q["w11"] = corners["w"]
    q["a1x"], q["a1y"], q["a2x"], q["a2y"] = x01 - x00, y01 - y00, x10 - x00, y10 - y00
    q["b1x"], q["b1y"], q["b2x"], q["b2y"] = x10 - x11, y10 - y11, x01 - x11, y01 - y11
    with np.errstate(divide="ignore", invalid="ignore"):
        area_a = q["a1x"] * q["a2y"] - q["a2x"] * q["a1y"]
        area_b = q["b1x"] * q["b2y"] - q["b2x"] * q["b1y"]
        q["inv_a"] = np.where(np.abs(area_a) > 1e-12, 1 / area_a, 0).astype(np.float32)
        q["inv_b"] = np.where(np.abs(area_b) > 1e-12, 1 / area_b, 0).astype(np.float32)
    xmin = np.minimum(np.minimum(x00, x01), np.minimum(x10, x11))
    xmax = np.maximum(np.maximum(x00, x01), np.maximum(x10, x11))
    ymin = np.minimum(np.minimum(y00, y01), np.minimum(y10, y11))
    ymax = np.maximum(np.maximum(y00, y01), np.maximum(y10, y11))
    good = np.logical_and(np.logical_and(corners["ok"][0], corners["ok"][1]),
                          np.logical_and(corners["ok"][2], corners["ok"][3]))
    good &= ~edges[r0:r1] | (np.maximum(xmax - xmin, ymax - ymin) <= max_stretch)
    x_lo = np.ceil(np.clip(xmin, -1, w)).astype(np.int32)
    np.maximum(x_lo, 0, out=x_lo)
    x_hi = np.floor(np.clip(xmax, -1, w)).astype(np.int32)
    np.minimum(x_hi, w - 1, out=x_hi)
    y_lo = np.ceil(np.clip(ymin, -1, h)).astype(np.int32)
    np.maximum(y_lo, 0, out=y_lo)
    y_hi = np.floor(np.clip(ymax, -1, h)).astype(np.int32)
    np.minimum(y_hi, h - 1, out=y_hi)
    nx, ny = x_hi - x_lo + 1, y_hi - y_lo + 1
    count = np.where(good & (nx > 0) & (ny > 0), nx * ny, 0)
    count[count > MAX_QUAD_PIXELS] = 0
    qi, qj = _quad_grid(r1 - r0, w - 1)  # the quad's top-left source pixel (row, column), strip-relative

    # The first candidate of every bounding box densely (most quads hold one or two),
    # the others through an explicit list.
    with np.errstate(divide="ignore", invalid="ignore"):
        hit, front, inverse_depth, sx, sy = _triangle_hits(x_lo.astype(np.float32), y_lo.astype(np.float32), q)
    hit &= count > 0
    out = [(y_lo[hit] * w + x_lo[hit], front[hit], inverse_depth[hit], qj[hit] + sx[hit], (qi[hit] + r0) + sy[hit])]
    extra = np.flatnonzero(count > 1)
    if extra.size:
        n_extra = count.ravel()[extra] - 1
        quad = np.repeat(extra, n_extra)
        offset = np.arange(quad.size) - np.repeat(np.cumsum(n_extra) - n_extra, n_extra) + 1
        width = nx.ravel()[quad]
        px, py = x_lo.ravel()[quad] + offset % width, y_lo.ravel()[quad] + offset // width
        sub = {k: v.ravel()[quad] for k, v in q.items()}
        with np.errstate(divide="ignore", invalid="ignore"):
            hit, front, inverse_depth, sx, sy = _triangle_hits(px.astype(np.float32), py.astype(np.float32), sub)
        quad = quad[hit]
        out.append((py[hit] * w + px[hit], front[hit], inverse_depth[hit], qj.ravel()[quad] + sx[hit],
                    (qi.ravel()[quad] + r0) + sy[hit]))
    return out


def forward_warp(image: np.ndarray, depth: np.ndarray, K: np.ndarray, pose: np.ndarray,
                 valid: np.ndarray | None = None, discontinuity: float = 0.2,
                 max_stretch: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Render ``image`` with per-pixel ``depth`` as a mesh from the camera ``pose``; returns ``(image, mask)``.

    ``valid`` (``(H, W)`` bool) marks the source pixels that are scene (the
    camera's picture area); ``mask`` marks the target pixels covered by the mesh.
    """
    h, w = depth.shape
    x, y, z, inv_z = _project32(depth, K, pose)
    ok = z > 1e-6 * float(np.median(depth))
    ok &= np.abs(x) < 1e6
    ok &= np.abs(y) < 1e6
    if valid is not None:
        ok &= valid
    for a in (x, y, inv_z):
        a[~ok] = 0
    edges = depth_edges(depth, discontinuity)
    parts = []
    for r0 in range(0, h - 1, STRIP_ROWS):
        parts += _strip_candidates(x, y, inv_z, edges, ok, slice(r0, min(r0 + STRIP_ROWS, h - 1)), w, h, max_stretch)
    pixel, front, inverse_depth, su, sv = (np.concatenate(a) for a in zip(*parts))

    # z-buffer: one int64 key per candidate, depth bits (a positive float32 orders as its int32
    # bits) then the candidate number, so the nearest wins and ties break the same way every run.
    keys = (1.0 / inverse_depth).view(np.int32).astype(np.int64) << 32
    keys |= np.arange(pixel.size, dtype=np.int64)
    empty = np.iinfo(np.int64).max
    zbuffer = np.full(h * w, empty, dtype=np.int64)
    np.minimum.at(zbuffer, pixel, keys)
    covered = np.flatnonzero(zbuffer != empty)
    winner = zbuffer[covered] & 0xFFFFFFFF
    map_u = np.full(h * w, -1, np.float32)
    map_v = np.full(h * w, -1, np.float32)
    map_u[covered] = su[winner]
    map_v[covered] = sv[winner]
    colours = cv2.remap(image, map_u.reshape(h, w), map_v.reshape(h, w), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_CONSTANT)
    mask = np.zeros(h * w, bool)
    mask[covered] = front[winner]  # a surface seen from behind hides what is beyond it, but its colour is unknown
    colours[~mask.reshape(h, w)] = 0
    return colours, mask.reshape(h, w)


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


def push_pull_fill(image: np.ndarray, mask: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """Fill pixels outside ``mask`` by pull-push interpolation (Gortler et al., The Lumigraph, 1996).

    Colours are averaged down an image pyramid with their validity as weight
    ("pull"), then every hole takes the colour of the next coarser level ("push").
    Linear in the number of pixels; holes become smooth blends of their borders.
    Only pixels inside ``region`` (default: all) are filled; the rest are left as they are.
    """
    weight = mask.astype(np.float32)
    levels = [np.dstack([image.astype(np.float32) * weight[..., None], weight])]  # premultiplied RGB + weight
    while min(levels[-1].shape[:2]) > 1:
        lh, lw = levels[-1].shape[:2]
        levels.append(cv2.resize(levels[-1], (max(1, (lw + 1) // 2), max(1, (lh + 1) // 2)), interpolation=cv2.INTER_AREA))
    filled = levels[-1][..., :3] / np.maximum(levels[-1][..., 3:], 1e-6)
    for level in reversed(levels[1:-1]):
        lh, lw = level.shape[:2]
        coarse = cv2.resize(filled, (lw, lh), interpolation=cv2.INTER_LINEAR).reshape(lh, lw, 3)
        alpha = np.minimum(level[..., 3:], 1.0)
        filled = level[..., :3] / np.maximum(level[..., 3:], 1e-6) * alpha + coarse * (1 - alpha)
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
        Vertical field of view; default from the paper's script (19 mm lens on a
        24 mm sensor, about 64.6 degrees).
    inpaint
        ``pushpull`` (default), ``telea``, ``ns`` or ``none`` (holes stay black).
    discontinuity, max_stretch
        Mesh renderer: a quad whose inverse-depth jump exceeds ``discontinuity``
        (relative) and is much larger than its neighbours' (:func:`depth_edges`),
        and that spans more than ``max_stretch`` target pixels, is dropped (a
        depth edge, not a surface).
    depth_tolerance
        Splat renderer: relative depth disagreement treated as occlusion.
    """

    name = "warp"
    summary = "depth mesh rendered from the new camera, pull-push hole filling"
    version = 2  # 2: mesh renderer, scene priors, frames
    defaults = {"depth": "scene", "depth_options": {}, "frame": "scene", "renderer": "mesh",
                "fovy_deg": DEFAULT_FOVY_DEG, "inpaint": "pushpull", "inpaint_radius": 3,
                "discontinuity": 0.2, "max_stretch": 2.0, "depth_tolerance": 0.05}

    def __init__(self, **options):
        super().__init__(**options)
        c = self.config
        if c["inpaint"] not in HOLE_FILLING:
            raise ConfigError(f"inpaint must be one of {', '.join(HOLE_FILLING)}, got {c['inpaint']!r}")
        if c["depth"] != "scene":
            depth_sources.check_source(c["depth"])
        if c["renderer"] not in RENDERERS:
            raise ConfigError(f"renderer must be one of {', '.join(RENDERERS)}, got {c['renderer']!r}")
        if not (c["frame"] in FRAME_CHOICES or str(c["frame"]).startswith("mask:")):
            raise ConfigError(f"frame must be one of {', '.join(FRAME_CHOICES)}, got {c['frame']!r}")
        if not isinstance(c["depth_options"], dict):
            raise ConfigError(f"depth_options must be a dict of depth-source options, got {c['depth_options']!r}")
        intrinsics(2, 2, c["fovy_deg"])  # validates the field of view
        self._frame_mask: np.ndarray | None = None

    def for_dataset(self, dataset) -> "Warp":
        """This synthesizer with ``depth="scene"`` and ``frame="scene"`` resolved for ``dataset``.

        The depth prior and its parameters come from ``dataset.scene`` (the
        registry entry of each paper dataset states them); the frame mask is
        detected once over the dataset's images when the scene declares a frame.
        The resolved values enter the configuration (and so every cache key).
        """
        from .frame import dataset_frame

        scene = getattr(dataset, "scene", None)
        options = dict(self.config)
        if options["depth"] == "scene" and scene is not None:
            options["depth"] = scene.depth
            options["depth_options"] = {**scene.depth_options, **options["depth_options"]}
        mask = None
        if options["frame"] == "scene":
            if scene is not None and scene.frame:
                mask = dataset_frame([*dataset.reference_paths, *dataset.query_paths])
                options["frame"] = f"mask:{mask_hash(mask)}" if not mask.all() else "none"
            else:
                options["frame"] = "none"
        bound = Warp(**options)
        bound._frame_mask = mask if (mask is not None and not mask.all()) else None
        return bound

    def _frame(self, image: np.ndarray) -> np.ndarray | None:
        frame = self.config["frame"]
        if frame == "detect":
            mask = detect_frame([image])
            return None if mask.all() else mask
        if str(frame).startswith("mask:"):
            if self._frame_mask is None or self._frame_mask.shape != image.shape[:2]:
                raise ConfigError(f"this synthesizer is bound to a frame mask of another camera ({frame}); "
                                  "use the dataset's own for_dataset() or frame='detect'")
            return self._frame_mask
        return None

    def depth_of(self, image: np.ndarray) -> np.ndarray:
        """The depth map this synthesizer uses for ``image`` (its configured source)."""
        h, w = image.shape[:2]
        K = intrinsics(w, h, self.config["fovy_deg"])
        source = "ground" if self.config["depth"] == "scene" else self.config["depth"]
        return check_depth(depth_sources.estimate(source, image, K, **self.config["depth_options"]), (h, w))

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
