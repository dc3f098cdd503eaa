"""Adapter around the official GenWarp (Seo et al., NeurIPS 2024; github.com/sony/genwarp).

GenWarp needs a CUDA GPU, its checkpoints (``scripts/download_models.sh`` of the
official repository: the ``multi1`` GenWarp weights and Stable Diffusion 1.5
image-variation parts) and a monocular depth model. None of that is
installable from a package registry, so this backend is used only where a user
has it: point ``root`` (or ``$NVSLIB_GENWARP``) at the cloned repository.

* **Camera.** Built from our :class:`~nvslib.synthesis.camera.Viewpoint` with
  the one convention of :mod:`nvslib.synthesis.camera`: :func:`genwarp_inputs`
  returns GenWarp's ``rel_view_mtx`` (OpenGL axes) and projection matrices. The
  field of view is GenWarp's example notebook's default (``examples/genwarp_inference.ipynb``
  at b5c228a: a 19 mm lens, 35 mm-equivalent, through ``focal_length_to_fov(19, 24.)``).
* **Non-square images.** GenWarp's example notebook (and its ``app.py``) crops a
  non-square image to its shorter side, resizes it to the square ``resolution``
  and uses ``aspect_wh = 1``. nvslib's choice differs, because a view must have
  its source's size and field of view to be injected into a dataset: the whole
  image is resized to the square (nothing is cropped away), the projection keeps
  the source's aspect ratio (``aspect_wh = W / H``, not ``H / W``: the swap reported
  upstream in issue 12 distorts non-square views), and the output is resized back
  to the source size. The paper does not say what its generation notebook did
  (``VPR.ipynb``, not in any public copy).
* **Depth.** ZoeDepth ``ZoeD_N``, loaded from ``extern/ZoeDepth`` of the checkout
  as GenWarp's README and example notebook do (the set-up steps below clone it);
  when that folder is absent or its model does not load, the same model through
  Hugging Face ``transformers`` (``Intel/zoedepth-nyu``,
  :func:`nvslib.synthesis.depth.zoedepth_depth`), and one warning line says so.
* **Seeds.** GenWarp draws its diffusion noise with ``torch.randn`` and no
  generator, so two calls on the same input differ. Every call here first seeds
  torch's global generators (CPU and CUDA) from the view's ``seed``
  (:func:`nvslib.experiment.view_seed` of the injection seed and slot), so the
  same injection plan gives the same views. (Bit-identical CUDA results also
  need deterministic kernels, ``torch.use_deterministic_algorithms``; fp16
  attention kernels may still differ across GPU models.)
* **Frame.** A framed camera keeps its frame: the source's frame pixels are
  pasted back over the output (see :mod:`nvslib.synthesis.frame`).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .base import SYNTHESIZERS, Synthesizer, View, check_depth, check_image, dataset_frame_mask
from .camera import DEFAULT_FOVY_DEG, Viewpoint, opengl_projection, opengl_relative_view
from .depth import ZOEDEPTH_DEFAULT

# GenWarp's requirements.txt (sony/genwarp) less what would break nvslib's environment: its torch==2.0.1 and
# torchvision==0.15.2 (older than nvslib's torch, which needs torch.serialization.safe_globals) and opencv-python
# (clashes with opencv-python-headless).
GENWARP_REQUIREMENTS = ("diffusers", "accelerate", "transformers", "scipy", "omegaconf", "einops", "roma", "jaxtyping",
                        "git+https://github.com/pesser/splatting")
# requirements_dev.txt's packages "For ZoeDepth" (GenWarp's README: "To use ZoeDepth, please install
# requirements_dev.txt"): timm==0.6.7, without which the checkout's ZoeDepth cannot load ZoeD_N ("Unexpected key(s)
# ... relative_position_index": sony/genwarp#2, isl-org/ZoeDepth#72), and matplotlib, which nvslib already has (its
# pin, 3.6.2, would downgrade nvslib's matplotlib >= 3.8 and is not needed); jupyter is for GenWarp's notebooks only.
ZOEDEPTH_REQUIREMENTS = ("timm==0.6.7",)
SETUP_STEPS = (
    "git clone https://github.com/sony/genwarp && cd genwarp && bash scripts/download_models.sh ./checkpoints "
    "&& git clone https://github.com/isl-org/ZoeDepth.git extern/ZoeDepth; "
    "then, in nvslib's own environment (do not run `pip install -r requirements.txt`: it would replace nvslib's torch "
    "with torch 2.0.1 and add opencv-python): pip install " + " ".join(f"'{r}'" for r in GENWARP_REQUIREMENTS)
    + " " + " ".join(f"'{r}'" for r in ZOEDEPTH_REQUIREMENTS)
    + "; then export NVSLIB_GENWARP=$PWD (a CUDA machine)"
)
INSTALL_HINT = "GenWarp is not installed: " + SETUP_STEPS + ", or pass root=..."


def genwarp_inputs(viewpoint: Viewpoint, mean_depth: float, width: int, height: int,
                   fovy_deg: float = DEFAULT_FOVY_DEG, near: float = 0.01, far: float = 100.0) -> dict[str, np.ndarray]:
    """GenWarp's camera inputs for one view, as float32 4x4 matrices."""
    projection = opengl_projection(fovy_deg, width / height, near, far)
    return {
        "rel_view_mtx": opengl_relative_view(viewpoint, mean_depth).astype(np.float32),
        "src_proj_mtx": projection.astype(np.float32),
        "tar_proj_mtx": projection.astype(np.float32),
    }


def seed_everything(seed: int) -> None:
    """Seed torch's global CPU and CUDA generators (what GenWarp's ``torch.randn`` calls draw from)."""
    import torch

    torch.manual_seed(int(seed))
    if torch.cuda.is_available():
        torch.cuda.manual_seed_all(int(seed))


def load_checkout_zoedepth(root: Path, device: str):
    """The checkout's ``extern/ZoeDepth`` ZoeD_N (what GenWarp's README and examples load), or ``None``.

    ``None`` when the folder is absent (``git clone https://github.com/isl-org/ZoeDepth.git extern/ZoeDepth``
    in the checkout adds it), or when the model does not load (most often a timm other than 0.6.7:
    "Unexpected key(s) ... relative_position_index"); then ZoeDepth comes from ``transformers``
    (:func:`nvslib.synthesis.depth.zoedepth_depth`) and one warning line says which model and why.
    """
    import warnings

    zoe = Path(root) / "extern" / "ZoeDepth"
    instead = f"using ZoeDepth from transformers ({ZOEDEPTH_DEFAULT}) instead"
    if not zoe.is_dir():
        warnings.warn(f"GenWarp checkout has no extern/ZoeDepth ({zoe}); {instead}. For the checkout's own: "
                      f"git clone https://github.com/isl-org/ZoeDepth.git {zoe}", RuntimeWarning, stacklevel=2)
        return None
    import torch

    try:
        return torch.hub.load(str(zoe), "ZoeD_N", source="local", pretrained=True, trust_repo=True).to(device)
    except Exception as exc:  # the checkout's own code: any failure means "use the other ZoeDepth"
        reason = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
        warnings.warn(f"GenWarp checkout's ZoeDepth ({zoe}) did not load ({type(exc).__name__}: {reason}); {instead}. "
                      "For the checkout's own, pip install 'timm==0.6.7'.", RuntimeWarning, stacklevel=2)
        return None


@SYNTHESIZERS.register
class GenWarpSynthesizer(Synthesizer):
    """The diffusion-based GenWarp model (GPU; user-installed)."""

    name = "genwarp"
    summary = "GenWarp diffusion NVS (official code and checkpoints; CUDA)"
    stochastic = True
    defaults = {"root": None, "checkpoint": "multi1", "fovy_deg": DEFAULT_FOVY_DEG, "resolution": 512,
                "half_precision": True, "device": "cuda", "near": 0.01, "far": 100.0,
                "depth_model": ZOEDEPTH_DEFAULT}
    cache_irrelevant = ("root", "device")

    def __init__(self, **options):
        super().__init__(**options)
        self._model = None
        self._depth_model = None
        self._frame_mask: np.ndarray | None = None

    def for_dataset(self, dataset) -> GenWarpSynthesizer:
        """This synthesizer, keeping the frame of ``dataset``'s camera when its scene declares one."""
        mask = dataset_frame_mask(dataset)
        if mask is None:
            return self
        bound = self.with_frame(mask)
        bound._model, bound._depth_model = self._model, self._depth_model
        return bound

    def unavailable_reason(self) -> str | None:
        try:
            self._root()
        except ConfigError as exc:
            return str(exc)
        try:
            import torch
        except ImportError:
            return "needs torch (pip install 'nvslib[torch]')"
        if str(self.config["device"]).startswith("cuda") and not torch.cuda.is_available():
            return "needs a CUDA GPU (device='cuda'); none is visible"
        return None

    def _root(self) -> Path:
        root = self.config["root"] or os.environ.get("NVSLIB_GENWARP")
        if not root or not (Path(root) / "genwarp").is_dir():
            raise ConfigError(INSTALL_HINT + (f" ({root!r} has no genwarp/ package)" if root else ""))
        return Path(root)

    def _load(self):
        if self._model is not None:
            return
        root = self._root()
        if str(root) not in sys.path:
            sys.path.insert(0, str(root))
        try:
            import torch  # noqa: F401 - GenWarp's own imports need it: its absence is this error's install hint
            from genwarp import GenWarp
        except ImportError as exc:
            raise ConfigError(f"{INSTALL_HINT} (import failed: {exc})") from None
        self._model = GenWarp(cfg=dict(pretrained_model_path=str(root / "checkpoints"),
                                       checkpoint_name=self.config["checkpoint"],
                                       half_precision_weights=self.config["half_precision"]))
        self._depth_model = load_checkout_zoedepth(root, self.config["device"])

    def source_depth(self, image: np.ndarray, src):
        """Metric depth of the (resized) source: the checkout's ZoeDepth, else ZoeDepth from transformers."""
        import torch
        import torch.nn.functional as F

        if self._depth_model is not None:
            return self._depth_model.infer(src)
        from .depth import zoedepth_depth

        depth = zoedepth_depth(image, None, model=self.config["depth_model"])
        res = self.config["resolution"]
        return F.interpolate(torch.from_numpy(depth)[None, None].float().to(src.device), (res, res), mode="bilinear")

    def synthesize(self, image: np.ndarray, viewpoint: Viewpoint, depth: np.ndarray | None = None,
                   seed: int | None = None) -> View:
        image = check_image(image)
        h, w = image.shape[:2]
        if depth is not None:
            depth = check_depth(depth, (h, w))
        self._load()
        import torch
        import torch.nn.functional as F

        dev, res = self.config["device"], self.config["resolution"]
        src = torch.from_numpy(np.array(image)).permute(2, 0, 1)[None].float().div(255).to(dev)
        src = F.interpolate(src, (res, res), mode="bilinear", align_corners=False, antialias=True)
        if depth is None:
            src_depth = self.source_depth(image, src)
        else:
            src_depth = F.interpolate(torch.from_numpy(depth)[None, None].float().to(dev), (res, res), mode="bilinear")
        mats = genwarp_inputs(viewpoint, float(src_depth.mean()), w, h, self.config["fovy_deg"], self.config["near"], self.config["far"])
        dtype = torch.float16 if self.config["half_precision"] else torch.float32
        mats = {k: torch.from_numpy(v)[None].to(dev, dtype) for k, v in mats.items()}
        seed_everything(0 if seed is None else seed)
        with torch.no_grad():
            renders = self._model(src_image=src.to(dtype), src_depth=src_depth.to(dtype), **mats)
        out = F.interpolate(renders["synthesized"].float().clamp(0, 1), (h, w), mode="bilinear", align_corners=False)
        mask = F.interpolate((renders["warped"].float().abs().sum(1, keepdim=True) > 0).float(), (h, w), mode="nearest")
        used = F.interpolate(src_depth.float(), (h, w), mode="bilinear")[0, 0].cpu().numpy()
        result = (out[0].permute(1, 2, 0).cpu().numpy() * 255).round().astype(np.uint8)
        valid = mask[0, 0].cpu().numpy() > 0.5
        if self._frame_mask is not None and self._frame_mask.shape == (h, w):
            result[~self._frame_mask] = image[~self._frame_mask]
            valid &= self._frame_mask
        return View(result, valid, used.astype(np.float64), viewpoint)
