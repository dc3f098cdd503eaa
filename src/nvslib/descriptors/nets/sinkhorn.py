"""SALAD's aggregation (serizba/salad ``models/aggregators/salad.py``; MegaLoc's ``FeatureAggregator``,
gmberton/MegaLoc ``megaloc_model.py``): ``token_features``, ``cluster_features``, ``score`` (1x1
convolutions), ``dust_bin``; optimal-transport assignment by 3 Sinkhorn iterations. The checkpoints' module names
are read at serizba/salad@3e39fa6dd66e15611ca157a622a88f9a19cbb55e and gmberton/MegaLoc@4a23a2b02376baf919367a5a7d8be20e4cd402bb;
the solver, :func:`optimal_transport_assignment`, is nvslib's own, written from the method and held equal to a
probability-domain Sinkhorn in float64 by ``tests/test_modern.py``."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from .layers import dims

SINKHORN_ITERATIONS = 3  # SALAD's and MegaLoc's aggregators run three


def optimal_transport_assignment(scores: torch.Tensor, dustbin: torch.Tensor, iterations: int = 3) -> torch.Tensor:
    """Log of the soft assignment of ``tokens`` local features to ``clusters`` and a dustbin, by entropic optimal
    transport (SALAD, Izquierdo and Civera, CVPR 2024, Sec. 3.2; the Sinkhorn algorithm in the log domain).

    ``scores`` is ``(batch, clusters, tokens)``; the dustbin is one more row, every entry ``dustbin``. The plan's
    marginals: each token carries mass ``1 / (tokens + clusters)``; each cluster receives the same, the dustbin the
    rest, ``(tokens - clusters) / (tokens + clusters)``, so both sides total ``tokens / (tokens + clusters)``.
    ``iterations`` alternate updates of the row and column potentials (each makes its own marginals exact). The
    plan is returned scaled by ``tokens + clusters`` (in the log domain), so that a token's column is its assignment
    over the clusters and the dustbin (summing to 1 once the column update has run).

    Returns
    -------
    torch.Tensor
        ``(batch, clusters + 1, tokens)``: log assignment weights, the dustbin's in the last row.
    """
    batch, clusters, tokens = scores.shape
    logits = torch.cat([scores, dustbin.to(scores.dtype).expand(batch, 1, tokens)], dim=1)
    log_total = math.log(tokens + clusters)
    options = {"dtype": scores.dtype, "device": scores.device}
    log_rows = torch.full((clusters + 1,), -log_total, **options)
    log_rows[clusters] += math.log(tokens - clusters)
    log_columns = torch.full((tokens,), -log_total, **options)
    row_potential, column_potential = torch.zeros(batch, clusters + 1, **options), torch.zeros(batch, tokens, **options)
    for _ in range(iterations):
        row_potential = log_rows - torch.logsumexp(logits + column_potential[:, None, :], dim=2)
        column_potential = log_columns - torch.logsumexp(logits + row_potential[:, :, None], dim=1)
    return logits + row_potential[:, :, None] + column_potential[:, None, :] + log_total


class SinkhornAggregator(nn.Module):
    def __init__(self, num_channels: int, num_clusters: int, cluster_dim: int, token_dim: int, mlp_dim: int = 512):
        super().__init__()
        self.num_clusters, self.cluster_dim = num_clusters, cluster_dim
        self.token_features = nn.Sequential(nn.Linear(num_channels, mlp_dim), nn.ReLU(), nn.Linear(mlp_dim, token_dim))
        self.cluster_features = nn.Sequential(nn.Conv2d(num_channels, mlp_dim, 1), nn.Identity(), nn.ReLU(),
                                              nn.Conv2d(mlp_dim, cluster_dim, 1))
        self.score = nn.Sequential(nn.Conv2d(num_channels, mlp_dim, 1), nn.Identity(), nn.ReLU(),
                                   nn.Conv2d(mlp_dim, num_clusters, 1))
        self.dust_bin = nn.Parameter(torch.tensor(1.0))

    def forward(self, features_and_token):
        x, t = features_and_token
        f = self.cluster_features(x).flatten(2)
        p = self.score(x).flatten(2)
        t = self.token_features(t)
        p = torch.exp(optimal_transport_assignment(p, self.dust_bin, SINKHORN_ITERATIONS))[:, :-1, :]
        p = p.unsqueeze(1).repeat(1, self.cluster_dim, 1, 1)
        f = f.unsqueeze(2).repeat(1, 1, self.num_clusters, 1)
        f = torch.cat([F.normalize(t, p=2, dim=-1), F.normalize((f * p).sum(dim=-1), p=2, dim=1).flatten(1)], dim=-1)
        return F.normalize(f, p=2, dim=-1)


def sinkhorn_shape(state: dict, prefix: str) -> dict[str, int]:
    return {"num_channels": dims(state, prefix + "score.0.weight", 1), "num_clusters": dims(state, prefix + "score.3.weight"),
            "cluster_dim": dims(state, prefix + "cluster_features.3.weight"), "token_dim": dims(state, prefix + "token_features.2.weight"),
            "mlp_dim": dims(state, prefix + "score.0.weight")}
