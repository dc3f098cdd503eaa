"""Cost of one geometric novel view at 640x480, relative to one cv2.remap of the same image.

Run: .venv/bin/python benchmarks/synthesis.py  (prints ratios measured in this one run)
"""

from __future__ import annotations

import time
import tracemalloc

import cv2
import numpy as np

from nvslib import synthesis


def best_of(fn, repeats=5):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main():
    rng = np.random.default_rng(0)
    small = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    image = cv2.resize(small, (640, 480), interpolation=cv2.INTER_CUBIC)
    vp = synthesis.Viewpoint(10, 10, 0.2)
    mx, my = np.meshgrid(np.arange(640, dtype=np.float32) + 0.3, np.arange(480, dtype=np.float32) + 0.2)
    base = best_of(lambda: cv2.remap(image, mx, my, cv2.INTER_LINEAR), repeats=20)
    print(f"cv2.remap 640x480: {base * 1e3:.2f} ms (the unit)")
    for label, synth in [
        ("warp, prior depth, no inpainting", synthesis.get("warp", inpaint="none")),
        ("warp, prior depth, pull-push filling (default)", synthesis.get("warp")),
        ("warp, prior depth, Telea inpainting", synthesis.get("warp", inpaint="telea")),
        ("warp, plane depth, pull-push filling", synthesis.get("warp", depth="plane")),
    ]:
        t = best_of(lambda: synth.synthesize(image, vp))
        tracemalloc.start()
        synth.synthesize(image, vp)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        print(f"{label}: {t * 1e3:.1f} ms = {t / base:.0f}x remap; peak Python memory {peak / 2**20:.0f} MiB")


if __name__ == "__main__":
    main()
