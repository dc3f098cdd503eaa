"""Depth sources for geometric synthesis: a registry of ``(image, K, **options) -> depth``.

Depth is metric (metres) when a source's stated geometry is right; the paper's
radius offsets (0.01-0.3) were in the metres of ZoeDepth's metric depth, so the
scale matters: the orbit pivot sits at the mean depth of the image.

* ``plane``: every pixel at the same depth (a fronto-parallel plane).
* ``ground`` (alias ``prior``): a level camera ``camera_height`` above flat
  ground, horizon at the middle row; below it the ground
  (``Z = h f / (v - c_y)``), capped at ``far``; above it a fronto-parallel
  backdrop at ``far``. Fits open outdoor scenes.
* ``box``: a corridor or street. The camera is level, ``camera_height`` above
  the floor, ``lateral`` metres right of the centre line, between two walls
  ``width`` apart, under a ceiling ``height`` above the floor (``None``: open
  sky), walls ``wall_height`` high (``None``: up to the ceiling), closed by a far
  end at depth ``far``. Each pixel's depth is that of the first surface its ray
  meets.
* ``zoedepth``: ZoeDepth (Bhat et al. 2023), the depth model of the paper's
  GenWarp runs (``ZoeD_N``, NYU; ``Intel/zoedepth-nyu`` in Hugging Face
  ``transformers``), with its flip augmentation.
* ``depth-anything``: Depth Anything V2, metric indoor or outdoor model.

The two learned sources need ``transformers`` (``pip install 'nvslib[depth]'``)
and their weights (downloaded by ``transformers`` on first use, or a local folder
passed as ``model=``). Loaded models are kept in memory per (source, model).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import ConfigError, WeightsError
from ..paths import offline

Estimator = Callable[..., np.ndarray]


def plane_depth(image: np.ndarray, K: np.ndarray, distance: float = 5.0) -> np.ndarray:
    if not distance > 0:
        raise ConfigError(f"plane distance must be positive, got {distance}")
    return np.full(image.shape[:2], float(distance))


def ground_depth(image: np.ndarray, K: np.ndarray, camera_height: float = 1.6, far: float = 30.0) -> np.ndarray:
    """Flat ground below the horizon (capped at ``far``), a backdrop at ``far`` above it."""
    if not (camera_height > 0 and far > 0):
        raise ConfigError(f"camera_height and far must be positive, got {camera_height} and {far}")
    h, w = image.shape[:2]
    f, cy = K[1, 1], K[1, 2]
    rows = np.arange(h, dtype=float)[:, None] - cy
    with np.errstate(divide="ignore"):
        ground = np.where(rows > 0, camera_height * f / np.maximum(rows, 1e-9), np.inf)
    return np.broadcast_to(np.minimum(ground, far), (h, w)).copy()


def box_depth(image: np.ndarray, K: np.ndarray, width: float = 2.0, height: float | None = 2.5,
              camera_height: float = 1.2, far: float = 25.0, lateral: float = 0.0,
              wall_height: float | None = None) -> np.ndarray:
    """Ray-cast depth of a level camera inside an axis-aligned corridor or street (OpenCV axes).

    Floor at ``y = camera_height``, ceiling at ``y = camera_height - height``,
    walls at ``x = -width / 2 - lateral`` and ``x = width / 2 - lateral`` up to
    ``wall_height`` above the floor, far end at ``z = far``.
    """
    if not (width > 0 and camera_height > 0 and far > 0):
        raise ConfigError(f"box needs positive width, camera_height and far, got {width}, {camera_height}, {far}")
    if height is not None and height <= camera_height:
        raise ConfigError(f"box ceiling height {height} m must be above the camera ({camera_height} m)")
    if abs(lateral) >= width / 2:
        raise ConfigError(f"lateral offset {lateral} m puts the camera outside the {width} m wide box")
    h, w = image.shape[:2]
    v, u = np.mgrid[0:h, 0:w].astype(float)
    rx, ry = (u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1]  # ray direction (rx, ry, 1): z = ray parameter
    top = camera_height - (wall_height if wall_height is not None else (height if height is not None else math.inf))
    z = np.full((h, w), float(far))
    with np.errstate(divide="ignore", invalid="ignore"):
        surfaces = [(ry, camera_height, None)]  # floor
        if height is not None:
            surfaces.append((ry, camera_height - height, None))  # ceiling
        surfaces += [(rx, -width / 2 - lateral, "wall"), (rx, width / 2 - lateral, "wall")]
        for direction, offset, kind in surfaces:
            t = offset / direction
            hit = (t > 0) & (t < z)
            if kind == "wall":
                hit &= ry * t >= top  # below the top of the wall
            z = np.where(hit, t, z)
    return z


# ------------------------------------------------------------------ learned depth

ZOEDEPTH_DEFAULT = "Intel/zoedepth-nyu"  # ZoeD_N: what GenWarp's README and example notebook load (extern/ZoeDepth)
DEPTH_ANYTHING_DEFAULT = "depth-anything/Depth-Anything-V2-Metric-Indoor-Small-hf"


def _offline() -> bool:
    """No downloads for the depth models: nvslib's own switch, or Hugging Face's."""
    return offline() or os.environ.get("HF_HUB_OFFLINE", "") not in ("", "0")


def default_model(source: str) -> str:
    return {"zoedepth": ZOEDEPTH_DEFAULT, "depth-anything": DEPTH_ANYTHING_DEFAULT}[source]


def weights_present(source: str, model: str | None = None) -> bool:
    """True when a learned source's model loads from disk alone (no download); True for the priors."""
    check_source(source)
    if not DEPTH_SOURCES[source].learned:
        return True
    from ..errors import NvslibError

    try:
        _load_transformers_model(source, model or default_model(source), local_only=True)
    except NvslibError:
        return False
    return True


@lru_cache(maxsize=4)
def _load_transformers_model(source: str, model: str, local_only: bool = False):
    """``(processor, network)`` of a Hugging Face depth model, loaded once per process."""
    try:
        import torch  # noqa: F401
        from transformers import AutoImageProcessor, AutoModelForDepthEstimation
    except ImportError as exc:
        raise ConfigError(
            f"depth source {source!r} needs torch and transformers ({exc}); install them with: "
            "pip install 'nvslib[torch,depth]'"
        ) from None
    try:
        local = local_only or _offline()
        processor = AutoImageProcessor.from_pretrained(model, local_files_only=local)
        net = AutoModelForDepthEstimation.from_pretrained(model, local_files_only=local).eval()
    except (OSError, ValueError) as exc:
        folder = os.environ.get("HF_HOME", os.path.expanduser("~/.cache/huggingface"))
        raise WeightsError(
            f"{source} model {model!r} is not available ({str(exc).splitlines()[0]}); on a machine with network "
            f"access it downloads into the Hugging Face cache ({folder}) on first use (unset NVSLIB_OFFLINE), or "
            f"download https://huggingface.co/{model} yourself and pass depth_options={{'model': '<that folder>'}}"
        ) from None
    return processor, net


def _transformers_depth(source: str, image: np.ndarray, model: str, flip: bool) -> np.ndarray:
    """Run a Hugging Face depth model on ``image`` and post-process its output to the image's size."""
    import torch

    processor, net = _load_transformers_model(source, model)
    size = [image.shape[:2]]
    with torch.inference_mode():
        inputs = processor(images=np.array(image), return_tensors="pt")
        outputs = net(**inputs)
        if source == "zoedepth":  # ZoeDepth pads its input; its post-processing removes the padding
            extra = {"source_sizes": size, "target_sizes": size}
            if flip:  # ZoeDepth's own infer() averages with the horizontally flipped image
                extra["outputs_flipped"] = net(pixel_values=torch.flip(inputs["pixel_values"], dims=[3]))
        else:
            extra = {"target_sizes": size}
        post = processor.post_process_depth_estimation(outputs, **extra)
    depth = post[0]["predicted_depth"].float().numpy().astype(np.float64)
    if depth.shape != image.shape[:2]:
        raise WeightsError(f"{source} model {model!r} returned depth of shape {depth.shape} for an image of {image.shape[:2]}")
    return np.maximum(depth, 1e-3)


def zoedepth_depth(image: np.ndarray, K: np.ndarray, model: str = ZOEDEPTH_DEFAULT, flip: bool = True) -> np.ndarray:
    """Metric depth from ZoeDepth (a Hub id or a local ``save_pretrained`` folder)."""
    return _transformers_depth("zoedepth", image, model, flip)


def depth_anything_depth(image: np.ndarray, K: np.ndarray, model: str = DEPTH_ANYTHING_DEFAULT) -> np.ndarray:
    """Metric depth from a Depth Anything V2 checkpoint (a Hub id or a local folder)."""
    return _transformers_depth("depth-anything", image, model, flip=False)


@dataclass(frozen=True)
class DepthSource:
    """One registered depth source.

    ``from_geometry``: the depth depends only on the image size, the intrinsics
    and the options (a prior), not on the pixels; :func:`estimate` computes it
    once per (size, intrinsics, options) and hands out the same read-only array.
    """

    estimate: Estimator
    summary: str
    learned: bool = False
    from_geometry: bool = False


DEPTH_SOURCES: dict[str, DepthSource] = {
    "plane": DepthSource(plane_depth, "fronto-parallel plane at `distance`", from_geometry=True),
    "ground": DepthSource(ground_depth, "flat ground below the horizon, backdrop at `far` (outdoor)", from_geometry=True),
    "prior": DepthSource(ground_depth, "alias of `ground`", from_geometry=True),
    "box": DepthSource(box_depth, "corridor or street: floor, ceiling or sky, two walls, far end", from_geometry=True),
    "zoedepth": DepthSource(zoedepth_depth, "ZoeDepth, metric (the paper's depth model)", learned=True),
    "depth-anything": DepthSource(depth_anything_depth, "Depth Anything V2, metric", learned=True),
}


def check_source(name: str) -> None:
    if name not in DEPTH_SOURCES:
        raise ConfigError(f"unknown depth source {name!r}; choose one of {', '.join(DEPTH_SOURCES)} or pass depth=")


def estimate(source: str, image: np.ndarray, K: np.ndarray, **options) -> np.ndarray:
    """Depth of ``image`` from the named source (read-only and shared for a prior: copy it to change it)."""
    check_source(source)
    if DEPTH_SOURCES[source].from_geometry:
        key = tuple(sorted((k, repr(v)) for k, v in options.items()))
        return _prior(source, image.shape[:2], np.ascontiguousarray(K, dtype=np.float64).tobytes(), key)
    return _call(source, image, K, options)


def _call(source: str, image: np.ndarray, K: np.ndarray, options: dict) -> np.ndarray:
    try:
        return DEPTH_SOURCES[source].estimate(image, K, **options)
    except TypeError as exc:
        if "unexpected keyword" not in str(exc):
            raise
        raise ConfigError(f"depth source {source!r}: {exc}") from None


@lru_cache(maxsize=32)
def _prior(source: str, shape: tuple[int, int], K_bytes: bytes, options: tuple) -> np.ndarray:
    """A prior's depth map, computed once per (source, image size, intrinsics, options)."""
    import ast

    K = np.frombuffer(K_bytes).reshape(3, 3)
    depth = np.asarray(_call(source, np.zeros((*shape, 3), np.uint8), K,
                             {k: ast.literal_eval(v) for k, v in options}), dtype=np.float64)
    if depth.shape != shape or not (np.isfinite(depth).all() and (depth > 0).all()):
        raise ConfigError(f"depth source {source!r} with {dict(options)} gives no positive depth everywhere")
    depth.setflags(write=False)
    return depth
