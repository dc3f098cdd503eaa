"""The dense SIFT's histograms one keypoint at a time, scattering each sample's eight terms into its bins, as
``nvslib.descriptors.densevlad`` computed them before its keypoints became SIMD lanes: the reference that
``tests/test_descriptors.py`` holds the lane kernel to, bit for bit (OpenCV's own ``SIFT.compute`` is the other)."""

import numpy as np
from numba import njit

from nvslib.descriptors.densevlad import (
    HIST_STRIDE,
    PHOW_BIN_SIZES,
    SIFT_BINS,
    SIFT_WIDTH,
    _window,
    dense_keypoints,
    opencv_normalise,
    sift_gradients,
)


@njit(cache=True, nogil=True, error_model="numpy")
def _one_keypoint_at_a_time(magnitude, orientation_bin, orientation_frac, rows_at, cols_at, di, dj, index, rfrac,
                            cfrac, weight, out):
    rows, cols = magnitude.shape
    n, stride = SIFT_BINS, HIST_STRIDE
    hist = np.zeros(stride * (SIFT_WIDTH + 2), np.float32)
    raw = np.zeros(SIFT_WIDTH * SIFT_WIDTH * n, np.float32)
    lanes = np.zeros(8, np.float32)
    for p in range(len(rows_at)):
        hist[:] = 0
        y, x = rows_at[p], cols_at[p]
        for k in range(len(di)):
            r, c = y + di[k], x + dj[k]
            if r <= 0 or r >= rows - 1 or c <= 0 or c >= cols - 1:  # OpenCV skips the image's outer pixels
                continue
            mag = magnitude[r, c] * weight[k]
            obin = orientation_frac[r, c]
            v_r1 = mag * rfrac[k]
            v_r0 = mag - v_r1
            v_rc11 = v_r1 * cfrac[k]
            v_rc10 = v_r1 - v_rc11
            v_rc01 = v_r0 * cfrac[k]
            v_rc00 = v_r0 - v_rc01
            at = index[k] + orientation_bin[r, c]
            v = v_rc00 * obin
            hist[at] += v_rc00 - v
            hist[at + 1] += v
            v = v_rc01 * obin
            hist[at + n + 2] += v_rc01 - v
            hist[at + n + 3] += v
            v = v_rc10 * obin
            hist[at + stride] += v_rc10 - v
            hist[at + stride + 1] += v
            v = v_rc11 * obin
            hist[at + stride + n + 2] += v_rc11 - v
            hist[at + stride + n + 3] += v
        for i in range(SIFT_WIDTH):
            for j in range(SIFT_WIDTH):
                at = ((i + 1) * (SIFT_WIDTH + 2) + j + 1) * (n + 2)
                hist[at] += hist[at + n]
                hist[at + 1] += hist[at + n + 1]
                for o in range(n):
                    raw[(i * SIFT_WIDTH + j) * n + o] = hist[at + o]
        opencv_normalise(raw, lanes, out[p])


def dense_sift_one_keypoint_at_a_time(grey, step=2, bin_sizes=PHOW_BIN_SIZES):
    """``densevlad.dense_sift``'s output, each keypoint's histogram scattered on its own."""
    magnitude, orientation_bin, orientation_frac = sift_gradients(grey)
    parts = []
    for b in bin_sizes:
        ys, xs = dense_keypoints(grey.shape, step, b)
        out = np.empty((len(ys), 128), np.float32)
        _one_keypoint_at_a_time(magnitude, orientation_bin, orientation_frac, ys.astype(np.int64),
                                xs.astype(np.int64), *_window(b, grey.shape), out)
        parts.append(out)
    return np.concatenate(parts) if parts else np.zeros((0, 128), np.float32)
