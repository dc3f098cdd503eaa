"""NetVLAD and Patch-NetVLAD from the official Patch-NetVLAD release, as VPR_Tutorial configures them.

Papers: Arandjelovic et al., NetVLAD: CNN architecture for weakly supervised place recognition, CVPR
2016; Hausler et al., Patch-NetVLAD: multi-scale fusion of locally-global descriptors for place
recognition, CVPR 2021. Upstream: QVPR/Patch-NetVLAD (the ``patchnetvlad`` package 0.1.8, which
tests/test_upstream.py installs and compares against end to end on the same weights), via
VPR_Tutorial ``feature_extraction/feature_extractor_patchnetvlad.py``.

* ``netvlad``: VGG-16 + NetVLAD + whitening PCA, holistic descriptors
  (``netvlad_extract.ini``); cosine similarity. The number of clusters and the
  PCA dimension are read from the checkpoint, as VPR_Tutorial reads them
  (``pool.centroids``, ``WPCA.0.bias``).
* ``patchnetvlad``: the same network's patch descriptors (patch size 5, stride 1,
  ``speed.ini``) compared by rapid spatial scoring, z-normalised per query as
  VPR_Tutorial does. Matching is batched over references, memory-bounded.

Network: :mod:`.nets.patchnetvlad`.

Upstream commit read: stschubert/VPR_Tutorial@080f6416a8ee81958dc38fae6e76db2d4d44c825
(``feature_extractor_patchnetvlad.py``); the network is the ``patchnetvlad`` 0.1.8 wheel's.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, WeightsError
from .base import register
from .torch_base import TorchDescriptor, require_torch

ENCODER_DIM = 512  # VGG-16 conv5_3 channels

PNV_CHECKPOINTS = {"mapillary-512": ("patchnetvlad-mapillary-512", 512), "mapillary-4096": ("patchnetvlad-mapillary-4096", 4096),
                   "pittsburgh-4096": ("patchnetvlad-pittsburgh-4096", 4096)}


class _PatchNetVLADBase(TorchDescriptor):
    """NetVLAD and Patch-NetVLAD share one network and one checkpoint."""

    reference = "Hausler et al., Patch-NetVLAD, CVPR 2021 (official release); Arandjelovic et al., NetVLAD, CVPR 2016"
    resize = [480, 640]  # netvlad_extract.ini / speed.ini: imageresizeh, imageresizew
    defaults = {**TorchDescriptor.defaults, "model": "mapillary-512"}
    choices = {"model": tuple(PNV_CHECKPOINTS)}

    @property
    def checkpoint(self) -> str:  # type: ignore[override]
        return PNV_CHECKPOINTS[self.config["model"]][0]

    def build(self, state):
        """The network the checkpoint describes: clusters from ``pool.centroids``, PCA from ``WPCA.0.bias``.

        A release checkpoint must have the PCA dimension its name promises (512 or
        4096); a ``weights_file`` of the user's may have any, or none.
        """
        from .weights import path_of

        file = self.config.get("weights_file") or path_of(self.checkpoint)
        centroids = state.get("pool.centroids")
        if centroids is None or centroids.ndim != 2 or centroids.shape[1] != ENCODER_DIM:
            found = "none" if centroids is None else tuple(centroids.shape)
            raise WeightsError(f"checkpoint {file} has no NetVLAD layer: pool.centroids expected (clusters, {ENCODER_DIM}), found {found}")
        bias = state.get("WPCA.0.bias")
        num_pcs = None if bias is None else int(bias.shape[0])
        expected = PNV_CHECKPOINTS[self.config["model"]][1]
        if not self.config.get("weights_file") and num_pcs != expected:
            raise WeightsError(f"checkpoint {file} is not the {self.config['model']} release: WPCA.0.bias expected ({expected},), "
                               f"found {'no WPCA layer' if num_pcs is None else (num_pcs,)}")
        from .nets.patchnetvlad import PatchNetVLADNet

        return PatchNetVLADNet(num_pcs, int(centroids.shape[0]))

    def pca(self, vlad):
        """Patch-NetVLAD's get_pca_encoding: WPCA on (M, K*C) -> (M, num_pcs); the identity without WPCA."""
        net = self.model()
        return net.WPCA(vlad[..., None, None]) if hasattr(net, "WPCA") else vlad


@register
class NetVLAD(_PatchNetVLADBase):
    name = "netvlad"
    label = "Net"
    tags = ("paper",)
    summary = "NetVLAD (VGG-16, clusters as in the checkpoint) + whitening PCA, Patch-NetVLAD release, cosine"

    def forward(self, x):
        net = self.model()
        return self.pca(net.pool(net.encoder(x)))


@register
class PatchNetVLAD(_PatchNetVLADBase):
    name = "patchnetvlad"
    label = "Patch"
    tags = ("paper",)
    summary = "Patch-NetVLAD patch descriptors (size 5, stride 1), rapid spatial scoring"
    defaults = {**_PatchNetVLADBase.defaults, "batch_size": 1, "reference_chunk": 32}
    cache_irrelevant = (*TorchDescriptor.cache_irrelevant, "reference_chunk")

    def forward(self, x):
        net = self.model()
        local = net.pool.patches(net.encoder(x))  # (N, K*C, P)
        n, kc, p = local.shape
        return self.pca(local.permute(0, 2, 1).reshape(-1, kc)).reshape(n, p, -1)  # (N, P, num_pcs)

    def postprocess(self, features):
        return features.astype(np.float32)  # (N, P, D): already L2-normalised by WPCA

    @staticmethod
    def patch_grid(h_feat: int, w_feat: int, patch: int = 5, stride: int = 1) -> np.ndarray:
        """(2, P) patch positions (x, y) in feature-map cells, row-major: local_matcher's ``indices``."""
        ys, xs = np.mgrid[0:h_feat - patch + 1:stride, 0:w_feat - patch + 1:stride]
        return np.stack([xs.ravel(), ys.ravel()])

    def pairwise_similarity(self, reference_features, query_features):
        """Rapid spatial scores (``compare_two_spatial``) of every (reference, query) pair.

        Returns the positive score sum / number of query patches (higher is better);
        :meth:`finalize_similarity` applies the per-query z-normalisation.
        """
        torch = require_torch()
        ref = torch.from_numpy(np.ascontiguousarray(reference_features))  # (R, P, D)
        qry = torch.from_numpy(np.ascontiguousarray(query_features))
        n_patches = ref.shape[1]
        h_feat, w_feat = self.resize[0] // 16, self.resize[1] // 16
        grid = torch.from_numpy(self.patch_grid(h_feat, w_feat)).double()
        if grid.shape[1] != n_patches:
            raise ConfigError(f"patch features have {n_patches} patches, expected {grid.shape[1]} for input {self.resize}")
        xmax, ymax = grid[0].max(), grid[1].max()
        S = np.zeros((ref.shape[0], qry.shape[0]))
        chunk = self.config["reference_chunk"]
        from ..determinism import fixed_threads

        with fixed_threads(), torch.inference_mode():
            for j in range(qry.shape[0]):
                q = qry[j]  # (Pq, D)
                for start in range(0, ref.shape[0], chunk):
                    r = ref[start:start + chunk]  # (B, Pr, D)
                    mul = torch.einsum("pd,brd->bpr", q, r)  # (B, Pq, Pr)
                    fw = mul.argmax(dim=1)  # (B, Pr): nearest query patch of each reference patch
                    bw = mul.argmax(dim=2)  # (B, Pq): nearest reference patch of each query patch
                    mutual = torch.gather(bw, 1, fw) == torch.arange(r.shape[1])[None]
                    dx = grid[0][None] - grid[0][fw]
                    dy = grid[1][None] - grid[1][fw]
                    m = mutual.double()
                    count = m.sum(1)
                    mean_x = (dx * m).sum(1) / count.clamp(min=1)
                    mean_y = (dy * m).sum(1) / count.clamp(min=1)
                    sx = (dx - mean_x[:, None]).abs()
                    sy = (dy - mean_y[:, None]).abs()
                    score = (((xmax - sx) ** 2 + (ymax - sy) ** 2) * m).sum(1) / q.shape[0]
                    S[start:start + chunk, j] = torch.where(count > 0, score, torch.zeros_like(score)).numpy()
        return S

    def finalize_similarity(self, S):
        """VPR_Tutorial's ``normalise_func`` per query (column), as similarities (higher = better)."""
        std = S.std(axis=0, keepdims=True)
        return (S - S.mean(axis=0, keepdims=True)) / np.where(std > 0, std, 1.0)
