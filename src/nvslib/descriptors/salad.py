"""SALAD: DINOv2 ViT-B/14 + Sinkhorn-assigned local aggregation, 8448-D, cosine.

Paper: Izquierdo & Civera, Optimal transport aggregation for visual place recognition, CVPR 2024.
Upstream: serizba/salad ``models/backbones/dinov2.py`` and ``models/aggregators/salad.py``;
preprocessing as its ``eval.py``: ``Resize(322, 322)`` bilinear on the image, ``ToTensor``,
``Normalize``. Networks: :mod:`.nets.dinov2`, :mod:`.nets.sinkhorn`, :mod:`.nets.vpr`.

Upstream commit read: serizba/salad@3e39fa6dd66e15611ca157a622a88f9a19cbb55e (both files).
"""

from __future__ import annotations

from .base import register
from .torch_base import IMAGENET_MEAN, IMAGENET_STD, ReleaseDescriptor


@register
class SALAD(ReleaseDescriptor):
    name = "salad"
    label = "SALAD"
    tags = ("modern",)
    summary = "SALAD: DINOv2 ViT-B/14 + Sinkhorn-assigned local aggregation, 8448-D, cosine"
    reference = "Izquierdo & Civera, Optimal transport aggregation for visual place recognition, CVPR 2024"
    checkpoint = "salad"

    def pipeline(self):
        from torchvision import transforms

        return transforms.Compose([
            transforms.ToPILImage(),
            transforms.Resize((322, 322), interpolation=transforms.InterpolationMode.BILINEAR),
            transforms.ToTensor(),
            transforms.Normalize(list(IMAGENET_MEAN), list(IMAGENET_STD)),
        ])

    def network(self, state):
        from .nets.dinov2 import DinoV2, vit_shape
        from .nets.sinkhorn import SinkhornAggregator, sinkhorn_shape
        from .nets.vpr import SaladBackbone, VPRModel

        model = DinoV2(**vit_shape(state, "backbone.model."))
        return VPRModel(SaladBackbone(model), SinkhornAggregator(**sinkhorn_shape(state, "aggregator.")))
