"""The extra-views study's row-by-row scoring (:func:`nvslib.scoring.score_rows`, the one scoring path of the grid and the extra-views study), in one run:
each image against all queries with ``pairwise_similarity`` (the queries' part, HOG's and HDC-SIFT's L2
normalisation or SAD's NaN masks, made again for every image, as before) and with ``query_scorer`` (made once).
Both must give the same bits.

    .venv/bin/python benchmarks/rowwise.py [--rows 200] [--queries 200]

The street study scores 60,000 rows per descriptor at the paper profile's parameters (4 query traverses of 200
places; 5 arms x 3 seeds x (200 references + the arm's 800 views)).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--queries", type=int, default=200)
    args = parser.parse_args()
    from nvslib import datasets, descriptors
    from nvslib.determinism import fixed_threads

    rng = np.random.default_rng(0)
    corridor = datasets.load("corridor")  # bundled
    images = [corridor.query_image(i) for i in range(0, corridor.n_query, 5)]
    for name in ("sad", "hog", "hdc-sift"):
        d = descriptors.get(name)
        features = d.describe(images)
        rows = features[rng.integers(0, len(features), args.rows)]
        queries = features[rng.integers(0, len(features), args.queries)]
        with fixed_threads():
            start = time.perf_counter()
            before = np.concatenate([d.pairwise_similarity(f[None], queries) for f in rows])
            per_row_before = (time.perf_counter() - start) / args.rows
            start = time.perf_counter()
            score = d.query_scorer(queries)
            after = np.concatenate([score(f[None]) for f in rows])
            per_row_after = (time.perf_counter() - start) / args.rows
        print(f"{name:9s} {features.shape[1]:6d} dims: {per_row_before * 1e3:7.3f} ms a row before, {per_row_after * 1e3:7.3f} ms "
              f"after ({per_row_before / per_row_after:5.1f}x), {args.queries} queries; same bits: {np.array_equal(before, after)}")


if __name__ == "__main__":
    main()
