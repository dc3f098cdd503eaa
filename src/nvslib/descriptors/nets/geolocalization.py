"""CosPlace's and EigenPlaces' ``GeoLocalizationNet('ResNet50', dim)`` (gmberton/CosPlace
``cosplace_model/cosplace_network.py``, gmberton/EigenPlaces ``eigenplaces_model/eigenplaces_network.py``):
module names ``backbone.*`` and ``aggregation.{1.p, 3.weight, 3.bias}``. Read at gmberton/CosPlace@7a6f8f69e98f0c9003db7469c58723a1f7d1c9d8
and gmberton/EigenPlaces@5325b16264b94840d4761b7e7b0e0b5e8272215b."""

from __future__ import annotations

import torchvision
from torch import nn

from .layers import Flatten, GeM, L2Norm


class GeoLocalizationNet(nn.Module):
    def __init__(self, fc_output_dim: int = 2048):
        super().__init__()
        resnet = torchvision.models.resnet50(weights=None)
        self.backbone = nn.Sequential(*list(resnet.children())[:-2])
        self.aggregation = nn.Sequential(L2Norm(1), GeM(), Flatten(), nn.Linear(2048, fc_output_dim), L2Norm(1))

    def forward(self, x):
        return self.aggregation(self.backbone(x))
