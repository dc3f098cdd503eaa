"""Describing and matching Corridor's 222 images (111 references, 111 queries), per weight-free
descriptor, as a ratio to SAD, all measured in this one run (cold: no feature cache).

For DenseVLAD the time includes learning its vocabulary from the 111 references. CoHOG's region
matching is batched over references (no Python loop over region pairs).

Run: NVSLIB_DATA=../shared/data .venv/bin/python benchmarks/descriptors.py
"""

from __future__ import annotations

import time

from nvslib import datasets, descriptors, experiment
from nvslib.determinism import fixed_threads


def main():
    ds = datasets.load("corridor", download=False)
    images = [ds.reference_image(i) for i in range(ds.n_reference)] + [ds.query_image(i) for i in range(ds.n_query)]
    rows = []
    for name in ("sad", "hog", "hdc-sift", "cohog", "densevlad"):
        start = time.perf_counter()
        d = descriptors.get(name).bind(ds)
        feats = d.describe(images)
        t_describe = time.perf_counter() - start
        start = time.perf_counter()
        with fixed_threads():
            S = d.similarity(feats[: ds.n_reference], feats[ds.n_reference:])
        t_match = time.perf_counter() - start
        auc = experiment.scores(S, ds)["auc"]
        rows.append((name, t_describe, t_match, auc))
    sad_describe, sad_match = rows[0][1], rows[0][2]
    print(f"Corridor, {len(images)} images; SAD: describe {sad_describe:.2f} s, match {sad_match * 1e3:.0f} ms (the units)")
    for name, t_d, t_m, auc in rows:
        print(f"  {name:10s} describe {t_d:7.2f} s = {t_d / sad_describe:6.1f}x SAD | match {t_m:7.3f} s = "
              f"{t_m / sad_match:7.1f}x SAD | AUC {auc:.4f}")


if __name__ == "__main__":
    main()
