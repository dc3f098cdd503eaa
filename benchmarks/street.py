"""The rendered town as a place-recognition benchmark: every weight-free descriptor's AUC and recall@1 on its two
traverses, beside the chance level of recall@1, and how often a query's best match is the same fixed number of
places away (a traverse that is offset from the references, not recognised).

    .venv/bin/python benchmarks/street.py [--strength 0.6] [--lateral 1.0] [--places 200]

The defaults are the registered dataset's; a descriptor at 0.99 AUC or more, or at chance, would mean the street
is too easy or too hard to tell descriptors apart.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pandas as pd

from nvslib import datasets, descriptors, experiment, metrics, street


def offset_share(S: np.ndarray, dataset) -> tuple[int, float]:
    """The most common non-zero offset (in places) of a query's best match from its place, and its share of queries."""
    best = metrics.best_match(S, dataset.gt_hard)
    offsets = best - np.arange(len(best))
    values, counts = np.unique(offsets[offsets != 0], return_counts=True)
    if not len(values):
        return 0, 0.0
    return int(values[counts.argmax()]), float(counts.max() / len(best))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--strength", type=float, default=street.QUERY_STRENGTH)
    parser.add_argument("--lateral", type=float, default=street.QUERY_LATERAL)
    parser.add_argument("--places", type=int, default=street.PLACES)
    parser.add_argument("--descriptor", action="append", default=None)
    args = parser.parse_args()
    start = time.perf_counter()
    ds = datasets.street_dataset(args.lateral, args.places, args.strength)
    print(f"town: {ds.n_reference} places, queries {args.lateral:g} m right, light strength {args.strength:g} "
          f"({time.perf_counter() - start:.0f} s to load or render)")
    rows = []
    for name in args.descriptor or descriptors.with_tags("weight-free"):
        t0 = time.perf_counter()
        d = descriptors.get(name)
        S = experiment.similarity_matrix(ds, d, progress=False)
        result = metrics.summary(S, ds.gt_hard, ds.gt_soft)
        offset, share = offset_share(S, ds)
        rows.append({"descriptor": name, "auc": result["auc"], "recall@1": result["recall@1"], "recall@5": result["recall@5"],
                     "chance recall@1": 1 / ds.n_reference, "top offset": offset, "its share": share,
                     "seconds": time.perf_counter() - t0})
    print(pd.DataFrame(rows).to_string(index=False, float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
