"""SALAD's aggregation (serizba/salad ``models/aggregators/salad.py``; MegaLoc's ``FeatureAggregator``,
gmberton/MegaLoc ``megaloc_model.py``): ``token_features``, ``cluster_features``, ``score`` (1x1
convolutions), ``dust_bin``; optimal-transport assignment by 3 Sinkhorn iterations. Read at
serizba/salad@3e39fa6dd66e15611ca157a622a88f9a19cbb55e and gmberton/MegaLoc@4a23a2b02376baf919367a5a7d8be20e4cd402bb."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F

from .layers import dims


def log_otp_solver(log_a, log_b, M, num_iters: int = 20, reg: float = 1.0):
    M = M / reg
    u, v = torch.zeros_like(log_a), torch.zeros_like(log_b)
    for _ in range(num_iters):
        u = log_a - torch.logsumexp(M + v.unsqueeze(1), dim=2).squeeze()
        v = log_b - torch.logsumexp(M + u.unsqueeze(2), dim=1).squeeze()
    return M + u.unsqueeze(2) + v.unsqueeze(1)


def get_matching_probs(S, dustbin_score, num_iters: int = 3, reg: float = 1.0):
    batch_size, m, n = S.size()
    S_aug = torch.empty(batch_size, m + 1, n, dtype=S.dtype, device=S.device)
    S_aug[:, :m, :n] = S
    S_aug[:, m, :] = dustbin_score
    norm = -torch.tensor(math.log(n + m), device=S.device)
    log_a, log_b = norm.expand(m + 1).contiguous(), norm.expand(n).contiguous()
    log_a[-1] = log_a[-1] + math.log(n - m)
    log_a, log_b = log_a.expand(batch_size, -1), log_b.expand(batch_size, -1)
    return log_otp_solver(log_a, log_b, S_aug, num_iters=num_iters, reg=reg) - norm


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
        p = torch.exp(get_matching_probs(p, self.dust_bin, 3))[:, :-1, :]
        p = p.unsqueeze(1).repeat(1, self.cluster_dim, 1, 1)
        f = f.unsqueeze(2).repeat(1, 1, self.num_clusters, 1)
        f = torch.cat([F.normalize(t, p=2, dim=-1), F.normalize((f * p).sum(dim=-1), p=2, dim=1).flatten(1)], dim=-1)
        return F.normalize(f, p=2, dim=-1)


def sinkhorn_shape(state: dict, prefix: str) -> dict[str, int]:
    return {"num_channels": dims(state, prefix + "score.0.weight", 1), "num_clusters": dims(state, prefix + "score.3.weight"),
            "cluster_dim": dims(state, prefix + "cluster_features.3.weight"), "token_dim": dims(state, prefix + "token_features.2.weight"),
            "mlp_dim": dims(state, prefix + "score.0.weight")}
