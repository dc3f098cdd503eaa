"""SAD: sum of absolute differences of patch-normalised thumbnails.

Origin: SeqSLAM (Milford and Wyeth, ICRA 2012) compares tiny, patch-normalised
greyscale images by their sum of absolute differences; VPR_Tutorial (Schubert et
al., 2023), whose code the paper used, implements it as: greyscale, resize to
about 2048 pixels keeping the aspect ratio with both sides multiples of 8, 8x8
patch normalisation to [0, 255] (rounded; a flat patch becomes NaN), and
similarity ``-mean |a - b|`` over the entries that are not NaN in either image.
This module reproduces that exactly (Pillow's greyscale and bilinear resize, as
torchvision's transforms call them) but vectorised.

Upstream commit read: stschubert/VPR_Tutorial@5ced9458273a4fbef7d8a9c6bc58bc2a22b39b63
(``feature_extraction/feature_extractor_holistic.py``, ``SAD``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image

from .base import Descriptor, register


def thumbnail_shape(height: int, width: int, n_pixels: int = 2048, patch: int = 8) -> tuple[int, int]:
    """VPR_Tutorial's choice of ``(h, w)``: about ``n_pixels``, sides multiples of ``patch``."""
    k = np.sqrt(n_pixels / (height * width))
    h = np.ceil(k * height)
    h -= np.mod(h, patch)
    w = np.ceil(k * width)
    w -= np.mod(w, patch)
    if abs(n_pixels - h * w) > abs(n_pixels - (h + patch) * (w + patch)):
        h += patch
        w += patch
    return int(h), int(w)


def patch_normalize(img: np.ndarray, patch: int = 8) -> np.ndarray:
    """Stretch every ``patch x patch`` block to [0, 255] and round; flat blocks become NaN."""
    h, w = img.shape
    blocks = img.astype(np.float32).reshape(h // patch, patch, w // patch, patch)
    low = blocks.min(axis=(1, 3), keepdims=True)
    high = blocks.max(axis=(1, 3), keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = (np.float32(255) * ((blocks - low) / (high - low))).round()
    return out.reshape(h, w)


@register
class SAD(Descriptor):
    name = "sad"
    label = "SAD"
    tags = ("paper", "quick")
    summary = "patch-normalised 2048-pixel greyscale thumbnails, sum of absolute differences"
    reference = "Milford & Wyeth, SeqSLAM, ICRA 2012; VPR_Tutorial implementation (Schubert et al. 2023)"
    defaults = {"n_pixels": 2048, "patch": 8, "chunk_elements": 16_000_000}
    cache_irrelevant = ("chunk_elements",)

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        n_pixels, patch = self.config["n_pixels"], self.config["patch"]
        out = []
        for img in images:
            h, w = thumbnail_shape(img.shape[0], img.shape[1], n_pixels, patch)
            grey = Image.fromarray(np.ascontiguousarray(img)).convert("L").resize((w, h), Image.BILINEAR)
            out.append(patch_normalize(np.asarray(grey), patch).ravel())
        return np.stack(out).astype(np.float32)

    def pairwise_similarity(self, reference_features: np.ndarray, query_features: np.ndarray) -> np.ndarray:
        """``-mean |a - b|`` over dimensions where neither thumbnail is NaN (vectorised)."""
        return self.query_scorer(query_features)(reference_features)

    def query_scorer(self, query_features: np.ndarray):
        """:meth:`pairwise_similarity` against ``query_features``, their NaN masks made once."""
        qry = np.asarray(query_features, dtype=np.float32)
        qry_valid, qry0 = ~np.isnan(qry), np.nan_to_num(qry)
        qry_complete = bool(qry_valid.all())

        def score(reference_features: np.ndarray) -> np.ndarray:
            ref = np.asarray(reference_features, dtype=np.float32)
            ref_valid, ref0 = ~np.isnan(ref), np.nan_to_num(ref)
            complete = qry_complete and bool(ref_valid.all())  # no NaN: the masks are all ones (x * 1 == x)
            S = np.empty((ref.shape[0], qry.shape[0]), dtype=np.float64)
            step = max(1, self.config["chunk_elements"] // max(1, ref.size))
            for start in range(0, qry.shape[0], step):
                q, qv = qry0[start : start + step], qry_valid[start : start + step]
                if complete:
                    diff = np.abs(ref0[:, None, :] - q[None, :, :])
                    S[:, start : start + step] = -diff.sum(axis=2, dtype=np.float64) / np.full((1, len(q)), ref.shape[1])
                    continue
                both = ref_valid[:, None, :] & qv[None, :, :]
                diff = np.abs(ref0[:, None, :] - q[None, :, :]) * both
                S[:, start : start + step] = -diff.sum(axis=2, dtype=np.float64) / both.sum(axis=2)
            return S

        return score
