"""Rendering the town exactly from any camera pose, under either traverse's light: colour (supersampled), z-depth."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from . import raycast, shading, surfaces
from .layout import Town, TownSpec
from .layout import town as lay_out
from .shading import DAY, Condition

SKY_DEPTH = 60.0  # the depth written for sky pixels (a far backdrop), metres


@lru_cache(maxsize=4)
def scene_of(spec: TownSpec = TownSpec()) -> tuple[Town, raycast.Scene]:
    town = lay_out(spec)
    return town, raycast.build_scene(town.primitives)


@lru_cache(maxsize=8)
def _rays_in_camera(K: tuple, shape: tuple[int, int]) -> np.ndarray:
    """Camera-frame directions of the pixel-centre rays, ``(h*w, 3)`` (one per intrinsics and size)."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.ascontiguousarray((np.linalg.inv(np.array(K).reshape(3, 3)) @ np.stack([u.ravel(), v.ravel(), np.ones(h * w)])).T)
    rays.flags.writeable = False
    return rays


def camera_rays(pose: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera's centre, the world directions of its pixel-centre rays ``(h*w, 3)`` and their camera z."""
    R, t = pose[:3, :3], pose[:3, 3]
    rays_cam = _rays_in_camera(tuple(np.asarray(K, float).ravel()), tuple(shape))
    return -R.T @ t, rays_cam @ R, rays_cam[:, 2]


def _lookups(town: Town, points: np.ndarray, u: np.ndarray, v: np.ndarray, need: np.ndarray) -> np.ndarray:
    """The texture values (and for the ground its town coordinates) that each hit's material reads, ``(m, 4)``
    (columns per :data:`surfaces.GROUND`... kind). Each lookup is one call on the points that need it, in ray
    order: OpenCV's ``remap`` gives a point's value by where it sits in the call's array."""
    lookups = np.zeros((len(need), 4))
    gravel, brick = shading.photo("gravel"), shading.photo("brick")
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    ground = np.flatnonzero(need == surfaces.GROUND)
    if len(ground):
        s, lateral = shading.town_coordinates(town, x[ground], z[ground])
        lookups[ground, 0] = shading.sample(gravel, x[ground], z[ground], 1.5)
        lookups[ground, 1] = shading.sample(brick, s, lateral, 1.2)
        lookups[ground, 2], lookups[ground, 3] = s, lateral
    front = np.flatnonzero(need == surfaces.FRONT)
    if len(front):
        lookups[front, 0] = shading.sample(brick, u[front], v[front], 2.0)
        lookups[front, 1] = shading.sample(gravel, u[front], v[front], 3.0)
    walls = np.flatnonzero((need == surfaces.WALL) | (need == surfaces.ROOF))
    if len(walls):
        lookups[walls, 0] = shading.sample(gravel, u[walls], v[walls], 3.0)
        roof = np.flatnonzero(need == surfaces.ROOF)
        lookups[roof, 1] = shading.sample(gravel, x[roof], z[roof], 3.0)
    for kind, metres in ((surfaces.BARK, 0.6), (surfaces.CROWN, 1.2)):
        on = np.flatnonzero(need == kind)
        if len(on):
            lookups[on, 0] = shading.sample(gravel, x[on] + y[on], z[on] - y[on], metres)
    return lookups


def shade(town: Town, scene: raycast.Scene, centre: np.ndarray, dirs: np.ndarray, t: np.ndarray, prim: np.ndarray,
          face: np.ndarray, light: Condition) -> np.ndarray:
    """Linear RGB of every ray: the sky where it hits nothing, else albedo x (sky light + sunlight where the sun
    is not occluded) + emitted light, times the exposure (:mod:`nvslib.street.surfaces` computes each hit's)."""
    colour = np.empty((len(t), 3))
    sky = prim == raycast.SKY
    surfaces.sky(colour, dirs, np.flatnonzero(sky), *shading.sky_inputs(light), float(light.exposure))
    hit = np.flatnonzero(~sky)
    p = town.primitives
    points, normal, u, v, length, need = surfaces.surfaces(np.asarray(centre, float), dirs, t, hit, prim, face,
                                                           scene.kind, scene.planes, p.centre, p.corners, p.material)
    lookups = _lookups(town, points, u, v, need)
    sun = light.sun_direction
    facing = normal @ sun
    lit = np.clip(facing, 0.0, None)
    candidates = np.flatnonzero(facing > 0)
    if len(candidates):
        origins = surfaces.lifted(points, normal, candidates, 0.01)
        lit[candidates[raycast.occluded(scene, origins, sun, t_limit=250.0)]] = 0.0
    b, route = town.buildings, town.route
    buildings = (b["tint"], b["material"], b["floor"], b["spacing"], b["window"], b["offset"], b["door"], b["lit"])
    surfaces.radiance(colour, hit, prim, face, u, v, length, need, lookups, lit, p.material, p.tint, p.index, buildings,
                      float(light.lit_windows), route.half_road, float(route.step), route.last_index,
                      np.asarray(town.junctions, float), float(town.spec.sidewalk), np.array(light.ambient),
                      np.array(light.sun), float(light.exposure))
    return colour


def render(pose: np.ndarray, K: np.ndarray, shape: tuple[int, int], light: Condition = DAY, spec: TownSpec = TownSpec(),
           supersample: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Image (uint8) and z-depth (metres; sky: :data:`SKY_DEPTH`) seen by a camera with world-to-camera ``pose``
    (4x4) and intrinsics ``K``, under ``light``. Colours are averaged over ``supersample`` x ``supersample`` rays per
    pixel (box filter); the depth is that of each pixel-centre ray."""
    return image_of(pose, K, shape, light, spec, supersample), depth_map(pose, K, shape, spec)


def image_of(pose: np.ndarray, K: np.ndarray, shape: tuple[int, int], light: Condition = DAY, spec: TownSpec = TownSpec(),
             supersample: int = 2) -> np.ndarray:
    """:func:`render`'s image alone (its depth is a cast of its own: a view that needs no depth skips it)."""
    import cv2

    town, scene = scene_of(spec)
    k = supersample
    K_fine = np.diag([k, k, 1.0]) @ K
    K_fine[0, 2], K_fine[1, 2] = k * K[0, 2] + (k - 1) / 2, k * K[1, 2] + (k - 1) / 2
    fine_shape = (shape[0] * k, shape[1] * k)
    centre, dirs, _ = camera_rays(pose, K_fine, fine_shape)
    t, prim, face = raycast.trace(scene, np.broadcast_to(centre, dirs.shape), dirs)
    colour = shade(town, scene, centre, dirs, t, prim, face, light).reshape(*fine_shape, 3).astype(np.float32)
    image = cv2.resize(colour, (shape[1], shape[0]), interpolation=cv2.INTER_AREA) if k > 1 else colour
    return np.clip(np.round(image * 255.0), 0, 255).astype(np.uint8)


def depth_map(pose: np.ndarray, K: np.ndarray, shape: tuple[int, int], spec: TownSpec = TownSpec()) -> np.ndarray:
    """The z-depth (metres; sky: :data:`SKY_DEPTH`) of each pixel-centre ray of :func:`render`'s camera, without
    shading (what the oracle's orbit pivot needs)."""
    _, scene = scene_of(spec)
    centre, dirs, z = camera_rays(pose, K, shape)
    t, _, _ = raycast.trace(scene, np.broadcast_to(centre, dirs.shape), dirs)
    depth = np.where(np.isfinite(t), t * z, SKY_DEPTH / np.maximum(z, 1e-12) * z).reshape(shape)
    return np.where(np.isfinite(t.reshape(shape)), depth, SKY_DEPTH)


def camera_pose(xz: np.ndarray, heading: float, yaw_deg: float = 0.0) -> np.ndarray:
    """World-to-camera pose of a level camera at ``xz`` (1.6 m above the ground) looking along ``heading``
    (radians, from +z towards +x) turned right by ``yaw_deg``."""
    a = heading + math.radians(yaw_deg)
    R = np.array([[math.cos(a), 0.0, -math.sin(a)], [0.0, 1.0, 0.0], [math.sin(a), 0.0, math.cos(a)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ np.array([xz[0], 0.0, xz[1]])
    return T
