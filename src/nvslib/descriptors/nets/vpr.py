"""The backbone + aggregator networks of MegaLoc, BoQ and SALAD, with their checkpoints' module names:
BoQ's ``src/backbones.py`` (amaralibey/Bag-of-Queries@1a4965ea7dfd9bd0dd846adf7a0e430f68101d12), SALAD's
``models/backbones/dinov2.py`` (serizba/salad@3e39fa6dd66e15611ca157a622a88f9a19cbb55e), MegaLoc's
``MegaLoc`` and ``Aggregator`` (gmberton/MegaLoc@4a23a2b02376baf919367a5a7d8be20e4cd402bb)."""

from __future__ import annotations

import torchvision
import torchvision.transforms.functional as tfm
from torch import nn
from torch.nn import functional as F

from .sinkhorn import SinkhornAggregator


class VPRModel(nn.Module):
    """BoQ's and SALAD's ``VPRModel``: ``backbone`` then ``aggregator``."""

    def __init__(self, backbone: nn.Module, aggregator: nn.Module):
        super().__init__()
        self.backbone, self.aggregator = backbone, aggregator

    def forward(self, x):
        return self.aggregator(self.backbone(x))


class BoQDinoBackbone(nn.Module):
    """BoQ's DinoV2: every block, no final norm, patch tokens only, as a feature map."""

    def __init__(self, dino: nn.Module):
        super().__init__()
        self.dino = dino

    def forward(self, x):
        B, _, H, W = x.shape
        tokens = self.dino.tokens(x)[:, 1:]
        return tokens.permute(0, 2, 1).reshape(B, -1, H // 14, W // 14)


class BoQResNetBackbone(nn.Module):
    """BoQ's ResNet-50 with ``crop_last_block``: up to layer3."""

    def __init__(self):
        super().__init__()
        resnet = torchvision.models.resnet50(weights=None)
        self.net = nn.Sequential(resnet.conv1, resnet.bn1, resnet.relu, resnet.maxpool, resnet.layer1, resnet.layer2,
                                 resnet.layer3)

    def forward(self, x):
        return self.net(x)


class SaladBackbone(nn.Module):
    """SALAD's DINOv2: ``norm_layer=True``, ``return_token=True``."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x):
        B, _, H, W = x.shape
        tokens = self.model.norm(self.model.tokens(x))
        return tokens[:, 1:].reshape(B, H // 14, W // 14, -1).permute(0, 3, 1, 2), tokens[:, 0]


class MegaLocAggregator(nn.Module):
    def __init__(self, agg_shape: dict, salad_dim: int, feat_dim: int):
        super().__init__()
        self.agg = SinkhornAggregator(**agg_shape)
        self.linear = nn.Linear(salad_dim, feat_dim)

    def forward(self, x):
        return self.linear(self.agg(x))


class MegaLocNet(nn.Module):
    """gmberton/MegaLoc's ``MegaLocModel``: resizes to multiples of 14, DINOv2 with its final norm, SALAD
    aggregation of the patch tokens and the class token, a linear layer, L2."""

    def __init__(self, backbone: nn.Module, aggregator: nn.Module):
        super().__init__()
        self.backbone, self.aggregator = backbone, aggregator

    def forward(self, images):
        _, _, h, w = images.shape
        if h % 14 or w % 14:
            images = tfm.resize(images, [round(h / 14) * 14, round(w / 14) * 14], antialias=True)
        B, _, H, W = images.shape
        x = self.backbone.norm(self.backbone.tokens(images))
        features = x[:, 1:].reshape(B, H // 14, W // 14, -1).permute(0, 3, 1, 2)
        return F.normalize(self.aggregator((features, x[:, 0])), p=2.0, dim=1)
