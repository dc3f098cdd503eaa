"""DenseVLAD: dense multi-scale SIFT aggregated by VLAD (Torii et al., 24/7 place recognition, CVPR 2015).

* Local features: upright SIFT (OpenCV) on a regular grid every ``step`` pixels
  of the greyscale image, at the four scales of VLFeat's ``vl_phow`` (spatial
  bins of 4, 6, 8 and 10 pixels), as RootSIFT (L1-normalised, square-rooted).
  Images larger than ``max_side`` pixels are first resized to it (Torii et al.
  work at 640 pixels).
* Vocabulary: ``n_words`` visual words. Learned by seeded k-means (k-means++
  seeding, then Lloyd iterations) on descriptors sampled from the *reference* images of the dataset
  being evaluated (``training_images`` of them, evenly spaced; :meth:`DenseVLAD.for_dataset`),
  or loaded from a ``.npy`` file
  of shape ``(n_words, 128)`` (``vocabulary_file``). The original work trained
  its vocabulary on a separate image collection and whitened the result with
  PCA; neither is available here, so this is DenseVLAD with a per-dataset
  vocabulary and no whitening.
* Aggregation: hard assignment to the nearest word, residual sums per word,
  intra-normalisation (L2 per word), then L2 over the whole vector; cosine similarity.

No upstream code is followed (Torii et al.'s is MATLAB, with a vocabulary and PCA trained elsewhere):
this is written from the paper and VLFeat's ``vl_phow`` scales, and tested on its own properties.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from ..cache import ArrayCache, file_hash, stable_hash
from ..determinism import fixed_threads
from ..errors import ConfigError
from .base import Descriptor, l2_normalize, register

PHOW_BIN_SIZES = (4, 6, 8, 10)
OPENCV_BIN_PER_SIZE = 1.5  # OpenCV's SIFT spatial bin is 3 * size / 2 pixels wide


def dense_rootsift(image: np.ndarray, step: int = 2, bin_sizes: Sequence[int] = PHOW_BIN_SIZES,
                   max_side: int = 640) -> np.ndarray:
    """``(n, 128)`` float32 RootSIFT descriptors on a dense grid at every scale."""
    grey = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    h, w = grey.shape
    if max(h, w) > max_side:
        scale = max_side / max(h, w)
        grey = cv2.resize(grey, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
        h, w = grey.shape
    keypoints = []
    for b in bin_sizes:
        margin = 2 * b  # the descriptor spans 4 bins: keep it inside the image
        ys, xs = np.mgrid[margin:h - margin:step, margin:w - margin:step]
        keypoints += [cv2.KeyPoint(float(x), float(y), b / OPENCV_BIN_PER_SIZE, 0) for x, y in zip(xs.ravel(), ys.ravel())]
    if not keypoints:
        return np.zeros((0, 128), np.float32)
    _, desc = cv2.SIFT_create().compute(grey, keypoints)  # one Gaussian pyramid for all scales
    if desc is None:
        return np.zeros((0, 128), np.float32)
    desc = desc.astype(np.float32)
    desc /= np.maximum(desc.sum(axis=1, keepdims=True), 1e-12)
    return np.sqrt(desc)


def _sum_by_word(data: np.ndarray, words: np.ndarray, k: int) -> np.ndarray:
    """Per-word sums of the rows of ``data`` (sorted segments; much faster than ``np.add.at``)."""
    order = np.argsort(words, kind="stable")
    present, starts = np.unique(words[order], return_index=True)
    sums = np.zeros((k, data.shape[1]), np.float64)
    sums[present] = np.add.reduceat(data[order].astype(np.float64), starts, axis=0)
    return sums


def kmeans(data: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 20) -> np.ndarray:
    """k-means++ seeding (Arthur & Vassilvitskii 2007), then Lloyd iterations; distances by BLAS."""
    data = data.astype(np.float32)
    norms = (data.astype(np.float64) ** 2).sum(1)
    distances = lambda c: norms[:, None] - 2 * (data @ c.T.astype(np.float32)).astype(np.float64) + (c**2).sum(1)[None]
    centroids = np.empty((k, data.shape[1]))
    centroids[0] = data[rng.integers(len(data))]
    nearest = distances(centroids[:1])[:, 0]
    for i in range(1, k):
        weights = np.maximum(nearest, 0)
        centroids[i] = data[rng.choice(len(data), p=weights / weights.sum())]
        nearest = np.minimum(nearest, distances(centroids[i:i + 1])[:, 0])
    for _ in range(iterations):
        words = distances(centroids).argmin(axis=1)
        counts = np.bincount(words, minlength=k)
        sums = _sum_by_word(data, words, k)
        moved = np.where(counts[:, None] > 0, sums / np.maximum(counts, 1)[:, None], centroids)  # an empty word stays put
        if np.allclose(moved, centroids):
            break
        centroids = moved
    return centroids


def learn_vocabulary(descriptor_sets: Sequence[np.ndarray], n_words: int, seed: int = 0,
                     max_descriptors: int = 50_000) -> np.ndarray:
    """Seeded k-means words from a sample of ``max_descriptors`` of the given descriptors."""
    data = np.concatenate(descriptor_sets)
    if len(data) < n_words:
        raise ConfigError(f"densevlad needs at least {n_words} local features to learn {n_words} words, got {len(data)}")
    rng = np.random.default_rng(seed)
    if len(data) > max_descriptors:
        data = data[np.sort(rng.choice(len(data), max_descriptors, replace=False))]
    with fixed_threads():
        return kmeans(data, n_words, rng).astype(np.float32)


def vlad(desc: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """Intra-normalised, L2-normalised VLAD of ``desc`` over ``centroids``."""
    k, d = centroids.shape
    if len(desc) == 0:
        return np.zeros(k * d, np.float32)
    with fixed_threads():
        distances = (centroids**2).sum(1)[None] - 2 * desc @ centroids.T
    words = distances.argmin(axis=1)
    residuals = _sum_by_word(desc, words, k) - np.bincount(words, minlength=k)[:, None] * centroids
    return l2_normalize(l2_normalize(residuals.astype(np.float32), axis=1).ravel())


@register
class DenseVLAD(Descriptor):
    name = "densevlad"
    label = "DenseVLAD"
    vprbench_method = "denseVLAD"  # its folder in VPR-Bench's precomputed_matches
    tags = ("vprbench",)
    summary = "dense multi-scale RootSIFT + VLAD (intra-normalised), vocabulary from the dataset's references, cosine"
    reference = "Torii et al., 24/7 place recognition by view synthesis, CVPR 2015; Arandjelovic & Zisserman, All about VLAD, CVPR 2013"
    defaults = {"n_words": 128, "step": 2, "max_side": 640, "seed": 0, "training_images": 50,
                "max_training_descriptors": 50_000, "vocabulary": None, "vocabulary_file": None}
    cache_irrelevant = ("vocabulary_file",)  # its content hash is in ``vocabulary``

    def __init__(self, **options):
        super().__init__(**options)
        self._centroids: np.ndarray | None = None
        file = self.config["vocabulary_file"]
        if file is not None:
            path = Path(file)
            if not path.is_file():
                raise ConfigError(f"densevlad vocabulary_file {path} does not exist; give a .npy of shape (n_words, 128)")
            centroids = np.load(path)
            if centroids.ndim != 2 or centroids.shape[1] != 128:
                raise ConfigError(f"densevlad vocabulary_file {path} has shape {centroids.shape}; expected (n_words, 128)")
            self._centroids = centroids.astype(np.float32)
            self.config["vocabulary"] = f"file:{file_hash(path)[:16]}"
            self.config["n_words"] = len(centroids)

    def for_dataset(self, dataset) -> "DenseVLAD":
        """This descriptor with its vocabulary learned from ``dataset``'s reference images (cached on disk)."""
        if self._centroids is not None:
            return self
        from ..images import load_image

        c = self.config
        recipe = {k: c[k] for k in ("n_words", "step", "max_side", "seed", "training_images", "max_training_descriptors")}
        paths = dataset.reference_paths
        chosen = [paths[i] for i in np.unique(np.linspace(0, len(paths) - 1, min(c["training_images"], len(paths))).round().astype(int))]
        key = stable_hash({"references": [file_hash(p) for p in chosen], **recipe}, length=24)
        store = ArrayCache("vocabularies/densevlad")
        centroids = store.get(key)
        if centroids is None:
            sets = [dense_rootsift(load_image(p), c["step"], max_side=c["max_side"]) for p in chosen]
            centroids = learn_vocabulary(sets, c["n_words"], c["seed"], c["max_training_descriptors"])
            store.put(key, centroids)
        bound = DenseVLAD(**{**c, "vocabulary": f"learned:{key}"})
        bound._centroids = centroids
        return bound

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        if self._centroids is None:
            raise ConfigError("densevlad has no vocabulary yet: use it through nvslib.experiment (which learns one from "
                              "the dataset's reference images), call descriptor.bind(dataset), or pass vocabulary_file=")
        c = self.config
        return np.stack([vlad(dense_rootsift(img, c["step"], max_side=c["max_side"]), self._centroids) for img in images])
