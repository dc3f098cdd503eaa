"""The test suite's reference for the rendered town's shading: nvslib's whole-array numpy implementation before
the per-hit arithmetic was compiled (:mod:`nvslib.street.surfaces`).

It evaluates each material's formulas as array operations over every hit, one boolean mask per material, with the
texture lookups' maps, the town coordinates and the sky in numpy and scipy (``map_coordinates``), the photographs
of :mod:`nvslib.street.shading`; unchanged except for its imports.
``test_rendering.py`` checks that the renderer gives the same colours, bit for bit;
``benchmarks/street_render.py`` times both.
"""

from __future__ import annotations

import math

import numpy as np

from nvslib.street import raycast
from nvslib.street.layout import BACKDROP, CANOPY, CAR, CYLINDER, FACADE, GROUND_Y, POLE, PRISM, SIGN, SPHERE, TRUNK, Town
from nvslib.street.shading import Condition, _clouds, _coordinate_maps, photo


def sky_colour(directions: np.ndarray, light: Condition) -> np.ndarray:
    """Sky colour of world ray directions ``(N, 3)``: the condition's gradient with soft clouds."""
    from scipy.ndimage import map_coordinates

    x, y, z = directions.T
    elevation = np.arctan2(-y, np.hypot(x, z))
    azimuth = np.arctan2(x, z)
    t = np.clip(elevation / 1.2, 0.0, 1.0)[:, None]
    colour = (1 - t) * np.array(light.horizon) + t * np.array(light.zenith)
    field = _clouds()
    cover = map_coordinates(field, [np.clip(elevation, 0, 1.5) / 1.5 * (field.shape[0] - 1),
                                    (azimuth / (2 * math.pi) + 0.5) * field.shape[1]], order=1, mode="grid-wrap")
    alpha = np.clip((cover - 0.5) / 0.2, 0.0, 1.0)[:, None] * 0.9
    cloud = np.array(light.horizon) * 0.35 + 0.65 * np.array([0.94, 0.95, 0.965]) * (1 - 0.45 * light.strength)
    return (1 - alpha) * colour + alpha * cloud


def sample(texture: np.ndarray, a: np.ndarray, b: np.ndarray, metres: float) -> np.ndarray:
    """Bilinear, wrapped lookup of ``texture`` at surface coordinates ``(a, b)`` (one tile = ``metres``)."""
    import cv2

    n, count = texture.shape[0], a.size
    if count == 0:
        return np.zeros(0)
    width = 1024  # cv2.remap takes 2-D maps of fewer than 32767 columns: fold the points into rows
    rows = -(-count // width)
    maps = np.zeros((2, rows * width), np.float32)
    maps[0, :count], maps[1, :count] = np.mod(a / metres, 1.0) * n - 0.5, np.mod(b / metres, 1.0) * n - 0.5
    out = cv2.remap(texture, maps[0].reshape(rows, width), maps[1].reshape(rows, width), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_WRAP)
    return out.ravel()[:count].astype(np.float64)


def town_coordinates(town: Town, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length along the route and signed distance right of it, for world points (x, z)."""
    from scipy.ndimage import map_coordinates

    lo, res, maps = _coordinate_maps(town.spec)
    coords = [(x - lo[0]) / res, (z - lo[1]) / res]
    return (map_coordinates(maps[0], coords, order=1, mode="nearest").astype(float),
            map_coordinates(maps[1], coords, order=1, mode="nearest").astype(float))


def _hash01(*keys: np.ndarray) -> np.ndarray:
    """A deterministic pseudo-random number in [0, 1) per integer key tuple (for which windows are lit)."""
    h = np.zeros(np.broadcast(*keys).shape, np.uint64)
    for k in keys:
        h = (h ^ np.asarray(k).astype(np.int64).astype(np.uint64)) * np.uint64(0x9E3779B97F4A7C15)
        h ^= h >> np.uint64(31)
    return (h >> np.uint64(11)).astype(np.float64) / float(1 << 53)


def facade(town: Town, index: np.ndarray, u: np.ndarray, v: np.ndarray, lit_share: float):
    """Albedo and emitted light of building fronts at distance ``u`` along the front and height ``v``: brick or
    plaster, windows on every floor above the ground floor at the building's spacing, a door, a plinth, a cornice."""
    b = town.buildings
    brick = sample(photo("brick"), u, v, 2.0)
    plaster = 0.5 + 0.35 * (sample(photo("gravel"), u, v, 3.0) - 0.5)
    texture = np.where(b["material"][index] == 0, brick, plaster)
    albedo = b["tint"][index] * (0.55 + 0.9 * texture)[:, None]
    floor, spacing = b["floor"][index], b["spacing"][index]
    storey, height_in = np.divmod(v, floor)
    slot, across = np.divmod(u - b["offset"][index] * spacing, spacing)
    inside = u > 0.5
    window = inside & (storey >= 1) & (height_in > 0.9) & (height_in < 2.4) & (across < b["window"][index])
    frame = inside & (storey >= 1) & (height_in > 0.8) & (height_in < 2.5) & (across < b["window"][index] + 0.1) & ~window
    glass = np.stack([0.16 + 0.12 * height_in / 2.4, 0.22 + 0.14 * height_in / 2.4, 0.29 + 0.16 * height_in / 2.4], -1)
    albedo = np.where(frame[:, None], 0.92, albedo)
    albedo = np.where(window[:, None], glass, albedo)
    door = (np.abs(u - b["door"][index] * 8.0) < 0.6) & (v < 2.3)
    albedo = np.where(door[:, None], np.array([0.27, 0.2, 0.15]) * (0.8 + 0.4 * texture[:, None]), albedo)
    albedo = np.where(((v < 0.4) & ~door)[:, None], albedo * 0.55, albedo)
    lit = window & (_hash01(b["lit"][index], storey, slot) < lit_share)
    emitted = np.where(lit[:, None], np.array([1.0, 0.78, 0.42]), 0.0)
    return albedo, emitted


def plain(tint: np.ndarray, u: np.ndarray, v: np.ndarray, scale: float = 3.0, dark: float = 0.8) -> np.ndarray:
    """A tinted plaster texture (side walls, backdrops, roofs)."""
    return tint * (dark * (0.6 + 0.8 * (sample(photo("gravel"), u, v, scale) - 0.5)))[:, None]


def ground(town: Town, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Albedo of the ground: asphalt with a dashed centre line and stop lines at junctions, kerbs, paved sidewalks,
    and beyond them (a gap, a side street's verge) gravel."""
    s, lateral = town_coordinates(town, x, z)
    half = town.route.at(s)[2]
    spec = town.spec
    asphalt = 0.24 + 0.27 * (sample(photo("gravel"), x, z, 1.5) - 0.5)
    albedo = np.stack([asphalt, asphalt + 0.008, asphalt + 0.024], -1)
    near_junction = np.zeros_like(s, bool)
    for j in town.junctions:
        near_junction |= np.abs(s - j) < 5.0
    dash = (np.abs(lateral) < 0.08) & (np.mod(s, 8.0) < 3.0) & ~near_junction
    albedo = np.where(dash[:, None], 0.88, albedo)
    paving = 0.6 + 0.6 * (sample(photo("brick"), s, lateral, 1.2) - 0.5)
    walk = np.stack([0.7 * paving, 0.67 * paving, 0.63 * paving], -1)
    kerb = np.abs(np.abs(lateral) - half) < 0.12
    on_walk = (np.abs(lateral) >= half - 0.12) & (np.abs(lateral) < half + spec.sidewalk + 3.0) & ~near_junction
    albedo = np.where(on_walk[:, None], np.where(kerb[:, None], 0.8, walk), albedo)
    return albedo


def _normals(town: Town, scene: raycast.Scene, prim: np.ndarray, face: np.ndarray, points: np.ndarray) -> np.ndarray:
    n = np.zeros_like(points)
    kind = town.primitives.kind[prim]
    side = (kind == PRISM) & (face < 4)
    n[side, 0], n[side, 2] = scene.planes[prim[side], face[side], 0], scene.planes[prim[side], face[side], 1]
    n[(kind == PRISM) & (face == 4), 1] = -1.0
    n[(kind == PRISM) & (face == 5), 1] = 1.0
    cyl = (kind == CYLINDER) & (face == 0)
    radial = points[cyl][:, [0, 2]] - town.primitives.centre[prim[cyl]][:, [0, 2]]
    radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-12)
    n[cyl, 0], n[cyl, 2] = radial[:, 0], radial[:, 1]
    n[(kind == CYLINDER) & (face == 4), 1] = -1.0
    sph = kind == SPHERE
    d = points[sph] - town.primitives.centre[prim[sph]]
    n[sph] = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    return n


def _albedo(town: Town, prim: np.ndarray, face: np.ndarray, points: np.ndarray, light: Condition):
    """Albedo and emitted light of primitive hits."""
    p = town.primitives
    material = p.material[prim]
    albedo = p.tint[prim] * 0.8
    emitted = np.zeros_like(albedo)
    v = GROUND_Y - points[:, 1]
    corners = p.corners[prim]
    k = np.clip(face, 0, 3)
    a = corners[np.arange(len(prim)), k]
    b = corners[np.arange(len(prim)), (k + 1) % 4]
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    u = ((points[:, [0, 2]] - a) * edge).sum(1) / np.maximum(length, 1e-12)
    front = (material == FACADE) & (face == 0)
    if front.any():
        albedo[front], emitted[front] = facade(town, p.index[prim[front]], u[front], v[front], light.lit_windows)
    walls = ((material == FACADE) & (face > 0)) | (material == BACKDROP)
    if walls.any():
        albedo[walls] = plain(p.tint[prim[walls]], u[walls], v[walls], dark=0.75)
        roof = walls & (face == 4)
        albedo[roof] = plain(np.full((int(roof.sum()), 3), 0.42), points[roof, 0], points[roof, 2], dark=1.0)
        grid = walls & (material == BACKDROP) & (face < 4) & (np.mod(u, 3.0) < 1.2) & (np.mod(v, 3.3) > 1.0) & (np.mod(v, 3.3) < 2.3)
        albedo[grid] = np.array([0.2, 0.25, 0.32])
    car = material == CAR
    if car.any():
        glass = car & (face < 4) & (v > 0.95)
        albedo[car] = p.tint[prim[car]] * 0.75
        albedo[glass] = np.array([0.12, 0.15, 0.18])
        albedo[car & (face == 4)] *= 0.9
    sign = (material == SIGN) & (face < 4)
    border = sign & ((u < 0.06) | (u > length - 0.06) | (v < 2.46) | (v > 2.94))
    albedo[border] = 0.9
    for mat, scale, base in ((TRUNK, 0.6, 0.8), (CANOPY, 1.2, 1.0)):
        on = material == mat
        if on.any():
            q = points[on]
            texture = sample(photo("gravel"), q[:, 0] + q[:, 1], q[:, 2] - q[:, 1], scale)
            albedo[on] = p.tint[prim[on]] * (base * (0.55 + 0.9 * (texture - 0.5) + 0.45))[:, None]
    albedo[material == POLE] = p.tint[prim[material == POLE]]
    return albedo, emitted


def shade(town: Town, scene: raycast.Scene, centre: np.ndarray, dirs: np.ndarray, t: np.ndarray, prim: np.ndarray,
          face: np.ndarray, light: Condition) -> np.ndarray:
    """Linear RGB of every ray: the sky where it hits nothing, else albedo x (sky light + sunlight where the sun
    is not occluded) + emitted light, times the exposure."""
    colour = np.empty((len(t), 3))
    sky = prim == raycast.SKY
    colour[sky] = sky_colour(dirs[sky], light)
    hit = ~sky
    points = centre + t[hit, None] * dirs[hit]
    normal = np.zeros_like(points)
    albedo = np.empty_like(points)
    emitted = np.zeros_like(points)
    on_ground = prim[hit] == raycast.GROUND
    normal[on_ground, 1] = -1.0
    albedo[on_ground] = ground(town, points[on_ground, 0], points[on_ground, 2])
    objects = ~on_ground
    normal[objects] = _normals(town, scene, prim[hit][objects], face[hit][objects], points[objects])
    albedo[objects], emitted[objects] = _albedo(town, prim[hit][objects], face[hit][objects], points[objects], light)
    sun = light.sun_direction
    facing = normal @ sun
    lit = np.clip(facing, 0.0, None)
    candidates = np.flatnonzero(facing > 0)
    if len(candidates):
        origins = points[candidates] + 0.01 * normal[candidates]
        blocked = raycast.trace(scene, origins, np.broadcast_to(sun, origins.shape), any_hit=True, t_limit=250.0)[1]
        lit[candidates[blocked != raycast.SKY]] = 0.0
    radiance = albedo * (np.array(light.ambient) + lit[:, None] * np.array(light.sun)) + emitted
    colour[hit] = radiance
    return colour * light.exposure

