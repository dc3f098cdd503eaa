"""The test suite's reference for the mesh renderer: nvslib 0.2's vectorised numpy implementation.

The library renders with the compiled loops of :mod:`nvslib.synthesis.raster`;
this file keeps the renderer they replaced, written with whole-array numpy
operations (candidate pixels of every quad generated as arrays, a z-buffer by
``np.minimum.at``), unchanged except for its names. ``test_rendering.py`` checks
that both give the same views, bit for bit.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from nvslib.synthesis.warp import _project32

MAX_QUAD_PIXELS = 4096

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


def depth_edges(depth: np.ndarray, discontinuity: float = 0.2, contrast: float = 3.0, ramp: int = 2) -> np.ndarray:
    """``(H-1, W-1)`` bool: the 2x2 pixel quads that straddle a depth discontinuity.

    Along each image axis, a quad's signed inverse-depth jump ``j`` (the larger
    of its two edges in that direction) is compared with the jumps ``j_before``
    and ``j_after`` of its two neighbours along that axis. It is an edge when

    * ``|j|`` exceeds ``discontinuity`` times the quad's largest inverse depth,
    * ``j`` does not lie between ``j_before`` and ``j_after``, and
    * ``|j|`` exceeds ``contrast`` times the smaller of ``|j_before|``, ``|j_after|``.

    For spans ``s`` = 2 .. ``ramp`` the same tests on each pixel line, for the change
    over ``s`` pixels against those before and after it ("between" with a slack of
    10^-5 of the inverse depth); the quads on either side of each of its pixel steps that
    carries at least ``1/(2s)`` of the change are edges. Whole-array numpy; ``ramp`` = 1 is the earlier one-pixel rule.
    """
    disparity = (1.0 / depth).astype(np.float32)
    q00, q01, q10, q11 = disparity[:-1, :-1], disparity[:-1, 1:], disparity[1:, :-1], disparity[1:, 1:]
    scale = np.float32(discontinuity) * np.maximum(np.maximum(q00, q01), np.maximum(q10, q11))
    edges = np.zeros(q00.shape, bool)
    for first, second, axis in (((q01 - q00), (q11 - q10), 1), ((q10 - q00), (q11 - q01), 0)):
        jump = np.where(np.abs(first) >= np.abs(second), first, second)
        padded = np.pad(jump, [(1, 1) if a == axis else (0, 0) for a in range(2)], mode="edge")
        before = padded[:-2] if axis == 0 else padded[:, :-2]
        after = padded[2:] if axis == 0 else padded[:, 2:]
        between = (jump >= np.minimum(before, after)) & (jump <= np.maximum(before, after))
        magnitude = np.abs(jump)
        edges |= (magnitude > scale) & ~between & (magnitude > np.float32(contrast) * np.minimum(np.abs(before), np.abs(after)))
    for q, flip in ((disparity, False), (disparity.T, True)):
        marked = np.zeros((q.shape[0] - 1, q.shape[1] - 1), bool)
        for s in range(2, ramp + 1):
            n = q.shape[1] - s
            if n <= 0:
                break
            change = q[:, s:] - q[:, :-s]
            start = np.arange(n)
            before = change[:, np.where(start >= s, start - s, start)]
            after = change[:, np.where(start + s < n, start + s, start)]
            largest = np.maximum(q[:, s:], q[:, :-s])
            slack = np.float32(1e-5) * largest
            between = (change >= np.minimum(before, after) - slack) & (change <= np.maximum(before, after) + slack)
            magnitude = np.abs(change)
            step = (magnitude > np.float32(discontinuity) * largest) & ~between & \
                (magnitude > np.float32(contrast) * np.minimum(np.abs(before), np.abs(after)))
            single = np.abs(q[:, 1:] - q[:, :-1])  # (lines, W-1): each pixel step
            for k in range(s):  # the k-th pixel step of each span carries enough of it
                line = step & (single[:, k:k + n] * np.float32(2 * s) >= magnitude)
                marked[:, k:k + n] |= line[:-1] | line[1:]
        edges |= marked.T if flip else marked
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


