"""The viewpoint model shared by every synthesizer (GenWarp's own camera model).

Frames are OpenCV's: x right, y down, z forward. The source camera sits at the
origin and looks at a pivot on its optical axis at the image's mean depth
``d``. The new camera sits at spherical coordinates ``(azimuth, elevation,
d + radius)`` around the pivot and looks at it, without roll:

* positive azimuth moves the camera to its right (it then looks left, at the pivot),
* positive elevation raises the camera (it then looks down),
* positive radius moves it further from the pivot (backwards).

This is GenWarp's convention (``genwarp/ops.py``: ``sph2cart`` in a z-up,
y-right, x-back world, ``camera_lookat(eye + at, at, z_up)``), expressed in
OpenCV axes; :func:`opengl_relative_view` gives GenWarp's own matrix.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import ConfigError

# GenWarp's example notebook (sony/genwarp examples/genwarp_inference.ipynb at b5c228a): focal_length_mm = 19
# ("35mm full frame equivalent") through genwarp.ops.focal_length_to_fov(19, 24.): about 64.6 degrees. The paper
# states no field of view; nvslib takes GenWarp's example default.
DEFAULT_FOVY_DEG = math.degrees(2 * math.atan(24.0 / 19.0 / 2.0))  # ~64.6 degrees
MAX_ABS_AZIMUTH = 180.0
MAX_ABS_ELEVATION = 89.0


@dataclass(frozen=True)
class Viewpoint:
    """A novel viewpoint relative to the source camera.

    Parameters
    ----------
    azimuth
        Degrees around the pivot; positive = camera moves to its right.
    elevation
        Degrees above the source camera's horizontal plane; positive = camera
        higher, looking down.
    radius
        Offset added to the pivot distance, in the depth map's units;
        positive = further away.
    """

    azimuth: float = 0.0
    elevation: float = 0.0
    radius: float = 0.0

    def __post_init__(self) -> None:
        for label, value in (("azimuth", self.azimuth), ("elevation", self.elevation), ("radius", self.radius)):
            if not math.isfinite(value):
                raise ConfigError(f"viewpoint {label} must be a finite number, got {value!r}")
        if abs(self.azimuth) > MAX_ABS_AZIMUTH:
            raise ConfigError(f"azimuth {self.azimuth} deg is outside [-180, 180]")
        if abs(self.elevation) > MAX_ABS_ELEVATION:
            raise ConfigError(f"elevation {self.elevation} deg is outside [-89, 89] (the look-at has no roll there)")

    @property
    def is_zero(self) -> bool:
        """True when the viewpoint is the source camera itself."""
        return self.azimuth == 0 and self.elevation == 0 and self.radius == 0

    def as_dict(self) -> dict[str, float]:
        """``{"azimuth", "elevation", "radius"}`` as floats (tables, cache keys)."""
        return {"azimuth": float(self.azimuth), "elevation": float(self.elevation), "radius": float(self.radius)}

    def pose(self, pivot_depth: float) -> np.ndarray:
        """The 4x4 world-to-camera pose of the new camera, orbiting a pivot ``pivot_depth`` ahead of the source."""
        return orbit_pose(self, pivot_depth)


@dataclass(frozen=True)
class Motion:
    """A move of the camera in its own frame: ``right`` and ``forward`` metres, then a turn of ``yaw``
    degrees to the right (no pivot: what a robot on a street does, unlike the paper's orbit).

    Accepted wherever a :class:`Viewpoint` is (``Synthesizer.synthesize``, :func:`relative_pose`).
    """

    right: float = 0.0
    forward: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for label, value in (("right", self.right), ("forward", self.forward), ("yaw", self.yaw)):
            if not math.isfinite(value):
                raise ConfigError(f"motion {label} must be a finite number, got {value!r}")
        if abs(self.yaw) > MAX_ABS_AZIMUTH:
            raise ConfigError(f"yaw {self.yaw} deg is outside [-180, 180]")

    @property
    def is_zero(self) -> bool:
        """True when the motion leaves the camera where it is."""
        return self.right == 0 and self.forward == 0 and self.yaw == 0

    def as_dict(self) -> dict[str, float]:
        """``{"right", "forward", "yaw"}`` as floats (tables, cache keys)."""
        return {"right": float(self.right), "forward": float(self.forward), "yaw": float(self.yaw)}

    def pose(self, pivot_depth: float = 0.0) -> np.ndarray:
        """The 4x4 world-to-camera pose of the moved camera (``pivot_depth`` unused: a motion has no pivot)."""
        a = math.radians(self.yaw)
        R = np.array([[math.cos(a), 0.0, -math.sin(a)], [0.0, 1.0, 0.0], [math.sin(a), 0.0, math.cos(a)]])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = -R @ np.array([self.right, 0.0, self.forward])
        return T


@dataclass(frozen=True)
class Lift:
    """A climb of the camera: ``up`` metres straight up (against its own y axis, the image's down), then pitched
    down by ``pitch`` degrees about its own x axis (no pivot: a ground robot's image raised to a drone's height).

    Accepted wherever a :class:`Viewpoint` is (``Synthesizer.synthesize``, :func:`relative_pose`).
    """

    up: float = 0.0
    pitch: float = 0.0

    def __post_init__(self) -> None:
        for label, value in (("up", self.up), ("pitch", self.pitch)):
            if not math.isfinite(value):
                raise ConfigError(f"lift {label} must be a finite number, got {value!r}")
        if not 0 <= self.pitch <= MAX_ABS_ELEVATION:
            raise ConfigError(f"lift pitch {self.pitch} deg is outside [0, {MAX_ABS_ELEVATION:g}] (down from level)")

    @property
    def is_zero(self) -> bool:
        """True when the camera stays where it is."""
        return self.up == 0 and self.pitch == 0

    def as_dict(self) -> dict[str, float]:
        """``{"up", "pitch"}`` as floats (tables, cache keys)."""
        return {"up": float(self.up), "pitch": float(self.pitch)}

    def pose(self, pivot_depth: float = 0.0) -> np.ndarray:
        """The 4x4 world-to-camera pose of the raised, pitched camera (``pivot_depth`` unused: a lift has no pivot)."""
        p = math.radians(self.pitch)
        R = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(p), -math.sin(p)], [0.0, math.sin(p), math.cos(p)]])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = -R @ np.array([0.0, -self.up, 0.0])
        return T


@dataclass(frozen=True)
class Level:
    """A viewpoint-change level: ranges of angle (degrees) and radius (depth units)."""

    angle: tuple[float, float]
    radius: tuple[float, float]


LEVELS: dict[str, Level] = {
    "small": Level(angle=(0, 5), radius=(0.01, 0.10)),
    "medium": Level(angle=(5, 10), radius=(0.11, 0.20)),
    "large": Level(angle=(10, 20), radius=(0.21, 0.30)),
}


def _whole_degrees(rng: np.random.Generator, low: float, high: float, n: int) -> np.ndarray:
    return rng.integers(int(low), int(high) + 1, n).astype(float)


def _radius_steps(rng: np.random.Generator, low: float, high: float, n: int) -> np.ndarray:
    steps = np.arange(round(low * 100), round(high * 100) + 1)
    return rng.choice(steps, n) / 100.0


def _paper(rng, level: Level, n: int) -> list[Viewpoint]:
    az = _whole_degrees(rng, *level.angle, n)
    el = _whole_degrees(rng, *level.angle, n)
    r = _radius_steps(rng, *level.radius, n)
    return [Viewpoint(a, e, d) for a, e, d in zip(az, el, r)]


def _elevation_only(rng, level: Level, n: int) -> list[Viewpoint]:
    el = _whole_degrees(rng, *level.angle, n)
    r = _radius_steps(rng, *level.radius, n)
    return [Viewpoint(0.0, e, d) for e, d in zip(el, r)]


def _signed(rng, level: Level, n: int) -> list[Viewpoint]:
    views = _paper(rng, level, n)
    signs = rng.choice([-1.0, 1.0], (n, 2))
    return [Viewpoint(v.azimuth * s[0], v.elevation * s[1], v.radius) for v, s in zip(views, signs)]


PRESETS: dict[str, Callable[[np.random.Generator, Level, int], list[Viewpoint]]] = {
    "paper": _paper,
    "elevation-only": _elevation_only,
    "signed": _signed,
}
"""How viewpoints are drawn for a level.

* ``paper``: azimuth and elevation drawn independently from the whole degrees of
  the level's range (the paper writes ``{0, ..., 5}``), radius from its 0.01
  steps; signs are not randomised (the paper states non-negative ranges), so
  every view moves right and up.
* ``elevation-only``: azimuth fixed at 0, elevation from whole degrees, radius
  from 0.01 steps: the camera only rises and backs off. nvslib's variant, to
  separate elevation from azimuth; the paper's generation notebook (``VPR.ipynb``,
  which its README says is copied into GenWarp's examples) is not in any public
  copy, so which of these it drew cannot be checked.
* ``signed``: as ``paper``, with independent random signs on both angles.
"""


def sample_viewpoints(level: str, n: int, rng: np.random.Generator | int, preset: str = "paper") -> list[Viewpoint]:
    """Draw ``n`` viewpoints of a level (``small``, ``medium``, ``large``).

    ``rng`` is a :class:`numpy.random.Generator` or an integer seed. For draws
    that must not depend on how many are taken (nested injections), use
    :func:`viewpoint_for`, which gives slot ``i`` its own generator.
    """
    if level not in LEVELS:
        raise ConfigError(f"unknown level {level!r}; choose one of {', '.join(LEVELS)}")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if n < 0:
        raise ConfigError(f"n must be >= 0, got {n}")
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    return PRESETS[preset](rng, LEVELS[level], n)


def viewpoint_for(level: str, seed: int, index: int, preset: str = "paper") -> Viewpoint:
    """The viewpoint of injection slot ``index`` for ``seed``: independent of how many slots are drawn."""
    return sample_viewpoints(level, 1, np.random.default_rng([seed, index]), preset)[0]


# ------------------------------------------------------------------ geometry


def intrinsics(width: int, height: int, fovy_deg: float = DEFAULT_FOVY_DEG) -> np.ndarray:
    """Pinhole ``K`` with square pixels, principal point at the image centre.

    Pixel ``(u, v)`` has its centre at integer coordinates, so the centre of the
    image is ``((width - 1) / 2, (height - 1) / 2)``.
    """
    if not 1.0 <= fovy_deg <= 170.0:
        raise ConfigError(f"fovy_deg must be in [1, 170], got {fovy_deg}")
    f = (height / 2.0) / math.tan(math.radians(fovy_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def camera_center(viewpoint: Viewpoint, pivot_depth: float) -> np.ndarray:
    """Centre of the new camera in the source camera's frame."""
    a, e = math.radians(viewpoint.azimuth), math.radians(viewpoint.elevation)
    rho = pivot_depth + viewpoint.radius
    pivot = np.array([0.0, 0.0, pivot_depth])
    return pivot + rho * np.array([math.sin(a) * math.cos(e), -math.sin(e), -math.cos(a) * math.cos(e)])


def look_at(center: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World-to-camera rotation (rows: camera x, y, z) looking from ``center`` at ``target``, no roll."""
    forward = target - center
    forward = forward / np.linalg.norm(forward)
    down = np.array([0.0, 1.0, 0.0])
    right = np.cross(down, forward)
    right = right / np.linalg.norm(right)
    return np.stack([right, np.cross(forward, right), forward])


@runtime_checkable
class CameraMove(Protocol):
    """A view's camera move from its source image, the one type every runner takes (the injection grid, the
    extra-views study, the view cache, ``Synthesizer.synthesize``): the paper's orbit about a pivot
    (:class:`Viewpoint`), a robot's move on the street (:class:`Motion`) or a climb (:class:`Lift`), each a frozen
    dataclass with these."""

    @property
    def is_zero(self) -> bool:
        """True when the camera stays where the source image was taken."""

    def as_dict(self) -> dict[str, float]:
        """The move's fields as floats (tables, cache keys)."""

    def pose(self, pivot_depth: float) -> np.ndarray:
        """The 4x4 world-to-camera pose of the moved camera (``pivot_depth``: the orbit's pivot, where it has one)."""


def relative_pose(viewpoint: CameraMove, pivot_depth: float) -> np.ndarray:
    """4x4 matrix mapping points in the source camera frame to the new camera frame.

    ``viewpoint`` is an orbit (:class:`Viewpoint`, about the pivot at ``pivot_depth``)
    or a :class:`Motion` (a translation and turn of the camera, which ignores the pivot).
    """
    return viewpoint.pose(pivot_depth)


def orbit_pose(viewpoint: Viewpoint, pivot_depth: float) -> np.ndarray:
    """:func:`relative_pose` of an orbit: the camera on its sphere about the pivot, looking at it."""
    if not (math.isfinite(pivot_depth) and pivot_depth > 0):
        raise ConfigError(f"pivot depth must be positive and finite, got {pivot_depth}")
    if pivot_depth + viewpoint.radius <= 0:
        raise ConfigError(f"radius {viewpoint.radius} puts the camera at or behind the pivot (depth {pivot_depth:.3g})")
    center = camera_center(viewpoint, pivot_depth)
    R = look_at(center, np.array([0.0, 0.0, pivot_depth]))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ center
    return T


OPENCV_TO_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])


def opengl_relative_view(viewpoint: Viewpoint, pivot_depth: float) -> np.ndarray:
    """GenWarp's ``rel_view_mtx`` (OpenGL camera axes: x right, y up, z back)."""
    return OPENCV_TO_OPENGL @ relative_pose(viewpoint, pivot_depth) @ OPENCV_TO_OPENGL


def opengl_projection(fovy_deg: float, aspect_wh: float, near: float = 0.01, far: float = 100.0) -> np.ndarray:
    """GenWarp's ``get_projection_matrix`` (its y axis flipped for nvdiffrast)."""
    t = math.tan(math.radians(fovy_deg) / 2.0)
    P = np.zeros((4, 4))
    P[0, 0] = 1.0 / (t * aspect_wh)
    P[1, 1] = -1.0 / t
    P[2, 2] = -(far + near) / (far - near)
    P[2, 3] = -2.0 * far * near / (far - near)
    P[3, 2] = -1.0
    return P
