"""The valid image region of a framed camera (vignette, fisheye circle, lens housing).

A camera with a fixed frame shows the same dark border in every image it takes:
Corridor's fisheye puts the picture in a circle inside a dark ring. Pixels of
the frame are not scene; a synthesizer must not warp them as if they were, and
a novel view from the same camera keeps the same frame at the same place.

:func:`detect_frame` finds the region over many images of one camera: a pixel
belongs to the frame where it is dark (every channel at most ``dark``) in at
least ``persistence`` of the images. The valid region is the connected part of
the rest that holds the image centre, with its holes filled, replaced by its
convex hull (a lens's picture area is convex) and shrunk by ``margin`` pixels,
so the bright rim reflections at its edge are left out too. When no frame is
found (a frame must cover at least ``min_frame`` of the image and leave at
least ``min_valid`` of it), every pixel is valid.
"""

from __future__ import annotations

import inspect
from collections.abc import Iterable

import cv2
import numpy as np

from ..cache import ArrayCache, file_hash, stable_hash
from ..errors import ConfigError


def detect_frame(images: Iterable[np.ndarray], dark: int = 50, persistence: float = 0.5, margin: int = 2,
                 min_frame: float = 0.005, min_valid: float = 0.3) -> np.ndarray:
    """Boolean ``(H, W)`` mask, True inside the picture area shared by ``images``."""
    count, dark_count, shape = 0, None, None
    for image in images:
        image = np.asarray(image)
        if shape is None:
            shape = image.shape[:2]
            dark_count = np.zeros(shape, np.int32)
        elif image.shape[:2] != shape:
            return np.ones(shape, bool)  # mixed sizes: no fixed frame
        dark_count += image.max(axis=2) <= dark
        count += 1
    if not count:
        raise ConfigError("detect_frame needs at least one image; pass a list of (H, W, 3) uint8 images")
    frame = dark_count >= persistence * count
    if frame.mean() < min_frame:
        return np.ones(shape, bool)
    labels = cv2.connectedComponents((~frame).astype(np.uint8), connectivity=4)[1]
    h, w = shape
    centre = labels[h // 2, w // 2]
    if centre == 0:  # the centre itself is dark in every image: no picture area to speak of
        return np.ones(shape, bool)
    region = (labels == centre).astype(np.uint8)
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    hull = cv2.convexHull(np.concatenate(contours))
    valid = np.zeros(shape, np.uint8)
    cv2.fillConvexPoly(valid, hull, 1)
    if margin > 0:
        valid = cv2.erode(valid, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * margin + 1, 2 * margin + 1)))
    valid = valid.astype(bool)
    if valid.mean() < min_valid or valid.all():
        return np.ones(shape, bool)
    return valid


def dataset_frame(paths: list, max_images: int = 60, **options) -> np.ndarray:
    """The frame mask of a camera from (up to ``max_images`` evenly spaced of) its image files.

    Cached on disk by the files' content and the options, so it is detected once per dataset.
    """
    from ..images import load_image

    paths = list(paths)
    chosen = [paths[i] for i in np.unique(np.linspace(0, len(paths) - 1, min(max_images, len(paths))).round().astype(int))]
    defaults = {k: v.default for k, v in inspect.signature(detect_frame).parameters.items() if k != "images"}
    key = stable_hash({"files": [file_hash(p) for p in chosen], "options": {**defaults, **options}}, length=24)
    store = ArrayCache("frames")
    cached = store.get(key)
    if cached is not None:
        return cached.astype(bool)
    mask = detect_frame((load_image(p) for p in chosen), **options)
    store.put(key, mask)
    return mask


def mask_hash(mask: np.ndarray) -> str:
    """Short content hash of a mask, for configuration hashes."""
    return stable_hash({"shape": list(mask.shape), "bits": np.packbits(mask).tobytes().hex()}, length=12)
