"""An example nvslib plugin: a training-free descriptor registered by entry point (see ``pyproject.toml``).

Origin: written for nvslib's documentation (no paper). No upstream code is followed.
"""

from __future__ import annotations

import cv2
import numpy as np

from nvslib.descriptors import Descriptor, l2_normalize


class GradientThumbnail(Descriptor):
    """The gradient magnitude of a small grey thumbnail, L2-normalised: a holistic descriptor compared by cosine."""

    name = "gradient-thumbnail"
    label = "GradThumb"
    summary = "gradient magnitude of a 32x24 grey thumbnail, L2-normalised (example plugin)"
    reference = "nvslib-example-plugin (no paper)"
    tags = ("plugin",)
    defaults = {"width": 32, "height": 24}

    def describe(self, images):
        size = (self.config["width"], self.config["height"])
        out = []
        for image in images:
            grey = cv2.resize(cv2.cvtColor(np.asarray(image), cv2.COLOR_RGB2GRAY), size, interpolation=cv2.INTER_AREA)
            grey = grey.astype(np.float32) / 255.0
            gx, gy = cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)
            out.append(np.sqrt(gx * gx + gy * gy).ravel())
        return l2_normalize(np.stack(out))
