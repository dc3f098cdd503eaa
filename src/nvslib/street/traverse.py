"""The town's two traverses as a place-recognition dataset: places 3 m apart along the route, a reference traverse
on the centre line in the day's light, a query traverse a lane to the right at another time of day with a small
yaw jitter per place, and held-out places beyond the dataset's for distractors.

Why 3 m: the paper's datasets have frames metres apart (GardensPoint's walk, StLucia's drive), and 3 m keeps
neighbouring places alike but not the same (perceptual aliasing) while 200 places cover 600 m of varied street.
The tolerance: ``gt_soft`` holds the places within 24 m, the paper's ±8 rows at this spacing (and about the 25 m
radius VPR benchmarks use for a true match); ``gt_hard`` the place itself.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image

from .layout import GROUND_Y, TownSpec
from .renderer import camera_pose, depth_map, image_of, render, scene_of
from .shading import DAY, Condition, condition

SPACING = 3.0  # metres between places
START = 45.0  # the first place, metres along the route (buildings behind it too)
PLACES = 200
HELD_OUT = 100  # places after the dataset's: images of the town that are in no database
SOFT_ROWS = 8  # gt_soft: +/- 8 places = 24 m
QUERY_LATERAL = 1.0  # the query traverse: this many metres right of the centre line (a lane's width apart)
QUERY_STRENGTH = 0.5  # its light: this far from the day's towards dusk (nvslib.street.shading.condition); benchmarks/street.py
YAW_JITTER = 3.0  # degrees: the query camera's heading wanders by up to this much, per place
SHAPE = (120, 160)
SEED = 5  # the query traverse's jitter
AIM_AHEAD = 15.0  # metres: a camera raised above a place pitches down to look at the point this far ahead at the
# ground camera's eye height (level at the ground camera's own height; 57 deg down at 25 m, where the road still runs
# up the image and the sky has left it)


def along(index: int) -> float:
    """Metres along the route of place ``index``."""
    return START + index * SPACING


def query_yaw(index: int) -> float:
    """The query camera's yaw at place ``index`` (degrees, uniform in +/- :data:`YAW_JITTER`, from (SEED, index))."""
    return float(np.random.default_rng([SEED, index]).uniform(-YAW_JITTER, YAW_JITTER))


def place_pose(index: int, lateral: float = 0.0, yaw_deg: float = 0.0, spec: TownSpec = TownSpec()) -> np.ndarray:
    """World-to-camera pose at place ``index``, ``lateral`` metres right of the centre line, turned ``yaw_deg``."""
    return traverse_pose(along(index), lateral, yaw_deg, spec)


def traverse_pose(s: float, lateral: float = 0.0, yaw_deg: float = 0.0, spec: TownSpec = TownSpec()) -> np.ndarray:
    """World-to-camera pose of a camera ``s`` metres along the route, ``lateral`` metres right of it, looking
    along it, turned right by ``yaw_deg``."""
    town, _ = scene_of(spec)
    xz, heading = town.route.frame(s, lateral)
    return camera_pose(xz, float(heading), yaw_deg)


def climb(altitude: float):
    """The :class:`~nvslib.synthesis.Lift` that takes a camera at the ground camera's height (:data:`GROUND_Y` above
    the road) to ``altitude`` metres above the road: up by the difference, pitched down to look at the point
    :data:`AIM_AHEAD` metres ahead at the ground camera's eye height (rounded: 1 mm, 0.01 deg)."""
    from ..errors import ConfigError
    from ..synthesis import Lift

    up = float(altitude) - GROUND_Y
    if not up >= 0:
        raise ConfigError(f"altitude {altitude!r} m is below the ground camera's own height ({GROUND_Y} m above the road)")
    return Lift(round(up, 3), round(math.degrees(math.atan2(up, AIM_AHEAD)), 2))


def aerial_pose(index: int, altitude: float) -> np.ndarray:
    """World-to-camera pose of the aerial camera of place ``index``: above the reference camera (the centre line),
    ``altitude`` metres above the road, pitched down by :func:`climb`'s rule."""
    return climb(altitude).pose() @ place_pose(index)


def intrinsics_of(shape=SHAPE) -> np.ndarray:
    """The town camera's 3x3 intrinsics for an image of ``shape`` (rows, columns), at the synthesizers' default
    vertical field of view."""
    from ..synthesis import DEFAULT_FOVY_DEG, intrinsics

    return intrinsics(shape[1], shape[0], DEFAULT_FOVY_DEG)


def _write(path: Path, pose, light: Condition, shape, depth_folder: Path) -> None:
    if path.exists():
        return
    image, depth = render(pose, intrinsics_of(shape), shape, light)
    np.save(depth_folder / f"{path.stem}.npy", depth.astype(np.float32))
    Image.fromarray(image).save(path)


def write_images(folder: str | Path, n: int = PLACES, lateral: float = QUERY_LATERAL, strength: float = QUERY_STRENGTH,
                 held_out: int = HELD_OUT, shape=SHAPE, sides=("reference", "query", "held_out"),
                 n_jobs: int = 1) -> dict[str, list[Path]]:
    """Render the town's traverses into ``folder`` (images already there are kept); returns the paths per side.
    ``n_jobs`` processes (joblib) render the missing images: each is rendered on its own, the same bits as one.

    ``reference/i.png``: place ``i`` on the centre line, the day's light; ``query/i.png``: place ``i``, ``lateral``
    metres right, turned by :func:`query_yaw`, in the light of :func:`~nvslib.street.shading.condition` ``(strength)``;
    ``held_out/i.png``: places ``n .. n + held_out - 1`` as references (day, centre line): images of the town in no
    database, for distractors. Each image's true depth is written beside it (``depth/<side>/<i>.npy``, :func:`true_depth`).
    """
    folder = Path(folder)
    light = condition(strength)
    plan = {"reference": [(i, place_pose(i), DAY) for i in range(n)],
            "query": [(i, place_pose(i, lateral, query_yaw(i)), light) for i in range(n)],
            "held_out": [(i, place_pose(n + i), DAY) for i in range(held_out)]}
    paths: dict[str, list[Path]] = {}
    todo = []
    for side in sides:
        (folder / side).mkdir(parents=True, exist_ok=True)
        (folder / "depth" / side).mkdir(parents=True, exist_ok=True)
        paths[side] = [folder / side / f"{i:04d}.png" for i, _, _ in plan[side]]
        todo += [(path, pose, side_light, shape, folder / "depth" / side)
                 for path, (_, pose, side_light) in zip(paths[side], plan[side]) if not path.exists()]
    if n_jobs != 1 and len(todo) > 1:
        from joblib import Parallel, delayed

        Parallel(n_jobs=n_jobs)(delayed(_write)(*job) for job in todo)
    else:
        for job in todo:
            _write(*job)
    return paths


def true_depth(image_path: str | Path) -> np.ndarray:
    """The exact depth of an image written by :func:`write_images` (float64, metres)."""
    from ..errors import DatasetError

    image_path = Path(image_path)
    sidecar = image_path.parent.parent / "depth" / image_path.parent.name / f"{image_path.stem}.npy"
    if not sidecar.is_file():
        raise DatasetError(f"no true depth for {image_path}: expected {sidecar} (written by nvslib.street.write_images; "
                           "delete the dataset folder to render it again)")
    return np.load(sidecar).astype(np.float64)


def exact_view(index: int, motion, lateral: float = 0.0, yaw_deg: float = 0.0, light: Condition = DAY,
               shape=SHAPE) -> np.ndarray:
    """The exact image from place ``index``'s camera (``lateral`` m right, turned ``yaw_deg``) moved by ``motion`` (a
    :class:`~nvslib.synthesis.Motion` or :class:`~nvslib.synthesis.Lift`, or an orbit about the true mean depth),
    under ``light``."""
    from ..synthesis import Viewpoint, relative_pose

    K = intrinsics_of(shape)
    source = place_pose(index, lateral, yaw_deg)
    pivot = _mean_depth(index, lateral, yaw_deg, tuple(shape)) if isinstance(motion, Viewpoint) else 0.0
    return image_of(relative_pose(motion, pivot) @ source, K, shape, light)


@lru_cache(maxsize=1024)
def _mean_depth(index: int, lateral: float, yaw_deg: float, shape: tuple[int, int]) -> float:
    """The mean true depth of place ``index``'s camera: the orbit pivot of every view made from it."""
    return float(depth_map(place_pose(index, lateral, yaw_deg), intrinsics_of(shape), shape).mean())


def contains(center: np.ndarray, margin: float = 0.3, spec: TownSpec = TownSpec()) -> bool:
    """True when a camera centre stands in the open: at least ``margin`` above the ground, below the tallest roof,
    and at least ``margin`` from the inside of every object (a building, a car, a tree's trunk or crown)."""
    from .layout import PRISM

    town, scene = scene_of(spec)
    p = town.primitives
    if not (p.y_top.min() < center[1] < GROUND_Y - margin):
        return False
    height = (p.y_top - margin <= center[1]) & (center[1] <= p.y_bottom + margin)
    planes = scene.planes
    in_prism = np.all((planes[:, :, :2] * center[[0, 2]]).sum(-1) <= planes[:, :, 2] + margin, axis=1)
    near_round = np.hypot(p.centre[:, 0] - center[0], p.centre[:, 2] - center[2]) < p.radius + margin
    inside = height & np.where(p.kind == PRISM, in_prism, near_round)
    return not inside.any()


def scene_prior(spec: TownSpec = TownSpec()) -> dict:
    """The box prior of the warp synthesizer that this town's traverses resemble, from the spec's means: façades
    2 x (half the mean road + sidewalk + mean setback) apart and of the mean height, the view closed 40 m ahead."""
    width = 2 * (np.mean(spec.road) / 2 + spec.sidewalk + np.mean(spec.setback))
    return {"width": round(float(width), 1), "height": None, "camera_height": GROUND_Y, "far": 40.0,
            "wall_height": round(float(np.mean(spec.building_height)), 1)}
