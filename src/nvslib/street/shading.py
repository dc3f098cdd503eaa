"""What the town looks like: materials (photographic textures from scikit-image, windows, doors, road markings)
and light (a sun that casts exact shadows, sky light, exposure and colour temperature), under a named condition.

A condition's ``strength`` runs from 0 (the reference traverse's light: a clear late morning, the sun high) to 1
(dusk: the sun low in the west, warm light, long shadows, a darker exposure, a third of the windows lit); a
chapter can sweep it. Every colour here is a function of the hit point alone, so a pose renders the same image
wherever and whenever it is asked for. Each material's formulas are evaluated per hit in
:mod:`nvslib.street.surfaces`; this module holds the light, the photographs, the texture and town-coordinate
look-ups and the sky.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .layout import BACKDROP, CANOPY, CAR, FACADE, POLE, ROOF, SIDE_WALL, SIGN, TRUNK, Town


@dataclass(frozen=True)
class Condition:
    """The light of one traverse. Angles in degrees: the sun's azimuth from +z towards +x, its elevation."""

    name: str
    sun_azimuth: float
    sun_elevation: float
    sun: tuple[float, float, float]  # the sun's light, RGB
    ambient: tuple[float, float, float]  # sky light, RGB
    exposure: float
    horizon: tuple[float, float, float]
    zenith: tuple[float, float, float]
    lit_windows: float  # share of windows lit
    strength: float = 0.0

    @property
    def sun_direction(self) -> np.ndarray:
        """Unit vector towards the sun (OpenCV axes: y down)."""
        a, e = math.radians(self.sun_azimuth), math.radians(self.sun_elevation)
        return np.array([math.cos(e) * math.sin(a), -math.sin(e), math.cos(e) * math.cos(a)])


DAY = Condition("day", sun_azimuth=40.0, sun_elevation=52.0, sun=(0.95, 0.93, 0.88), ambient=(0.46, 0.5, 0.56),
                exposure=1.0, horizon=(214 / 255, 224 / 255, 236 / 255), zenith=(86 / 255, 136 / 255, 204 / 255),
                lit_windows=0.0)
DUSK = Condition("dusk", sun_azimuth=255.0, sun_elevation=9.0, sun=(1.25, 0.72, 0.38), ambient=(0.32, 0.31, 0.42),
                 exposure=0.85, horizon=(236 / 255, 160 / 255, 110 / 255), zenith=(60 / 255, 70 / 255, 120 / 255),
                 lit_windows=0.35, strength=1.0)


def condition(strength: float) -> Condition:
    """The light ``strength`` of the way from :data:`DAY` (0) to :data:`DUSK` (1); the sun moves along the sky."""
    if not 0.0 <= strength <= 1.0:
        from ..errors import ConfigError

        raise ConfigError(f"condition strength must be in [0, 1] (0: the reference's light, 1: dusk), got {strength}")
    mix = lambda a, b: tuple(float(x) for x in np.asarray(a) * (1 - strength) + np.asarray(b) * strength)
    return Condition("day" if strength == 0 else "dusk" if strength == 1 else f"dusk x {strength:g}",
                     DAY.sun_azimuth + (DUSK.sun_azimuth - DAY.sun_azimuth) * strength,
                     DAY.sun_elevation + (DUSK.sun_elevation - DAY.sun_elevation) * strength, mix(DAY.sun, DUSK.sun),
                     mix(DAY.ambient, DUSK.ambient), DAY.exposure + (DUSK.exposure - DAY.exposure) * strength,
                     mix(DAY.horizon, DUSK.horizon), mix(DAY.zenith, DUSK.zenith), DUSK.lit_windows * strength, strength)


# ---------------------------------------------------------------------- textures


@lru_cache(maxsize=4)
def photo(name: str) -> np.ndarray:
    """A bundled scikit-image photograph as float32 in [0, 1], high-pass normalised to mean 0.5 (tiles seamlessly)."""
    import cv2
    import skimage.data

    grey = getattr(skimage.data, name)().astype(np.float32) / 255.0
    low = cv2.GaussianBlur(grey, (0, 0), 40)
    return np.clip(grey - low + 0.5, 0.0, 1.0)


def sample(texture: np.ndarray, a: np.ndarray, b: np.ndarray, metres: float) -> np.ndarray:
    """Bilinear, wrapped lookup of ``texture`` at surface coordinates ``(a, b)`` (one tile = ``metres``)."""
    import cv2

    from .surfaces import texture_maps

    count = a.size
    if count == 0:
        return np.zeros(0)
    # cv2.remap takes 2-D maps of fewer than 32767 columns: the points are folded into rows of 1024
    maps = texture_maps(np.ravel(a), np.ravel(b), float(metres), float(texture.shape[0]), 1024)
    out = cv2.remap(texture, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return out.ravel()[:count].astype(np.float64)


@lru_cache(maxsize=4)
def _coordinate_maps(spec, resolution: float = 0.5):
    """(s, lateral) of the nearest centre-line point on a raster over the town (metres), for bilinear lookup.
    The raster's nearest-point query takes about 18 s, so it is made once per town and kept in the cache
    (``<cache>/street/coordinates``), read back bit for bit by every process that renders."""
    import hashlib

    from ..cache import ArrayCache, stable_hash
    from .layout import town as lay_out

    route = lay_out(spec).route
    lo = route.xz.min(axis=0) - 60
    store = ArrayCache("street/coordinates")
    route_bytes = hashlib.sha256(route.xz.tobytes() + route.heading.tobytes()).hexdigest()
    key = stable_hash({"spec": repr(spec), "resolution": resolution, "route": route_bytes}, length=24)
    maps = store.get(key)
    if maps is None:
        maps = _nearest_centre_line(route, lo, route.xz.max(axis=0) + 60, resolution)
        store.put(key, maps)
    return lo, resolution, maps


def _nearest_centre_line(route, lo: np.ndarray, hi: np.ndarray, resolution: float) -> np.ndarray:
    """``(2, nx, nz)`` float32: arc length and signed lateral distance of the route's nearest point, per raster cell."""
    from scipy.spatial import cKDTree

    xs, zs = np.arange(lo[0], hi[0], resolution), np.arange(lo[1], hi[1], resolution)
    grid = np.stack(np.meshgrid(xs, zs, indexing="ij"), -1).reshape(-1, 2)
    _, nearest = cKDTree(route.xz).query(grid)
    heading = route.heading[nearest]
    right = np.stack([np.cos(heading), -np.sin(heading)], -1)
    forward = np.stack([np.sin(heading), np.cos(heading)], -1)
    delta = grid - route.xz[nearest]
    s = nearest * route.step + (delta * forward).sum(-1)
    lateral = (delta * right).sum(-1)
    shape = (len(xs), len(zs))
    return np.stack([s.reshape(shape), lateral.reshape(shape)]).astype(np.float32)


def town_coordinates(town: Town, x: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length along the route and signed distance right of it, for world points (x, z): the raster of
    :func:`_coordinate_maps` interpolated bilinearly (:func:`nvslib.street.surfaces.bilinear_nearest`, scipy's
    ``map_coordinates(order=1, mode="nearest")`` bit for bit)."""
    from .surfaces import bilinear_nearest

    lo, res, maps = _coordinate_maps(town.spec)
    s, lateral = bilinear_nearest(maps, np.ravel((x - lo[0]) / res), np.ravel((z - lo[1]) / res))
    return s, lateral


@lru_cache(maxsize=1)
def _clouds() -> np.ndarray:
    """A smooth random cloud field over (elevation, azimuth), fixed seed: the same sky on every machine."""
    from scipy.ndimage import gaussian_filter

    field = gaussian_filter(np.random.default_rng(2024).random((96, 384)), (4, 8), mode="wrap")
    return (field - field.min()) / (field.max() - field.min())


def sky_inputs(light: Condition) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What :func:`nvslib.street.surfaces.sky` reads for ``light``: the cloud field, the horizon's and the zenith's
    colours, and the clouds' colour (the horizon's tinted towards white, greyer at dusk)."""
    cloud = np.array(light.horizon) * 0.35 + 0.65 * np.array([0.94, 0.95, 0.965]) * (1 - 0.45 * light.strength)
    return _clouds(), np.array(light.horizon), np.array(light.zenith), cloud


def sky(directions: np.ndarray, light: Condition) -> np.ndarray:
    """Sky colour of world ray directions ``(N, 3)``: the condition's gradient from the horizon to the zenith (over
    the elevation up to 1.2 rad), with soft clouds where the smooth field of :func:`_clouds` (elevation up to 1.5 rad
    x azimuth, bilinear, wrapped) passes 0.5 (opaque at 0.7, 90% at most); computed by
    :func:`nvslib.street.surfaces.sky`."""
    from .surfaces import sky as sky_kernel

    directions = np.ascontiguousarray(directions, float)
    colour = np.empty((len(directions), 3))
    sky_kernel(colour, directions, np.arange(len(directions)), *sky_inputs(light), 1.0)
    return colour


MATERIAL_NAMES = {FACADE: "facade", SIDE_WALL: "side wall", ROOF: "roof", CAR: "car", TRUNK: "trunk", CANOPY: "canopy",
                  POLE: "pole", SIGN: "sign", BACKDROP: "backdrop"}
