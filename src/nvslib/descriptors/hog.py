"""HOG: one histogram-of-oriented-gradients vector for the whole image.

Origin: Dalal and Triggs (CVPR 2005) introduced HOG for detection; VPR-Bench
(Zaffar et al., IJCV 2021) uses it as a holistic place descriptor by resizing the
greyscale image to 512x512 and computing OpenCV's HOG over the whole image with
32x32 blocks, 16x16 block stride and cells, and 9 orientation bins, compared by
cosine similarity. Those are the defaults here.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

from .base import Descriptor, l2_normalize, register


@register
class HOG(Descriptor):
    name = "hog"
    summary = "whole-image HOG on a 512x512 greyscale resize (VPR-Bench settings), cosine"
    reference = "Dalal & Triggs, CVPR 2005; VPR-Bench configuration (Zaffar et al., IJCV 2021)"
    defaults = {"size": 512, "block": 32, "stride": 16, "cell": 16, "bins": 9}

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        c = self.config
        hog = cv2.HOGDescriptor(
            (c["size"], c["size"]), (c["block"], c["block"]), (c["stride"], c["stride"]),
            (c["cell"], c["cell"]), c["bins"],
        )
        feats = []
        for img in images:
            grey = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
            grey = cv2.resize(grey, (c["size"], c["size"]), interpolation=cv2.INTER_AREA)
            feats.append(hog.compute(grey).ravel())
        return l2_normalize(np.stack(feats))
