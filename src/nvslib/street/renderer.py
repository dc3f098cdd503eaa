"""Rendering the town exactly from any camera pose, under either traverse's light: colour (supersampled), z-depth."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from . import raycast, shading
from .layout import (BACKDROP, CANOPY, CAR, CYLINDER, FACADE, GROUND_Y, POLE, PRISM, SIGN, SPHERE, TRUNK, Town, TownSpec,
                     town as lay_out)
from .shading import DAY, Condition

SKY_DEPTH = 60.0  # the depth written for sky pixels (a far backdrop), metres


@lru_cache(maxsize=4)
def scene_of(spec: TownSpec = TownSpec()) -> tuple[Town, raycast.Scene]:
    town = lay_out(spec)
    return town, raycast.build_scene(town.primitives)


@lru_cache(maxsize=8)
def _rays_in_camera(K: tuple, shape: tuple[int, int]) -> np.ndarray:
    """Camera-frame directions of the pixel-centre rays, ``(3, h*w)`` (one per intrinsics and size)."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays = np.linalg.inv(np.array(K).reshape(3, 3)) @ np.stack([u.ravel(), v.ravel(), np.ones(h * w)])
    rays.flags.writeable = False
    return rays


def camera_rays(pose: np.ndarray, K: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera's centre, the world directions of its pixel-centre rays ``(h*w, 3)`` and their camera z."""
    R, t = pose[:3, :3], pose[:3, 3]
    rays_cam = _rays_in_camera(tuple(np.asarray(K, float).ravel()), tuple(shape))
    return -R.T @ t, rays_cam.T @ R, rays_cam[2]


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
        albedo[front], emitted[front] = shading.facade(town, p.index[prim[front]], u[front], v[front], light.lit_windows)
    walls = ((material == FACADE) & (face > 0)) | (material == BACKDROP)
    if walls.any():
        albedo[walls] = shading.plain(p.tint[prim[walls]], u[walls], v[walls], dark=0.75)
        roof = walls & (face == 4)
        albedo[roof] = shading.plain(np.full((int(roof.sum()), 3), 0.42), points[roof, 0], points[roof, 2], dark=1.0)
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
            texture = shading.sample(shading.photo("gravel"), q[:, 0] + q[:, 1], q[:, 2] - q[:, 1], scale)
            albedo[on] = p.tint[prim[on]] * (base * (0.55 + 0.9 * (texture - 0.5) + 0.45))[:, None]
    albedo[material == POLE] = p.tint[prim[material == POLE]]
    return albedo, emitted


def shade(town: Town, scene: raycast.Scene, centre: np.ndarray, dirs: np.ndarray, t: np.ndarray, prim: np.ndarray,
          face: np.ndarray, light: Condition) -> np.ndarray:
    """Linear RGB of every ray: the sky where it hits nothing, else albedo x (sky light + sunlight where the sun
    is not occluded) + emitted light, times the exposure."""
    colour = np.empty((len(t), 3))
    sky = prim == raycast.SKY
    colour[sky] = shading.sky(dirs[sky], light)
    hit = ~sky
    points = centre + t[hit, None] * dirs[hit]
    normal = np.zeros_like(points)
    albedo = np.empty_like(points)
    emitted = np.zeros_like(points)
    on_ground = prim[hit] == raycast.GROUND
    normal[on_ground, 1] = -1.0
    albedo[on_ground] = shading.ground(town, points[on_ground, 0], points[on_ground, 2])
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
