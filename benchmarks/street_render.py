"""The rendered town's exact views: milliseconds a view for this renderer and for the array-formula shader it
replaced, in one run, on one thread (as a book chapter's process runs), and where this renderer's time goes.

    .venv/bin/python benchmarks/street_render.py [--views 40] [--repeats 3]

The views are the traverses' (160x120, 2x2 rays a pixel, cast shadows): the query traverse's places under its
light and the reference traverse's by day. "array shader" is ``tests/street_shading_reference.py`` (every
material's formulas as whole-array numpy operations, the texture maps and town coordinates in numpy and scipy) on
rays cast without the primitives' bounding boxes (every primitive a cell lists is tested exactly) and shadow rays
that walk the cells (``raycast.trace`` with ``any_hit``; the renderer's take their candidates from the grid across
the sun, ``raycast.occluded``: the two are timed alone on the views' shadow rays too); both read the one origin as
one row. Every image must come out the same bits, every shadow ray the same answer.
Each figure is the best of ``--repeats`` passes over the views.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import street_shading_reference  # noqa: E402  (the whole-array numpy shader, the tests' reference)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--views", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    import cv2
    from threadpoolctl import threadpool_limits

    from nvslib.street import raycast, renderer, shading, surfaces, traverse

    cv2.setNumThreads(1)
    shape = traverse.SHAPE
    K = traverse.intrinsics_of(shape)
    query_light = shading.condition(traverse.QUERY_STRENGTH)
    views = [(traverse.place_pose(i, traverse.QUERY_LATERAL, traverse.query_yaw(i)), query_light) if n % 2 else
             (traverse.place_pose(i), shading.DAY) for n, i in enumerate(np.linspace(0, 199, args.views).astype(int))]
    town, scene = renderer.scene_of()
    unbounded = dataclasses.replace(scene, box_lo=np.full_like(scene.box_lo, -np.inf),
                                    box_hi=np.full_like(scene.box_hi, np.inf))
    k = 2
    K_fine = np.diag([k, k, 1.0]) @ K
    K_fine[0, 2], K_fine[1, 2] = k * K[0, 2] + (k - 1) / 2, k * K[1, 2] + (k - 1) / 2
    fine = (shape[0] * k, shape[1] * k)

    def downsample(colour):
        image = cv2.resize(colour.reshape(*fine, 3).astype(np.float32), (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
        return np.clip(np.round(image * 255.0), 0, 255).astype(np.uint8)

    def shadow_origins(pose, light):
        """The lifted lit-side hits of a view's rays: where its shadow rays start."""
        centre, dirs, _ = renderer.camera_rays(pose, K_fine, fine)
        t, prim, face = raycast.trace(scene, np.broadcast_to(centre, dirs.shape), dirs)
        p = town.primitives
        points, normal, *_ = surfaces.surfaces(centre, dirs, t, np.flatnonzero(prim != raycast.SKY), prim, face,
                                               scene.kind, scene.planes, p.centre, p.corners, p.material)
        return surfaces.lifted(points, normal, np.flatnonzero(normal @ light.sun_direction > 0), 0.01)

    shadows = {id(pose): shadow_origins(pose, light) for pose, light in views}

    def shadows_walking(pose, light):
        origins = shadows[id(pose)]
        sun = np.broadcast_to(light.sun_direction, origins.shape)
        return raycast.trace(scene, origins, sun, any_hit=True, t_limit=250.0)[1] != raycast.SKY

    def shadows_along(pose, light):
        return raycast.occluded(scene, shadows[id(pose)], light.sun_direction, t_limit=250.0)

    def array_shader(pose, light):
        centre, dirs, _ = renderer.camera_rays(pose, K_fine, fine)
        t, prim, face = raycast.trace(unbounded, np.broadcast_to(centre, dirs.shape), dirs)
        return downsample(street_shading_reference.shade(town, unbounded, centre, dirs, t, prim, face, light))

    def primary_cast(pose, light):
        centre, dirs, _ = renderer.camera_rays(pose, K_fine, fine)
        return raycast.trace(scene, np.broadcast_to(centre, dirs.shape), dirs)

    runs = {"this renderer (street.image_of)": lambda pose, light: renderer.image_of(pose, K, shape, light),
            "array shader, no bounding boxes": array_shader,
            "this renderer's primary rays alone": primary_cast,
            "this renderer's shadow rays alone": shadows_along,
            "shadow rays walking the cells": shadows_walking,
            "street.render (image and depth)": lambda pose, light: renderer.render(pose, K, shape, light)}
    with threadpool_limits(1):
        for run in runs.values():
            run(*views[0])  # compiled and warm
        best, images = {}, {}
        for _ in range(args.repeats):
            for name, run in runs.items():
                start = time.perf_counter()
                out = [run(pose, light) for pose, light in views]
                best[name] = min(best.get(name, np.inf), (time.perf_counter() - start) / len(views) * 1000)
                images[name] = out
    same = all(np.array_equal(a, b) for a, b in zip(images["this renderer (street.image_of)"],
                                                      images["array shader, no bounding boxes"]))
    same &= all(np.array_equal(a, b) for a, b in zip(images["this renderer's shadow rays alone"],
                                                       images["shadow rays walking the cells"]))
    base, ours = best["array shader, no bounding boxes"], best["this renderer (street.image_of)"]
    print(f"{len(views)} views of the town, {shape[1]}x{shape[0]}, 2x2 rays a pixel, one thread, best of {args.repeats}:")
    along = best["this renderer's shadow rays alone"]
    for name, ms in best.items():
        against = ("the reference" if ms == base else f"{ms / ours:.0%} of this renderer's view" if "alone" in name
                   else f"{ms / along:.2f}x the grid along the sun"
                   if "walking" in name else f"{base / ms:.2f}x faster than the array shader")
        print(f"  {name:<38} {ms:7.1f} ms a view   ({against})")
    print(f"images the same bits as the array shader's, shadow rays the same answers as the walk's: {same}")
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
