"""HDC-DELF: DELF local features (TensorFlow Hub, at most 200) aggregated by HDC, as VPR_Tutorial does.

Papers: Noh et al., Large-scale image retrieval with attentive deep local features, ICCV 2017; Neubert
& Schubert, Hyperdimensional computing as a framework for systematic aggregation of image descriptors,
CVPR 2021. Upstream: stschubert/VPR_Tutorial ``feature_extraction/feature_extractor_local.py``
(``DELF``, ``https://tfhub.dev/google/delf/1``) and ``feature_aggregation/hdc.py``
(:mod:`nvslib.descriptors.hdc`). Needs TensorFlow (``pip install 'nvslib[tf]'``).

Upstream commits read: stschubert/VPR_Tutorial@24c08d232564700e93ba8e3f2e72b6c15b0e9b25
(``feature_extractor_local.py``), @28136448d096e592548647d781529c6730d51e45 (``hdc.py``).
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from ..errors import ConfigError
from .base import Descriptor, l2_normalize, register
from .hdc import LocalFeatures, hdc_aggregate


@register
class HDCDELF(Descriptor):
    name = "hdc-delf"
    label = "HDC"
    tags = ("paper",)
    summary = "DELF local features (<= 200) aggregated by HDC (4096-D), cosine"
    reference = "Neubert & Schubert, CVPR 2021 (HDC); Noh et al., DELF, ICCV 2017"
    weights = ("delf",)
    defaults = {"max_features": 200, "n_dims": 4096, "n_x": 5, "n_y": 7}

    def __init__(self, **options):
        super().__init__(**options)
        self._delf = None

    def _load(self):
        if self._delf is None:
            os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")  # TensorFlow's start-up log is not the user's business
            try:
                import tensorflow  # noqa: F401

                with warnings.catch_warnings():  # tensorflow-hub 0.16 imports the deprecated pkg_resources
                    warnings.simplefilter("ignore", UserWarning)
                    import tensorflow_hub as hub
            except ImportError as exc:
                raise ConfigError(f"hdc-delf needs TensorFlow and tensorflow-hub ({exc}); install with: pip install 'nvslib[tf]'") from None
            from .weights import fetch

            folder = fetch("delf")  # the unpacked SavedModel folder; offline and missing, the error names URL and folder
            self._delf = hub.load(str(folder)).signatures["default"]
        return self._delf

    def local_features(self, image: np.ndarray) -> LocalFeatures:
        delf = self._load()
        import tensorflow as tf

        out = delf(image=tf.image.convert_image_dtype(image, tf.float32), score_threshold=tf.constant(0.0),
                           image_scales=tf.constant([1.0]), max_feature_num=tf.constant(self.config["max_features"]))
        return LocalFeatures(np.array(out["features"]), np.array(out["locations"]), image.shape[0], image.shape[1])

    def describe(self, images):
        c = self.config
        return l2_normalize(np.stack([hdc_aggregate(self.local_features(img), c["n_dims"], c["n_x"], c["n_y"]) for img in images]))
