"""Describing and matching Corridor's 222 images (111 references, 111 queries), per weight-free
descriptor, as a ratio to SAD, all measured in this one run (cold: no feature cache).

For DenseVLAD the time includes learning its vocabulary from the 111 references. CoHOG's region
matching is batched over references (no Python loop over region pairs).

Then CoHOG's matching in pairs per second: nvslib 0.1's loop (every region of a query), the good regions only in
one product per chunk of references (nvslib until 2026-12-22), and the good regions 96 at a time (today's), each
kept in this file or the library and measured here; and where DenseVLAD's time per image goes, with its dense SIFT
against OpenCV's SIFT.compute on the same keypoints and against its own kernel of one keypoint at a time (nvslib
until 2026-12-23, kept as tests/densevlad_reference.py).

Run: .venv/bin/python benchmarks/descriptors.py
"""

from __future__ import annotations

import time

from nvslib import datasets, descriptors, experiment
from nvslib.descriptors.cohog import REGION_BLOCK
from nvslib.determinism import fixed_threads


def main():
    ds = datasets.load("corridor", download=False)
    images = [ds.reference_image(i) for i in range(ds.n_reference)] + [ds.query_image(i) for i in range(ds.n_query)]
    rows = []
    for name in ["sad", *(n for n in descriptors.with_tags("weight-free") if n != "sad")]:  # SAD first: the unit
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


def cohog_every_region(d, reference_features, query_features):
    """CoHOG's scores as nvslib 0.1 computed them: every region of a query matched, the zero-weight ones too, one
    product per chunk of references."""
    import numpy as np

    ref, _ = d._split(reference_features)
    qry, goodness = d._split(query_features)
    S = np.empty((len(ref), len(qry)))
    chunk = d.config["reference_chunk"]
    with fixed_threads():
        for j in range(len(qry)):
            weights = goodness[j] if goodness[j].any() else np.ones_like(goodness[j])
            for start in range(0, len(ref), chunk):
                block = ref[start:start + chunk]
                best = (qry[j] @ block.reshape(-1, block.shape[-1]).T).reshape(len(qry[j]), len(block), -1).max(axis=2)
                S[start:start + chunk, j] = (weights @ best) / weights.sum()
    return S.astype(np.float32).astype(np.float64)


def cohog_whole_products(d, reference_features, query_features):
    """CoHOG's scores as nvslib computed them until 2026-12-22 (the "before" of the region blocks): a query's good
    regions in one product per chunk of references (55 MB of output for 16 references)."""
    import numpy as np

    ref, _ = d._split(reference_features)
    qry, goodness = d._split(query_features)
    n_ref, k, dim = ref.shape
    columns = np.ascontiguousarray(ref.reshape(-1, dim).T)
    S = np.empty((n_ref, len(qry)))
    chunk = d.config["reference_chunk"]
    with fixed_threads():
        for j in range(len(qry)):
            weights = goodness[j] if goodness[j].any() else np.ones_like(goodness[j])
            good = weights > 0
            rows = np.ascontiguousarray(qry[j][good])
            best = np.zeros((len(weights), chunk), np.float32)
            for start in range(0, n_ref, chunk):
                stop = min(start + chunk, n_ref)
                dots = rows @ columns[:, start * k:stop * k]
                best[good, :stop - start] = dots.reshape(len(rows), stop - start, k).max(axis=2)
                S[start:stop, j] = (weights @ best[:, :stop - start]) / weights.sum()
    return S.astype(np.float32).astype(np.float64)


def cohog_pairs(ds, images) -> None:
    """CoHOG's matching in pairs per second: every region (nvslib 0.1), the good regions in whole products (until
    2026-12-22), the good regions in blocks (today's); each ratio to the whole products, and whether its scores
    are theirs bit for bit."""
    import numpy as np

    d = descriptors.get("cohog").bind(ds)
    feats = d.describe(images)
    ref, qry = feats[: ds.n_reference], feats[ds.n_reference:]
    timings = {}
    for label, match in (("every region", lambda: cohog_every_region(d, ref, qry)),
                         ("good regions, whole products", lambda: cohog_whole_products(d, ref, qry)),
                         (f"good regions, {REGION_BLOCK} a product", lambda: d.pairwise_similarity(ref, qry))):
        match()  # warm-up
        start = time.perf_counter()
        S = match()
        timings[label] = (time.perf_counter() - start, S)
    pairs = len(ref) * len(qry)
    t1, S1 = timings["good regions, whole products"]
    print(f"CoHOG matching, {pairs} pairs: " + "; ".join(
        f"{k} {pairs / t:,.0f} pairs/s ({t1 / t:.2f}x, " + ("the same bits" if np.array_equal(S, S1) else
                                                             f"scores within {np.abs(S - S1).max():.1e}") + ")"
        for k, (t, S) in timings.items()))


def densevlad_split(ds, images) -> None:
    """Where DenseVLAD's time per image goes: dense SIFT (four scales), the assignment to words, the aggregation;
    and its dense SIFT against OpenCV's ``SIFT.compute`` on the same keypoints (what it was until 2026-12-22), on
    one OpenCV thread (as in a chapter beside another) and on OpenCV's default threads, and against its kernel of one
    keypoint at a time (``tests/densevlad_reference.py``, what it was until 2026-12-23)."""
    import sys
    from pathlib import Path

    import cv2
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from densevlad_reference import dense_sift_one_keypoint_at_a_time

    from nvslib.descriptors.base import l2_normalize
    from nvslib.descriptors.densevlad import _sum_by_word, dense_rootsift, dense_sift, opencv_dense_sift

    d = descriptors.get("densevlad").bind(ds)
    centroids = d._centroids
    c = d.config
    n = min(40, len(images))
    sift = assign = aggregate = 0.0
    dense_rootsift(images[0], c["step"], max_side=c["max_side"])  # warm-up: the compiled kernel's first call loads it
    for img in images[:n]:
        t0 = time.perf_counter()
        desc = dense_rootsift(img, c["step"], max_side=c["max_side"])
        t1 = time.perf_counter()
        with fixed_threads():
            words = ((centroids**2).sum(1)[None] - 2 * desc @ centroids.T).argmin(axis=1)
        t2 = time.perf_counter()
        residuals = _sum_by_word(desc, words, len(centroids)) - np.bincount(words, minlength=len(centroids))[:, None] * centroids
        l2_normalize(l2_normalize(residuals.astype(np.float32), axis=1).ravel())
        t3 = time.perf_counter()
        sift, assign, aggregate = sift + t1 - t0, assign + t2 - t1, aggregate + t3 - t2
    total = (sift + assign + aggregate) / n
    print(f"DenseVLAD {total:.3f} s/image ({len(desc):,} local features an image): dense SIFT {sift / n:.3f} s "
          f"({sift / n / total:.0%}), assignment {assign / n:.3f} s, aggregation {aggregate / n:.3f} s")
    greys = [cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY) for img in images[:n]]
    default_threads = cv2.getNumThreads()
    timings, outputs = {}, {}
    for label, threads, sift_of in (("OpenCV SIFT.compute, 1 thread", 1, opencv_dense_sift),
                                    (f"OpenCV SIFT.compute, {default_threads} threads", default_threads, opencv_dense_sift),
                                    ("one keypoint at a time (1 thread)", default_threads, dense_sift_one_keypoint_at_a_time),
                                    ("keypoints as SIMD lanes (today's, 1 thread)", default_threads, dense_sift)):
        cv2.setNumThreads(threads)
        sift_of(greys[0])  # warm-up (the compiled kernel's first call loads it)
        start = time.perf_counter()
        outputs[label] = [sift_of(g) for g in greys]
        timings[label] = (time.perf_counter() - start) / n
    cv2.setNumThreads(default_threads)
    ours, scalar, opencv = (outputs[k] for k in ("keypoints as SIMD lanes (today's, 1 thread)",
                                                  "one keypoint at a time (1 thread)", "OpenCV SIFT.compute, 1 thread"))
    differ = sum(int((a != b).sum()) for a, b in zip(ours, opencv))
    same = all(np.array_equal(a, b) for a, b in zip(ours, scalar))
    before = timings["OpenCV SIFT.compute, 1 thread"]
    print("Dense SIFT per image: " + "; ".join(f"{k} {t * 1000:.1f} ms ({before / t:.2f}x)" for k, t in timings.items())
          + f"; the lanes {timings['one keypoint at a time (1 thread)'] / timings[next(reversed(timings))]:.2f}x "
          f"one keypoint at a time, {'the same bits' if same else 'VALUES DIFFER'}; {differ} of "
          f"{n * len(desc) * 128:,} values differ from OpenCV's (by 1 of 255)")


if __name__ == "__main__":
    main()
    ds = datasets.load("corridor", download=False)
    images = [ds.reference_image(i) for i in range(ds.n_reference)] + [ds.query_image(i) for i in range(ds.n_query)]
    cohog_pairs(ds, images)
    densevlad_split(ds, images)
