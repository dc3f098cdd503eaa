"""Today's learned place descriptors: MegaLoc, BoQ (DINOv2 and ResNet-50) and SALAD.

Networks are defined here with the module names of their published checkpoints
(read from the upstream code: gmberton/MegaLoc ``megaloc_model.py``,
amaralibey/Bag-of-Queries ``src/backbones.py`` and ``src/boq.py``,
serizba/salad ``models/backbones/dinov2.py`` and ``models/aggregators/salad.py``,
and facebookresearch/dinov2 ``dinov2/models/vision_transformer.py``), so their
checkpoints load offline with strict keys and shapes, without executing hub code.
The architecture is read from the checkpoint (ViT width and depth, clusters,
queries, output size); a file under a release name must have the release's
shapes (:data:`nvslib.descriptors.weights.WEIGHTS`).

Preprocessing, as each method's own evaluation code does it:

* ``megaloc``: ``ToTensor``, ``Normalize`` (gmberton/VPR-methods-evaluation);
  the model itself resizes to the nearest multiple of 14 (antialiased).
* ``boq`` (``backbone="dinov2"``): ``ToTensor``, ``Resize(322, 322)`` bicubic
  antialiased on the tensor, ``Normalize`` (the BoQ README); ``backbone="resnet50"``: 384 x 384.
* ``salad``: ``Resize(322, 322)`` bilinear on the image, ``ToTensor``, ``Normalize`` (SALAD's ``eval.py``).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from ..errors import ConfigError, WeightsError
from .learned import IMAGENET_MEAN, IMAGENET_STD, TorchDescriptor, _torch
from .base import register


# ------------------------------------------------------------------ DINOv2


def dinov2(embed_dim: int = 768, depth: int = 12, num_patches: int = 1369, patch_size: int = 14,
           mask_token: bool = True, explicit_attention: bool = False):
    """DINOv2's ViT (``vit_base`` for the defaults) with its module names: ``cls_token``,
    ``pos_embed``, ``mask_token``, ``patch_embed.proj``, ``blocks.N.{norm1, attn.qkv, attn.proj,
    ls1.gamma, norm2, mlp.fc1, mlp.fc2, ls2.gamma}``, ``norm``; 64-dimensional heads, LayerNorm eps 1e-6.

    ``explicit_attention`` computes ``softmax(q k^T * scale) v`` as MegaLoc's own copy does;
    otherwise ``scaled_dot_product_attention`` as DINOv2's current code.
    """
    torch = _torch()
    from torch import nn
    from torch.nn import functional as F

    heads = embed_dim // 64

    class Attention(nn.Module):
        def __init__(self):
            super().__init__()
            self.qkv = nn.Linear(embed_dim, 3 * embed_dim)
            self.proj = nn.Linear(embed_dim, embed_dim)

        def forward(self, x):
            B, N, C = x.shape
            qkv = self.qkv(x).reshape(B, N, 3, heads, C // heads)
            if explicit_attention:
                q, k, v = qkv.permute(2, 0, 3, 1, 4)
                attn = ((q @ k.transpose(-2, -1)) * (C // heads) ** -0.5).softmax(dim=-1)
                x = (attn @ v).transpose(1, 2).reshape(B, N, C)
            else:
                q, k, v = (t.transpose(1, 2) for t in torch.unbind(qkv, 2))
                x = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).contiguous().view(B, N, C)
            return self.proj(x)

    class LayerScale(nn.Module):
        def __init__(self):
            super().__init__()
            self.gamma = nn.Parameter(torch.ones(embed_dim))

        def forward(self, x):
            return x * self.gamma

    class Mlp(nn.Module):
        def __init__(self):
            super().__init__()
            self.fc1 = nn.Linear(embed_dim, 4 * embed_dim)
            self.act = nn.GELU()
            self.fc2 = nn.Linear(4 * embed_dim, embed_dim)

        def forward(self, x):
            return self.fc2(self.act(self.fc1(x)))

    class Block(nn.Module):
        def __init__(self):
            super().__init__()
            self.norm1, self.attn, self.ls1 = nn.LayerNorm(embed_dim, eps=1e-6), Attention(), LayerScale()
            self.norm2, self.mlp, self.ls2 = nn.LayerNorm(embed_dim, eps=1e-6), Mlp(), LayerScale()

        def forward(self, x):
            x = x + self.ls1(self.attn(self.norm1(x)))
            return x + self.ls2(self.mlp(self.norm2(x)))

    class PatchEmbed(nn.Module):
        def __init__(self):
            super().__init__()
            self.proj = nn.Conv2d(3, embed_dim, kernel_size=patch_size, stride=patch_size)

        def forward(self, x):
            return self.proj(x).flatten(2).transpose(1, 2)

    class ViT(nn.Module):
        def __init__(self):
            super().__init__()
            self.patch_size, self.embed_dim = patch_size, embed_dim
            self.patch_embed = PatchEmbed()
            self.cls_token = nn.Parameter(torch.zeros(1, 1, embed_dim))
            self.pos_embed = nn.Parameter(torch.zeros(1, num_patches + 1, embed_dim))
            if mask_token:
                self.mask_token = nn.Parameter(torch.zeros(1, embed_dim))
            self.blocks = nn.ModuleList([Block() for _ in range(depth)])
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

    return ViT()


def vit_shape(state: dict, prefix: str) -> dict[str, Any]:
    """DINOv2 architecture parameters from a checkpoint's tensors under ``prefix``."""
    pos = state.get(prefix + "pos_embed")
    if pos is None:
        raise WeightsError(f"no {prefix}pos_embed in the checkpoint: not a DINOv2 backbone")
    depth = len({k.split(".")[len(prefix.split(".")) ] for k in state if k.startswith(prefix + "blocks.")})
    return {"embed_dim": int(pos.shape[-1]), "depth": depth, "num_patches": int(pos.shape[1]) - 1,
            "mask_token": prefix + "mask_token" in state}


def _dims(state: dict, key: str, axis: int = 0) -> int:
    if key not in state:
        raise WeightsError(f"no {key} in the checkpoint")
    return int(state[key].shape[axis])


# ------------------------------------------------------------------ aggregators


def sinkhorn_aggregator(num_channels: int, num_clusters: int, cluster_dim: int, token_dim: int, mlp_dim: int = 512):
    """SALAD's aggregation (MegaLoc's ``FeatureAggregator``): ``token_features``, ``cluster_features``,
    ``score`` (1x1 convolutions), ``dust_bin``; optimal-transport assignment by 3 Sinkhorn iterations."""
    torch = _torch()
    from torch import nn
    from torch.nn import functional as F

    def log_otp_solver(log_a, log_b, M, num_iters=20, reg=1.0):
        M = M / reg
        u, v = torch.zeros_like(log_a), torch.zeros_like(log_b)
        for _ in range(num_iters):
            u = log_a - torch.logsumexp(M + v.unsqueeze(1), dim=2).squeeze()
            v = log_b - torch.logsumexp(M + u.unsqueeze(2), dim=1).squeeze()
        return M + u.unsqueeze(2) + v.unsqueeze(1)

    def get_matching_probs(S, dustbin_score, num_iters=3, reg=1.0):
        batch_size, m, n = S.size()
        S_aug = torch.empty(batch_size, m + 1, n, dtype=S.dtype, device=S.device)
        S_aug[:, :m, :n] = S
        S_aug[:, m, :] = dustbin_score
        norm = -torch.tensor(math.log(n + m), device=S.device)
        log_a, log_b = norm.expand(m + 1).contiguous(), norm.expand(n).contiguous()
        log_a[-1] = log_a[-1] + math.log(n - m)
        log_a, log_b = log_a.expand(batch_size, -1), log_b.expand(batch_size, -1)
        return log_otp_solver(log_a, log_b, S_aug, num_iters=num_iters, reg=reg) - norm

    class Aggregator(nn.Module):
        def __init__(self):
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

    return Aggregator()


def sinkhorn_shape(state: dict, prefix: str) -> dict[str, int]:
    return {"num_channels": _dims(state, prefix + "score.0.weight", 1), "num_clusters": _dims(state, prefix + "score.3.weight"),
            "cluster_dim": _dims(state, prefix + "cluster_features.3.weight"), "token_dim": _dims(state, prefix + "token_features.2.weight"),
            "mlp_dim": _dims(state, prefix + "score.0.weight")}


def bag_of_queries(in_channels: int, proj_channels: int, num_queries: int, num_layers: int, row_dim: int):
    """BoQ's aggregator: ``proj_c`` (3x3 conv), ``norm_input``, ``boqs.N.{encoder, queries, self_attn,
    norm_q, cross_attn, norm_out}`` (torch's own transformer modules), ``fc``."""
    torch = _torch()
    from torch import nn

    class BoQBlock(nn.Module):
        def __init__(self, dim, heads):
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

    class BoQ(nn.Module):
        def __init__(self):
            super().__init__()
            self.proj_c = nn.Conv2d(in_channels, proj_channels, kernel_size=3, padding=1)
            self.norm_input = nn.LayerNorm(proj_channels)
            self.boqs = nn.ModuleList([BoQBlock(proj_channels, proj_channels // 64) for _ in range(num_layers)])
            self.fc = nn.Linear(num_layers * num_queries, row_dim)

        def forward(self, x):
            x = self.norm_input(self.proj_c(x).flatten(2).permute(0, 2, 1))
            outs = []
            for block in self.boqs:
                x, out = block(x)
                outs.append(out)
            out = self.fc(torch.cat(outs, dim=1).permute(0, 2, 1)).flatten(1)
            return torch.nn.functional.normalize(out, p=2, dim=-1)

    return BoQ()


def boq_shape(state: dict, prefix: str) -> dict[str, int]:
    layers = len({k.split(".")[len(prefix.split("."))] for k in state if k.startswith(prefix + "boqs.")})
    return {"in_channels": _dims(state, prefix + "proj_c.weight", 1), "proj_channels": _dims(state, prefix + "proj_c.weight"),
            "num_queries": _dims(state, prefix + "boqs.0.queries", 1), "num_layers": layers,
            "row_dim": _dims(state, prefix + "fc.weight")}


def vpr_model(backbone, aggregator):
    """BoQ's and SALAD's ``VPRModel``: ``backbone`` then ``aggregator`` (their module names)."""
    from torch import nn

    class VPRModel(nn.Module):
        def __init__(self):
            super().__init__()
            self.backbone, self.aggregator = backbone, aggregator

        def forward(self, x):
            return self.aggregator(self.backbone(x))

    return VPRModel()


# ------------------------------------------------------------------ the three methods


class _ModernDescriptor(TorchDescriptor):
    """Shared: the release file's shapes are checked before anything is built."""

    def build(self, state):
        from .weights import WEIGHTS, path_of

        file = self.config.get("weights_file") or path_of(self.checkpoint)
        if not self.config.get("weights_file"):
            release = WEIGHTS[self.checkpoint]
            wrong = [f"{k}: expected {shape}, found {tuple(state[k].shape) if k in state else 'missing'}"
                     for k, shape in release.shapes.items() if k not in state or str(tuple(state[k].shape)) != shape]
            if wrong:
                raise WeightsError(f"checkpoint {file} is not the {release.source} release: " + "; ".join(wrong[:3]))
        try:
            return self.network(state)
        except WeightsError as exc:
            raise WeightsError(f"checkpoint {file} does not fit {self.name}: {exc}") from None

    def network(self, state):
        raise NotImplementedError


@register
class MegaLoc(_ModernDescriptor):
    name = "megaloc"
    label = "MegaLoc"
    summary = "MegaLoc: DINOv2 ViT-B/14 + optimal-transport aggregation, 8448-D, cosine"
    reference = "Berton & Masone, MegaLoc: one retrieval to place them all, CVPRW 2025"
    checkpoint = "megaloc"

    def pipeline(self):
        from torchvision import transforms

        return transforms.Compose([transforms.ToTensor(), transforms.Normalize(list(IMAGENET_MEAN), list(IMAGENET_STD))])

    def network(self, state):
        from torch import nn
        from torch.nn import functional as F
        import torchvision.transforms.functional as tfm

        backbone = dinov2(**vit_shape(state, "backbone."), explicit_attention=True)
        agg_shape = sinkhorn_shape(state, "aggregator.agg.")
        feat_dim, salad_dim = _dims(state, "aggregator.linear.weight"), _dims(state, "aggregator.linear.weight", 1)

        class Aggregator(nn.Module):
            def __init__(self):
                super().__init__()
                self.agg = sinkhorn_aggregator(**agg_shape)
                self.linear = nn.Linear(salad_dim, feat_dim)

            def forward(self, x):
                return self.linear(self.agg(x))

        class MegaLocNet(nn.Module):
            def __init__(self):
                super().__init__()
                self.backbone, self.aggregator = backbone, Aggregator()

            def forward(self, images):
                _, _, h, w = images.shape
                if h % 14 or w % 14:
                    images = tfm.resize(images, [round(h / 14) * 14, round(w / 14) * 14], antialias=True)
                B, _, H, W = images.shape
                x = self.backbone.norm(self.backbone.tokens(images))
                features = x[:, 1:].reshape(B, H // 14, W // 14, -1).permute(0, 3, 1, 2)
                return F.normalize(self.aggregator((features, x[:, 0])), p=2.0, dim=1)

        return MegaLocNet()


BOQ_BACKBONES = {"dinov2": ("boq-dinov2", 322), "resnet50": ("boq-resnet50", 384)}


@register
class BoQ(_ModernDescriptor):
    name = "boq"
    label = "BoQ"
    summary = "Bag-of-Queries: learned queries cross-attending DINOv2 (12288-D) or ResNet-50 (16384-D) features, cosine"
    reference = "Ali-bey et al., BoQ: a place is worth a bag of learnable queries, CVPR 2024"
    defaults = {**TorchDescriptor.defaults, "backbone": "dinov2"}

    def __init__(self, **options):
        super().__init__(**options)
        if self.config["backbone"] not in BOQ_BACKBONES:
            raise ConfigError(f"boq backbone must be one of {', '.join(BOQ_BACKBONES)}, got {self.config['backbone']!r}")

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
        import torchvision
        from torch import nn

        aggregator = bag_of_queries(**boq_shape(state, "aggregator."))
        if self.config["backbone"] == "dinov2":
            dino = dinov2(**vit_shape(state, "backbone.dino."))

            class Backbone(nn.Module):
                def __init__(self):
                    super().__init__()
                    self.dino = dino

                def forward(self, x):  # BoQ's DinoV2: every block, no final norm, patch tokens only
                    B, _, H, W = x.shape
                    tokens = self.dino.tokens(x)[:, 1:]
                    return tokens.permute(0, 2, 1).reshape(B, -1, H // 14, W // 14)
        else:
            resnet = torchvision.models.resnet50(weights=None)

            class Backbone(nn.Module):
                def __init__(self):
                    super().__init__()  # BoQ's ResNet with crop_last_block: up to layer3
                    self.net = nn.Sequential(resnet.conv1, resnet.bn1, resnet.relu, resnet.maxpool, resnet.layer1,
                                             resnet.layer2, resnet.layer3)

                def forward(self, x):
                    return self.net(x)

        return vpr_model(Backbone(), aggregator)


@register
class SALAD(_ModernDescriptor):
    name = "salad"
    label = "SALAD"
    summary = "SALAD: DINOv2 ViT-B/14 + Sinkhorn-assigned local aggregation, 8448-D, cosine"
    reference = "Izquierdo & Civera, Optimal transport aggregation for visual place recognition, CVPR 2024"
    checkpoint = "salad"

    def pipeline(self):
        from torchvision import transforms

        return transforms.Compose([
            transforms.ToPILImage(),
            transforms.Resize((322, 322), interpolation=transforms.InterpolationMode.BILINEAR),
            transforms.ToTensor(),
            transforms.Normalize(list(IMAGENET_MEAN), list(IMAGENET_STD)),
        ])

    def network(self, state):
        from torch import nn

        model = dinov2(**vit_shape(state, "backbone.model."))
        aggregator = sinkhorn_aggregator(**sinkhorn_shape(state, "aggregator."))

        class Backbone(nn.Module):
            def __init__(self):
                super().__init__()
                self.model = model

            def forward(self, x):  # SALAD's DINOv2: norm_layer=True, return_token=True
                B, _, H, W = x.shape
                tokens = self.model.norm(self.model.tokens(x))
                return tokens[:, 1:].reshape(B, H // 14, W // 14, -1).permute(0, 3, 1, 2), tokens[:, 0]

        return vpr_model(Backbone(), aggregator)
