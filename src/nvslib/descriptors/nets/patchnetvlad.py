"""Patch-NetVLAD's model (QVPR/Patch-NetVLAD ``patchnetvlad/models/models_generic.py`` ``get_model``,
``patchnetvlad/models/netvlad.py``, ``patchnetvlad/models/local_matcher.py``): ``encoder`` = VGG-16
conv layers up to conv5_3 (ReLU and pool removed), ``pool`` = (Patch)NetVLAD with ``conv.weight`` and
``centroids`` (vladv1, no bias), ``WPCA`` = 1x1 conv to ``num_pcs`` + L2 (none when ``num_pcs`` is None). The
``patchnetvlad`` 0.1.8 wheel is the tests' reference (tests/test_upstream.py, end to end on the same weights)."""

from __future__ import annotations

import torch
import torchvision
from torch import nn
from torch.nn import functional as F

from .layers import Flatten, L2Norm

ENCODER_DIM = 512  # VGG-16 conv5_3 channels


class VLAD(nn.Module):
    def __init__(self, num_clusters: int = 64, patch_size: int = 5, stride: int = 1):
        super().__init__()
        self.patch_size, self.stride = patch_size, stride
        self.conv = nn.Conv2d(ENCODER_DIM, num_clusters, kernel_size=(1, 1), bias=False)
        self.centroids = nn.Parameter(torch.rand(num_clusters, ENCODER_DIM))

    def residuals(self, x):
        """Soft-assigned residuals ``(N, K, C, H, W)`` of L2-normalised local features."""
        x = F.normalize(x, p=2, dim=1)
        a = F.softmax(self.conv(x), dim=1)  # (N, K, H, W)
        return (x[:, None] - self.centroids[None, :, :, None, None]) * a[:, :, None]

    def forward(self, x):
        """Holistic NetVLAD (N, K*C): intra-normalised, then L2-normalised."""
        x = F.normalize(x, p=2, dim=1)
        a = F.softmax(self.conv(x), dim=1).flatten(2)  # (N, K, HW)
        flat = x.flatten(2)  # (N, C, HW)
        vlad = torch.einsum("nkl,ncl->nkc", a, flat) - self.centroids[None] * a.sum(-1)[..., None]
        return F.normalize(F.normalize(vlad, p=2, dim=2).flatten(1), p=2, dim=1)

    def patches(self, x):
        """Patch descriptors (N, K*C, P) over patch_size x patch_size windows of the feature map.

        Window means come from an integral image and a dilated grouped convolution,
        the operations (and so the rounding) of Patch-NetVLAD's own
        ``get_integral_feature`` and ``get_square_regions_from_integral``.
        """
        n = x.shape[0]
        res = self.residuals(x)
        _, k, c, h, w = res.shape
        integral = F.pad(torch.cumsum(torch.cumsum(res.reshape(n, k * c, h, w), dim=-1), dim=-2), (1, 0, 1, 0))
        kernel = torch.ones(k * c, 1, 2, 2, dtype=integral.dtype, device=integral.device)
        kernel[:, :, 0, -1] = -1
        kernel[:, :, -1, 0] = -1
        regions = F.conv2d(integral, kernel, stride=self.stride, groups=k * c, dilation=self.patch_size) / self.patch_size**2
        regions = F.normalize(regions.reshape(n, k, c, -1), p=2, dim=2).reshape(n, k * c, -1)
        return F.normalize(regions, p=2, dim=1)


class PatchNetVLADNet(nn.Module):
    def __init__(self, num_pcs: int | None = 512, num_clusters: int = 64, patch_size: int = 5, stride: int = 1):
        super().__init__()
        self.encoder = nn.Sequential(*list(torchvision.models.vgg16(weights=None).features.children())[:-2])
        self.pool = VLAD(num_clusters, patch_size, stride)
        if num_pcs is not None:
            self.WPCA = nn.Sequential(nn.Conv2d(ENCODER_DIM * num_clusters, num_pcs, kernel_size=(1, 1)), Flatten(), L2Norm(-1))
