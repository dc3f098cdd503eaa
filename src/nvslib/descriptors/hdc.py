"""Hyperdimensional-computing (HDC) aggregation of local features.

Origin: Neubert and Schubert, "Hyperdimensional computing as a framework for
systematic aggregation of image descriptors", CVPR 2021. Each local descriptor is
projected to 4096 dimensions by a fixed orthogonal random projection,
standardised over the image's features, bound (element-wise product) to a
bipolar encoding of its keypoint position (5 x 7 multi-attractor pose encoding)
and bundled (summed) into one holistic vector. This follows VPR_Tutorial's
``feature_aggregation/hdc.py`` (seeds 123, 456, 789), vectorised over keypoints.

The aggregation accepts any local features. ``hdc-sift`` (registered here) uses
OpenCV SIFT (at most 200 keypoints, the DELF budget VPR_Tutorial uses) and needs
no weights; ``hdc-delf`` (:mod:`nvslib.descriptors.delf`) feeds it DELF.

Upstream commit read: stschubert/VPR_Tutorial@28136448d096e592548647d781529c6730d51e45.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
from scipy.linalg import orth

from ..determinism import fixed_threads
from .base import Descriptor, l2_normalize, register


@dataclass
class LocalFeatures:
    """Local features of one image.

    Attributes
    ----------
    descriptors
        ``(n, d)`` float array.
    keypoints
        ``(n, 2)`` positions as ``(row, column)`` in pixels (DELF's ``locations`` order).
    height, width
        Image size in pixels.
    """

    descriptors: np.ndarray
    keypoints: np.ndarray
    height: int
    width: int


@lru_cache(maxsize=8)
def _projection(in_dims: int, n_dims: int) -> np.ndarray:
    rng = np.random.default_rng(123)
    proj = rng.standard_normal((in_dims, n_dims), "float32")
    with fixed_threads():
        return orth(proj.T).T.astype(np.float32)


@lru_cache(maxsize=8)
def _pose_vectors(n_x: int, n_y: int, n_dims: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(456)
    X = (1.0 - 2.0 * (rng.random((n_x, n_dims), "float32") > 0.5)).astype("float32")
    rng = np.random.default_rng(789)
    Y = (1.0 - 2.0 * (rng.random((n_y, n_dims), "float32") > 0.5)).astype("float32")
    return X, Y


def _attractor_code(p: np.ndarray, vectors: np.ndarray, n_dims: int) -> np.ndarray:
    """Blend the two attractor vectors nearest to each relative position ``p``."""
    positions = np.linspace(0.0, 1.0, len(vectors))
    dist = np.abs(positions[None, :] - p[:, None])
    idx = np.sort(np.argpartition(dist, 2, axis=1)[:, :2], axis=1)
    d1 = np.take_along_axis(dist, idx[:, :1], axis=1)[:, 0]
    d2 = np.take_along_axis(dist, idx[:, 1:], axis=1)[:, 0]
    split = np.round(d2 / (d1 + d2) * n_dims)
    first = np.arange(n_dims)[None, :] < split[:, None]
    return np.where(first, vectors[idx[:, 0]], vectors[idx[:, 1]])


def hdc_aggregate(features: LocalFeatures, n_dims: int = 4096, n_x: int = 5, n_y: int = 7) -> np.ndarray:
    """Holistic HDC vector (length ``n_dims``) of one image's local features.

    An image with fewer than two local features gets the zero vector (its
    standardisation is undefined); cosine similarity then scores it 0.
    """
    desc = np.asarray(features.descriptors, dtype=np.float32)
    if desc.shape[0] < 2:
        return np.zeros(n_dims, dtype=np.float32)
    with fixed_threads():  # same bits in every process, whatever its BLAS thread count
        projected = desc @ _projection(desc.shape[1], n_dims)
    sigma = projected.std(axis=0)
    standardised = (projected - projected.mean(axis=0)) / np.where(sigma > 0, sigma, 1.0)
    X, Y = _pose_vectors(n_x, n_y, n_dims)
    kp = np.asarray(features.keypoints, dtype=np.float64)
    pose = _attractor_code(kp[:, 1] / features.width, X, n_dims) * _attractor_code(kp[:, 0] / features.height, Y, n_dims)
    return (standardised * pose).sum(axis=0).astype(np.float32)


def sift_features(image: np.ndarray, max_features: int = 200) -> LocalFeatures:
    """OpenCV SIFT on the greyscale image, strongest ``max_features`` keypoints."""
    grey = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    sift = cv2.SIFT_create(nfeatures=max_features)
    keypoints, descriptors = sift.detectAndCompute(grey, None)
    if descriptors is None:
        return LocalFeatures(np.zeros((0, 128), np.float32), np.zeros((0, 2)), *grey.shape)
    rows_cols = np.array([(kp.pt[1], kp.pt[0]) for kp in keypoints], dtype=np.float64)
    return LocalFeatures(descriptors[:max_features], rows_cols[:max_features], *grey.shape)


@register
class HDCSIFT(Descriptor):
    name = "hdc-sift"
    label = "HDC-SIFT"
    tags = ("stand-in", "quick")
    summary = "HDC aggregation (4096-D, 5x7 poses) of at most 200 SIFT features, cosine"
    reference = "Neubert & Schubert, CVPR 2021 (HDC); Lowe, IJCV 2004 (SIFT)"
    defaults = {"max_features": 200, "n_dims": 4096, "n_x": 5, "n_y": 7}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        c = self.config
        vectors = [
            hdc_aggregate(sift_features(img, c["max_features"]), c["n_dims"], c["n_x"], c["n_y"]) for img in images
        ]
        return l2_normalize(np.stack(vectors))
