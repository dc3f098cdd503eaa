"""AlexNet conv3 with a Gaussian random projection, as VPR_Tutorial configures it.

Paper: Krizhevsky et al., ImageNet classification with deep convolutional neural networks, NeurIPS
2012; the conv3 place descriptor of Sunderhauf et al., On the performance of ConvNet features for place
recognition, IROS 2015. Upstream: stschubert/VPR_Tutorial ``feature_extraction/feature_extractor_holistic.py``
(``AlexNetConv3Extractor``): ImageNet AlexNet ``features[:7]``, 224x224 input, flattened and projected to
4096-D by ``standard_normal`` (seed 0) with unit-norm rows. Checked by tests/test_upstream.py against
torchvision's own transforms and model on the same weights.

Upstream commit read: stschubert/VPR_Tutorial@5ced9458273a4fbef7d8a9c6bc58bc2a22b39b63.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from .base import register
from .torch_base import TorchDescriptor


@lru_cache(maxsize=2)
def gaussian_projection(in_dims: int, out_dims: int, seed: int = 0) -> np.ndarray:
    """VPR_Tutorial's projection: ``standard_normal([in, out])`` (float32), rows scaled to unit norm."""
    proj = np.random.default_rng(seed).standard_normal([in_dims, out_dims], "float32")
    return proj / np.linalg.norm(proj, axis=1, keepdims=True)


@register
class AlexNetConv3(TorchDescriptor):
    name = "alexnet"
    label = "Alex"
    tags = ("paper",)
    summary = "ImageNet AlexNet conv3, 4096-D Gaussian random projection, cosine"
    reference = "Krizhevsky et al., NeurIPS 2012; conv3 place descriptor of Sunderhauf et al., IROS 2015"
    checkpoint = "alexnet"
    resize = [224, 224]
    defaults = {**TorchDescriptor.defaults, "n_dims": 4096}

    def build(self, state):
        import torchvision

        return torchvision.models.alexnet(weights=None)

    def forward(self, x):
        return self.model().features[:7](x)

    def postprocess(self, features):
        flat = features.reshape(len(features), -1)
        from ..determinism import fixed_threads

        with fixed_threads():
            return flat @ gaussian_projection(flat.shape[1], self.config["n_dims"])
