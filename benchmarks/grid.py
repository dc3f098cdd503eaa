"""The Table IV grid (query injection, k 10/50/100, medium and large) on one dataset and
descriptor, three ways in one process: nvslib cold cache, nvslib warm, and the naive
protocol (every configuration synthesises its own views and describes every image from
scratch, as a script built on VPR_Tutorial would). Prints the ratios.

Run: NVSLIB_DATA=../shared/data .venv/bin/python benchmarks/grid.py [--dataset corridor] [--descriptor sad]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from nvslib import datasets, descriptors, experiment, metrics, synthesis

KS, LEVELS = (10, 50, 100), ("medium", "large")


def naive(ds, descriptor, synth, seed=0):
    aucs = []
    for level in LEVELS:
        for k in KS:
            sources, viewpoints = experiment.injection_plan(ds.n_query, k, level, seed)
            refs = [ds.reference_image(i) for i in range(ds.n_reference)]
            queries = [ds.query_image(i) for i in range(ds.n_query)]
            queries += [synth.synthesize(ds.query_image(s), vp).image for s, vp in zip(sources, viewpoints)]
            S = descriptor.similarity(descriptor.describe(refs), descriptor.describe(queries))
            hard = np.concatenate([ds.gt_hard, ds.gt_hard[:, sources]], axis=1)
            soft = np.concatenate([ds.gt_soft, ds.gt_soft[:, sources]], axis=1)
            aucs.append(metrics.auc(S, hard, soft))
    return aucs


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--dataset", default="corridor")
    parser.add_argument("--descriptor", default="sad")
    parser.add_argument("--n-jobs", type=int, default=1)
    args = parser.parse_args()
    ds = datasets.load(args.dataset, download=False)
    descriptor, synth = descriptors.get(args.descriptor), synthesis.get("warp")
    bound = synth.bind(ds)  # what run_grid uses: the dataset's depth prior and frame
    with tempfile.TemporaryDirectory() as cache:
        os.environ["NVSLIB_CACHE"] = cache
        t0 = time.perf_counter()
        cold = experiment.run_grid([ds], [descriptor], synth, ks=KS, levels=LEVELS, n_jobs=args.n_jobs, progress=False)
        t_cold = time.perf_counter() - t0
        t0 = time.perf_counter()
        warm = experiment.run_grid([ds], [descriptor], synth, ks=KS, levels=LEVELS, n_jobs=args.n_jobs, progress=False)
        t_warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    reference = naive(ds, descriptor, bound)
    t_naive = time.perf_counter() - t0
    ours = cold.sort_values(["level", "k"], key=lambda c: c.map({"medium": 0, "large": 1}) if c.name == "level" else c)["auc"].to_numpy()
    assert np.allclose(sorted(ours), sorted(reference)), "the three ways must give the same AUCs"
    assert cold["auc"].equals(warm["auc"])
    print(f"{args.dataset}/{args.descriptor}, {len(cold)} configurations, n_jobs={args.n_jobs}")
    print(f"naive {t_naive:.2f} s | nvslib cold {t_cold:.2f} s | nvslib warm {t_warm:.3f} s")
    print(f"cold is {t_naive / t_cold:.1f}x faster than naive; warm takes {100 * t_warm / t_cold:.1f}% of cold")


if __name__ == "__main__":
    main()
