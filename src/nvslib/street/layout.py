"""The rendered town's geometry, laid out from a seed: a route of straights and bends both ways with junctions,
and along it buildings of varied width, height and setback with gaps, side streets, trees, lamp posts, signs and
parked cars. Everything is a primitive the ray caster (:mod:`nvslib.street.raycast`) intersects exactly.

Axes are OpenCV's (x right, y down, z forward); the ground is the plane ``y = GROUND_Y`` (a camera at ``y = 0``
stands 1.6 m above it). The route starts at the origin heading along +z; a heading ``theta`` points along
``(sin theta, cos theta)`` in (x, z) and a positive curvature turns right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

GROUND_Y = 1.6  # the ground, metres below a camera at y = 0 (the traverses' camera height)

# primitive kinds (the ray caster's codes)
PRISM, CYLINDER, SPHERE = 0, 1, 2
# materials (the shader's codes)
FACADE, SIDE_WALL, ROOF, CAR, TRUNK, CANOPY, POLE, SIGN, BACKDROP = range(9)


@dataclass(frozen=True)
class TownSpec:
    """What the town is made of, in metres; ``seed`` lays it out."""

    length: float = 1000.0  # route length
    seed: int = 11
    road: tuple[float, float] = (6.0, 9.0)  # carriageway width, drawn per straight or bend
    sidewalk: float = 2.5
    building_width: tuple[float, float] = (5.0, 14.0)
    building_height: tuple[float, float] = (6.0, 21.0)
    setback: tuple[float, float] = (0.0, 3.0)
    gap_chance: float = 0.12
    junction_every: tuple[float, float] = (90.0, 180.0)  # route length between side streets
    tree_spacing: tuple[float, float] = (8.0, 22.0)
    lamp_spacing: tuple[float, float] = (18.0, 30.0)
    car_chance: float = 0.45  # per 6 m of kerb
    designs: int = 10  # a catalogue of façade designs (tint, material, floors, windows) that buildings repeat...
    repeat_chance: float = 0.55  # ...this often: places that look alike (perceptual aliasing)


@dataclass
class Route:
    """The centre line sampled every ``step`` metres: positions ``(n, 2)`` as (x, z), headings, road half-widths."""

    step: float
    xz: np.ndarray
    heading: np.ndarray
    half_road: np.ndarray
    segments: list = field(default_factory=list)  # (start s, length, curvature, half road) per piece

    @property
    def last_index(self) -> float:
        """The largest fractional sample index :meth:`at` reads (just below the last sample, so ``lo + 1`` exists)."""
        return len(self.xz) - 1.000001

    def at(self, s: float | np.ndarray):
        """Position (x, z), heading and road half-width at arc length ``s`` (linear between samples)."""
        i = np.clip(np.asarray(s, float) / self.step, 0, self.last_index)
        lo = np.floor(i).astype(int)
        f = i - lo
        xz = self.xz[lo] * (1 - f)[..., None] + self.xz[lo + 1] * f[..., None]
        heading = self.heading[lo] * (1 - f) + self.heading[lo + 1] * f
        return xz, heading, self.half_road[lo]

    def frame(self, s, lateral):
        """The point ``lateral`` metres right of the centre line at ``s``, and the heading there."""
        xz, heading, _ = self.at(s)
        right = np.stack([np.cos(heading), -np.sin(heading)], -1)
        return xz + np.asarray(lateral)[..., None] * right, heading


def lay_route(spec: TownSpec, rng: np.random.Generator, step: float = 0.25) -> Route:
    """Straights and bends both ways, the heading kept within 100 degrees of the start so the route never meets
    itself; each piece has its own road width."""
    pieces, total, heading, turn = [], 0.0, 0.0, 1.0
    while total < spec.length:
        half_road = rng.uniform(*spec.road) / 2
        if rng.random() < 0.45:
            length, curvature = rng.uniform(15.0, 45.0), 0.0
        else:
            radius, angle = rng.uniform(25.0, 70.0), math.radians(rng.uniform(25.0, 75.0))
            turn = -turn if rng.random() < 0.75 else turn  # mostly alternate: bends both ways
            if abs(heading + turn * angle) > math.radians(100):
                turn = -turn
            length, curvature = radius * angle, turn / radius
            heading += turn * angle
        pieces.append((total, length, curvature, half_road))
        total += length
    s = np.arange(0.0, total + step, step)
    piece = np.clip(np.searchsorted([p[0] for p in pieces], s, side="right") - 1, 0, len(pieces) - 1)
    kappa = np.array([pieces[i][2] for i in piece])
    half = np.array([pieces[i][3] for i in piece])
    heading = np.concatenate([[0.0], np.cumsum(kappa[:-1] * step)])
    dx, dz = np.sin(heading), np.cos(heading)
    xz = np.stack([np.concatenate([[0.0], np.cumsum((dx[:-1] + dx[1:]) / 2 * step)]),
                   np.concatenate([[0.0], np.cumsum((dz[:-1] + dz[1:]) / 2 * step)])], -1)
    return Route(step, xz, heading, half, pieces)


@dataclass
class Primitives:
    """Every object of the town as arrays the ray caster reads.

    Prisms: a convex quadrilateral footprint ``corners`` ``(n, 4, 2)`` (x, z, counter-clockwise seen from above...
    any consistent order) extruded from ``y_bottom`` to ``y_top`` (y down: top < bottom). Cylinders and spheres:
    ``centre`` ``(n, 3)`` and ``radius``; a cylinder spans ``y_top`` .. ``y_bottom``. Each has a ``material`` and a
    ``tint`` (RGB albedo multiplier) and an ``index`` (the building number, for its windows).
    """

    kind: np.ndarray
    corners: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    y_top: np.ndarray
    y_bottom: np.ndarray
    material: np.ndarray
    tint: np.ndarray
    index: np.ndarray


class _Builder:
    def __init__(self):
        self.rows = []

    def prism(self, corners, top, bottom, material, tint, index=-1):
        self.rows.append((PRISM, np.asarray(corners, float), np.zeros(3), 0.0, top, bottom, material, tint, index))

    def cylinder(self, x, z, radius, top, bottom, material, tint, index=-1):
        self.rows.append((CYLINDER, np.zeros((4, 2)), np.array([x, 0.0, z]), radius, top, bottom, material, tint, index))

    def sphere(self, x, y, z, radius, material, tint, index=-1):
        self.rows.append((SPHERE, np.zeros((4, 2)), np.array([x, y, z]), radius, y - radius, y + radius, material, tint, index))

    def done(self) -> Primitives:
        cols = list(zip(*self.rows))
        return Primitives(np.array(cols[0], np.int64), np.stack(cols[1]), np.stack(cols[2]), np.array(cols[3], float),
                          np.array(cols[4], float), np.array(cols[5], float), np.array(cols[6], np.int64),
                          np.stack([np.asarray(t, float) for t in cols[7]]), np.array(cols[8], np.int64))


PALETTE = np.array([[196, 120, 92], [214, 196, 160], [150, 160, 170], [226, 214, 190], [170, 92, 72],
                    [120, 132, 110], [205, 170, 120], [236, 230, 220], [180, 150, 140], [140, 120, 100]], float) / 255
CAR_COLOURS = np.array([[200, 30, 30], [30, 60, 160], [230, 230, 230], [30, 30, 30], [150, 150, 155], [20, 110, 60],
                        [220, 180, 40]], float) / 255


@dataclass
class Town:
    """The laid-out town: its route, its primitives, the junctions' arc lengths, and per building the window and
    material parameters the shader reads (:mod:`nvslib.street.shading`)."""

    spec: TownSpec
    route: Route
    primitives: Primitives
    junctions: list
    buildings: dict


def _quad(route: Route, s0: float, s1: float, near: float, far: float, side: int) -> np.ndarray:
    """The footprint between arc lengths s0 and s1, from ``near`` to ``far`` metres off the centre line on ``side``
    (+1 right, -1 left), as four corners: the front chord, then the back chord."""
    (a, _), (b, _) = route.frame(s0, side * near), route.frame(s1, side * near)
    (c, _), (d, _) = route.frame(s1, side * far), route.frame(s0, side * far)
    return np.array([a, b, c, d])


def _design(rng) -> dict:
    """One façade design: tint, material (0 brick, 1 plaster), floor height and the windows' spacing, width, offset."""
    spacing = rng.uniform(2.0, 3.6)
    return {"tint": PALETTE[rng.integers(len(PALETTE))] * rng.uniform(0.85, 1.1), "material": int(rng.integers(0, 2)),
            "floor": float(rng.choice([3.0, 3.3, 3.6])), "spacing": spacing, "window": spacing * rng.uniform(0.35, 0.6),
            "offset": rng.uniform(0.0, 1.0)}


def _buildings(route: Route, spec: TownSpec, rng, build: _Builder, junctions, records: dict) -> None:
    """Both rows of buildings along the route: front chords offset by the sidewalk and a setback, gaps with a back
    row, no building across a side street (whose far end is closed by a row of buildings). Buildings repeat the
    designs of a small catalogue often, as streets do."""
    end = route.xz.shape[0] * route.step - route.step
    catalogue = [_design(rng) for _ in range(spec.designs)]
    for side in (1, -1):
        s = 0.0
        while s < end - 2.0:
            width = rng.uniform(*spec.building_width)
            s1 = min(s + width, end)
            junction = next((j for j in junctions if s - 6 < j < s1 + 6), None)
            if junction is not None:  # a side street: no building across it; its far end closed 40 m away
                half = float(route.at(junction)[2])
                near = half + spec.sidewalk
                back = _quad(route, junction - 12, junction + 12, near + 40.0, near + 48.0, side)
                build.prism(back, GROUND_Y - rng.uniform(8, 18), GROUND_Y, BACKDROP, PALETTE[rng.integers(len(PALETTE))] * 0.9)
                s = junction + 6.0
                continue
            if rng.random() < spec.gap_chance:  # a gap between buildings: a back row seen through it
                gap = rng.uniform(2.5, 7.0)
                half = float(route.at(s)[2])
                near = half + spec.sidewalk
                back = _quad(route, s - 2, s + gap + 2, near + 14.0, near + 22.0, side)
                build.prism(back, GROUND_Y - rng.uniform(6, 15), GROUND_Y, BACKDROP, PALETTE[rng.integers(len(PALETTE))] * 0.85)
                s += gap
                continue
            half = float(np.max(route.at(np.linspace(s, s1, 5))[2]))
            near = half + spec.sidewalk + rng.uniform(*spec.setback)
            height = rng.uniform(*spec.building_height)
            depth = rng.uniform(9.0, 15.0)
            index = len(records["tint"])
            design = catalogue[rng.integers(len(catalogue))] if rng.random() < spec.repeat_chance else _design(rng)
            for key, value in design.items():
                records[key].append(value)
            tint = design["tint"]
            records["door"].append(rng.uniform(0.15, 0.85))
            records["lit"].append(int(rng.integers(0, 2**31)))
            build.prism(_quad(route, s, s1, near, near + depth, side), GROUND_Y - height, GROUND_Y, FACADE, tint, index)
            s = s1


def _street_furniture(route: Route, spec: TownSpec, rng, build: _Builder, junctions) -> None:
    """Trees and lamp posts (some with a sign) on the sidewalks, parked cars along the kerbs."""
    end = route.xz.shape[0] * route.step - route.step
    near_junction = lambda s: any(abs(s - j) < 9 for j in junctions)
    for side in (1, -1):
        s = rng.uniform(2, 10)
        while s < end - 2:
            if not near_junction(s):
                half = float(route.at(s)[2])
                (x, z), _ = route.frame(s, side * (half + spec.sidewalk * 0.55))
                trunk = rng.uniform(2.2, 3.2)
                build.cylinder(x, z, rng.uniform(0.12, 0.2), GROUND_Y - trunk, GROUND_Y, TRUNK, np.array([0.35, 0.26, 0.18]))
                crown = rng.uniform(1.3, 2.4)
                build.sphere(x, GROUND_Y - trunk - crown * 0.8, z, crown, CANOPY,
                             np.array([0.22, 0.42, 0.18]) * rng.uniform(0.8, 1.2))
            s += rng.uniform(*spec.tree_spacing)
        s = rng.uniform(0, 15)
        while s < end - 2:
            if not near_junction(s):
                half = float(route.at(s)[2])
                (x, z), heading = route.frame(s, side * (half + 0.35))
                build.cylinder(x, z, 0.07, GROUND_Y - 5.5, GROUND_Y, POLE, np.array([0.42, 0.43, 0.45]))
                if rng.random() < 0.4:  # a sign on the post, facing the road
                    (sx, sz), _ = route.frame(s, side * (half + 0.35))
                    c, n = np.array([sx, sz]), np.array([np.sin(heading), np.cos(heading)])
                    right = np.array([np.cos(heading), -np.sin(heading)])
                    corners = [c - 0.3 * right - 0.04 * n, c + 0.3 * right - 0.04 * n, c + 0.3 * right + 0.04 * n,
                               c - 0.3 * right + 0.04 * n]
                    colour = [np.array([0.8, 0.1, 0.1]), np.array([0.1, 0.3, 0.7]), np.array([0.9, 0.8, 0.1])][rng.integers(3)]
                    build.prism(corners, GROUND_Y - 3.0, GROUND_Y - 2.4, SIGN, colour)
            s += rng.uniform(*spec.lamp_spacing)
        s = rng.uniform(0, 6)
        while s < end - 6:
            half = float(route.at(s)[2])
            if not near_junction(s) and half >= 3.6 and rng.random() < spec.car_chance:  # room for a lane beside them
                length = rng.uniform(3.8, 4.8)
                corners = _quad(route, s, s + length, half - 1.9, half - 0.15, side)
                build.prism(corners, GROUND_Y - rng.uniform(1.35, 1.6), GROUND_Y - 0.15, CAR,
                            CAR_COLOURS[rng.integers(len(CAR_COLOURS))])
                s += length + rng.uniform(0.8, 3.0)
            else:
                s += 6.0


@lru_cache(maxsize=4)
def town(spec: TownSpec = TownSpec()) -> Town:
    """The town ``spec`` lays out (deterministic: the same spec gives the same town on every machine)."""
    rng = np.random.default_rng(spec.seed)
    route = lay_route(spec, rng)
    end = route.xz.shape[0] * route.step
    junctions, s = [], rng.uniform(*spec.junction_every)
    while s < end - 30:
        junctions.append(float(s))
        s += rng.uniform(*spec.junction_every)
    build = _Builder()
    records = {k: [] for k in ("tint", "material", "floor", "spacing", "window", "offset", "door", "lit")}
    _buildings(route, spec, rng, build, junctions, records)
    _street_furniture(route, spec, rng, build, junctions)
    buildings = {k: np.array(v) for k, v in records.items()}
    return Town(spec, route, build.done(), junctions, buildings)
