"""The test suite's reference DINOv2: nvslib 0.3's own ViT, written after facebookresearch/dinov2's hub code
(which MegaLoc, BoQ and SALAD load). The library now builds the backbone from transformers' ``Dinov2Model``
(:mod:`nvslib.descriptors.nets.dinov2`); ``tests/test_modern.py`` checks that it gives this module's tokens
on the same weights, and makes its stand-in checkpoints with it.

DINOv2's ViT with its module names (facebookresearch/dinov2 ``dinov2/models/vision_transformer.py``,
``dinov2/layers/``): ``cls_token``, ``pos_embed``, ``mask_token``, ``patch_embed.proj``,
``blocks.N.{norm1, attn.qkv, attn.proj, ls1.gamma, norm2, mlp.fc1, mlp.fc2, ls2.gamma}``, ``norm``;
64-dimensional heads, LayerNorm eps 1e-6. The backbone of MegaLoc, BoQ (DINOv2) and SALAD."""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F


class Attention(nn.Module):
    """``explicit``: ``softmax(q k^T * scale) v`` as MegaLoc's own copy computes it; otherwise
    ``scaled_dot_product_attention`` as DINOv2's current code."""

    def __init__(self, dim: int, explicit: bool = False):
        super().__init__()
        self.heads, self.explicit = dim // 64, explicit
        self.qkv = nn.Linear(dim, 3 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x):
        B, N, C = x.shape
        qkv = self.qkv(x).reshape(B, N, 3, self.heads, C // self.heads)
        if self.explicit:
            q, k, v = qkv.permute(2, 0, 3, 1, 4)
            attn = ((q @ k.transpose(-2, -1)) * (C // self.heads) ** -0.5).softmax(dim=-1)
            x = (attn @ v).transpose(1, 2).reshape(B, N, C)
        else:
            q, k, v = (t.transpose(1, 2) for t in torch.unbind(qkv, 2))
            x = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).contiguous().view(B, N, C)
        return self.proj(x)


class LayerScale(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.gamma = nn.Parameter(torch.ones(dim))

    def forward(self, x):
        return x * self.gamma


class Mlp(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.fc1 = nn.Linear(dim, 4 * dim)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(4 * dim, dim)

    def forward(self, x):
        return self.fc2(self.act(self.fc1(x)))


class Block(nn.Module):
    def __init__(self, dim: int, explicit: bool = False):
        super().__init__()
        self.norm1, self.attn, self.ls1 = nn.LayerNorm(dim, eps=1e-6), Attention(dim, explicit), LayerScale(dim)
        self.norm2, self.mlp, self.ls2 = nn.LayerNorm(dim, eps=1e-6), Mlp(dim), LayerScale(dim)

    def forward(self, x):
        x = x + self.ls1(self.attn(self.norm1(x)))
        return x + self.ls2(self.mlp(self.norm2(x)))


class PatchEmbed(nn.Module):
    def __init__(self, dim: int, patch_size: int):
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x):
        return self.proj(x).flatten(2).transpose(1, 2)


class DinoV2(nn.Module):
    """``vit_base`` for the defaults."""

    def __init__(self, embed_dim: int = 768, depth: int = 12, num_patches: int = 1369, patch_size: int = 14,
                 mask_token: bool = True, explicit_attention: bool = False):
        super().__init__()
        self.patch_size, self.embed_dim = patch_size, embed_dim
        self.patch_embed = PatchEmbed(embed_dim, patch_size)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, embed_dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, num_patches + 1, embed_dim))
        if mask_token:
            self.mask_token = nn.Parameter(torch.zeros(1, embed_dim))
        self.blocks = nn.ModuleList([Block(embed_dim, explicit_attention) for _ in range(depth)])
        self.norm = nn.LayerNorm(embed_dim, eps=1e-6)

    def interpolate_pos_encoding(self, x, w, h):
        """DINOv2's: bicubic, scale factors with its 0.1 offset, no antialiasing (``w`` is the height)."""
        npatch, N = x.shape[1] - 1, self.pos_embed.shape[1] - 1
        if npatch == N and w == h:
            return self.pos_embed
        pos_embed = self.pos_embed.float()
        class_pos_embed, patch_pos_embed = pos_embed[:, 0], pos_embed[:, 1:]
        w0, h0, M = w // self.patch_size, h // self.patch_size, int(math.sqrt(N))
        patch_pos_embed = F.interpolate(patch_pos_embed.reshape(1, M, M, -1).permute(0, 3, 1, 2), mode="bicubic",
                                        antialias=False, scale_factor=((w0 + 0.1) / M, (h0 + 0.1) / M))
        patch_pos_embed = patch_pos_embed.permute(0, 2, 3, 1).view(1, -1, x.shape[-1])
        return torch.cat((class_pos_embed.unsqueeze(0), patch_pos_embed), dim=1).to(x.dtype)

    def tokens(self, x):
        """``prepare_tokens_with_masks`` (no masks), then every block; ``(B, 1 + patches, C)``."""
        _, _, w, h = x.shape
        x = self.patch_embed(x)
        x = torch.cat((self.cls_token.expand(x.shape[0], -1, -1), x), dim=1)
        x = x + self.interpolate_pos_encoding(x, w, h)
        for block in self.blocks:
            x = block(x)
        return x
