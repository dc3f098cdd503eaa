"""Layers shared by the learned descriptors' networks, defined once."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from ...errors import WeightsError


def dims(state: dict, key: str, axis: int = 0) -> int:
    """One dimension of a checkpoint tensor, or the error that it is missing."""
    if key not in state:
        raise WeightsError(f"no {key} in the checkpoint")
    return int(state[key].shape[axis])


class L2Norm(nn.Module):
    """L2 normalisation along ``dim``."""

    def __init__(self, dim: int = -1):
        super().__init__()
        self.dim = dim

    def forward(self, x):
        return F.normalize(x, p=2.0, dim=self.dim)


class GeM(nn.Module):
    """Generalised-mean pooling with a learned exponent ``p`` (gmberton's ``GeM``)."""

    def __init__(self, p: float = 3, eps: float = 1e-6):
        super().__init__()
        self.p = nn.Parameter(torch.ones(1) * p)
        self.eps = eps

    def forward(self, x):
        return F.avg_pool2d(x.clamp(min=self.eps).pow(self.p), (x.size(-2), x.size(-1))).pow(1.0 / self.p)


class Flatten(nn.Module):
    """``(N, ...) -> (N, -1)``."""

    def forward(self, x):
        return x.reshape(x.size(0), -1)
