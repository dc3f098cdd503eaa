"""The test suite's numeric references for the heads of SALAD, MegaLoc and BoQ: numpy, float64, from a checkpoint's
state dict (its upstream key names), written from the papers and from reading the upstream code
(serizba/salad ``models/aggregators/salad.py``, gmberton/MegaLoc ``megaloc_model.py``, amaralibey/Bag-of-Queries
``src/boq.py``), apart from the library's torch modules. Each reference takes switches that break it on purpose
(another Sinkhorn iteration count, a missing normalisation) so that the tests can show a wrong head is told apart.
"""

from __future__ import annotations

import numpy as np


def unit(v: np.ndarray, axis: int = -1) -> np.ndarray:
    return v / np.linalg.norm(v, axis=axis, keepdims=True)


def linear(x: np.ndarray, state: dict, name: str) -> np.ndarray:
    """``x @ W.T + b`` over the last axis."""
    return x @ state[name + ".weight"].T + state[name + ".bias"]


def conv1x1(x: np.ndarray, state: dict, name: str) -> np.ndarray:
    """A 1x1 convolution of ``(channels, n)`` features."""
    weight = state[name + ".weight"][:, :, 0, 0]
    return weight @ x + state[name + ".bias"][:, None]


def layer_norm(x: np.ndarray, state: dict, name: str, eps: float = 1e-5) -> np.ndarray:
    mean = x.mean(axis=-1, keepdims=True)
    variance = ((x - mean) ** 2).mean(axis=-1, keepdims=True)
    return (x - mean) / np.sqrt(variance + eps) * state[name + ".weight"] + state[name + ".bias"]


def relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0)


def sinkhorn(scores: np.ndarray, dustbin: float, iterations: int) -> np.ndarray:
    """SALAD's assignment (its paper, Sec. 3.2) in the probability domain: the kernel ``exp(scores)`` with a
    dustbin row, scaled ``iterations`` times to the marginals (each token ``1 / (n + m)``, each cluster the same, the
    dustbin ``(n - m) / (n + m)``), then multiplied by ``n + m``. ``scores`` is ``(clusters, tokens)``."""
    m, n = scores.shape
    kernel = np.exp(np.vstack([scores, np.full((1, n), dustbin)]))
    rows = np.full(m + 1, 1.0 / (n + m))
    rows[m] = (n - m) / (n + m)
    columns = np.full(n, 1.0 / (n + m))
    row_scale, column_scale = np.ones(m + 1), np.ones(n)
    for _ in range(iterations):
        row_scale = rows / (kernel @ column_scale)
        column_scale = columns / (kernel.T @ row_scale)
    return row_scale[:, None] * kernel * column_scale[None, :] * (n + m)


def salad_head(features: np.ndarray, token: np.ndarray, state: dict, prefix: str, iterations: int = 3,
               normalise_clusters: bool = True, normalise_output: bool = True) -> np.ndarray:
    """SALAD's aggregation of one image: ``features`` ``(channels, n)`` (the normed patch tokens), ``token``
    ``(channels,)`` (the normed class token). Scores and reduced features by two 1x1 convolutions with a ReLU between,
    the global token by a two-layer MLP; the Sinkhorn assignment without its dustbin row weighs the reduced features
    into each cluster; each cluster L2-normalised, beside the L2-normalised token, the whole L2-normalised."""
    p = prefix
    reduced = conv1x1(relu(conv1x1(features, state, p + "cluster_features.0")), state, p + "cluster_features.3")
    scores = conv1x1(relu(conv1x1(features, state, p + "score.0")), state, p + "score.3")
    global_token = linear(relu(linear(token, state, p + "token_features.0")), state, p + "token_features.2")
    assignment = sinkhorn(scores, float(state[p + "dust_bin"]), iterations)[:-1]  # (clusters, n)
    clusters = reduced @ assignment.T  # (cluster_dim, clusters)
    if normalise_clusters:
        clusters = unit(clusters, axis=0)
    out = np.concatenate([unit(global_token), clusters.ravel()])
    return unit(out) if normalise_output else out


def megaloc_head(features: np.ndarray, token: np.ndarray, state: dict, normalise_output: bool = True, **salad) -> np.ndarray:
    """MegaLoc's: SALAD's aggregation (``aggregator.agg.``), a linear layer (``aggregator.linear``), L2."""
    out = linear(salad_head(features, token, state, "aggregator.agg.", **salad), state, "aggregator.linear")
    return unit(out) if normalise_output else out


def multi_head_attention(query: np.ndarray, key: np.ndarray, value: np.ndarray, state: dict, name: str,
                         heads: int) -> np.ndarray:
    """torch's ``MultiheadAttention`` (packed ``in_proj``): per head ``softmax(q k^T / sqrt(d)) v``, heads
    concatenated, ``out_proj``. ``query`` ``(nq, dim)``, ``key``/``value`` ``(nk, dim)``."""
    dim = query.shape[-1]
    w, b = state[name + ".in_proj_weight"], state[name + ".in_proj_bias"]
    q, k, v = (x @ w[i * dim:(i + 1) * dim].T + b[i * dim:(i + 1) * dim] for i, x in enumerate((query, key, value)))
    d = dim // heads
    out = []
    for h in range(heads):
        qh, kh, vh = q[:, h * d:(h + 1) * d], k[:, h * d:(h + 1) * d], v[:, h * d:(h + 1) * d]
        logits = qh @ kh.T / np.sqrt(d)
        weights = np.exp(logits - logits.max(axis=1, keepdims=True))
        out.append((weights / weights.sum(axis=1, keepdims=True)) @ vh)
    return linear(np.concatenate(out, axis=1), state, name + ".out_proj")


def conv3x3(x: np.ndarray, state: dict, name: str) -> np.ndarray:
    """A 3x3 convolution with zero padding 1 of one ``(channels, h, w)`` map."""
    weight, bias = state[name + ".weight"], state[name + ".bias"]
    _, h, w = x.shape
    padded = np.pad(x, ((0, 0), (1, 1), (1, 1)))
    out = np.zeros((weight.shape[0], h, w)) + bias[:, None, None]
    for di in range(3):
        for dj in range(3):
            out += np.einsum("oc,chw->ohw", weight[:, :, di, dj], padded[:, di:di + h, dj:dj + w])
    return out


def boq_head(feature_map: np.ndarray, state: dict, prefix: str = "aggregator.", query_self_attention: bool = True,
             normalise_output: bool = True) -> np.ndarray:
    """BoQ's aggregation of one ``(channels, h, w)`` feature map (Ali-bey et al., CVPR 2024, Sec. 3): a 3x3
    projection, LayerNorm over the tokens; per block a transformer encoder layer (post-norm, ReLU feed-forward of
    four times the width), learned queries refined by self-attention (residual, LayerNorm), cross-attending the
    block's tokens, LayerNorm; the blocks' query outputs stacked, each channel's row mapped by ``fc``, flattened,
    L2. Heads are the width / 64, as upstream."""
    p = prefix
    x = conv3x3(feature_map, state, p + "proj_c").reshape(state[p + "proj_c.weight"].shape[0], -1).T  # (n, dim)
    x = layer_norm(x, state, p + "norm_input")
    heads = x.shape[1] // 64
    outs = []
    layers = len({k.split(".")[len(p.split("."))] for k in state if k.startswith(p + "boqs.")})
    for i in range(layers):
        b = f"{p}boqs.{i}."
        x = layer_norm(x + multi_head_attention(x, x, x, state, b + "encoder.self_attn", heads), state, b + "encoder.norm1")
        forward = linear(relu(linear(x, state, b + "encoder.linear1")), state, b + "encoder.linear2")
        x = layer_norm(x + forward, state, b + "encoder.norm2")
        q = state[b + "queries"][0]
        if query_self_attention:
            q = layer_norm(q + multi_head_attention(q, q, q, state, b + "self_attn", heads), state, b + "norm_q")
        outs.append(layer_norm(multi_head_attention(q, x, x, state, b + "cross_attn", heads), state, b + "norm_out"))
    rows = linear(np.concatenate(outs, axis=0).T, state, p + "fc")  # (dim, row_dim)
    out = rows.ravel()
    return unit(out) if normalise_output else out
