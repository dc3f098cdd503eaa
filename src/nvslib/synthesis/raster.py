"""The mesh renderer's inner loops, compiled with numba: depth-edge detection, triangle rasterisation, and
the per-pixel steps of pull-push hole filling.

A source depth map is a mesh: every pixel centre is a vertex, every 2x2 block
of pixels a quad of two triangles, triangle a = (top-left, top-right,
bottom-left) and triangle b = (bottom-right, bottom-left, top-right). Once the
vertices are projected into the new camera (``x``, ``y``, inverse depth
``inv_z``, each ``(H, W)`` float32), :func:`rasterise` visits every quad,
tests the target pixel centres inside its bounding box against its two
triangles, and keeps, per target pixel, the nearest surface point: its
perspective-correct (screen-linear ``1/z``) depth and its position in the
source image. The arithmetic is float32, operation for operation as written
here (numba compiles it without fast-math), so results do not depend on the
machine or the thread count.

Among candidates at exactly the same depth the first one wins, in this order:
strips of :data:`STRIP_ROWS` quad rows from the top; in each strip, first the
first pixel of every quad's box (quads in row-major order), then the remaining
pixels of every box. It is the order of nvslib 0.2's vectorised numpy
renderer, which the test suite keeps as its reference: both give the same
views bit for bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

STRIP_ROWS = 48
MAX_QUAD_PIXELS = 4096  # a quad covering more target pixels is degenerate (it grazes the camera plane)


RAMP = 2  # a depth step spread over up to this many pixels is an edge too


def depth_edges(depth: np.ndarray, discontinuity: float = 0.2, contrast: float = 3.0, ramp: int = RAMP) -> np.ndarray:
    """``(H-1, W-1)`` bool: the 2x2 pixel quads that straddle a depth discontinuity.

    Along each image axis, a quad's signed inverse-depth jump ``j`` (the larger
    of its two edges in that direction) is compared with the jumps ``j_before``
    and ``j_after`` of its two neighbours along that axis (at the border: its
    own). It is an edge when

    * ``|j|`` exceeds ``discontinuity`` times the quad's largest inverse depth,
    * ``j`` does not lie between ``j_before`` and ``j_after``, and
    * ``|j|`` exceeds ``contrast`` times the smaller of ``|j_before|``, ``|j_after|``.

    A plane, however grazing, has inverse depth affine in the image: its jumps
    equal its neighbours', so it is never an edge. A crease (floor meeting wall,
    ground meeting backdrop) has a jump between its neighbours' and is not either.
    A step between two surfaces, or a thin object in front of a background
    (neighbours' jumps of opposite sign), is.

    A step that a resampled or antialiased depth map spreads over ``s`` = 2 to
    ``ramp`` pixels (a real stereo ground truth's object borders) has single-pixel
    jumps each like its neighbour's, so the same three tests are made on each
    pixel row (column) of the image for the change over ``s`` pixels against the
    changes over the ``s`` pixels before and after it; of the ``s`` pixel steps it
    spans, those that carry at least ``1/(2s)`` of it make the quads above and
    below them edges (so a sharp step marks only the quads that straddle it, as
    the one-pixel test does). Made per line, not per quad, so that a crease seen
    obliquely stays a crease; "between" allows 10^-5 of the inverse depth for
    rounding. ``ramp`` = 1 is the one-pixel rule of the warp synthesizer's version 2.
    """
    disparity = (1.0 / np.asarray(depth, np.float64)).astype(np.float32)
    relative, factor = np.float32(discontinuity), np.float32(contrast)
    edges = np.zeros((disparity.shape[0] - 1, disparity.shape[1] - 1), np.bool_)
    across = np.zeros((disparity.shape[1] - 1, disparity.shape[0] - 1), np.bool_)
    transposed = np.ascontiguousarray(disparity.T)
    _mark_quad_jumps(disparity, relative, factor, edges)
    _mark_quad_jumps(transposed, relative, factor, across)
    for span in range(2, ramp + 1):
        _mark_ramps(disparity, relative, factor, span, edges)
        _mark_ramps(transposed, relative, factor, span, across)
    edges |= across.T
    return edges


@njit(cache=True, nogil=True, error_model="numpy")
def _mark_quad_jumps(q: np.ndarray, relative: np.float32, factor: np.float32, edges: np.ndarray) -> None:
    """:func:`depth_edges`' quad test along the rows of the inverse depth ``q`` (quad ``(i, j)``: rows ``i, i+1``)."""
    rows, cols = q.shape
    jump = np.empty((rows - 1, cols - 1), np.float32)
    scale = np.empty((rows - 1, cols - 1), np.float32)
    for i in range(rows - 1):
        for j in range(cols - 1):
            a, b, c, d = q[i, j], q[i, j + 1], q[i + 1, j], q[i + 1, j + 1]
            top, bottom = b - a, d - c
            jump[i, j] = top if abs(top) >= abs(bottom) else bottom
            scale[i, j] = relative * max(max(a, b), max(c, d))
    for i in range(rows - 1):
        for j in range(cols - 1):
            here, before, after = jump[i, j], jump[i, max(j - 1, 0)], jump[i, min(j + 1, cols - 2)]
            between = min(before, after) <= here <= max(before, after)
            magnitude = abs(here)
            if magnitude > scale[i, j] and not between and magnitude > factor * min(abs(before), abs(after)):
                edges[i, j] = True


@njit(cache=True, nogil=True, error_model="numpy")
def _mark_ramps(q: np.ndarray, relative: np.float32, factor: np.float32, span: int, edges: np.ndarray) -> None:
    """:func:`depth_edges`' ramp test over ``span`` pixels along each row of ``q``."""
    rows, cols = q.shape
    n = cols - span  # changes start at columns 0 .. n-1
    if n <= 0:
        return
    change = np.empty((rows, n), np.float32)
    for r in range(rows):
        for j in range(n):
            change[r, j] = q[r, j + span] - q[r, j]
    rounding = np.float32(1e-5)
    for r in range(rows):
        for j in range(n):
            here = change[r, j]
            before = change[r, j - span] if j >= span else here
            after = change[r, j + span] if j + span < n else here
            largest = max(q[r, j], q[r, j + span])
            slack = rounding * largest
            between = min(before, after) - slack <= here <= max(before, after) + slack
            magnitude = abs(here)
            if magnitude > relative * largest and not between and magnitude > factor * min(abs(before), abs(after)):
                for k in range(j, j + span):  # the quads on either side of the line where the step is
                    if abs(q[r, k + 1] - q[r, k]) * (2 * span) >= magnitude:
                        if r > 0:
                            edges[r - 1, k] = True
                        if r < rows - 1:
                            edges[r, k] = True


@njit(cache=True, nogil=True, error_model="numpy")
def quad_boxes(x, y, ok, edges, max_stretch: float) -> np.ndarray:
    """``(4, H-1, W-1)`` int32: per quad, the first column and row of target pixel centres in its
    bounding box, the box width, and the number of pixel centres in the box (0: not rasterised).

    A quad is not rasterised when a corner is not ``ok``, when it straddles a depth edge and the
    new view stretches it over more than ``max_stretch`` pixels, or when its box is empty or holds
    more than :data:`MAX_QUAD_PIXELS` pixels.
    """
    h, w = x.shape
    width, height, minus_one, zero = np.float32(w), np.float32(h), np.float32(-1.0), np.float32(0.0)
    stretch = np.float32(max_stretch)
    box = np.empty((4, h - 1, w - 1), np.int32)
    for i in range(h - 1):
        for j in range(w - 1):  # branch-free, so the compiler can vectorise it
            x00, x01, x10, x11 = x[i, j], x[i, j + 1], x[i + 1, j], x[i + 1, j + 1]
            y00, y01, y10, y11 = y[i, j], y[i, j + 1], y[i + 1, j], y[i + 1, j + 1]
            x_min, x_max = min(min(x00, x01), min(x10, x11)), max(max(x00, x01), max(x10, x11))
            y_min, y_max = min(min(y00, y01), min(y10, y11)), max(max(y00, y01), max(y10, y11))
            good = ok[i, j] & ok[i, j + 1] & ok[i + 1, j] & ok[i + 1, j + 1]
            good &= ~edges[i, j] | (max(x_max - x_min, y_max - y_min) <= stretch)
            if not good:  # a corner that is not ok may be inf or NaN: keep the conversions defined
                x_min = x_max = y_min = y_max = zero
            x_lo = max(np.int32(np.ceil(min(max(x_min, minus_one), width))), 0)
            x_hi = min(np.int32(np.floor(min(max(x_max, minus_one), width))), w - 1)
            y_lo = max(np.int32(np.ceil(min(max(y_min, minus_one), height))), 0)
            y_hi = min(np.int32(np.floor(min(max(y_max, minus_one), height))), h - 1)
            nx, ny = x_hi - x_lo + 1, y_hi - y_lo + 1
            good &= (nx > 0) & (ny > 0) & (nx * ny <= MAX_QUAD_PIXELS)
            box[0, i, j], box[1, i, j], box[2, i, j] = x_lo, y_lo, nx
            box[3, i, j] = nx * ny if good else 0
    return box


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _surface_point(px, py, i, j, x, y, inv_z):
    """Where the quad ``(i, j)`` (its top-left vertex) is seen at pixel centre ``(px, py)``:
    ``(z, u, v, flags)`` with the point's depth and its source position ``(u, v)``, both
    perspective-correct; ``flags`` bit 0: the centre lies in triangle a or b; bit 1: that
    triangle faces the camera. Branch-free (both triangles are evaluated and one is selected),
    so a loop over many quads compiles to vector instructions; float32 throughout."""
    zero, one, tiny = np.float32(0.0), np.float32(1.0), np.float32(1e-12)
    x00, x01, x10, x11 = x[i, j], x[i, j + 1], x[i + 1, j], x[i + 1, j + 1]
    y00, y01, y10, y11 = y[i, j], y[i, j + 1], y[i + 1, j], y[i + 1, j + 1]
    w00, w01, w10, w11 = inv_z[i, j], inv_z[i, j + 1], inv_z[i + 1, j], inv_z[i + 1, j + 1]
    a1x, a1y, a2x, a2y = x01 - x00, y01 - y00, x10 - x00, y10 - y00
    b1x, b1y, b2x, b2y = x10 - x11, y10 - y11, x01 - x11, y01 - y11
    area_a = a1x * a2y - a2x * a1y
    area_b = b1x * b2y - b2x * b1y
    quotient_a, quotient_b = one / area_a, one / area_b  # computed before the selection: no branch
    inv_a = quotient_a if abs(area_a) > tiny else zero  # negative: seen from behind
    inv_b = quotient_b if abs(area_b) > tiny else zero
    rx, ry = px - x00, py - y00
    la1 = (rx * a2y - ry * a2x) * inv_a  # weight of the top-right corner
    la2 = (ry * a1x - rx * a1y) * inv_a  # weight of the bottom-left corner
    in_a = (la1 >= zero) & (la2 >= zero) & (la1 + la2 <= one) & (inv_a != zero)
    rx, ry = px - x11, py - y11
    lb1 = (rx * b2y - ry * b2x) * inv_b  # weight of the bottom-left corner
    lb2 = (ry * b1x - rx * b1y) * inv_b  # weight of the top-right corner
    in_b = (lb1 >= zero) & (lb2 >= zero) & (lb1 + lb2 <= one) & (inv_b != zero)
    # Offsets inside the quad times the inverse depth; the third corner of triangle b is the
    # bottom-right one, offset (1, 1).
    a_right, a_down, a_corner = la1 * w01, la2 * w10, (one - la1 - la2) * w00
    b_right, b_down, b_corner = lb2 * w01, lb1 * w10, (one - lb1 - lb2) * w11
    t_right = a_right if in_a else b_right
    t_down = a_down if in_a else b_down
    t_corner = a_corner if in_a else b_corner
    corner = zero if in_a else b_corner
    faces = (inv_a > zero) if in_a else (inv_b > zero)
    inverse_depth = t_corner + t_right + t_down
    return (one / inverse_depth, np.float32(j) + (t_right + corner) / inverse_depth,
            np.float32(i) + (t_down + corner) / inverse_depth, np.uint8(in_a | in_b) | (np.uint8(faces) << 1))


@njit(cache=True, nogil=True, error_model="numpy")
def rasterise(x, y, inv_z, box):
    """Rasterise the projected mesh; returns ``(map_u, map_v, front)``.

    ``map_u``, ``map_v`` (``(H, W)`` float32, -1 where nothing is seen) are the
    source position of the nearest surface point at every target pixel centre,
    for :func:`cv2.remap`; pixels whose nearest triangle is seen from behind (a
    wall the camera has passed: it hides what lies beyond, but its colour is
    unknown) get -1 too, and ``front`` (bool) is False there and where nothing is seen.

    The first pixel of every quad in a row of quads is evaluated in one vector
    loop, then kept or not in quad order; the remaining pixels of each strip follow.
    """
    h, w = x.shape
    map_u = np.full((h, w), -1.0, np.float32)
    map_v = np.full((h, w), -1.0, np.float32)
    depth = np.zeros((h, w), np.float32)
    covered = np.zeros((h, w), np.bool_)
    front = np.zeros((h, w), np.bool_)
    row_z, row_u, row_v = np.empty(w - 1, np.float32), np.empty(w - 1, np.float32), np.empty(w - 1, np.float32)
    row_flags = np.empty(w - 1, np.uint8)
    for r0 in range(0, h - 1, STRIP_ROWS):
        r1 = min(r0 + STRIP_ROWS, h - 1)
        for i in range(r0, r1):  # the first pixel of every quad's box
            for j in range(w - 1):
                row_z[j], row_u[j], row_v[j], row_flags[j] = _surface_point(
                    np.float32(box[0, i, j]), np.float32(box[1, i, j]), i, j, x, y, inv_z)
            for j in range(w - 1):  # kept in quad order (written out: a helper call here halves the speed)
                if box[3, i, j] == 0 or not row_flags[j] & 1:
                    continue
                px, py, z = box[0, i, j], box[1, i, j], row_z[j]
                if not covered[py, px] or z < depth[py, px]:
                    covered[py, px], depth[py, px], front[py, px] = True, z, row_flags[j] & 2 != 0
                    map_u[py, px], map_v[py, px] = row_u[j], row_v[j]
        for i in range(r0, r1):  # the remaining pixels of every box
            for j in range(w - 1):
                count = box[3, i, j]
                if count < 2:
                    continue
                x_lo, y_lo, nx = box[0, i, j], box[1, i, j], box[2, i, j]
                for py in range(y_lo, y_lo + count // nx):
                    for px in range(x_lo + 1 if py == y_lo else x_lo, x_lo + nx):
                        z, u, v, flags = _surface_point(np.float32(px), np.float32(py), i, j, x, y, inv_z)
                        if flags & 1 and (not covered[py, px] or z < depth[py, px]):
                            covered[py, px], depth[py, px], front[py, px] = True, z, flags & 2 != 0
                            map_u[py, px], map_v[py, px] = u, v
    for py in range(h):
        for px in range(w):
            if covered[py, px] and not front[py, px]:
                map_u[py, px] = map_v[py, px] = -1.0
    return map_u, map_v, front


# ------------------------------------------------------------------ pull-push filling, per pixel


@njit(cache=True, nogil=True, error_model="numpy")
def pull_push_blend(level, coarse):
    """One push step: ``colour / max(weight, 1e-6) * a + coarse * (1 - a)`` with ``a = min(weight, 1)``,
    float32, operation for operation as numpy evaluates it on the arrays."""
    h, w, c = coarse.shape
    out = np.empty((h, w, c), np.float32)
    one, eps = np.float32(1.0), np.float32(1e-6)
    for i in range(h):
        for j in range(w):
            weight = level[i, j, c]
            alpha = min(weight, one)
            inverse = one - alpha
            for k in range(c):
                out[i, j, k] = level[i, j, k] / max(weight, eps) * alpha + coarse[i, j, k] * inverse
    return out
