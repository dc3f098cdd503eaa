"""BoQ: learned queries cross-attending DINOv2 (12288-D) or ResNet-50 (16384-D) features, cosine.

Paper: Ali-bey et al., BoQ: a place is worth a bag of learnable queries, CVPR 2024. Upstream:
amaralibey/Bag-of-Queries ``src/backbones.py`` and ``src/boq.py``; preprocessing as its README:
``ToTensor``, ``Resize(322, 322)`` bicubic antialiased on the tensor (ResNet-50: 384 x 384),
``Normalize``. Networks: :mod:`.nets.boq`, :mod:`.nets.dinov2`, :mod:`.nets.vpr`.

Upstream commits read: amaralibey/Bag-of-Queries@1a4965ea7dfd9bd0dd846adf7a0e430f68101d12
(``src/backbones.py``), @fb61976bd2d6ee8612f991d53947a9280f406123 (``src/boq.py``).
"""

from __future__ import annotations

from .base import register
from .torch_base import IMAGENET_MEAN, IMAGENET_STD, ReleaseDescriptor, TorchDescriptor

BOQ_BACKBONES = {"dinov2": ("boq-dinov2", 322), "resnet50": ("boq-resnet50", 384)}


@register
class BoQ(ReleaseDescriptor):
    name = "boq"
    label = "BoQ"
    tags = ("modern",)
    summary = "Bag-of-Queries: learned queries cross-attending DINOv2 (12288-D) or ResNet-50 (16384-D) features, cosine"
    reference = "Ali-bey et al., BoQ: a place is worth a bag of learnable queries, CVPR 2024"
    defaults = {**TorchDescriptor.defaults, "backbone": "dinov2"}
    choices = {"backbone": tuple(BOQ_BACKBONES)}

    @property
    def checkpoint(self) -> str:  # type: ignore[override]
        return BOQ_BACKBONES[self.config["backbone"]][0]

    def pipeline(self):
        from torchvision import transforms

        size = BOQ_BACKBONES[self.config["backbone"]][1]
        return transforms.Compose([
            transforms.ToTensor(),
            transforms.Resize((size, size), interpolation=transforms.InterpolationMode.BICUBIC, antialias=True),
            transforms.Normalize(list(IMAGENET_MEAN), list(IMAGENET_STD)),
        ])

    def network(self, state):
        from .nets.boq import BagOfQueries, boq_shape
        from .nets.dinov2 import DinoV2, vit_shape
        from .nets.vpr import BoQDinoBackbone, BoQResNetBackbone, VPRModel

        aggregator = BagOfQueries(**boq_shape(state, "aggregator."))
        if self.config["backbone"] == "dinov2":
            return VPRModel(BoQDinoBackbone(DinoV2(**vit_shape(state, "backbone.dino."))), aggregator)
        return VPRModel(BoQResNetBackbone(), aggregator)
