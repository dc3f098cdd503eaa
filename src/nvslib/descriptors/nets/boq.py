"""BoQ's aggregator (amaralibey/Bag-of-Queries ``src/boq.py``): ``proj_c`` (3x3 conv), ``norm_input``,
``boqs.N.{encoder, queries, self_attn, norm_q, cross_attn, norm_out}`` (torch's own transformer
modules), ``fc``. Read at
amaralibey/Bag-of-Queries@fb61976bd2d6ee8612f991d53947a9280f406123."""

from __future__ import annotations

import torch
from torch import nn

from .layers import dims


class BoQBlock(nn.Module):
    def __init__(self, dim: int, heads: int, num_queries: int):
        super().__init__()
        self.encoder = nn.TransformerEncoderLayer(d_model=dim, nhead=heads, dim_feedforward=4 * dim, batch_first=True, dropout=0.0)
        self.queries = nn.Parameter(torch.randn(1, num_queries, dim))
        self.self_attn = nn.MultiheadAttention(dim, num_heads=heads, batch_first=True)
        self.norm_q = nn.LayerNorm(dim)
        self.cross_attn = nn.MultiheadAttention(dim, num_heads=heads, batch_first=True)
        self.norm_out = nn.LayerNorm(dim)

    def forward(self, x):
        x = self.encoder(x)
        q = self.queries.repeat(x.size(0), 1, 1)
        q = self.norm_q(q + self.self_attn(q, q, q)[0])
        out, _ = self.cross_attn(q, x, x)
        return x, self.norm_out(out)


class BagOfQueries(nn.Module):
    def __init__(self, in_channels: int, proj_channels: int, num_queries: int, num_layers: int, row_dim: int):
        super().__init__()
        self.proj_c = nn.Conv2d(in_channels, proj_channels, kernel_size=3, padding=1)
        self.norm_input = nn.LayerNorm(proj_channels)
        self.boqs = nn.ModuleList([BoQBlock(proj_channels, proj_channels // 64, num_queries) for _ in range(num_layers)])
        self.fc = nn.Linear(num_layers * num_queries, row_dim)

    def forward(self, x):
        x = self.norm_input(self.proj_c(x).flatten(2).permute(0, 2, 1))
        outs = []
        for block in self.boqs:
            x, out = block(x)
            outs.append(out)
        out = self.fc(torch.cat(outs, dim=1).permute(0, 2, 1)).flatten(1)
        return torch.nn.functional.normalize(out, p=2, dim=-1)


def boq_shape(state: dict, prefix: str) -> dict[str, int]:
    layers = len({k.split(".")[len(prefix.split("."))] for k in state if k.startswith(prefix + "boqs.")})
    return {"in_channels": dims(state, prefix + "proj_c.weight", 1), "proj_channels": dims(state, prefix + "proj_c.weight"),
            "num_queries": dims(state, prefix + "boqs.0.queries", 1), "num_layers": layers,
            "row_dim": dims(state, prefix + "fc.weight")}
