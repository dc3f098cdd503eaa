"""Adapter around the official GenWarp (Seo et al., NeurIPS 2024; github.com/sony/genwarp).

GenWarp needs a CUDA GPU, its checkpoints (``scripts/download_models.sh`` of the
official repository: the ``multi1`` GenWarp weights and Stable Diffusion 1.5
image-variation parts) and a monocular depth model (ZoeDepth, as the paper's
runs used, loaded from ``extern/ZoeDepth`` of the same checkout). None of that is
installable from a package registry, so this backend is used only where a user
has it: point ``root`` (or ``$NVSLIB_GENWARP``) at the cloned repository.

The camera is built from our :class:`~nvslib.synthesis.camera.Viewpoint` with the
one convention of :mod:`nvslib.synthesis.camera`: :func:`genwarp_inputs` returns
GenWarp's ``rel_view_mtx`` (OpenGL axes) and projection matrices. Non-square
images are resized to GenWarp's square ``resolution`` and the projection keeps
the source's aspect ratio (``aspect_wh = W / H``, not ``H / W``: the swap
reported upstream in issue 12 distorts non-square views); the output is resized
back to the source size, as the paper's generation script does.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .base import SYNTHESIZERS, Synthesizer, View, check_depth, check_image
from .camera import DEFAULT_FOVY_DEG, Viewpoint, opengl_projection, opengl_relative_view

INSTALL_HINT = (
    "GenWarp is not installed: clone https://github.com/sony/genwarp, run its scripts/download_models.sh "
    "(checkpoints) and `pip install -r requirements.txt` on a CUDA machine, then set NVSLIB_GENWARP=/path/to/genwarp "
    "or pass root=..."
)


def genwarp_inputs(viewpoint: Viewpoint, mean_depth: float, width: int, height: int,
                   fovy_deg: float = DEFAULT_FOVY_DEG, near: float = 0.01, far: float = 100.0) -> dict[str, np.ndarray]:
    """GenWarp's camera inputs for one view, as float32 4x4 matrices."""
    projection = opengl_projection(fovy_deg, width / height, near, far)
    return {
        "rel_view_mtx": opengl_relative_view(viewpoint, mean_depth).astype(np.float32),
        "src_proj_mtx": projection.astype(np.float32),
        "tar_proj_mtx": projection.astype(np.float32),
    }


@SYNTHESIZERS.register
class GenWarpSynthesizer(Synthesizer):
    """The diffusion-based GenWarp model (GPU; user-installed)."""

    name = "genwarp"
    summary = "GenWarp diffusion NVS (official code and checkpoints; CUDA)"
    defaults = {"root": None, "checkpoint": "multi1", "fovy_deg": DEFAULT_FOVY_DEG, "resolution": 512,
                "half_precision": True, "device": "cuda", "near": 0.01, "far": 100.0}
    cache_irrelevant = ("root", "device")

    def __init__(self, **options):
        super().__init__(**options)
        self._model = None
        self._depth_model = None

    def _root(self) -> Path:
        root = self.config["root"] or os.environ.get("NVSLIB_GENWARP")
        if not root or not (Path(root) / "genwarp").is_dir():
            raise ConfigError(INSTALL_HINT + (f" ({root!r} has no genwarp/ package)" if root else ""))
        return Path(root)

    def _load(self):
        if self._model is not None:
            return
        root = self._root()
        sys.path.insert(0, str(root))
        try:
            import torch
            from genwarp import GenWarp
        except ImportError as exc:
            raise ConfigError(f"{INSTALL_HINT} (import failed: {exc})") from None
        self._model = GenWarp(cfg=dict(pretrained_model_path=str(root / "checkpoints"),
                                       checkpoint_name=self.config["checkpoint"],
                                       half_precision_weights=self.config["half_precision"]))
        self._depth_model = torch.hub.load(str(root / "extern" / "ZoeDepth"), "ZoeD_N", source="local",
                                           pretrained=True, trust_repo=True).to(self.config["device"])

    def synthesize(self, image: np.ndarray, viewpoint: Viewpoint, depth: np.ndarray | None = None) -> View:
        image = check_image(image)
        h, w = image.shape[:2]
        if depth is not None:
            depth = check_depth(depth, (h, w))
        self._load()
        import torch
        import torch.nn.functional as F

        dev, res = self.config["device"], self.config["resolution"]
        src = torch.from_numpy(image).permute(2, 0, 1)[None].float().div(255).to(dev)
        src = F.interpolate(src, (res, res), mode="bilinear", align_corners=False, antialias=True)
        if depth is None:
            src_depth = self._depth_model.infer(src)
        else:
            src_depth = F.interpolate(torch.from_numpy(depth)[None, None].float().to(dev), (res, res), mode="bilinear")
        mats = genwarp_inputs(viewpoint, float(src_depth.mean()), w, h, self.config["fovy_deg"], self.config["near"], self.config["far"])
        mats = {k: torch.from_numpy(v)[None].to(src) for k, v in mats.items()}
        with torch.no_grad():
            renders = self._model(src_image=src, src_depth=src_depth, **mats)
        out = F.interpolate(renders["synthesized"].float().clamp(0, 1), (h, w), mode="bilinear", align_corners=False)
        mask = F.interpolate((renders["warped"].float().abs().sum(1, keepdim=True) > 0).float(), (h, w), mode="nearest")
        used = F.interpolate(src_depth.float(), (h, w), mode="bilinear")[0, 0].cpu().numpy()
        result = (out[0].permute(1, 2, 0).cpu().numpy() * 255).round().astype(np.uint8)
        return View(result, mask[0, 0].cpu().numpy() > 0.5, used, viewpoint)
