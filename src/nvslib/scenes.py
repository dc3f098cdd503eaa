"""Scenes the project renders itself, so every novel view has its exact truth.

* The street (:class:`Street`): a curved street between two rows of buildings,
  under a sky, textured with scikit-image's bundled photographs (brick, gravel)
  tinted per surface. Façades are split into buildings of irregular width, each
  with its own tint, windows on every floor and a door, so places along the
  street differ as they do in a real one. :func:`render` ray-casts it for any
  camera pose, so a synthesised view can be compared with the exact view from
  the same pose (chapter "Fidelity"); :func:`write_street_dataset` writes a
  two-traverse dataset of it (a reference path on the centre line and a
  laterally offset query path) that needs no download.
* The ground plane: a textured flat ground below a level camera and a
  backdrop beyond ``far`` (:func:`ground_scene`). Its true novel view on the
  ground is an exact homography of the source image (:func:`ground_truth_view`),
  so a renderer can be checked against it to the grey level.

Why the street curves: the paper's orbit turns the camera about a pivot at the
image's mean depth, so a viewpoint change of 20 degrees moves the camera a third
of that depth sideways. A straight street shows its far end, and its mean depth
(15-20 m) would put the large level's cameras through a wall. The bend closes
the view at about 23 m at every place, the same at each, which keeps every
viewpoint of the three levels inside the street (``tests/test_rendering.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image



@dataclass(frozen=True)
class Street:
    """A street that bends left, in the first camera's frame (OpenCV axes: x right, y down, z forward).

    The centre line is a circle of ``radius`` metres about the vertical axis
    through ``(-radius, 0, 0)``; the first camera stands on it at the origin,
    ``camera_height`` above the ground, looking along it. The façades are
    circles ``half_width`` to either side, ``wall_top`` metres above the camera;
    above them is the sky, at infinity for colour, at ``sky_depth`` for depth.
    ``seed`` lays out the buildings.
    """

    radius: float = 40.0
    half_width: float = 6.0
    camera_height: float = 1.6
    wall_top: float = 12.0
    sky_depth: float = 40.0
    sidewalk: float = 2.5
    seed: int = 7

    @property
    def view_distance(self) -> float:
        """How far a camera on the centre line sees straight ahead (to the outer façade), metres."""
        return math.sqrt((self.radius + self.half_width) ** 2 - self.radius**2)

    def lateral_of(self, center: np.ndarray) -> float:
        """Signed distance of a point from the centre line (positive: towards the outer, right-hand façade)."""
        return float(math.hypot(center[0] + self.radius, center[2]) - self.radius)

    def contains(self, center: np.ndarray, margin: float = 0.3) -> bool:
        """True when a camera centre stands in the street: ``margin`` metres from each façade, above the
        ground and below the roofs."""
        return (abs(self.lateral_of(center)) <= self.half_width - margin
                and -self.wall_top + margin <= center[1] <= self.camera_height - margin)


STREET = Street()


# ---------------------------------------------------------------------- textures


@lru_cache(maxsize=4)
def _photo(name: str) -> np.ndarray:
    """A bundled scikit-image photograph as float32 in [0, 1], high-pass normalised to mean 0.5."""
    import skimage.data

    import cv2

    grey = getattr(skimage.data, name)().astype(np.float32) / 255.0
    low = cv2.GaussianBlur(grey, (0, 0), 40)  # remove the photograph's uneven lighting: it tiles seamlessly
    return np.clip(grey - low + 0.5, 0.0, 1.0)


def _sample(texture: np.ndarray, a: np.ndarray, b: np.ndarray, metres: float) -> np.ndarray:
    """Bilinear, wrapped lookup of ``texture`` at surface coordinates ``(a, b)`` (one tile = ``metres``)."""
    import cv2

    n, count = texture.shape[0], a.size
    if count == 0:
        return np.zeros(0)
    width = 1024  # cv2.remap takes 2-D maps of fewer than 32767 columns: fold the points into rows
    rows = -(-count // width)
    maps = np.zeros((2, rows * width), np.float32)
    maps[0, :count], maps[1, :count] = a / metres * n - 0.5, b / metres * n - 0.5
    out = cv2.remap(texture, maps[0].reshape(rows, width), maps[1].reshape(rows, width), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_WRAP)
    return out.ravel()[:count].astype(np.float64)


@dataclass(frozen=True)
class _Facades:
    """One row of buildings along a façade: per building its start (metres of arc), width, tint,
    material, floor height, window spacing, width and offset, and door position."""

    start: np.ndarray
    width: np.ndarray
    tint: np.ndarray
    material: np.ndarray
    floor: np.ndarray
    spacing: np.ndarray
    window: np.ndarray
    offset: np.ndarray
    door: np.ndarray


@lru_cache(maxsize=8)
def _facades(street: Street, side: int) -> _Facades:
    rng = np.random.default_rng([street.seed, side])
    circumference = 2 * math.pi * (street.radius + (1 if side else -1) * street.half_width)
    widths = rng.uniform(4.0, 12.0, int(circumference / 4.0) + 2)
    start = -circumference / 2 + np.concatenate([[0.0], np.cumsum(widths)[:-1]])
    n = len(widths)
    palette = np.array([[196, 120, 92], [214, 196, 160], [150, 160, 170], [226, 214, 190], [170, 92, 72],
                        [120, 132, 110], [205, 170, 120], [236, 230, 220]], float)
    tint = palette[rng.integers(0, len(palette), n)] * rng.uniform(0.85, 1.1, (n, 1))
    spacing = rng.uniform(2.0, 3.6, n)
    return _Facades(start=start, width=widths, tint=tint, material=rng.integers(0, 2, n),
                    floor=rng.choice([3.0, 3.3, 3.6], n), spacing=spacing, window=spacing * rng.uniform(0.35, 0.6, n),
                    offset=rng.uniform(0.0, 1.0, n), door=rng.uniform(0.15, 0.85, n))


def _facade_colour(street: Street, side: int, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Colour of façade ``side`` (0 left, 1 right) at arc length ``u`` and height ``v`` above the ground."""
    f = _facades(street, side)
    i = np.clip(np.searchsorted(f.start, u, side="right") - 1, 0, len(f.start) - 1)
    local = u - f.start[i]
    brick = _sample(_photo("brick"), u, v, 2.0)
    plaster = 0.5 + 0.35 * (_sample(_photo("gravel"), u, v, 3.0) - 0.5)
    texture = np.where(f.material[i] == 0, brick, plaster)
    colour = f.tint[i] * (0.55 + 0.9 * texture)[:, None]
    # windows: on every floor above the ground floor, at the building's own spacing
    storey, height_in = np.divmod(v, f.floor[i])
    across = np.mod(local - f.offset[i] * f.spacing[i], f.spacing[i])
    inside = (local > 0.5) & (local < f.width[i] - 0.5)
    window = inside & (storey >= 1) & (height_in > 0.9) & (height_in < 2.4) & (across < f.window[i])
    frame = inside & (storey >= 1) & (height_in > 0.8) & (height_in < 2.5) & (across < f.window[i] + 0.1) & ~window
    glass = np.stack([40 + 30 * height_in / 2.4, 55 + 35 * height_in / 2.4, 75 + 40 * height_in / 2.4], -1)
    colour = np.where(frame[:, None], 235.0, colour)
    colour = np.where(window[:, None], glass, colour)
    # the ground floor: one door per building, and a dark plinth
    door_at = f.door[i] * f.width[i]
    door = (np.abs(local - door_at) < 0.6) & (v < 2.3)
    colour = np.where(door[:, None], np.array([70.0, 50.0, 38.0]) * (0.8 + 0.4 * texture[:, None]), colour)
    colour = np.where((v < 0.4)[:, None] & ~door[:, None], colour * 0.55, colour)
    # a gap between buildings (a downpipe) and a cornice under the roof line
    colour = np.where((local < 0.15)[:, None], colour * 0.5, colour)
    roof = street.camera_height + street.wall_top
    return np.where((v > roof - 0.5)[:, None], colour * 0.6, colour)


def _ground_colour(street: Street, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Colour of the ground at arc length ``u`` along the centre line and ``w`` metres right of it."""
    asphalt = 62 + 70 * (_sample(_photo("gravel"), u, w, 1.5) - 0.5)
    road = np.stack([asphalt, asphalt + 2, asphalt + 6], -1)
    dash = (np.abs(w) < 0.08) & (np.mod(u, 8.0) < 3.0)
    road = np.where(dash[:, None], 225.0, road)
    paving = 0.6 + 0.6 * (_sample(_photo("brick"), u, w, 1.2) - 0.5)
    walk = np.stack([180 * paving, 172 * paving, 160 * paving], -1)
    kerb = np.abs(np.abs(w) - (street.half_width - street.sidewalk)) < 0.12
    walk = np.where(kerb[:, None], 205.0, walk)
    return np.where((np.abs(w) >= street.half_width - street.sidewalk - 0.12)[:, None], walk, road)


@lru_cache(maxsize=1)
def _clouds() -> np.ndarray:
    """A smooth random cloud field over (elevation, azimuth), fixed seed: the same sky on every machine."""
    from scipy.ndimage import gaussian_filter

    field = gaussian_filter(np.random.default_rng(2024).random((96, 384)), (4, 8), mode="wrap")
    return (field - field.min()) / (field.max() - field.min())


def _sky_colour(directions: np.ndarray) -> np.ndarray:
    """Sky colour of world ray directions ``(3, N)``: a blue gradient with soft clouds (depends on direction only)."""
    from scipy.ndimage import map_coordinates

    x, y, z = directions
    elevation = np.arctan2(-y, np.hypot(x, z))  # y is down
    azimuth = np.arctan2(x, z)
    t = np.clip(elevation / 1.2, 0.0, 1.0)[:, None]
    colour = (1 - t) * np.array([214.0, 224.0, 236.0]) + t * np.array([86.0, 136.0, 204.0])
    field = _clouds()
    cover = map_coordinates(field, [np.clip(elevation, 0, 1.5) / 1.5 * (field.shape[0] - 1),
                                    (azimuth / (2 * math.pi) + 0.5) * field.shape[1]], order=1, mode="grid-wrap")
    alpha = np.clip((cover - 0.5) / 0.2, 0.0, 1.0)[:, None] * 0.9
    return (1 - alpha) * colour + alpha * np.array([240.0, 242.0, 246.0])


# ---------------------------------------------------------------------- rendering


def _cylinder_exit(q: np.ndarray, d: np.ndarray, r: float) -> np.ndarray:
    """Ray parameter where rays from ``q`` (inside the vertical cylinder of radius ``r``) leave it."""
    a = (d * d).sum(0)
    b = 2 * (q[:, None] * d).sum(0)
    c = float(q @ q) - r * r
    with np.errstate(divide="ignore", invalid="ignore"):
        return (-b + np.sqrt(np.maximum(b * b - 4 * a * c, 0))) / (2 * a)


def _cylinder_entry(q: np.ndarray, d: np.ndarray, r: float) -> np.ndarray:
    """Ray parameter where rays from ``q`` (outside the cylinder) first meet it; ``inf`` where they miss."""
    a = (d * d).sum(0)
    b = 2 * (q[:, None] * d).sum(0)
    c = float(q @ q) - r * r
    disc = b * b - 4 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (-b - np.sqrt(np.where(disc >= 0, disc, 0))) / (2 * a)
    return np.where((disc >= 0) & (s > 1e-9), s, np.inf)


def render(pose: np.ndarray, K: np.ndarray, shape: tuple[int, int], street: Street = STREET,
           supersample: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Image (uint8) and z-depth seen by a camera with world-to-camera ``pose`` (4x4) in ``street``.

    Colours are averaged over ``supersample`` x ``supersample`` rays per pixel
    (anti-aliasing); the depth is that of the pixel-centre ray. Sky pixels have
    depth ``street.sky_depth``.
    """
    if supersample > 1:
        import cv2

        k = supersample
        K_fine = np.diag([k, k, 1.0]) @ K
        K_fine[0, 2], K_fine[1, 2] = k * K[0, 2] + (k - 1) / 2, k * K[1, 2] + (k - 1) / 2
        fine, _ = render(pose, K_fine, (shape[0] * k, shape[1] * k), street, supersample=1)
        _, depth = render(pose, K, shape, street, supersample=1)
        return cv2.resize(fine, (shape[1], shape[0]), interpolation=cv2.INTER_AREA), depth
    h, w = shape
    R, t = pose[:3, :3], pose[:3, 3]
    center = -R.T @ t
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rays_cam = np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(h * w)])
    rays = R.T @ rays_cam
    q = np.array([center[0] + street.radius, center[2]])  # horizontal position about the street's axis
    d = rays[[0, 2]]
    with np.errstate(divide="ignore", invalid="ignore"):
        ground = np.where(rays[1] > 0, (street.camera_height - center[1]) / rays[1], np.inf)
    walls = np.stack([_cylinder_entry(q, d, street.radius - street.half_width),
                      _cylinder_exit(q, d, street.radius + street.half_width)])
    side = np.argmin(walls, 0)
    s_wall = walls[side, np.arange(h * w)]
    wall_y = center[1] + s_wall * rays[1]
    s_wall = np.where(wall_y >= -street.wall_top, s_wall, np.inf)  # above the roofs: the sky
    hit_wall = s_wall < ground
    hit_ground = ~hit_wall & np.isfinite(ground)
    sky = ~hit_wall & ~hit_ground
    colour = np.empty((h * w, 3))
    p = center[:, None] + s_wall[hit_wall] * rays[:, hit_wall]
    for wall in (0, 1):
        on = side[hit_wall] == wall
        r = street.radius + (1 if wall else -1) * street.half_width
        arc = np.arctan2(p[2, on], p[0, on] + street.radius) * r
        colour[np.flatnonzero(hit_wall)[on]] = _facade_colour(street, wall, arc, street.camera_height - p[1, on])
    g = center[:, None] + ground[hit_ground] * rays[:, hit_ground]
    along = np.arctan2(g[2], g[0] + street.radius) * street.radius
    colour[hit_ground] = _ground_colour(street, along, np.hypot(g[0] + street.radius, g[2]) - street.radius)
    colour[sky] = _sky_colour(rays[:, sky])
    s = np.where(hit_wall, s_wall, np.where(hit_ground, ground, street.sky_depth / rays_cam[2]))
    depth = (s * rays_cam[2]).reshape(h, w)
    return np.clip(np.round(colour), 0, 255).astype(np.uint8).reshape(h, w, 3), depth


def traverse_pose(along: float, lateral: float = 0.0, yaw_deg: float = 0.0, street: Street = STREET) -> np.ndarray:
    """World-to-camera pose of a camera ``along`` metres down the street's centre line, ``lateral`` metres to
    its right (towards the outer façade), looking along the street, turned right by ``yaw_deg``."""
    theta = along / street.radius
    position = np.array([-street.radius + (street.radius + lateral) * math.cos(theta), 0.0,
                         (street.radius + lateral) * math.sin(theta)])
    a = math.radians(yaw_deg) - theta  # the street bends left: the heading turns with it
    R = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ position
    return T


STEP = 0.3  # metres between places along the street
QUERY_LATERAL, QUERY_YAW = 0.25, 2.0  # the query traverse: 0.25 m right of the centre line, turned 2 degrees right
SHAPE = (120, 160)


def place_pose(index: int, lateral: float = 0.0, yaw_deg: float = 0.0, street: Street = STREET) -> np.ndarray:
    """Pose of the camera at place ``index`` of a traverse ``lateral`` metres right of the centre line."""
    return traverse_pose(index * STEP, lateral, yaw_deg, street)


def write_street_images(folder: str | Path, n: int = 200, lateral: float = QUERY_LATERAL, yaw_deg: float = QUERY_YAW,
                        shape: tuple[int, int] = SHAPE, street: Street = STREET) -> dict[str, list[Path]]:
    """Render a two-traverse dataset of the street into ``folder``; returns the image paths per side.

    Reference image ``i`` is taken at place ``i`` (``i * STEP`` metres down the
    centre line), query ``i`` at the same place, ``lateral`` metres to the right
    and turned by ``yaw_deg``; each image's true depth is written beside it
    (``depth/<side>/<i>.npy``, :func:`true_depth`). Images already there are kept.
    :func:`nvslib.datasets.write_street_dataset` gives the :class:`~nvslib.datasets.Dataset`.
    """
    from .synthesis import DEFAULT_FOVY_DEG, intrinsics

    folder = Path(folder)
    K = intrinsics(shape[1], shape[0], DEFAULT_FOVY_DEG)
    paths: dict[str, list[Path]] = {"reference": [], "query": []}
    for side, (x, yaw) in {"reference": (0.0, 0.0), "query": (lateral, yaw_deg)}.items():
        (folder / side).mkdir(parents=True, exist_ok=True)
        (folder / "depth" / side).mkdir(parents=True, exist_ok=True)
        for i in range(n):
            path = folder / side / f"{i:04d}.png"
            if not path.exists():
                image, depth = render(place_pose(i, x, yaw, street), K, shape, street)
                np.save(folder / "depth" / side / f"{i:04d}.npy", depth.astype(np.float32))
                Image.fromarray(image).save(path)
            paths[side].append(path)
    return paths


def true_depth(image_path: str | Path) -> np.ndarray:
    """The exact depth of an image of :func:`write_street_dataset` (float64, metres)."""
    from .errors import DatasetError

    image_path = Path(image_path)
    sidecar = image_path.parent.parent / "depth" / image_path.parent.name / f"{image_path.stem}.npy"
    if not sidecar.is_file():
        raise DatasetError(f"no true depth for {image_path}: expected {sidecar} (written by scenes.write_street_dataset; "
                           "delete the dataset folder to render it again)")
    return np.load(sidecar).astype(np.float64)


def exact_view(index: int, motion, lateral: float = 0.0, yaw_deg: float = 0.0, shape: tuple[int, int] = SHAPE,
               street: Street = STREET) -> np.ndarray:
    """The exact image from place ``index``'s camera (on a traverse ``lateral`` m right, turned ``yaw_deg``)
    moved by ``motion`` (a :class:`~nvslib.synthesis.Motion`, or an orbit about the true mean depth)."""
    from .synthesis import DEFAULT_FOVY_DEG, intrinsics, relative_pose

    K = intrinsics(shape[1], shape[0], DEFAULT_FOVY_DEG)
    source = place_pose(index, lateral, yaw_deg, street)
    pivot = float(render(source, K, shape, street, supersample=1)[1].mean())
    return render(relative_pose(motion, pivot) @ source, K, shape, street)[0]


# ---------------------------------------------------------------------- the ground plane


def _ground_texture(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A smooth colour texture on plane coordinates in metres (periods 1-5 m)."""
    r = 128 + 60 * np.sin(2.1 * a + 0.3) * np.cos(1.7 * b) + 40 * np.sin(5.3 * a + 3.1 * b)
    g = 128 + 70 * np.cos(1.3 * a - 2.2 * b + 1.0)
    bl = 128 + 50 * np.sin(3.7 * b + 0.5) + 30 * np.cos(4.1 * a)
    return np.clip(np.stack([r, g, bl], -1), 0, 255)


def ground_scene(shape: tuple[int, int] = (240, 320), fovy_deg: float = 60.0, camera_height: float = 1.6,
                 far: float = 30.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A level camera ``camera_height`` above textured ground, a textured backdrop at depth ``far``.

    Returns the image (uint8), its exact depth, and the mask of ground pixels.
    """
    from .synthesis import intrinsics

    h, w = shape
    K = intrinsics(w, h, fovy_deg)
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rx, ry = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]
    with np.errstate(divide="ignore"):
        ground_z = np.where(ry > 0, camera_height / ry, np.inf)
    ground = ground_z < far
    depth = np.where(ground, ground_z, far)
    colour = np.where(ground[..., None], _ground_texture(rx * depth, depth), _ground_texture(rx * far / 3, ry * far / 3))
    return np.round(colour).astype(np.uint8), depth, ground


def ground_truth_view(image: np.ndarray, ground: np.ndarray, pose: np.ndarray, K: np.ndarray,
                      camera_height: float = 1.6) -> tuple[np.ndarray, np.ndarray]:
    """The exact view of the ground from ``pose``: the plane-induced homography ``K (R + t n^T / d) K^-1``.

    Returns the image and the mask of target pixels that see the ground,
    eroded by one pixel (off the horizon and the image border, where a
    bilinear sample mixes in what is not ground).
    """
    import cv2

    h, w = ground.shape
    normal = np.array([0.0, 1.0, 0.0])  # OpenCV axes: the ground is y = camera_height
    H = K @ (pose[:3, :3] + np.outer(pose[:3, 3], normal) / camera_height) @ np.linalg.inv(K)
    truth = cv2.warpPerspective(image, H, (w, h), flags=cv2.INTER_LINEAR)
    seen = cv2.warpPerspective(ground.astype(np.uint8), H, (w, h), flags=cv2.INTER_NEAREST)
    return truth, cv2.erode(seen, np.ones((3, 3), np.uint8)) > 0
