"""Exact ray casting of the town's primitives (:mod:`nvslib.street.layout`), compiled with numba.

A uniform grid over the ground plane lists the primitives overlapping each cell; a ray walks the cells it crosses
(Amanatides and Woo's traversal) and tests only their primitives, keeping the nearest hit, and stops as soon as
the nearest hit lies before the cell it is in: the result is the same as testing every primitive. Prisms (convex
quadrilateral footprints extruded vertically: buildings, cars, signs) are clipped against their six planes
(Cyrus-Beck), vertical cylinders (trunks, posts) and spheres (tree crowns) are solved exactly; the ground is the
plane ``y = GROUND_Y``. Single-threaded, no fast-math: the same images on every machine.

What spares work without changing a hit (``tests/test_rendering.py`` checks both against the plain walk): each
primitive's bounding box, grown by :data:`BOX_MARGIN`, is tested first and the exact test runs only when the ray
passes through it before the nearest hit so far; a shadow ray first tries the primitive that blocked the ray before
it (a shadow ray needs any blocker, and neighbouring ones mostly share it). The walk is inlined into the loop over
rays (numba counts references to each of its array arguments on every call: a fifth of the time), and each ray's
origin and direction are read as six numbers rather than as two row views (each view is counted too).

Shadow rays all run along the sun's direction, so :func:`occluded` needs no walk: a ray along a fixed direction is
one point of the plane across it, and a grid over that plane (:func:`along_grid`, one per direction, kept with the
scene) lists per cell every primitive whose grown box's shadow on the plane overlaps the cell. A ray tests its
cell's candidates (boxes first, then the exact test) and stops at the first blocker: the same answer as the walk
(``tests/test_rendering.py`` checks them against each other), three times faster by day.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .layout import CYLINDER, GROUND_Y, PRISM, Primitives

SKY, GROUND = -1, -2  # the "primitive" of a ray that hits nothing, and of one that hits the ground
MAX_DISTANCE = 300.0
CELL = 4.0  # metres
BOX_MARGIN = 1e-6  # metres: far beyond the exact tests' rounding (about 1e-13 of a distance)


@dataclass(frozen=True)
class Scene:
    """The primitives in the form the kernels read: per prism its four side planes, the grid's cells."""

    kind: np.ndarray
    planes: np.ndarray  # (n, 4, 3): nx, nz, d with n . (x, z) <= d inside
    centre: np.ndarray
    radius: np.ndarray
    y_top: np.ndarray
    y_bottom: np.ndarray
    origin: np.ndarray  # the grid's (x, z) corner
    shape: tuple[int, int]
    cell_start: np.ndarray
    cell_items: np.ndarray
    cell_top: np.ndarray  # per cell, the top (smallest y) of its tallest primitive: a ray above it skips the cell
    box_lo: np.ndarray  # (n, 3): each primitive's bounding box, grown by BOX_MARGIN: a ray that misses it is not
    box_hi: np.ndarray  # tested exactly (the exact test would miss too)
    along: dict = field(init=False, repr=False, compare=False, default_factory=dict)  # direction -> AlongGrid


@dataclass(frozen=True)
class AlongGrid:
    """The primitives seen along one direction: a grid over the plane across it (axes ``u``, ``w``), each cell listing
    the primitives whose grown bounding box's shadow on that plane overlaps it. Every ray along the direction is one
    point of the plane, so its candidates are one cell's list."""

    u: np.ndarray
    w: np.ndarray
    origin: np.ndarray  # the grid's (u, w) corner
    shape: tuple[int, int]
    cell_start: np.ndarray
    cell_items: np.ndarray


def _planes(corners: np.ndarray) -> np.ndarray:
    """Outward side planes of convex footprints ``(n, 4, 2)`` whatever their winding: n . p <= d inside."""
    a, b = corners, np.roll(corners, -1, axis=1)
    edge = b - a
    normal = np.stack([edge[..., 1], -edge[..., 0]], -1)
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    d = (normal * a).sum(-1)
    centroid = corners.mean(axis=1, keepdims=True)
    flip = ((normal * centroid).sum(-1) > d)[..., None]  # the centroid must be inside
    normal = np.where(flip, -normal, normal)
    d = (normal * a).sum(-1)
    return np.concatenate([normal, d[..., None]], -1)


def _cell_lists(lo: np.ndarray, hi: np.ndarray, cell: float):
    """A uniform 2-D grid (cells of ``cell`` metres, one spare cell around) over rectangles ``lo``-``hi`` ``(n, 2)``:
    its corner, its shape and, per cell, the rectangles overlapping it in index order (``start``, ``items``: cell
    ``c``'s are ``items[start[c]:start[c + 1]]``)."""
    origin = lo.min(axis=0) - cell
    shape = tuple(int(n) for n in np.ceil((hi.max(axis=0) + cell - origin) / cell).astype(int))
    first, last = np.floor((lo - origin) / cell).astype(int), np.floor((hi - origin) / cell).astype(int)
    cells = [(a * shape[1] + np.arange(first[i, 1], last[i, 1] + 1), i) for i in range(len(lo))
             for a in range(first[i, 0], last[i, 0] + 1)]
    index = np.concatenate([c for c, _ in cells])
    items = np.concatenate([np.full(len(c), i) for c, i in cells])[np.argsort(index, kind="stable")]
    start = np.concatenate([[0], np.cumsum(np.bincount(index, minlength=shape[0] * shape[1]))])
    return origin.astype(float), shape, start.astype(np.int64), items.astype(np.int64)


def build_scene(p: Primitives) -> Scene:
    """The kernels' arrays and the grid (cells of :data:`CELL` metres) of ``p``."""
    lo = np.where((p.kind == PRISM)[:, None], p.corners.min(axis=1), p.centre[:, [0, 2]] - p.radius[:, None])
    hi = np.where((p.kind == PRISM)[:, None], p.corners.max(axis=1), p.centre[:, [0, 2]] + p.radius[:, None])
    origin, shape, start, items = _cell_lists(lo, hi, CELL)
    top = np.array([p.y_top[items[a:b]].min() if b > a else np.inf for a, b in zip(start[:-1], start[1:])])
    box_lo = np.stack([lo[:, 0], p.y_top, lo[:, 1]], -1) - BOX_MARGIN
    box_hi = np.stack([hi[:, 0], p.y_bottom, hi[:, 1]], -1) + BOX_MARGIN
    return Scene(p.kind.astype(np.int64), _planes(p.corners), p.centre.astype(float), p.radius.astype(float),
                 p.y_top.astype(float), p.y_bottom.astype(float), origin, shape, start, items, top,
                 box_lo.astype(float), box_hi.astype(float))


ALONG_CELL = 2.0  # metres, on the plane across the direction
MAX_DIRECTIONS = 16  # the grids a scene keeps (one per light in use)


def along_grid(scene: Scene, direction: np.ndarray) -> AlongGrid:
    """``scene``'s :class:`AlongGrid` for ``direction`` (made once, kept in ``scene.along``): each primitive's grown
    box's eight corners projected on the plane across the direction, grown again by :data:`BOX_MARGIN`, listed in
    every cell of :data:`ALONG_CELL` metres their rectangle overlaps."""
    d = np.asarray(direction, float)
    key = tuple(d.tolist())
    if key in scene.along:
        return scene.along[key]
    up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(d, up)
    u /= np.linalg.norm(u)
    w = np.cross(d, u)
    corners = np.stack([np.where(np.array([(c >> k) & 1 for k in range(3)], bool), scene.box_hi, scene.box_lo)
                        for c in range(8)], 1)  # (n, 8, 3)
    plane = np.stack([corners @ u, corners @ w], -1)
    origin, shape, start, items = _cell_lists(plane.min(axis=1) - BOX_MARGIN, plane.max(axis=1) + BOX_MARGIN, ALONG_CELL)
    grid = AlongGrid(u, w, origin, shape, start, items)
    if len(scene.along) >= MAX_DIRECTIONS:
        scene.along.pop(next(iter(scene.along)))
    scene.along[key] = grid
    return grid


@njit(cache=True, nogil=True, error_model="numpy")
def _hit(i, kind, planes, centre, radius, y_top, y_bottom, ox, oy, oz, dx, dy, dz, t_min):
    """Distance along the ray to primitive ``i`` (``inf`` for a miss) and the face hit (prism: 0-3 sides, 4 top,
    5 bottom; cylinder: 0 side, 4 top cap; sphere: 0)."""
    inf = np.inf
    if kind[i] == PRISM:
        t0, t1, face = t_min, inf, -1
        for k in range(6):
            if k < 4:
                nx, nz, d = planes[i, k, 0], planes[i, k, 1], planes[i, k, 2]
                denom = nx * dx + nz * dz
                num = d - (nx * ox + nz * oz)
            elif k == 4:  # the top: y >= y_top
                denom = -dy
                num = -y_top[i] + oy
            else:  # the bottom: y <= y_bottom
                denom = dy
                num = y_bottom[i] - oy
            if abs(denom) < 1e-12:
                if num < 0:
                    return inf, -1
                continue
            t = num / denom
            if denom < 0:
                if t > t0:
                    t0, face = t, k
            elif t < t1:
                t1 = t
            if t0 > t1:
                return inf, -1
        return (t0, face) if face >= 0 else (inf, -1)
    if kind[i] == CYLINDER:
        cx, cz, r = centre[i, 0], centre[i, 2], radius[i]
        best, face = inf, -1
        if abs(dy) > 1e-12:  # the top cap
            t = (y_top[i] - oy) / dy
            if t > t_min and (ox + t * dx - cx) ** 2 + (oz + t * dz - cz) ** 2 <= r * r:
                best, face = t, 4
        a = dx * dx + dz * dz
        if a > 1e-18:
            fx, fz = ox - cx, oz - cz
            b = 2 * (fx * dx + fz * dz)
            c = fx * fx + fz * fz - r * r
            disc = b * b - 4 * a * c
            if disc >= 0:
                root = np.sqrt(disc)
                for t in ((-b - root) / (2 * a), (-b + root) / (2 * a)):
                    if t > t_min and t < best:
                        y = oy + t * dy
                        if y_top[i] <= y <= y_bottom[i]:
                            best, face = t, 0
                            break
        return best, face
    # a sphere
    fx, fy, fz = ox - centre[i, 0], oy - centre[i, 1], oz - centre[i, 2]
    b = fx * dx + fy * dy + fz * dz
    c = fx * fx + fy * fy + fz * fz - radius[i] * radius[i]
    disc = b * b - c * (dx * dx + dy * dy + dz * dz)
    if disc < 0:
        return inf, -1
    a = dx * dx + dy * dy + dz * dz
    root = np.sqrt(disc)
    for t in ((-b - root) / a, (-b + root) / a):
        if t > t_min:
            return t, 0
    return inf, -1


@njit(cache=True, nogil=True, error_model="numpy")
def _misses_box(i, box_lo, box_hi, ox, oy, oz, ix, iy, iz, t_min, t_max):
    """True when the ray (inverse direction ``ix, iy, iz``; ``inf`` along an axis it does not move on) passes no
    point of primitive ``i``'s grown bounding box between ``t_min`` and ``t_max``."""
    near, far = t_min, t_max
    for o, inv, lo, hi in ((ox, ix, box_lo[i, 0], box_hi[i, 0]), (oy, iy, box_lo[i, 1], box_hi[i, 1]),
                           (oz, iz, box_lo[i, 2], box_hi[i, 2])):
        if inv == np.inf:  # parallel to the slab: inside it or never
            if o < lo or o > hi:
                return True
            continue
        a, b = (lo - o) * inv, (hi - o) * inv
        if a > b:
            a, b = b, a
        near, far = max(near, a), min(far, b)
        if near > far:
            return True
    return False


@njit(cache=True, nogil=True, error_model="numpy")
def _rising_limit(oy, dy, top, t_limit):
    """``t_limit``, or for a rising ray where it passes the tallest primitive's top ``top`` if that is nearer:
    above it nothing is left to hit."""
    return min(t_limit, (top - oy) / dy) if dy < -1e-12 else t_limit


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _walk(ox, oy, oz, dx, dy, dz, kind, planes, centre, radius, y_top, y_bottom, origin, nx, nz, cell_start, cell_items,
          cell_top, top, box_lo, box_hi, mailbox, ray, any_hit, t_limit, t_min):
    """The nearest hit along one ray (``any_hit``: the first one found before ``t_limit``): (t, primitive, face)."""
    best, prim, face = _rising_limit(oy, dy, top, t_limit), SKY, -1
    if not any_hit and dy > 1e-12:
        t = (GROUND_Y - oy) / dy
        if t > t_min and t < best:
            best, prim, face = t, GROUND, 0
    gx, gz = (ox - origin[0]) / CELL, (oz - origin[1]) / CELL
    cx, cz = int(np.floor(gx)), int(np.floor(gz))
    step_x = 1 if dx > 0 else -1
    step_z = 1 if dz > 0 else -1
    inf = np.inf
    ix = 1.0 / dx if dx != 0.0 else inf
    iy = 1.0 / dy if dy != 0.0 else inf
    iz = 1.0 / dz if dz != 0.0 else inf
    t_dx = CELL / abs(dx) if abs(dx) > 1e-12 else inf
    t_dz = CELL / abs(dz) if abs(dz) > 1e-12 else inf
    t_x = ((cx + (step_x > 0)) - gx) * CELL / dx if abs(dx) > 1e-12 else inf
    t_z = ((cz + (step_z > 0)) - gz) * CELL / dz if abs(dz) > 1e-12 else inf
    t_cell = 0.0
    while t_cell < best:
        t_next = min(t_x, t_z)
        if 0 <= cx < nx and 0 <= cz < nz and not (dy < 0 and oy + t_cell * dy < cell_top[cx * nz + cz]):
            cell = cx * nz + cz
            for j in range(cell_start[cell], cell_start[cell + 1]):
                i = cell_items[j]
                if mailbox[i] == ray:
                    continue
                mailbox[i] = ray
                if _misses_box(i, box_lo, box_hi, ox, oy, oz, ix, iy, iz, t_min, best):
                    continue
                t, f = _hit(i, kind, planes, centre, radius, y_top, y_bottom, ox, oy, oz, dx, dy, dz, t_min)
                if t < best:
                    best, prim, face = t, i, f
                    if any_hit:
                        return best, prim, face
        elif (cx < 0 and step_x < 0) or (cx >= nx and step_x > 0) or (cz < 0 and step_z < 0) or (cz >= nz and step_z > 0):
            break  # outside the grid and leaving it
        if t_next >= best:
            break
        if t_x < t_z:
            t_cell, t_x, cx = t_x, t_x + t_dx, cx + step_x
        else:
            t_cell, t_z, cz = t_z, t_z + t_dz, cz + step_z
    if prim == SKY:
        best = inf
    return best, prim, face


@njit(cache=True, nogil=True, error_model="numpy")
def cast(origins, dirs, kind, planes, centre, radius, y_top, y_bottom, origin, nx, nz, cell_start, cell_items, cell_top,
         box_lo, box_hi, any_hit, t_limit, t_min):
    """Every ray's nearest hit: distance (``inf`` for the sky), primitive (:data:`SKY`, :data:`GROUND` or an index)
    and face. With ``any_hit`` (shadow rays): whether anything lies before ``t_limit``, and one such hit (the
    primitive that blocked the ray before is tried first: neighbouring shadow rays are mostly blocked by the same)."""
    n = max(origins.shape[0], dirs.shape[0])  # one origin (or one direction) is every ray's
    t = np.empty(n)
    prim = np.empty(n, np.int64)
    face = np.empty(n, np.int64)
    mailbox = np.full(kind.shape[0], -1, np.int64)
    top = y_top.min()
    blocker = -1
    for r in range(n):
        ro, rd = r if origins.shape[0] > 1 else 0, r if dirs.shape[0] > 1 else 0
        ox, oy, oz = origins[ro, 0], origins[ro, 1], origins[ro, 2]
        dx, dy, dz = dirs[rd, 0], dirs[rd, 1], dirs[rd, 2]
        if any_hit and blocker >= 0:
            limit = _rising_limit(oy, dy, top, t_limit)
            t_hit, f = _hit(blocker, kind, planes, centre, radius, y_top, y_bottom, ox, oy, oz, dx, dy, dz, t_min)
            if t_hit < limit:
                t[r], prim[r], face[r] = t_hit, blocker, f
                continue
        t[r], prim[r], face[r] = _walk(ox, oy, oz, dx, dy, dz, kind, planes, centre, radius, y_top, y_bottom, origin, nx, nz,
                                       cell_start, cell_items, cell_top, top, box_lo, box_hi, mailbox, r, any_hit, t_limit,
                                       t_min)
        if any_hit and prim[r] >= 0:
            blocker = prim[r]
    return t, prim, face


@njit(cache=True, nogil=True, error_model="numpy")
def occluded_along(origins, d, u, w, grid_origin, n0, n1, cell_start, cell_items, kind, planes, centre, radius, y_top,
                   y_bottom, box_lo, box_hi, t_limit, t_min):
    """Per ray from ``origins`` along ``d``: whether a primitive lies between ``t_min`` and ``t_limit`` (or where the
    ray rises past the tallest primitive's top), from the candidates the :class:`AlongGrid` lists for its point on the
    plane across ``d``; the primitive that blocked the ray before is tried first."""
    n = origins.shape[0]
    out = np.zeros(n, np.bool_)
    top = y_top.min()
    dx, dy, dz = d[0], d[1], d[2]
    inf = np.inf
    ix = 1.0 / dx if dx != 0.0 else inf
    iy = 1.0 / dy if dy != 0.0 else inf
    iz = 1.0 / dz if dz != 0.0 else inf
    blocker = -1
    for r in range(n):
        ox, oy, oz = origins[r, 0], origins[r, 1], origins[r, 2]
        limit = _rising_limit(oy, dy, top, t_limit)
        if blocker >= 0:
            t, f = _hit(blocker, kind, planes, centre, radius, y_top, y_bottom, ox, oy, oz, dx, dy, dz, t_min)
            if t < limit:
                out[r] = True
                continue
            blocker = -1  # it missed: forget it until the next ray that is blocked
        a = int(np.floor((ox * u[0] + oy * u[1] + oz * u[2] - grid_origin[0]) / ALONG_CELL))
        b = int(np.floor((ox * w[0] + oy * w[1] + oz * w[2] - grid_origin[1]) / ALONG_CELL))
        if a < 0 or a >= n0 or b < 0 or b >= n1:
            continue
        cell = a * n1 + b
        for j in range(cell_start[cell], cell_start[cell + 1]):
            i = cell_items[j]
            if _misses_box(i, box_lo, box_hi, ox, oy, oz, ix, iy, iz, t_min, limit):
                continue
            t, f = _hit(i, kind, planes, centre, radius, y_top, y_bottom, ox, oy, oz, dx, dy, dz, t_min)
            if t < limit:
                out[r], blocker = True, i
                break
    return out


def _rows(a: np.ndarray) -> np.ndarray:
    """``a`` as contiguous float rows; a row broadcast to many (stride 0) as that one row."""
    a = np.asarray(a, float)
    return np.ascontiguousarray(a[:1] if len(a) > 1 and a.strides[0] == 0 else a)


def trace(scene: Scene, origins: np.ndarray, dirs: np.ndarray, any_hit: bool = False, t_limit: float = MAX_DISTANCE,
          t_min: float = 1e-6):
    """:func:`cast` on ``scene``: ``(t, primitive, face)`` per ray. ``origins`` and ``dirs`` are ``(n, 3)``, or
    either broadcast from one row (``np.broadcast_to``), which the kernel then reads as that one row."""
    return cast(_rows(origins), _rows(dirs), scene.kind, scene.planes,
                scene.centre, scene.radius, scene.y_top, scene.y_bottom, scene.origin, scene.shape[0], scene.shape[1],
                scene.cell_start, scene.cell_items, scene.cell_top, scene.box_lo, scene.box_hi, any_hit, t_limit, t_min)


def occluded(scene: Scene, origins: np.ndarray, direction: np.ndarray, t_limit: float = MAX_DISTANCE,
             t_min: float = 1e-6) -> np.ndarray:
    """Whether anything lies along ``direction`` from each of ``origins`` ``(n, 3)`` before ``t_limit``: what
    :func:`trace` with ``any_hit`` answers (a hit other than :data:`SKY`), from the primitives listed for the ray's
    point on the plane across the direction (:func:`along_grid`) instead of a walk through the cells."""
    grid = along_grid(scene, direction)
    return occluded_along(np.ascontiguousarray(origins, float), np.asarray(direction, float), grid.u, grid.w,
                          grid.origin, grid.shape[0], grid.shape[1], grid.cell_start, grid.cell_items, scene.kind,
                          scene.planes, scene.centre, scene.radius, scene.y_top, scene.y_bottom, scene.box_lo,
                          scene.box_hi, t_limit, t_min)
