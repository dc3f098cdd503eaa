"""MegaLoc: DINOv2 ViT-B/14 + optimal-transport aggregation, 8448-D, cosine.

Paper: Berton & Masone, MegaLoc: one retrieval to place them all, CVPRW 2025. Upstream: gmberton/MegaLoc
``megaloc_model.py`` (the network and its module names) and gmberton/VPR-methods-evaluation (the
preprocessing: ``ToTensor``, ``Normalize``; the model itself resizes to the nearest multiple of 14,
antialiased). Networks: :mod:`.nets.dinov2`, :mod:`.nets.sinkhorn`, :mod:`.nets.vpr`.

Upstream commit read: gmberton/MegaLoc@4a23a2b02376baf919367a5a7d8be20e4cd402bb (``megaloc_model.py``:
its own ViT, no mask token, written-out attention, position offset 0.1, no antialiasing).
"""

from __future__ import annotations

from .base import register
from .torch_base import IMAGENET_MEAN, IMAGENET_STD, ReleaseDescriptor


@register
class MegaLoc(ReleaseDescriptor):
    name = "megaloc"
    label = "MegaLoc"
    tags = ("modern",)
    summary = "MegaLoc: DINOv2 ViT-B/14 + optimal-transport aggregation, 8448-D, cosine"
    reference = "Berton & Masone, MegaLoc: one retrieval to place them all, CVPRW 2025"
    checkpoint = "megaloc"

    def pipeline(self):
        from torchvision import transforms

        return transforms.Compose([transforms.ToTensor(), transforms.Normalize(list(IMAGENET_MEAN), list(IMAGENET_STD))])

    def network(self, state):
        from .nets.dinov2 import DinoV2, vit_shape
        from .nets.layers import dims
        from .nets.sinkhorn import sinkhorn_shape
        from .nets.vpr import MegaLocAggregator, MegaLocNet

        backbone = DinoV2(**vit_shape(state, "backbone."), explicit_attention=True)
        agg_shape = sinkhorn_shape(state, "aggregator.agg.")
        feat_dim, salad_dim = dims(state, "aggregator.linear.weight"), dims(state, "aggregator.linear.weight", 1)
        return MegaLocNet(backbone, MegaLocAggregator(agg_shape, salad_dim, feat_dim))
