"""CoHOG: entropy-selected regions matched region to region (Zaffar et al., RA-L 2020).

As VPR-Bench's ``VPR_Techniques/CoHOG_Python/CoHOG.py`` and its Cython HOG
(``Hog_feature/hog.pyx``) compute it, vectorised:

1. greyscale, resized to 512x512 (bilinear); gamma ``sqrt(img / max) * 255``;
2. 5x5 Sobel gradients ``gx, gy``; strength ``|0.5 gx + 0.5 gy|`` (the upstream
   weighted sum, not a norm), angle ``atan2`` in [0, 360) degrees;
3. 16x16-pixel cells, 8 bins of 45 degrees, each pixel's strength split
   linearly between its two nearest bins (float32 weights, float64 sums);
4. 31x31 overlapping blocks of 2x2 cells, each L2-normalised: 961 regions of 32 values;
5. region goodness: the image entropy (disk radius 5, on a 100x100 copy,
   resized back) averaged over each region's 32x32 pixels and divided by 8
   bits; a region is good when it is at least ``entropy_threshold`` (0.4);
6. score of a reference for a query: every good query region takes its best
   dot product with any reference region; the score is their mean.

The score depends on the query's goodness, so S is not symmetric. A query with
no good region (upstream: 0/0) is scored over all its regions.

Upstream: MubarizZaffar/VPR-Bench, ``CoHOG.py`` as stored at ac73c37707c6929cb626f3596910c6fb48edf605 and
``hog.pyx`` at 72d3b66756da70c426ec8f67126f7ade1d9130c6; the check is the benchmark's own precomputed
Corridor matrix, which ``tests/test_vprbench.py`` reproduces.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from ..determinism import fixed_threads
from .base import Descriptor, register


def cohog_regions(image: np.ndarray, size: int = 512, cell: int = 16, bins: int = 8,
                  entropy_threshold: float = 0.4) -> tuple[np.ndarray, np.ndarray]:
    """``(regions, goodness)``: ``(n_regions, 4 * bins)`` float32 block vectors and a ``(n_regions,)`` 0/1 mask."""
    from skimage.filters.rank import entropy
    from skimage.morphology import disk

    grey = cv2.resize(cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY), (size, size))
    img = np.sqrt(grey / float(max(grey.max(), 1))) * 255
    gx = cv2.Sobel(img, cv2.CV_64F, 1, 0, ksize=5)
    gy = cv2.Sobel(img, cv2.CV_64F, 0, 1, ksize=5)
    strength = np.abs(cv2.addWeighted(gx, 0.5, gy, 0.5, 0)).astype(np.float32)
    angle = cv2.phase(gx, gy, angleInDegrees=True).astype(np.float32)
    unit = 360 // bins
    low = (angle / np.float32(unit)).astype(np.int64)
    mod = np.fmod(angle, np.float32(unit))
    high = np.where(low == bins, 0, (low + 1) % bins)
    low = np.where(low == bins, bins - 1, low)
    share = mod / np.float32(unit)
    n = size // cell
    # pixels in cell-major order (rows, then columns, inside each cell), each pixel's two votes in turn:
    # the order of the upstream loop, so the float64 sums are the same
    order = lambda a: a.reshape(n, cell, n, cell).transpose(0, 2, 1, 3).reshape(n * n, cell * cell)
    cell_id = np.repeat(np.arange(n * n), cell * cell * 2)
    votes = np.stack([order(low), order(high)], axis=-1).reshape(-1)
    weights = np.stack([order(strength * (1 - share)), order(strength * share)], axis=-1).reshape(-1).astype(np.float64)
    hist = np.bincount(cell_id * bins + votes, weights, minlength=n * n * bins).reshape(n, n, bins)
    blocks = np.concatenate([hist[:-1, :-1], hist[:-1, 1:], hist[1:, :-1], hist[1:, 1:]], axis=2).reshape(-1, 4 * bins)
    norm = np.sqrt((blocks**2).sum(axis=1)).astype(np.float32).astype(np.float64)  # upstream keeps it as a C float
    regions = np.where(norm[:, None] > 0, blocks / np.where(norm > 0, norm, 1)[:, None], blocks).astype(np.float32)

    small = cv2.resize(grey, (100, 100))
    entropy_map = cv2.resize(entropy(small, disk(5)), (size, size))
    windows = np.lib.stride_tricks.sliding_window_view(entropy_map, (2 * cell, 2 * cell))[::cell, ::cell]
    local = windows.sum(axis=(2, 3))[: n - 1, : n - 1] / (8 * (cell * 4 * cell))
    return regions, (local >= entropy_threshold).astype(np.float32).ravel()


# good regions per matrix product: a multiple of the row tiles of BLAS's single-precision kernels (4 to 48 rows on
# common CPUs), so that each region's dot products are computed as in the whole product, bit for bit
REGION_BLOCK = 96


def region_blocks(n: int, size: int = REGION_BLOCK) -> list[tuple[int, int]]:
    """``(start, stop)`` of ``n`` rows in blocks of ``size``; a last block of one row joins the one before (a
    single row's product is a matrix-vector product, which sums in another order)."""
    edges = [*range(0, n, size), n]
    if len(edges) > 2 and edges[-1] - edges[-2] == 1:
        del edges[-2]
    return list(zip(edges[:-1], edges[1:]))


@register
class CoHOG(Descriptor):
    name = "cohog"
    label = "CoHOG"
    vprbench_method = "CoHOG"  # its folder in VPR-Bench's precomputed_matches
    tags = ("vprbench",)
    summary = "CoHOG: entropy-selected HOG regions, best region-to-region matches (VPR-Bench), training-free"
    reference = "Zaffar et al., CoHOG, IEEE RA-L 2020; VPR-Bench CoHOG_Python"
    defaults = {"size": 512, "cell": 16, "bins": 8, "entropy_threshold": 0.4, "reference_chunk": 16}
    cache_irrelevant = ("reference_chunk",)
    version = 2  # 2: only the good regions matched (scores within a float32 rounding of version 1's)

    @property
    def n_regions(self) -> int:
        n = self.config["size"] // self.config["cell"]
        return (n - 1) ** 2

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """One row per image: the flattened region vectors, then the region goodness."""
        c = self.config
        rows = []
        for img in images:
            regions, goodness = cohog_regions(img, c["size"], c["cell"], c["bins"], c["entropy_threshold"])
            rows.append(np.concatenate([regions.ravel(), goodness]))
        return np.stack(rows).astype(np.float32)

    def _split(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self.n_regions
        features = np.asarray(features, dtype=np.float32)
        return features[:, : k * 4 * self.config["bins"]].reshape(len(features), k, -1), features[:, k * 4 * self.config["bins"]:]

    def pairwise_similarity(self, reference_features: np.ndarray, query_features: np.ndarray) -> np.ndarray:
        """CoHOG scores, ``(n_reference, n_query)``: per query, each of its good regions (the others weigh 0 in its
        score) takes its best dot product with any region of the reference; the score is their mean.

        Only the good regions are matched: a matrix product of a query's good regions with a chunk of references'
        regions (transposed once for all queries), the best of each region per reference, then the weighted mean
        over all the query's regions as before (the zero-weight rows at 0). Scores within a float32 rounding of
        matching every region (the product's blocking differs). The product runs :data:`REGION_BLOCK` good regions
        at a time, so that its output (5.9 MB for 16 references, not 55) is likelier in the CPU's cache when its
        maxima are taken: 1.58x the pairs a second here, the same bits (``tests/test_descriptors.py``)."""
        ref, _ = self._split(reference_features)
        qry, goodness = self._split(query_features)
        n_ref, k, dim = ref.shape
        columns = np.ascontiguousarray(ref.reshape(-1, dim).T)  # (32, n_ref * regions)
        S = np.empty((n_ref, len(qry)))
        chunk = self.config["reference_chunk"]
        with fixed_threads():
            for j in range(len(qry)):
                weights = goodness[j] if goodness[j].any() else np.ones_like(goodness[j])
                good = weights > 0
                good_index = np.flatnonzero(good)
                rows = np.ascontiguousarray(qry[j][good])
                best = np.zeros((len(weights), chunk), np.float32)
                for start in range(0, n_ref, chunk):
                    stop = min(start + chunk, n_ref)
                    block = columns[:, start * k:stop * k]
                    for a, b in region_blocks(len(rows)):
                        dots = rows[a:b] @ block  # (good regions a..b, B * regions)
                        best[good_index[a:b], :stop - start] = dots.reshape(b - a, stop - start, k).max(axis=2)
                    S[start:stop, j] = (weights @ best[:, :stop - start]) / weights.sum()
        return S.astype(np.float32).astype(np.float64)  # VPR-Bench keeps the scores as float32
