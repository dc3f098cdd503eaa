"""HOG: one histogram-of-oriented-gradients vector for the whole image, as VPR-Bench computes it.

Origin: Dalal and Triggs (CVPR 2005) introduced HOG for detection; VPR-Bench
(Zaffar et al., IJCV 2021, ``VPR_Techniques/HOG_VPR.py``) uses it as a holistic
place descriptor: the colour image as OpenCV reads it, resized to 512x512 with
``cv2.resize``'s default (bilinear) interpolation, OpenCV's HOG over the whole
image with 16x16 blocks, 8x8 block stride, 16x16 cells and 9 orientation bins
(a colour image contributes, at each pixel, the gradient of its strongest
channel, the first in OpenCV's BGR order where channels tie, so the image is
given in the BGR order VPR-Bench reads), compared by cosine similarity. Those
are the defaults here. On Corridor images decoded by IJG libjpeg 9 (VPR-Bench's
decoder) this gives the benchmark's precomputed score matrix to 1e-5
(``tests/test_vprbench.py``); pip's OpenCV and Pillow decode with libjpeg-turbo,
whose slightly different pixels move Corridor's AUC from 0.309 to 0.316.

Upstream commit read: MubarizZaffar/VPR-Bench@1f78cf83661886840ba4ef9ac3d66a01db2f1458 (``HOG_VPR.py``).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from .base import Descriptor, l2_normalize, register


@register
class HOG(Descriptor):
    name = "hog"
    label = "HOG"
    vprbench_method = "HOG"  # its folder in VPR-Bench's precomputed_matches
    tags = ("vprbench", "quick")
    summary = "whole-image HOG of the colour image resized to 512x512 (VPR-Bench's HOG_VPR), cosine"
    reference = "Dalal & Triggs, CVPR 2005; VPR-Bench HOG_VPR (Zaffar et al., IJCV 2021)"
    version = 2  # 2: VPR-Bench's parameters and image handling
    defaults = {"size": 512, "block": 16, "stride": 8, "cell": 16, "bins": 9}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        c = self.config
        hog = cv2.HOGDescriptor((c["size"], c["size"]), (c["block"], c["block"]), (c["stride"], c["stride"]),
                                (c["cell"], c["cell"]), c["bins"])
        # OpenCV's HOG keeps the first strongest channel's gradient: ties (grey pixels) make the order matter
        bgr = (np.ascontiguousarray(img[..., ::-1]) for img in images)
        return l2_normalize(np.stack([hog.compute(cv2.resize(im, (c["size"], c["size"]))).ravel() for im in bgr]))
