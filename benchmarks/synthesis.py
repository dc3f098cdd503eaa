"""Cost of one geometric novel view at 640x480, relative to one cv2.remap of the same image.

The image is a view of the rendered street canyon with its true depth (walls, ground, backdrop:
magnified, minified and disoccluded regions in one view). Every time below is the best of
several runs, measured in this one run, and reported as a ratio to the remap. The first line per
viewpoint compares the library's compiled rasteriser with nvslib 0.2's whole-array numpy renderer
(``tests/mesh_reference.py``), which the test suite checks gives the same pixels.

Run: .venv/bin/python benchmarks/synthesis.py
"""

from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

import cv2
import numpy as np

from nvslib import street, synthesis
from nvslib.synthesis import Viewpoint, intrinsics, relative_pose
from nvslib.synthesis.warp import forward_warp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import mesh_reference  # noqa: E402  (nvslib 0.2's whole-array numpy renderer, the tests' reference)


def best_of(fn, repeats=7):
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main():
    h, w = 480, 640
    image, depth = street.render(street.place_pose(3), intrinsics(w, h), (h, w), supersample=1)
    mx, my = np.meshgrid(np.arange(w, dtype=np.float32) + 0.3, np.arange(h, dtype=np.float32) + 0.2)
    remaps = []

    def unit():
        """One remap, measured again next to every case (on a small machine it drifts by up to 1.7x)."""
        remaps.append(best_of(lambda: cv2.remap(image, mx, my, cv2.INTER_LINEAR), repeats=50))
        return min(remaps[-2:])

    unit()
    cases = [
        ("mesh renderer, no hole filling", synthesis.get("warp", inpaint="none"), depth),
        ("mesh renderer, pull-push filling (default)", synthesis.get("warp"), depth),
        ("mesh renderer, box prior depth, pull-push", synthesis.get("warp", depth="box"), None),
        ("0.1 splat renderer, no hole filling", synthesis.get("warp", renderer="splat", inpaint="none"), depth),
        ("0.1 splat renderer, pull-push filling", synthesis.get("warp", renderer="splat"), depth),
        ("mesh renderer, Telea inpainting", synthesis.get("warp", inpaint="telea"), depth),
    ]
    K = intrinsics(w, h)
    for vp in (Viewpoint(5, 5, 0.1), Viewpoint(15, 15, 0.25)):
        print(f"\nviewpoint {vp.azimuth:g} deg azimuth, {vp.elevation:g} deg elevation, radius {vp.radius:g}")
        pose = relative_pose(vp, float(depth.mean()))
        compiled = best_of(lambda pose=pose: forward_warp(image, depth, K, pose))
        vectorised = best_of(lambda pose=pose: mesh_reference.forward_warp(image, depth, K, pose))
        base = unit()
        print(f"  mesh rendering alone: compiled loops (nvslib.synthesis.raster) {compiled * 1e3:.1f} ms = "
              f"{compiled / base:.0f}x remap; nvslib 0.2's numpy arrays {vectorised * 1e3:.1f} ms = {vectorised / base:.0f}x "
              f"(speed-up {vectorised / compiled:.1f}x, same pixels)")
        for label, synth, d in cases:
            t = best_of(lambda synth=synth, vp=vp, d=d: synth.synthesize(image, vp, depth=d))
            base = unit()
            tracemalloc.start()
            view = synth.synthesize(image, vp, depth=d)
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            print(f"  {label}: {t * 1e3:.1f} ms = {t / base:.0f}x remap; holes {1 - view.mask.mean():.0%}; "
                  f"peak memory {peak / 2**20:.0f} MiB")
    report_unit(remaps)


def report_unit(remaps):
    print(f"\ncv2.remap 640x480 (the unit, min of the two measurements around each case): "
          f"{min(remaps) * 1e3:.2f}-{max(remaps) * 1e3:.2f} ms over the run")


if __name__ == "__main__":
    main()
