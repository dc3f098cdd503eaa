"""The shader's per-hit arithmetic, compiled with numba: each hit's point, normal and surface coordinates, then its
albedo (brick or plaster fronts with windows, frames, doors and plinths; plain walls and roofs; backdrops' window
grids; cars and their glass; sign borders; bark and crowns; poles; asphalt, centre dashes, kerbs and paving),
emitted light (lit windows) and radiance.

Numpy evaluated these formulas one array operation at a time over every hit, with a boolean mask per material
(``tests/street_shading_reference.py`` keeps that shader); here one loop visits each hit once, in the same
operations in the same order (no fast-math, no fused multiply-adds), so every colour is the same float64
(``tests/test_rendering.py`` holds the two to each other, bit for bit). So are the texture maps
(:func:`texture_maps`: numpy's float remainder, :func:`divmod_like_numpy`) and the town coordinates
(:func:`bilinear_nearest`: scipy's ``map_coordinates``), and the sky (:func:`sky`, its cloud cover by
:func:`bilinear_grid_wrap`). What stays outside: OpenCV's ``remap`` of the textures (its result for a point depends
on where the point sits in the call's array, so each look-up is called on the same points in the same order as
before) and the sun's visibility (a product with BLAS, then the shadow rays).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .layout import BACKDROP, CANOPY, CAR, CYLINDER, FACADE, GROUND_Y, POLE, PRISM, SIGN, SPHERE, TRUNK
from .raycast import GROUND as _GROUND_PRIMITIVE

# what a hit needs from the texture lookups (the columns of the ``lookups`` array :func:`radiance` reads)
GROUND, FRONT, WALL, ROOF, BARK, CROWN, UNTEXTURED = range(7)


@njit(cache=True, nogil=True, error_model="numpy")
def divmod_like_numpy(a, b):
    """``np.divmod(a, b)`` for float64 scalars, as numpy computes it (``npy_divmod``): floor quotient, remainder."""
    mod = np.fmod(a, b)
    if b == 0.0:
        return a / b, mod
    div = (a - mod) / b
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
            div -= 1.0
    else:
        mod = math.copysign(0.0, b)
    if div != 0.0:
        floordiv = np.floor(div)
        if div - floordiv > 0.5:
            floordiv += 1.0
    else:
        floordiv = math.copysign(0.0, a / b)
    return floordiv, mod


@njit(cache=True, nogil=True, error_model="numpy")
def texture_maps(a, b, metres, size, width):
    """The float32 ``cv2.remap`` maps of :func:`nvslib.street.shading.sample`: ``np.mod(a / metres, 1.0) * size -
    0.5`` (and the same of ``b``), folded into rows of ``width`` and padded with zeros, ``(2, rows, width)``."""
    count = a.shape[0]
    maps = np.zeros((2, -(-count // width) * width), np.float32)
    for i in range(count):
        maps[0, i] = np.float32(divmod_like_numpy(a[i] / metres, 1.0)[1] * size - 0.5)
        maps[1, i] = np.float32(divmod_like_numpy(b[i] / metres, 1.0)[1] * size - 0.5)
    return maps.reshape(2, -1, width)


@njit(cache=True, nogil=True, error_model="numpy")
def bilinear_nearest(grids, a, b):
    """``scipy.ndimage.map_coordinates(grid, [a, b], order=1, mode="nearest")`` of each float32 grid of ``grids``
    ``(k, n0, n1)``, as float64 ``(k, len(a))``: scipy's arithmetic (``ni_interpolation.c``'s
    ``NI_GeometricTransform`` and ``ni_splines.c``'s weights, read at scipy 003457761e0ce6fb33e31194963ab8ae8c25d625):
    coordinates clamped to the grid, weights ``1 - x`` and ``1 - (1 - x)``, the four products summed in row-major
    order in float64, the sum rounded to float32; past the last row or column the mirrored neighbour (weight 0)."""
    k, n0, n1 = grids.shape
    out = np.empty((k, a.shape[0]))
    for i in range(a.shape[0]):
        c0 = min(max(a[i], 0.0), n0 - 1.0)
        c1 = min(max(b[i], 0.0), n1 - 1.0)
        f0, f1 = np.floor(c0), np.floor(c1)
        w00 = 1.0 - (c0 - f0)
        w10 = 1.0 - (c1 - f1)
        w01, w11 = 1.0 - w00, 1.0 - w10
        i0, i1 = int(f0), int(f1)
        j0 = i0 + 1 if i0 + 1 < n0 else max(2 * n0 - 2 - (i0 + 1), 0)
        j1 = i1 + 1 if i1 + 1 < n1 else max(2 * n1 - 2 - (i1 + 1), 0)
        for g in range(k):
            t = 0.0
            t += np.float64(grids[g, i0, i1]) * w00 * w10
            t += np.float64(grids[g, i0, j1]) * w00 * w11
            t += np.float64(grids[g, j0, i1]) * w01 * w10
            t += np.float64(grids[g, j0, j1]) * w01 * w11
            out[g, i] = np.float64(np.float32(t))
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _grid_wrap_index(i, n):
    """scipy's ``map_coordinate(i, n, NI_EXTEND_GRID_WRAP)`` of a coordinate ``i`` (float64) on an axis of ``n``."""
    if i < 0:
        return i + n * (int((-1 - i) / n) + 1)
    if i > n - 1:
        return i - n * int(i / n)
    return i


@njit(cache=True, nogil=True, error_model="numpy")
def bilinear_grid_wrap(grid, a, b):
    """``scipy.ndimage.map_coordinates(grid, [[a], [b]], order=1, mode="grid-wrap")[0]`` of a float64 grid at one
    point, in scipy's arithmetic (the same sources as :func:`bilinear_nearest`): each coordinate wrapped, its
    neighbour's index wrapped again past the last row or column, weights ``1 - x`` and ``1 - (1 - x)``, the four
    products ``value * weight0 * weight1`` summed in row-major order."""
    n0, n1 = grid.shape
    c0, c1 = _grid_wrap_index(a, n0), _grid_wrap_index(b, n1)
    f0, f1 = np.floor(c0), np.floor(c1)
    w00 = 1.0 - (c0 - f0)
    w10 = 1.0 - (c1 - f1)
    w01, w11 = 1.0 - w00, 1.0 - w10
    i0, j0 = int(_grid_wrap_index(f0, n0)), int(_grid_wrap_index(f0 + 1.0, n0))
    i1, j1 = int(_grid_wrap_index(f1, n1)), int(_grid_wrap_index(f1 + 1.0, n1))
    t = 0.0
    t += grid[i0, i1] * w00 * w10
    t += grid[i0, j1] * w00 * w11
    t += grid[j0, i1] * w01 * w10
    t += grid[j0, j1] * w01 * w11
    return t


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _clip(x, lo, hi):
    """``np.clip`` of a float64 scalar as numpy computes it: the larger of ``x`` and ``lo`` (``x`` only if greater),
    then the smaller of that and ``hi``."""
    x = x if x > lo else lo
    return x if x < hi else hi


@njit(cache=True, nogil=True, error_model="numpy")
def sky(colour, dirs, rays, clouds, horizon, zenith, cloud, exposure):
    """The sky's colour of rays ``rays`` (indices into ``dirs``), times ``exposure``, written into ``colour``: the
    gradient from ``horizon`` to ``zenith`` over the elevation, then the cloud colour ``cloud`` by the cover that
    ``clouds`` (elevation x azimuth) gives, as :func:`nvslib.street.shading.sky` describes; elevation and azimuth from
    the C library's ``atan2`` and ``hypot`` (what numpy calls for float64 on x86-64 without AVX-512)."""
    n0, n1 = clouds.shape
    for r in rays:
        x, y, z = dirs[r, 0], dirs[r, 1], dirs[r, 2]
        elevation = np.arctan2(-y, np.hypot(x, z))
        azimuth = np.arctan2(x, z)
        t = _clip(elevation / 1.2, 0.0, 1.0)
        cover = bilinear_grid_wrap(clouds, _clip(elevation, 0.0, 1.5) / 1.5 * (n0 - 1),
                                   (azimuth / (2 * math.pi) + 0.5) * n1)
        alpha = _clip((cover - 0.5) / 0.2, 0.0, 1.0) * 0.9
        for c in range(3):
            gradient = (1 - t) * horizon[c] + t * zenith[c]
            colour[r, c] = ((1 - alpha) * gradient + alpha * cloud[c]) * exposure


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@njit(cache=True, nogil=True, error_model="numpy")
def _mix(h, key):
    h = (h ^ np.uint64(np.int64(key))) * _GOLDEN
    return h ^ (h >> np.uint64(31))


@njit(cache=True, nogil=True, error_model="numpy")
def hash01(a, b, c):
    """A deterministic pseudo-random number in [0, 1) from three integer keys (floats are truncated first): which
    windows are lit (a building's key, the storey, the window's slot)."""
    h = _mix(_mix(_mix(np.uint64(0), a), b), c)
    return np.float64(h >> np.uint64(11)) / 9007199254740992.0  # 2 ** 53


@njit(cache=True, nogil=True, error_model="numpy")
def surfaces(centre, dirs, t, rays, prim, face, kind, planes, prim_centre, corners, material):
    """Per hit ray ``rays[j]``: its point, outward normal, distance ``u`` along the face's edge and height ``v``
    above the ground (objects; the ground's are 0), the edge's length, and which texture lookups it needs."""
    m = rays.shape[0]
    points = np.empty((m, 3))
    normal = np.zeros((m, 3))
    u = np.zeros(m)
    v = np.zeros(m)
    length = np.zeros(m)
    need = np.empty(m, np.int64)
    for j in range(m):
        r = rays[j]
        for c in range(3):
            points[j, c] = centre[c] + t[r] * dirs[r, c]
        p, f = prim[r], face[r]
        if p == _GROUND_PRIMITIVE:
            normal[j, 1] = -1.0
            need[j] = GROUND
            continue
        x, y, z = points[j, 0], points[j, 1], points[j, 2]
        if kind[p] == PRISM:
            if f < 4:
                normal[j, 0], normal[j, 2] = planes[p, f, 0], planes[p, f, 1]
            elif f == 4:
                normal[j, 1] = -1.0
            elif f == 5:
                normal[j, 1] = 1.0
        elif kind[p] == CYLINDER:
            if f == 0:
                rx, rz = x - prim_centre[p, 0], z - prim_centre[p, 2]
                norm = max(math.sqrt(rx * rx + rz * rz), 1e-12)
                normal[j, 0], normal[j, 2] = rx / norm, rz / norm
            elif f == 4:
                normal[j, 1] = -1.0
        elif kind[p] == SPHERE:
            dx, dy, dz = x - prim_centre[p, 0], y - prim_centre[p, 1], z - prim_centre[p, 2]
            norm = max(math.sqrt(dx * dx + dy * dy + dz * dz), 1e-12)
            normal[j, 0], normal[j, 1], normal[j, 2] = dx / norm, dy / norm, dz / norm
        k = min(max(f, 0), 3)
        ax, az = corners[p, k, 0], corners[p, k, 1]
        ex, ez = corners[p, (k + 1) % 4, 0] - ax, corners[p, (k + 1) % 4, 1] - az
        length[j] = math.sqrt(ex * ex + ez * ez)
        u[j] = ((x - ax) * ex + (z - az) * ez) / max(length[j], 1e-12)
        v[j] = GROUND_Y - y
        mat = material[p]
        if mat == FACADE and f == 0:
            need[j] = FRONT
        elif (mat == FACADE and f > 0) or mat == BACKDROP:
            need[j] = ROOF if f == 4 else WALL
        elif mat == TRUNK:
            need[j] = BARK
        elif mat == CANOPY:
            need[j] = CROWN
        else:
            need[j] = UNTEXTURED
    return points, normal, u, v, length, need


@njit(cache=True, nogil=True, error_model="numpy")
def lifted(points, normal, rows, distance):
    """``points[rows] + distance * normal[rows]``: where the shadow rays of those hits start."""
    out = np.empty((rows.shape[0], 3))
    for k in range(rows.shape[0]):
        for c in range(3):
            out[k, c] = points[rows[k], c] + distance * normal[rows[k], c]
    return out


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _facade(out, emitted, b, texture, u, v, buildings, lit_share):
    """A building front's albedo and emitted light (into ``out`` and ``emitted``, RGB)."""
    tint, _, floor, spacing, window_width, offset, door_at, lit_key = buildings
    for c in range(3):
        out[c] = tint[b, c] * (0.55 + 0.9 * texture)
    storey, height_in = divmod_like_numpy(v, floor[b])
    slot, across = divmod_like_numpy(u - offset[b] * spacing[b], spacing[b])
    inside = u > 0.5
    window = inside and storey >= 1 and height_in > 0.9 and height_in < 2.4 and across < window_width[b]
    frame = (inside and storey >= 1 and height_in > 0.8 and height_in < 2.5 and across < window_width[b] + 0.1
             and not window)
    if frame:
        out[0] = out[1] = out[2] = 0.92
    if window:
        out[0] = 0.16 + 0.12 * height_in / 2.4
        out[1] = 0.22 + 0.14 * height_in / 2.4
        out[2] = 0.29 + 0.16 * height_in / 2.4
    door = abs(u - door_at[b] * 8.0) < 0.6 and v < 2.3
    if door:
        out[0] = 0.27 * (0.8 + 0.4 * texture)
        out[1] = 0.2 * (0.8 + 0.4 * texture)
        out[2] = 0.15 * (0.8 + 0.4 * texture)
    if v < 0.4 and not door:
        for c in range(3):
            out[c] = out[c] * 0.55
    if window and hash01(lit_key[b], storey, slot) < lit_share:
        emitted[0], emitted[1], emitted[2] = 1.0, 0.78, 0.42


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _ground(out, lookups, j, half_road, step, last, junctions, sidewalk):
    """The ground's albedo (into ``out``) from hit ``j``'s lookups: the asphalt's and the paving's textures, the
    arc length and the lateral offset: asphalt with a dashed centre line, kerbs, paved sidewalks, none of it at
    junctions."""
    asphalt_texture, paving_texture, s, lateral = lookups[j, 0], lookups[j, 1], lookups[j, 2], lookups[j, 3]
    half = half_road[int(math.floor(min(max(s / step, 0.0), last)))]
    asphalt = 0.24 + 0.27 * (asphalt_texture - 0.5)
    out[0], out[1], out[2] = asphalt, asphalt + 0.008, asphalt + 0.024
    near_junction = False
    for junction in junctions:
        near_junction = near_junction or abs(s - junction) < 5.0
    _, along_dash = divmod_like_numpy(s, 8.0)
    if abs(lateral) < 0.08 and along_dash < 3.0 and not near_junction:
        out[0] = out[1] = out[2] = 0.88
    paving = 0.6 + 0.6 * (paving_texture - 0.5)
    if abs(lateral) >= half - 0.12 and abs(lateral) < half + sidewalk + 3.0 and not near_junction:
        if abs(abs(lateral) - half) < 0.12:
            out[0] = out[1] = out[2] = 0.8
        else:
            out[0], out[1], out[2] = 0.7 * paving, 0.67 * paving, 0.63 * paving


@njit(cache=True, nogil=True, error_model="numpy")
def radiance(colour, rays, prim, face, u, v, length, need, lookups, lit, material, tint, index, buildings, lit_share,
             half_road, step, last, junctions, sidewalk, ambient, sun, exposure):
    """Each hit's (albedo x (``ambient`` + ``lit`` x ``sun``) + its emitted light) x ``exposure``, into its ray's row
    of ``colour``. ``lookups`` holds, per hit, the texture values (and for the ground its town coordinates) that
    :func:`surfaces`'s ``need`` asked for."""
    albedo = np.empty(3)
    emitted = np.empty(3)
    for j in range(rays.shape[0]):
        r = rays[j]
        p, f, kind_of_lookup = prim[r], face[r], need[j]
        emitted[0] = emitted[1] = emitted[2] = 0.0
        if kind_of_lookup == GROUND:
            _ground(albedo, lookups, j, half_road, step, last, junctions, sidewalk)
            _light(colour, r, albedo, emitted, lit[j], ambient, sun, exposure)
            continue
        mat = material[p]
        for c in range(3):
            albedo[c] = tint[p, c] * 0.8
        if kind_of_lookup == FRONT:
            b = index[p]
            brick, plaster = lookups[j, 0], 0.5 + 0.35 * (lookups[j, 1] - 0.5)
            _facade(albedo, emitted, b, brick if buildings[1][b] == 0 else plaster, u[j], v[j], buildings, lit_share)
        elif kind_of_lookup == WALL or kind_of_lookup == ROOF:
            if kind_of_lookup == ROOF:
                shade = 1.0 * (0.6 + 0.8 * (lookups[j, 1] - 0.5))
                albedo[0] = albedo[1] = albedo[2] = 0.42 * shade
            else:
                shade = 0.75 * (0.6 + 0.8 * (lookups[j, 0] - 0.5))
                for c in range(3):
                    albedo[c] = tint[p, c] * shade
            if mat == BACKDROP and f < 4:
                _, across = divmod_like_numpy(u[j], 3.0)
                _, up = divmod_like_numpy(v[j], 3.3)
                if across < 1.2 and up > 1.0 and up < 2.3:
                    albedo[0], albedo[1], albedo[2] = 0.2, 0.25, 0.32
        elif kind_of_lookup == BARK or kind_of_lookup == CROWN:
            base = 0.8 if kind_of_lookup == BARK else 1.0
            shade = base * (0.55 + 0.9 * (lookups[j, 0] - 0.5) + 0.45)
            for c in range(3):
                albedo[c] = tint[p, c] * shade
        elif mat == CAR:
            for c in range(3):
                albedo[c] = tint[p, c] * 0.75
            if f < 4 and v[j] > 0.95:
                albedo[0], albedo[1], albedo[2] = 0.12, 0.15, 0.18
            if f == 4:
                for c in range(3):
                    albedo[c] = albedo[c] * 0.9
        elif mat == SIGN:
            if f < 4 and (u[j] < 0.06 or u[j] > length[j] - 0.06 or v[j] < 2.46 or v[j] > 2.94):
                albedo[0] = albedo[1] = albedo[2] = 0.9
        elif mat == POLE:
            for c in range(3):
                albedo[c] = tint[p, c]
        _light(colour, r, albedo, emitted, lit[j], ambient, sun, exposure)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _light(colour, r, albedo, emitted, lit, ambient, sun, exposure):
    for c in range(3):
        colour[r, c] = (albedo[c] * (ambient[c] + lit * sun[c]) + emitted[c]) * exposure
