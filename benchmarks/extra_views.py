"""The extra-views study's describing and scoring in one process against ``n_jobs`` processes, in one run.

The views are made first (into a scratch cache, not timed); then the feature cache is emptied and the study's
describing and row-by-row scoring is timed with one process and with ``--jobs`` processes, each from the same
empty feature cache. The two runs' results must be the same bits (every image and row is computed on its own).

    .venv/bin/python benchmarks/extra_views.py [--places 100] [--per-place 4] [--jobs 2]

Compare ratios from a quiet machine only: the second process needs a free core.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time

import numpy as np


def same(a, b) -> bool:
    """Every cell of two result frames equal (arrays element for element, NaN equal to NaN)."""
    def equal(x, y):
        if isinstance(x, np.ndarray):
            return np.array_equal(x, y)
        return x == y or (x != x and y != y)

    return list(a.columns) == list(b.columns) and all(equal(x, y) for c in a.columns for x, y in zip(a[c], b[c]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--places", type=int, default=100)
    parser.add_argument("--per-place", type=int, default=4)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["NVSLIB_CACHE"] = tmp
        from nvslib import descriptors
        from nvslib.augment import MotionSpec
        from nvslib.augment.study import street_study
        from nvslib.paths import cache_dir

        descs = [descriptors.get(n) for n in ("sad", "hog", "hdc-sift")]
        spec = MotionSpec(per_place=args.per_place)
        street_study([1.0], args.places, descs, spec, [0], n_jobs=args.jobs)  # the views and traverses, untimed
        seconds, results = {}, {}
        for jobs in (1, args.jobs):
            shutil.rmtree(cache_dir() / "descriptors", ignore_errors=True)
            start = time.perf_counter()
            results[jobs] = street_study([1.0], args.places, descs, spec, [0], n_jobs=jobs).results
            seconds[jobs] = time.perf_counter() - start
    print(f"{args.places} places x {args.per_place} views, 5 arms, SAD, HOG, HDC-SIFT: describing and scoring "
          f"{seconds[1]:.1f} s in 1 process, {seconds[args.jobs]:.1f} s in {args.jobs} "
          f"({seconds[1] / seconds[args.jobs]:.2f}x); results the same bits: {same(results[1], results[args.jobs])}")


if __name__ == "__main__":
    main()
