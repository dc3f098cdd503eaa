"""DINOv2's ViT, the backbone of MegaLoc, BoQ (DINOv2) and SALAD, built from transformers' ``Dinov2Model``.

Paper: Oquab et al., DINOv2: learning robust visual features without supervision, TMLR 2024. Upstream:
facebookresearch/dinov2 ``dinov2/models/vision_transformer.py`` (the hub code the three methods load; read
at commit 027a9ac3ac5ac2efcaeef5281519a37996a22af4: ``interpolate_pos_encoding``, ``prepare_tokens_with_masks``).

The network is transformers' (maintained, with its SDPA and eager attention); two things are nvslib's:

* the checkpoints' key names: the hub's (``cls_token``, ``pos_embed``, ``mask_token``, ``patch_embed.proj``,
  ``blocks.N.{norm1, attn.qkv, attn.proj, ls1.gamma, norm2, mlp.fc1, mlp.fc2, ls2.gamma}``, ``norm``), mapped
  to transformers' when a state dict is loaded and back when one is read, so a published checkpoint loads
  strictly and the strict key check names the hub's keys;
* the position embeddings' resampling to another grid: the hub code's (bicubic, ``scale_factor=(n + 0.1) / M``,
  no antialiasing), where transformers resamples to ``size=n``; at the 322x322 inputs of BoQ and SALAD the
  two differ by up to 0.4 in a token.

``tests/test_modern.py`` checks this module against nvslib 0.3's own ViT (``tests/dinov2_reference.py``) on
the same weights, on the checkpoint's grid and a resampled one, with either attention.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn
from torch.nn import functional as F

from ...errors import ConfigError, WeightsError

try:
    from transformers import Dinov2Config, Dinov2Model
    from transformers.models.dinov2.modeling_dinov2 import Dinov2Embeddings
except ImportError as exc:
    raise ConfigError(f"MegaLoc, BoQ (DINOv2) and SALAD build their DINOv2 backbone with transformers ({exc}); "
                      "install with: pip install 'nvslib[torch]'") from None


class HubPositionEmbeddings(Dinov2Embeddings):
    """transformers' DINOv2 embeddings with the hub code's resampling of the position embeddings."""

    def interpolate_pos_encoding(self, embeddings: torch.Tensor, height: int, width: int) -> torch.Tensor:
        npatch, N = embeddings.shape[1] - 1, self.position_embeddings.shape[1] - 1
        if npatch == N and height == width:
            return self.position_embeddings
        pos_embed = self.position_embeddings.float()
        class_pos_embed, patch_pos_embed = pos_embed[:, 0], pos_embed[:, 1:]
        patch = self.patch_size if isinstance(self.patch_size, int) else self.patch_size[0]
        rows, cols, M = height // patch, width // patch, int(math.sqrt(N))
        patch_pos_embed = F.interpolate(patch_pos_embed.reshape(1, M, M, -1).permute(0, 3, 1, 2), mode="bicubic",
                                        antialias=False, scale_factor=((rows + 0.1) / M, (cols + 0.1) / M))
        patch_pos_embed = patch_pos_embed.permute(0, 2, 3, 1).view(1, -1, embeddings.shape[-1])
        return torch.cat((class_pos_embed.unsqueeze(0), patch_pos_embed), dim=1).to(embeddings.dtype)


class DinoV2(nn.Module):
    """``vit_base`` for the defaults; ``explicit_attention``: ``softmax(q k^T * scale) v`` written out (transformers'
    eager attention), as MegaLoc's own copy of the ViT computes it; otherwise scaled-dot-product attention, as
    DINOv2's current hub code."""

    def __init__(self, embed_dim: int = 768, depth: int = 12, num_patches: int = 1369, patch_size: int = 14,
                 mask_token: bool = True, explicit_attention: bool = False):
        super().__init__()
        self.patch_size, self.embed_dim, self.depth, self.has_mask_token = patch_size, embed_dim, depth, mask_token
        config = Dinov2Config(hidden_size=embed_dim, num_hidden_layers=depth, num_attention_heads=embed_dim // 64,
                              intermediate_size=4 * embed_dim, patch_size=patch_size,
                              image_size=int(round(math.sqrt(num_patches))) * patch_size, layer_norm_eps=1e-6,
                              layerscale_value=1.0, hidden_act="gelu", qkv_bias=True)
        config._attn_implementation = "eager" if explicit_attention else "sdpa"
        self.model = Dinov2Model(config)
        self.model.embeddings = HubPositionEmbeddings(config)
        names = self.model.state_dict()
        self._layer_names = (("q_proj", "k_proj", "v_proj", "o_proj") if "encoder.layer.0.attention.q_proj.weight" in names
                             else ("attention.query", "attention.key", "attention.value", "output.dense"))  # transformers < 5
        self.register_state_dict_post_hook(_state_to_hub_names)
        self.register_load_state_dict_pre_hook(_state_from_hub_names)

    @property
    def pos_embed(self) -> nn.Parameter:
        return self.model.embeddings.position_embeddings

    def tokens(self, x: torch.Tensor) -> torch.Tensor:
        """The class token and the patch tokens after every block, before the final norm; ``(B, 1 + patches, C)``."""
        return self.model.encoder(self.model.embeddings(x)).last_hidden_state

    def norm(self, tokens: torch.Tensor) -> torch.Tensor:
        """The final LayerNorm (the hub's ``norm``)."""
        return self.model.layernorm(tokens)


def _renames(net: DinoV2) -> list[tuple[str, str]]:
    """``(hub name, transformers name)`` of every tensor but the fused ``qkv`` (:func:`_qkv`)."""
    pairs = [("cls_token", "embeddings.cls_token"), ("pos_embed", "embeddings.position_embeddings"),
             ("patch_embed.proj.weight", "embeddings.patch_embeddings.projection.weight"),
             ("patch_embed.proj.bias", "embeddings.patch_embeddings.projection.bias"),
             ("norm.weight", "layernorm.weight"), ("norm.bias", "layernorm.bias")]
    if net.has_mask_token:
        pairs.append(("mask_token", "embeddings.mask_token"))
    output = net._layer_names[3]
    for i in range(net.depth):
        hub, ours = f"blocks.{i}.", f"encoder.layer.{i}."
        for name in ("norm1", "norm2", "mlp.fc1", "mlp.fc2"):
            pairs += [(f"{hub}{name}.{part}", f"{ours}{name}.{part}") for part in ("weight", "bias")]
        pairs += [(f"{hub}attn.proj.{part}", f"{ours}attention.{output}.{part}") for part in ("weight", "bias")]
        pairs += [(f"{hub}ls1.gamma", f"{ours}layer_scale1.lambda1"), (f"{hub}ls2.gamma", f"{ours}layer_scale2.lambda1")]
    return pairs


def _qkv(net: DinoV2, i: int, part: str) -> tuple[str, list[str]]:
    """The hub's fused ``qkv`` tensor of block ``i`` and transformers' three that it splits into."""
    return (f"blocks.{i}.attn.qkv.{part}",
            [f"encoder.layer.{i}.attention.{name}.{part}" for name in net._layer_names[:3]])


def _state_to_hub_names(net: DinoV2, state: dict, prefix: str, local_metadata) -> None:
    inner = prefix + "model."
    for hub, ours in _renames(net):
        state[prefix + hub] = state.pop(inner + ours)
    state.pop(inner + "embeddings.mask_token", None)  # without a mask token: an unused parameter of transformers'
    for i in range(net.depth):
        for part in ("weight", "bias"):
            fused, split = _qkv(net, i, part)
            state[prefix + fused] = torch.cat([state.pop(inner + name) for name in split])


def _state_from_hub_names(net: DinoV2, state: dict, prefix: str, local_metadata, strict, missing_keys,
                          unexpected_keys, error_msgs) -> None:
    inner = prefix + "model."
    for hub, ours in _renames(net):
        if prefix + hub in state:
            state[inner + ours] = state.pop(prefix + hub)
    if not net.has_mask_token:
        state[inner + "embeddings.mask_token"] = net.model.embeddings.mask_token.detach().clone()
    for i in range(net.depth):
        for part in ("weight", "bias"):
            fused, split = _qkv(net, i, part)
            if prefix + fused in state:
                for name, tensor in zip(split, state.pop(prefix + fused).chunk(3)):
                    state[inner + name] = tensor


def vit_shape(state: dict, prefix: str) -> dict[str, Any]:
    """DINOv2 architecture parameters from a checkpoint's tensors under ``prefix`` (the hub's key names)."""
    pos = state.get(prefix + "pos_embed")
    if pos is None:
        raise WeightsError(f"no {prefix}pos_embed in the checkpoint: not a DINOv2 backbone")
    depth = len({k.split(".")[len(prefix.split("."))] for k in state if k.startswith(prefix + "blocks.")})
    return {"embed_dim": int(pos.shape[-1]), "depth": depth, "num_patches": int(pos.shape[1]) - 1,
            "mask_token": prefix + "mask_token" in state}
