"""What every PyTorch descriptor shares: lazy model construction, strict checkpoint loading, batched
inference, and VPR_Tutorial's input transform.

Images go through torchvision's own transforms, composed as each VPR_Tutorial
extractor composes them (``ToPILImage``, ``Resize``, ``ToTensor``,
``Normalize``): Pillow resizes the uint8 image, so inputs are equal to upstream
bit for bit. Networks (:mod:`nvslib.descriptors.nets`) carry the published
checkpoints' module names, so a state dict loads offline with strict keys,
without executing hub code; every key or shape mismatch is one
:class:`~nvslib.errors.WeightsError` naming the file. PyTorch is imported only
when a learned descriptor is used.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from ..errors import ConfigError, WeightsError
from .base import Descriptor, l2_normalize
from .weights import WEIGHTS, load_state_dict

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def require_torch():
    try:
        import torch
        import torchvision  # noqa: F401
    except ImportError as exc:
        raise ConfigError(f"learned descriptors need PyTorch and torchvision ({exc}); install with: pip install 'nvslib[torch]'") from None
    return torch


def select_device(name: str = "auto") -> str:
    """``cuda``, ``mps`` or ``cpu``; ``auto`` picks the first available."""
    torch = require_torch()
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
    require_torch()
    from torchvision import transforms

    return transforms.Compose([
        transforms.ToPILImage(),
        transforms.Resize(resize),
        transforms.ToTensor(),
        transforms.Normalize(mean=list(IMAGENET_MEAN), std=list(IMAGENET_STD)),
    ])


def preprocess(images: Sequence[np.ndarray], resize):
    """A batch ``(N, 3, H, W)`` of images through :func:`image_pipeline`."""
    torch = require_torch()
    pipeline = image_pipeline(resize)
    return torch.stack([pipeline(np.require(img, requirements=["C", "W"])) for img in images])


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


def batch_from_memory(free_bytes: int, per_image_bytes: int, share: float = 0.5, most: int = 64) -> int:
    """Images per forward pass that fit ``share`` of ``free_bytes`` when one image's pass takes
    ``per_image_bytes`` (activations and outputs); at least 1, at most ``most``."""
    if per_image_bytes <= 0:
        return most
    return int(max(1, min(most, share * free_bytes // per_image_bytes)))


class TorchDescriptor(Descriptor):
    """Shared machinery: lazy model construction, strict checkpoint loading, batched inference."""

    checkpoint: ClassVar[str] = ""
    defaults: ClassVar[dict[str, Any]] = {"device": "auto", "batch_size": "auto", "weights_file": None}
    cache_irrelevant = ("device", "batch_size", "weights_file")
    resize: ClassVar[Any] = None  # the upstream extractor's transforms.Resize argument

    def __init__(self, **options):
        super().__init__(**options)
        self._model = None
        self._auto_batch = None  # CUDA images per pass with batch_size="auto", once measured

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
        however images are grouped. On a GPU, ``batch_size="auto"`` measures the
        memory one image's forward pass takes and fills half the free memory
        (:func:`batch_from_memory`); GPU features agree across groupings to float
        precision, not bit for bit.
        """
        torch = require_torch()
        self.model()  # loads the weights and picks the device
        pipeline = self.pipeline()
        out = []
        with torch.inference_mode():
            start = 0
            while start < len(images):
                step = self._batch_size(torch)
                x = torch.stack([pipeline(np.require(img, requirements=["C", "W"])) for img in images[start:start + step]])
                out.append(self.postprocess(self.forward(x.to(self._device)).float().cpu().numpy()))
                start += len(x)
        return np.concatenate(out)

    def _batch_size(self, torch) -> int:
        """1 on the CPU; else the configured size, or with ``"auto"`` on CUDA: one image for the first pass,
        whose memory is measured, then what half the free memory holds."""
        if self._device == "cpu":
            return 1
        if self.config["batch_size"] != "auto":
            return int(self.config["batch_size"])
        if self._device != "cuda":
            return 8
        if self._auto_batch is None:  # this pass measures
            torch.cuda.synchronize()
            self._memory_before = torch.cuda.memory_allocated()
            torch.cuda.reset_peak_memory_stats()
            self._auto_batch = 0
            return 1
        if self._auto_batch == 0:  # the measuring pass has run
            free, _ = torch.cuda.mem_get_info()
            self._auto_batch = batch_from_memory(free, torch.cuda.max_memory_allocated() - self._memory_before)
        return self._auto_batch

    def postprocess(self, features: np.ndarray) -> np.ndarray:
        return l2_normalize(features.reshape(len(features), -1))


class ReleaseDescriptor(TorchDescriptor):
    """A torch descriptor whose release file's shapes (in the weights table) are checked before anything is built."""

    def build(self, state):
        from .weights import path_of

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
