"""DenseVLAD: dense multi-scale SIFT aggregated by VLAD (Torii et al., 24/7 place recognition, CVPR 2015).

* Local features: upright SIFT on a regular grid every ``step`` pixels
  of the greyscale image, at the four scales of VLFeat's ``vl_phow`` (spatial
  bins of 4, 6, 8 and 10 pixels), as RootSIFT (L1-normalised, square-rooted).
  The SIFT is OpenCV's ``SIFT.compute`` arithmetic, compiled for a dense grid
  (:func:`dense_sift`: each pixel's gradient once, not once per keypoint; a grid
  row's keypoints side by side as SIMD lanes):
  ``tests/test_descriptors.py`` holds it to OpenCV's own output, value for value
  but for ±1 (of 255) in a few values in ten million, where OpenCV's magnitude
  of a keypoint's last samples differs with the length of its sample list.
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

No upstream code is followed for DenseVLAD itself (Torii et al.'s is MATLAB, with a vocabulary and PCA trained
elsewhere): it is written from the paper and VLFeat's ``vl_phow`` scales, and tested on its own properties. Its
SIFT follows OpenCV's ``calcSIFTDescriptor`` (``modules/features2d/src/sift.simd.hpp``, read at
0274389b70cab89417988fc9f2ac15c28c563b2b) on the float32 first pyramid level of ``createInitialImage``
(``sift.dispatch.cpp``, read at 0293a7df0f7fdb05eff3d1b1b48f37a2c5655440; the installed OpenCV 4.14's is float32),
and is tested against the installed OpenCV's own ``SIFT.compute``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
from numba import njit

from ..cache import ArrayCache, file_hash, stable_hash
from ..determinism import fixed_threads
from ..errors import ConfigError
from .base import Descriptor, l2_normalize, register

PHOW_BIN_SIZES = (4, 6, 8, 10)
OPENCV_BIN_PER_SIZE = 1.5  # OpenCV's SIFT spatial bin is 3 * size / 2 pixels wide
SIFT_WIDTH, SIFT_BINS = 4, 8  # OpenCV's descriptor: 4 x 4 spatial bins of 8 orientations
HIST_STRIDE = (SIFT_WIDTH + 2) * (SIFT_BINS + 2)  # a spatial row of OpenCV's padded histogram


def dense_rootsift(image: np.ndarray, step: int = 2, bin_sizes: Sequence[int] = PHOW_BIN_SIZES,
                   max_side: int = 640) -> np.ndarray:
    """``(n, 128)`` float32 RootSIFT descriptors on a dense grid at every scale (:func:`dense_sift`)."""
    grey = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
    h, w = grey.shape
    if max(h, w) > max_side:
        scale = max_side / max(h, w)
        grey = cv2.resize(grey, (round(w * scale), round(h * scale)), interpolation=cv2.INTER_AREA)
    desc = dense_sift(grey, step, bin_sizes)
    desc /= np.maximum(desc.sum(axis=1, keepdims=True), 1e-12)
    return np.sqrt(desc)


def dense_keypoints(shape: tuple[int, int], step: int, bin_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of one scale's grid: every ``step`` pixels, ``2 * bin_size`` from the border (the
    descriptor spans 4 bins: it stays inside the image)."""
    h, w = shape
    margin = 2 * bin_size
    ys, xs = np.meshgrid(np.arange(margin, h - margin, step), np.arange(margin, w - margin, step), indexing="ij")
    return ys.ravel(), xs.ravel()  # none where the image is narrower than two margins


def opencv_dense_sift(grey: np.ndarray, step: int = 2, bin_sizes: Sequence[int] = PHOW_BIN_SIZES) -> np.ndarray:
    """What :func:`dense_sift` computes, by OpenCV's ``SIFT.compute`` on upright keypoints of size
    ``bin / 1.5`` (OpenCV's spatial bin is 3 x size / 2 pixels wide): the reference it is tested against."""
    keypoints = [cv2.KeyPoint(float(x), float(y), b / OPENCV_BIN_PER_SIZE, 0)
                 for b in bin_sizes for y, x in zip(*dense_keypoints(grey.shape, step, b))]
    if not keypoints:
        return np.zeros((0, 128), np.float32)
    desc = cv2.SIFT_create().compute(grey, keypoints)[1]
    return np.zeros((0, 128), np.float32) if desc is None else desc.astype(np.float32)


def _window(bin_size: int, shape: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """The samples of one scale's descriptor window as OpenCV's ``calcSIFTDescriptor`` takes them (upright: no
    rotation), in its raster order: their (row, column) offsets, the padded histogram index of their lower
    spatial bins, the fractions towards the upper ones and the Gaussian weights; float32 as OpenCV computes them."""
    f32 = np.float32
    hist_width = f32(3) * f32(f32(bin_size / OPENCV_BIN_PER_SIZE) * f32(0.5))  # SIFT_DESCR_SCL_FCTR x scale
    radius = int(np.rint(hist_width * f32(1.4142135623730951) * f32(SIFT_WIDTH + 1) * f32(0.5)))
    radius = min(radius, int(np.sqrt(float(shape[0]) ** 2 + float(shape[1]) ** 2)))  # OpenCV's clip to the diagonal
    per_pixel = f32(1) / hist_width
    i, j = (a.ravel() for a in np.mgrid[-radius:radius + 1, -radius:radius + 1])
    r_rot, c_rot = i.astype(f32) * per_pixel, j.astype(f32) * per_pixel
    rbin, cbin = r_rot + f32(SIFT_WIDTH // 2) - f32(0.5), c_rot + f32(SIFT_WIDTH // 2) - f32(0.5)
    inside = (rbin > -1) & (rbin < SIFT_WIDTH) & (cbin > -1) & (cbin < SIFT_WIDTH)
    exponent = (c_rot * c_rot + r_rot * r_rot) * (f32(-1) / f32(SIFT_WIDTH * SIFT_WIDTH * 0.5))
    weight = cv2.exp(exponent[inside][None]).ravel()  # OpenCV's exp32f, as calcSIFTDescriptor calls it
    rbin, cbin = rbin[inside], cbin[inside]
    r0, c0 = np.floor(rbin), np.floor(cbin)
    index = (((r0 + 1) * (SIFT_WIDTH + 2) + c0 + 1) * (SIFT_BINS + 2)).astype(np.int64)
    return i[inside], j[inside], index, (rbin - r0).astype(f32), (cbin - c0).astype(f32), weight


@njit(cache=True, nogil=True, error_model="numpy")
def opencv_normalise(raw, lanes, out):
    """``calcSIFTDescriptor``'s end: the squared norm as OpenCV's 8-lane fused multiply-adds sum it (``lanes``: 8
    float32 of scratch) and its lane reduction, the clip at 0.2 of the norm, and the rescaling of ``raw`` (128
    float32) to 0..255 into ``out``."""
    lanes[:] = 0
    for k in range(0, len(raw), 8):
        for v in range(8):
            lanes[v] = np.float32(np.float64(raw[k + v]) * np.float64(raw[k + v]) + np.float64(lanes[v]))
    nrm2 = ((lanes[0] + lanes[4]) + (lanes[2] + lanes[6])) + ((lanes[1] + lanes[5]) + (lanes[3] + lanes[7]))
    threshold = np.sqrt(nrm2) * np.float32(0.2)
    nrm2 = np.float32(0)
    for k in range(len(raw)):
        raw[k] = min(raw[k], threshold)
        nrm2 += raw[k] * raw[k]
    scale = np.float32(512) / max(np.sqrt(nrm2), np.float32(1.1920929e-07))
    for k in range(len(raw)):
        out[k] = min(max(np.rint(raw[k] * scale), np.float32(0)), np.float32(255))


KEYPOINT_LANES = 16  # keypoints of a grid row described side by side, one SIMD lane each (16 measured fastest here)


@njit(cache=True, nogil=True, error_model="numpy")
def _sift_histograms(magnitude, orientation_bin, orientation_frac, pad, keypoint_rows, keypoint_cols, di, dj, index,
                     rfrac, cfrac, weight, out):
    """OpenCV's ``calcSIFTDescriptor`` (upright, float32, no fast-math) for every keypoint of one scale, the
    keypoints of a grid row :data:`KEYPOINT_LANES` at a time as SIMD lanes: each sample's magnitude x weight
    spread trilinearly over (row, column, orientation) bins in the window's raster order, then the orientation
    wrap and :func:`opencv_normalise`.

    Every lane adds the same window sample at once, so each histogram bin sums OpenCV's terms in OpenCV's order.
    A lane's orientation bins differ from its neighbours', so every sample adds to all nine orientation slots of
    its four spatial bins, ``+0`` to those it does not reach: adding ``+0`` leaves a float as it is, which keeps
    every bin's value bit for bit. A sample OpenCV skips (on or beyond the image's outer pixels) is one of
    magnitude ``+0`` here.

    Parameters
    ----------
    magnitude, orientation_bin, orientation_frac : ndarray
        ``(2, rows + 2 pad, columns)`` each pixel's gradient magnitude (``+0`` off the image's interior), lower
        orientation bin and fraction towards the next, split by column parity (:func:`_by_column_parity`).
    pad : int
        The padding (even) added to every side of the image.
    keypoint_rows, keypoint_cols : ndarray
        The grid's rows and columns (every keypoint is a pair), in the image's coordinates.
    di, dj, index, rfrac, cfrac, weight : ndarray
        The window's samples (:func:`_window`).
    out : ndarray
        ``(len(keypoint_rows) * len(keypoint_cols), 128)`` float32, written row-major.
    """
    n, stride, lanes_n = SIFT_BINS, HIST_STRIDE, KEYPOINT_LANES
    magnitudes, fractions, bins = magnitude.ravel(), orientation_frac.ravel(), orientation_bin.ravel()
    hist = np.zeros(stride * (SIFT_WIDTH + 2) * lanes_n, np.float32)  # [padded bin][lane]
    raw = np.zeros(SIFT_WIDTH * SIFT_WIDTH * n, np.float32)
    lanes = np.zeros(8, np.float32)  # opencv_normalise's scratch
    plane, width = magnitude.shape[1], magnitude.shape[2]
    # unsigned indices: numba adds no negative-index wrap to them, which lets LLVM vectorise the lane loop
    corner = (np.uint64(0), np.uint64((n + 2) * lanes_n), np.uint64(stride * lanes_n), np.uint64((stride + n + 2) * lanes_n))
    p = 0
    for y in keypoint_rows:
        for first in range(0, len(keypoint_cols), lanes_n):
            x = keypoint_cols[first]
            hist[:] = 0
            for k in range(len(di)):
                column = x + dj[k] + pad
                source = np.uint64(((column & 1) * plane + y + di[k] + pad) * width + (column >> 1))
                target = np.uint64(index[k] * lanes_n)
                w, rf, cf = weight[k], rfrac[k], cfrac[k]
                for lane in range(lanes_n):
                    at = source + np.uint64(lane)
                    mag = magnitudes[at] * w
                    obin = fractions[at]
                    q = bins[at]
                    v_r1 = mag * rf
                    v_r0 = mag - v_r1
                    v_rc11 = v_r1 * cf
                    v_rc10 = v_r1 - v_rc11
                    v_rc01 = v_r0 * cf
                    v_rc00 = v_r0 - v_rc01
                    up00, up01, up10, up11 = v_rc00 * obin, v_rc01 * obin, v_rc10 * obin, v_rc11 * obin
                    low00, low01, low10, low11 = v_rc00 - up00, v_rc01 - up01, v_rc10 - up10, v_rc11 - up11
                    slot = target + np.uint64(lane)
                    for o in range(n + 1):  # the lower bin takes low, the next one up; 0 x a finite term is +0
                        is_low, is_up = np.float32(q == np.int32(o)), np.float32(q == np.int32(o - 1))
                        bin_at = slot + np.uint64(o * lanes_n)
                        hist[bin_at + corner[0]] += is_low * low00 + is_up * up00
                        hist[bin_at + corner[1]] += is_low * low01 + is_up * up01
                        hist[bin_at + corner[2]] += is_low * low10 + is_up * up10
                        hist[bin_at + corner[3]] += is_low * low11 + is_up * up11
            for lane in range(min(lanes_n, len(keypoint_cols) - first)):
                for i in range(SIFT_WIDTH):
                    for j in range(SIFT_WIDTH):
                        at = ((i + 1) * (SIFT_WIDTH + 2) + j + 1) * (n + 2)
                        raw[(i * SIFT_WIDTH + j) * n] = hist[at * lanes_n + lane] + hist[(at + n) * lanes_n + lane]
                        raw[(i * SIFT_WIDTH + j) * n + 1] = (hist[(at + 1) * lanes_n + lane]
                                                             + hist[(at + n + 1) * lanes_n + lane])
                        for o in range(2, n):
                            raw[(i * SIFT_WIDTH + j) * n + o] = hist[(at + o) * lanes_n + lane]
                opencv_normalise(raw, lanes, out[p])
                p += 1


def _by_column_parity(image: np.ndarray, pad: int, interior_only: bool = False) -> np.ndarray:
    """``image`` padded by ``pad`` (even) with zeros on every side and :data:`KEYPOINT_LANES` more columns on the
    right (the last group of lanes reads past the grid), split into its even and odd columns: ``(2, rows + 2 pad,
    columns)``, so that keypoints every second column read consecutive values. ``interior_only``: zero on the
    image's outer pixels too (the samples OpenCV skips)."""
    rows, cols = image.shape
    width = (cols + 2 * pad) // 2 + KEYPOINT_LANES + 1
    full = np.zeros((rows + 2 * pad, 2 * width), image.dtype)
    edge = 1 if interior_only else 0
    full[pad + edge:pad + rows - edge, pad + edge:pad + cols - edge] = image[edge:rows - edge, edge:cols - edge]
    return np.ascontiguousarray(np.stack([full[:, 0::2], full[:, 1::2]]))


def sift_gradients(grey: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each pixel's gradient magnitude, lower orientation bin (int32, of :data:`SIFT_BINS`) and the fraction
    towards the next bin, as ``calcSIFTDescriptor`` computes them on OpenCV's first pyramid level (the image blurred
    to sigma 1.6, float32) but once per image instead of once per keypoint and sample."""
    f32 = np.float32
    sigma = float(np.sqrt(np.maximum(f32(1.6) * f32(1.6) - f32(0.5) * f32(0.5), f32(0.01))))  # createInitialImage
    base = cv2.GaussianBlur(grey.astype(f32), (0, 0), sigma, sigma)
    dx, dy = np.zeros_like(base), np.zeros_like(base)
    dx[:, 1:-1] = base[:, 2:] - base[:, :-2]
    dy[1:-1] = base[:-2] - base[2:]
    orientation = cv2.phase(dx, dy, angleInDegrees=True) * (f32(SIFT_BINS) / f32(360))  # OpenCV's fastAtan2
    lower = np.floor(orientation)
    orientation_bin = lower.astype(np.int32) % SIFT_BINS  # the lower bin, wrapped as OpenCV wraps it
    return cv2.magnitude(dx, dy), orientation_bin, orientation - lower


def dense_sift(grey: np.ndarray, step: int = 2, bin_sizes: Sequence[int] = PHOW_BIN_SIZES) -> np.ndarray:
    """``(n, 128)`` float32 SIFT descriptors (values 0..255) of a uint8 greyscale image on a dense grid every
    ``step`` pixels at each spatial bin size, the scales in turn: OpenCV's ``SIFT.compute`` on upright keypoints
    (:func:`opencv_dense_sift`), which all read its first pyramid level (the image blurred to sigma 1.6), value for
    value but for ±1 in a few in ten million (``tests/test_descriptors.py``); 3.7x as fast as OpenCV on one core,
    and 2.0x the same kernel one keypoint at a time, which gives the same bits (``benchmarks/descriptors.py``)."""
    f32 = np.float32
    magnitude, orientation_bin, orientation_frac = sift_gradients(grey)
    parts = []
    for b in bin_sizes:
        ys, xs = dense_keypoints(grey.shape, step, b)
        out = np.empty((len(ys), SIFT_WIDTH * SIFT_WIDTH * SIFT_BINS), f32)
        window = _window(b, grey.shape)
        if len(ys) and len(window[0]):
            pad = int(max(np.abs(window[0]).max(), np.abs(window[1]).max()))
            pad += pad & 1  # even: the padding keeps each column's parity
            _sift_histograms(_by_column_parity(magnitude, pad, interior_only=True),
                             _by_column_parity(orientation_bin, pad), _by_column_parity(orientation_frac, pad), pad,
                             np.unique(ys).astype(np.int64), np.unique(xs).astype(np.int64), *window, out)
        else:
            out[:] = 0  # OpenCV's descriptor of a window with no sample inside the image
        parts.append(out)
    return np.concatenate(parts) if parts else np.zeros((0, 128), f32)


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
    version = 2  # 2: the compiled dense SIFT (OpenCV's values but for ±1 in a few in ten million)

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

    def for_dataset(self, dataset) -> DenseVLAD:
        """This descriptor with its vocabulary learned from ``dataset``'s reference images (cached on disk)."""
        if self._centroids is not None:
            return self
        from ..images import load_image

        c = self.config
        recipe = {k: c[k] for k in ("n_words", "step", "max_side", "seed", "training_images", "max_training_descriptors")}
        paths = dataset.reference_paths
        chosen = [paths[i] for i in np.unique(np.linspace(0, len(paths) - 1, min(c["training_images"], len(paths))).round().astype(int))]
        key = stable_hash({"references": [file_hash(p) for p in chosen], "version": self.version, **recipe}, length=24)
        store = ArrayCache("vocabularies/densevlad")
        centroids = store.get(key)
        if centroids is None:
            sets = [dense_rootsift(load_image(p), c["step"], max_side=c["max_side"]) for p in chosen]
            centroids = learn_vocabulary(sets, c["n_words"], c["seed"], c["max_training_descriptors"])
            store.put(key, centroids)
        bound = DenseVLAD(**{**c, "vocabulary": f"learned:{key}"})
        bound._centroids = centroids
        return bound

    def bound_state(self) -> dict[str, str]:
        """The vocabulary this descriptor describes with, by its content (``config["vocabulary"]`` names where it
        came from)."""
        if self._centroids is None:
            return {}
        return {"centroids": stable_hash({"shape": list(self._centroids.shape), "bytes": self._centroids.tobytes().hex()})}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        if self._centroids is None:
            raise ConfigError("densevlad has no vocabulary yet: use it through nvslib.experiment (which learns one from "
                              "the dataset's reference images), call descriptor.bind(dataset), or pass vocabulary_file=")
        c = self.config
        return np.stack([vlad(dense_rootsift(img, c["step"], max_side=c["max_side"]), self._centroids) for img in images])
