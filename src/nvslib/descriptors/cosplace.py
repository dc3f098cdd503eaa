"""CosPlace and EigenPlaces: ResNet-50 + GeM + FC to 2048-D, short side resized to 480.

Papers: Berton et al., Rethinking visual geo-localization for large-scale applications, CVPR 2022;
Berton et al., EigenPlaces: training viewpoint robust models for visual place recognition, ICCV 2023.
Upstream: gmberton/CosPlace ``cosplace_model/cosplace_network.py`` and gmberton/EigenPlaces
``eigenplaces_model/eigenplaces_network.py`` (``GeoLocalizationNet``), loaded as VPR_Tutorial's
``CosPlaceFeatureExtractor`` / ``EigenPlacesFeatureExtractor`` do. Network: :mod:`.nets.geolocalization`.

Upstream commits read: gmberton/CosPlace@7a6f8f69e98f0c9003db7469c58723a1f7d1c9d8,
gmberton/EigenPlaces@5325b16264b94840d4761b7e7b0e0b5e8272215b.
"""

from __future__ import annotations

from .base import register
from .torch_base import TorchDescriptor


@register
class CosPlace(TorchDescriptor):
    name = "cosplace"
    label = "Cos"
    tags = ("paper",)
    summary = "CosPlace ResNet-50 + GeM, 2048-D, cosine"
    reference = "Berton et al., Rethinking visual geo-localization for large-scale applications, CVPR 2022"
    checkpoint = "cosplace"
    resize = 480  # the short side, as VPR_Tutorial's transforms.Resize(480)

    def build(self, state):
        from .nets.geolocalization import GeoLocalizationNet

        return GeoLocalizationNet(2048)


@register
class EigenPlaces(CosPlace):
    name = "eigenplaces"
    label = "Eigen"
    summary = "EigenPlaces ResNet-50 + GeM, 2048-D, cosine"
    reference = "Berton et al., EigenPlaces: training viewpoint robust models for VPR, ICCV 2023"
    checkpoint = "eigenplaces"
