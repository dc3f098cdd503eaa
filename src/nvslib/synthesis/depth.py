"""Depth sources for geometric synthesis: a registry of ``(image, K) -> depth``.

* ``plane``: every pixel at the same depth (a fronto-parallel plane).
* ``prior``: a street/corridor scene prior. The camera is level at
  ``camera_height`` above flat ground, the horizon is the image's middle row;
  pixels below it lie on the ground (``Z = h f / (v - c_y)``), capped at
  ``far``; pixels above it lie on a fronto-parallel backdrop at ``far``. Depth is
  metric (metres) when the stated height is right; the paper's radius offsets
  (0.01-0.3) were in the metric units of ZoeDepth.
* ``depth-anything``: Depth Anything V2 (metric, indoor or outdoor) through the
  Hugging Face ``transformers`` library, when it and the weights are installed.
"""

from __future__ import annotations

import os
from typing import Callable

import numpy as np

from ..errors import ConfigError, WeightsError


def plane_depth(image: np.ndarray, K: np.ndarray, distance: float = 5.0) -> np.ndarray:
    return np.full(image.shape[:2], float(distance))


def prior_depth(image: np.ndarray, K: np.ndarray, camera_height: float = 1.6, far: float = 30.0) -> np.ndarray:
    h, w = image.shape[:2]
    f, cy = K[1, 1], K[1, 2]
    rows = np.arange(h, dtype=float)[:, None] - cy
    with np.errstate(divide="ignore"):
        ground = np.where(rows > 0, camera_height * f / np.maximum(rows, 1e-9), np.inf)
    return np.broadcast_to(np.minimum(ground, far), (h, w)).copy()


DEPTH_ANYTHING_DEFAULT = "depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf"


def learned_depth(image: np.ndarray, K: np.ndarray, model: str = DEPTH_ANYTHING_DEFAULT) -> np.ndarray:
    """Metric depth from a Depth Anything V2 checkpoint (a Hub id or a local folder)."""
    try:
        import torch
        from transformers import AutoImageProcessor, AutoModelForDepthEstimation
    except ImportError as exc:
        raise ConfigError(
            f"depth source 'depth-anything' needs torch and transformers ({exc}); "
            "install them with: pip install 'nvslib[torch]' transformers"
        ) from None
    offline = os.environ.get("NVSLIB_OFFLINE", "") not in ("", "0") or os.environ.get("HF_HUB_OFFLINE") == "1"
    try:
        processor = AutoImageProcessor.from_pretrained(model, local_files_only=offline)
        net = AutoModelForDepthEstimation.from_pretrained(model, local_files_only=offline).eval()
    except OSError as exc:
        raise WeightsError(
            f"Depth Anything weights {model!r} are not available ({exc}); download them from "
            f"https://huggingface.co/{model} into the Hugging Face cache "
            f"({os.environ.get('HF_HOME', '~/.cache/huggingface')}) or pass model=<local folder>"
        ) from None
    with torch.no_grad():
        inputs = processor(images=image, return_tensors="pt")
        predicted = net(**inputs).predicted_depth[:, None]
        depth = torch.nn.functional.interpolate(predicted, size=image.shape[:2], mode="bicubic", align_corners=False)
    return np.maximum(depth[0, 0].numpy().astype(np.float64), 1e-3)


DEPTH_SOURCES: dict[str, Callable[..., np.ndarray]] = {
    "plane": plane_depth,
    "prior": prior_depth,
    "depth-anything": learned_depth,
}


def estimate(source: str, image: np.ndarray, K: np.ndarray, **options) -> np.ndarray:
    """Depth of ``image`` from the named source."""
    if source not in DEPTH_SOURCES:
        raise ConfigError(f"unknown depth source {source!r}; choose one of {', '.join(DEPTH_SOURCES)} or pass depth=")
    return DEPTH_SOURCES[source](image, K, **options)
