"""The paper's learned descriptors, configured as VPR_Tutorial configures them.

* ``alexnet``: ImageNet AlexNet, conv3 output (``features[:7]``), 224x224 input,
  flattened and projected to 4096-D by a fixed Gaussian matrix (seed 0, unit-norm rows).
* ``netvlad``: Patch-NetVLAD's VGG-16 + NetVLAD + whitening PCA, holistic
  descriptors (``netvlad_extract.ini``); cosine similarity. The number of
  clusters and the PCA dimension are read from the checkpoint, as VPR_Tutorial
  reads them (``pool.centroids``, ``WPCA.0.bias``).
* ``patchnetvlad``: the same network's patch descriptors (patch size 5, stride 1,
  ``speed.ini``) compared by rapid spatial scoring, z-normalised per query as
  VPR_Tutorial does. Matching is batched over references, memory-bounded.
* ``cosplace``, ``eigenplaces``: ResNet-50 + GeM + FC to 2048-D (gmberton's
  ``GeoLocalizationNet``), short side resized to 480.
* ``hdc-delf``: DELF (TensorFlow Hub, at most 200 features) aggregated by HDC
  (:mod:`nvslib.descriptors.hdc`).

Images go through torchvision's own transforms, composed as each VPR_Tutorial
extractor composes them (``ToPILImage``, ``Resize``, ``ToTensor``,
``Normalize``): Pillow resizes the uint8 image, so inputs are equal to upstream
bit for bit. Networks are defined here with the published checkpoints' module
names, so a state dict loads offline with strict keys, without executing hub
code; every key or shape mismatch is one :class:`~nvslib.errors.WeightsError`
naming the file. PyTorch is imported only when a learned descriptor is used.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, ClassVar, Sequence

import numpy as np

from ..errors import ConfigError, WeightsError
from .base import Descriptor, l2_normalize, register
from .hdc import LocalFeatures, hdc_aggregate
from .weights import WEIGHTS, load_state_dict

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _torch():
    try:
        import torch
        import torchvision  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"learned descriptors need PyTorch and torchvision ({exc}); install with: pip install 'nvslib[torch]'") from None
    return torch


def select_device(name: str = "auto") -> str:
    """``cuda``, ``mps`` or ``cpu``; ``auto`` picks the first available."""
    torch = _torch()
    if name != "auto":
        return name
    if torch.cuda.is_available():
        return "cuda"
    if getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
        return "mps"
    return "cpu"


def image_pipeline(resize):
    """VPR_Tutorial's input transform: ``ToPILImage``, ``Resize(resize)``, ``ToTensor``, ImageNet ``Normalize``.

    ``resize`` is what the upstream extractor passes to ``transforms.Resize``: a
    ``[height, width]`` pair (AlexNet, Patch-NetVLAD) or one int, the short side
    (CosPlace, EigenPlaces; the long side is truncated, ``int(size * long / short)``).
    """
    _torch()
    from torchvision import transforms

    return transforms.Compose([
        transforms.ToPILImage(),
        transforms.Resize(resize),
        transforms.ToTensor(),
        transforms.Normalize(mean=list(IMAGENET_MEAN), std=list(IMAGENET_STD)),
    ])


def preprocess(images: Sequence[np.ndarray], resize):
    """A batch ``(N, 3, H, W)`` of images through :func:`image_pipeline`."""
    torch = _torch()
    pipeline = image_pipeline(resize)
    return torch.stack([pipeline(np.ascontiguousarray(img)) for img in images])


def check_state(net, state: dict, file) -> None:
    """Strict key and shape check of ``state`` against ``net``: one clear error naming what differs."""
    own = net.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [f"{k}: expected {tuple(own[k].shape)}, found {tuple(state[k].shape)}"
              for k in own if k in state and tuple(own[k].shape) != tuple(state[k].shape)]
    if missing or unexpected or shapes:
        parts = []
        if shapes:
            parts.append("shape mismatch " + "; ".join(shapes[:4]) + (f" (+{len(shapes) - 4} more)" if len(shapes) > 4 else ""))
        if missing:
            parts.append(f"missing keys {missing[:5]}" + (f" (+{len(missing) - 5} more)" if len(missing) > 5 else ""))
        if unexpected:
            parts.append(f"unexpected keys {unexpected[:5]}" + (f" (+{len(unexpected) - 5} more)" if len(unexpected) > 5 else ""))
        raise WeightsError(f"checkpoint {file} does not fit the {type(net).__name__} network: {', '.join(parts)}")


class TorchDescriptor(Descriptor):
    """Shared machinery: lazy model construction, strict checkpoint loading, batched inference."""

    checkpoint: ClassVar[str] = ""
    defaults: ClassVar[dict[str, Any]] = {"device": "auto", "batch_size": 8, "weights_file": None}
    cache_irrelevant = ("device", "batch_size", "weights_file")
    resize: ClassVar[Any] = None  # the upstream extractor's transforms.Resize argument

    def __init__(self, **options):
        super().__init__(**options)
        self._model = None

    @property
    def weights(self) -> tuple[str, ...]:  # type: ignore[override]
        return (self.checkpoint,)

    def weights_present(self) -> bool:
        from pathlib import Path

        from .weights import is_present

        if self.config.get("weights_file"):
            return Path(self.config["weights_file"]).exists()
        return is_present(self.checkpoint)

    def build(self, state: dict):
        """The network with the checkpoint's module names and shapes (random weights)."""
        raise NotImplementedError

    def pipeline(self):
        """The upstream input transform of one uint8 image (default: VPR_Tutorial's, :func:`image_pipeline`)."""
        return image_pipeline(self.resize)

    def model(self):
        """The network with the published weights loaded (strict keys and shapes), in eval mode."""
        if self._model is None:
            state, file = load_state_dict(self.checkpoint, self.config.get("weights_file"))
            net = self.build(state)
            check_state(net, state, file)
            net.load_state_dict(state, strict=True)
            self._device = select_device(self.config["device"])
            self._model = net.to(self._device).eval()
        return self._model

    def forward(self, x):
        return self.model()(x)

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """Features of ``images``, ``batch_size`` at a time on a GPU.

        On the CPU every image gets its own forward pass: oneDNN picks its
        convolution kernels by batch size, so a batched feature would depend on
        its batch-mates in the last bits, and a resumed run would not reproduce
        an uninterrupted one. One image per pass makes features bit-identical
        however images are grouped.
        """
        torch = _torch()
        self.model()  # loads the weights and picks the device
        pipeline = self.pipeline()
        step = 1 if self._device == "cpu" else self.config["batch_size"]
        out = []
        with torch.inference_mode():
            for start in range(0, len(images), step):
                x = torch.stack([pipeline(np.ascontiguousarray(img)) for img in images[start:start + step]])
                out.append(self.postprocess(self.forward(x.to(self._device)).float().cpu().numpy()))
        return np.concatenate(out)

    def postprocess(self, features: np.ndarray) -> np.ndarray:
        return l2_normalize(features.reshape(len(features), -1))


# ----------------------------------------------------------------------- AlexNet


@lru_cache(maxsize=2)
def gaussian_projection(in_dims: int, out_dims: int, seed: int = 0) -> np.ndarray:
    """VPR_Tutorial's projection: ``standard_normal([in, out])`` (float32), rows scaled to unit norm."""
    proj = np.random.default_rng(seed).standard_normal([in_dims, out_dims], "float32")
    return proj / np.linalg.norm(proj, axis=1, keepdims=True)


@register
class AlexNetConv3(TorchDescriptor):
    name = "alexnet"
    label = "Alex"
    summary = "ImageNet AlexNet conv3, 4096-D Gaussian random projection, cosine"
    reference = "Krizhevsky et al., NeurIPS 2012; conv3 place descriptor of Sunderhauf et al., IROS 2015"
    checkpoint = "alexnet"
    resize = [224, 224]
    defaults = {**TorchDescriptor.defaults, "n_dims": 4096}

    def build(self, state):
        import torchvision

        return torchvision.models.alexnet(weights=None)

    def forward(self, x):
        return self.model().features[:7](x)

    def postprocess(self, features):
        flat = features.reshape(len(features), -1)
        from ..determinism import fixed_threads

        with fixed_threads():
            return flat @ gaussian_projection(flat.shape[1], self.config["n_dims"])


# --------------------------------------------------- CosPlace and EigenPlaces


def geolocalization_net(fc_output_dim: int = 2048):
    """gmberton's ``GeoLocalizationNet('ResNet50', dim)``: module names ``backbone.*`` and
    ``aggregation.{1.p, 3.weight, 3.bias}`` (cosplace_model/cosplace_network.py,
    eigenplaces_model/eigenplaces_network.py)."""
    torch = _torch()
    import torchvision
    from torch import nn

    class L2Norm(nn.Module):
        def __init__(self, dim=1):
            super().__init__()
            self.dim = dim

        def forward(self, x):
            return nn.functional.normalize(x, p=2.0, dim=self.dim)

    class GeM(nn.Module):
        def __init__(self, p=3, eps=1e-6):
            super().__init__()
            self.p = nn.Parameter(torch.ones(1) * p)
            self.eps = eps

        def forward(self, x):
            return nn.functional.avg_pool2d(x.clamp(min=self.eps).pow(self.p), (x.size(-2), x.size(-1))).pow(1.0 / self.p)

    class Flatten(nn.Module):
        def forward(self, x):
            return x[:, :, 0, 0]

    class GeoLocalizationNet(nn.Module):
        def __init__(self):
            super().__init__()
            resnet = torchvision.models.resnet50(weights=None)
            self.backbone = nn.Sequential(*list(resnet.children())[:-2])
            self.aggregation = nn.Sequential(L2Norm(), GeM(), Flatten(), nn.Linear(2048, fc_output_dim), L2Norm())

        def forward(self, x):
            return self.aggregation(self.backbone(x))

    return GeoLocalizationNet()


@register
class CosPlace(TorchDescriptor):
    name = "cosplace"
    label = "Cos"
    summary = "CosPlace ResNet-50 + GeM, 2048-D, cosine"
    reference = "Berton et al., Rethinking visual geo-localization for large-scale applications, CVPR 2022"
    checkpoint = "cosplace"
    resize = 480  # the short side, as VPR_Tutorial's transforms.Resize(480)

    def build(self, state):
        return geolocalization_net(2048)


@register
class EigenPlaces(CosPlace):
    name = "eigenplaces"
    label = "Eigen"
    summary = "EigenPlaces ResNet-50 + GeM, 2048-D, cosine"
    reference = "Berton et al., EigenPlaces: training viewpoint robust models for VPR, ICCV 2023"
    checkpoint = "eigenplaces"


# ------------------------------------------------------- NetVLAD, Patch-NetVLAD

PNV_CHECKPOINTS = {"mapillary-512": ("patchnetvlad-mapillary-512", 512), "mapillary-4096": ("patchnetvlad-mapillary-4096", 4096),
                   "pittsburgh-4096": ("patchnetvlad-pittsburgh-4096", 4096)}
ENCODER_DIM = 512  # VGG-16 conv5_3 channels


def patchnetvlad_net(num_pcs: int | None = 512, num_clusters: int = 64, patch_size: int = 5, stride: int = 1):
    """Patch-NetVLAD's model (``models_generic.get_model``): ``encoder`` = VGG-16 conv layers up to
    conv5_3 (ReLU and pool removed), ``pool`` = (Patch)NetVLAD with ``conv.weight`` and
    ``centroids`` (vladv1, no bias), ``WPCA`` = 1x1 conv to ``num_pcs`` + L2 (none when ``num_pcs`` is None)."""
    torch = _torch()
    import torchvision
    from torch import nn

    F = nn.functional

    class VLAD(nn.Module):
        def __init__(self):
            super().__init__()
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
            regions = F.conv2d(integral, kernel, stride=stride, groups=k * c, dilation=patch_size) / patch_size**2
            regions = F.normalize(regions.reshape(n, k, c, -1), p=2, dim=2).reshape(n, k * c, -1)
            return F.normalize(regions, p=2, dim=1)

    class Flatten(nn.Module):
        def forward(self, x):
            return x.reshape(x.size(0), -1)

    class L2Norm(nn.Module):
        def forward(self, x):
            return F.normalize(x, p=2, dim=-1)

    net = nn.Module()
    net.add_module("encoder", nn.Sequential(*list(torchvision.models.vgg16(weights=None).features.children())[:-2]))
    net.add_module("pool", VLAD())
    if num_pcs is not None:
        net.add_module("WPCA", nn.Sequential(nn.Conv2d(ENCODER_DIM * num_clusters, num_pcs, kernel_size=(1, 1)), Flatten(), L2Norm()))
    return net


class _PatchNetVLADBase(TorchDescriptor):
    reference = "Hausler et al., Patch-NetVLAD, CVPR 2021 (official release); Arandjelovic et al., NetVLAD, CVPR 2016"
    resize = [480, 640]  # netvlad_extract.ini / speed.ini: imageresizeh, imageresizew
    defaults = {**TorchDescriptor.defaults, "model": "mapillary-512"}

    def __init__(self, **options):
        super().__init__(**options)
        if self.config["model"] not in PNV_CHECKPOINTS:
            raise ConfigError(f"model must be one of {', '.join(PNV_CHECKPOINTS)}, got {self.config['model']!r}")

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
        return patchnetvlad_net(num_pcs, int(centroids.shape[0]))

    def pca(self, vlad):
        """Patch-NetVLAD's get_pca_encoding: WPCA on (M, K*C) -> (M, num_pcs); the identity without WPCA."""
        net = self.model()
        return net.WPCA(vlad[..., None, None]) if hasattr(net, "WPCA") else vlad


@register
class NetVLAD(_PatchNetVLADBase):
    name = "netvlad"
    label = "Net"
    summary = "NetVLAD (VGG-16, clusters as in the checkpoint) + whitening PCA, Patch-NetVLAD release, cosine"

    def forward(self, x):
        net = self.model()
        return self.pca(net.pool(net.encoder(x)))


@register
class PatchNetVLAD(_PatchNetVLADBase):
    name = "patchnetvlad"
    label = "Patch"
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
        torch = _torch()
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


# ------------------------------------------------------------------- HDC-DELF


@register
class HDCDELF(Descriptor):
    name = "hdc-delf"
    label = "HDC"
    summary = "DELF local features (<= 200) aggregated by HDC (4096-D), cosine"
    reference = "Neubert & Schubert, CVPR 2021 (HDC); Noh et al., DELF, ICCV 2017"
    weights = ("delf",)
    defaults = {"max_features": 200, "n_dims": 4096, "n_x": 5, "n_y": 7}

    def __init__(self, **options):
        super().__init__(**options)
        self._delf = None

    def _load(self):
        if self._delf is None:
            try:
                import tensorflow  # noqa: F401
                import tensorflow_hub as hub
            except ImportError as exc:
                raise ConfigError(f"hdc-delf needs TensorFlow and tensorflow-hub ({exc}); install with: pip install 'nvslib[tf]'") from None
            from .weights import fetch, is_present, path_of

            source = str(path_of("delf")) if is_present("delf") else WEIGHTS["delf"].url
            if source.startswith("https://"):
                fetch("delf")  # raises the offline error with the URL and folder
            self._delf = hub.load(source).signatures["default"]
        return self._delf

    def local_features(self, image: np.ndarray) -> LocalFeatures:
        delf = self._load()
        import tensorflow as tf

        out = delf(image=tf.image.convert_image_dtype(image, tf.float32), score_threshold=tf.constant(0.0),
                           image_scales=tf.constant([1.0]), max_feature_num=tf.constant(self.config["max_features"]))
        return LocalFeatures(np.array(out["features"]), np.array(out["locations"]), image.shape[0], image.shape[1])

    def describe(self, images):
        c = self.config
        return l2_normalize(np.stack([hdc_aggregate(self.local_features(img), c["n_dims"], c["n_x"], c["n_y"]) for img in images]))
