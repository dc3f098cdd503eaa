"""The synthesizer interface, the :class:`View` it returns, and input checks."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from PIL import Image

from ..cache import atomic_write, file_hash, stable_hash
from ..errors import ConfigError
from ..registry import Configurable, Registry
from .camera import CameraMove

SYNTHESIZERS: Registry[Synthesizer] = Registry("synthesizer", group="nvslib.synthesizers")


@dataclass
class View:
    """A synthesised novel view.

    Attributes
    ----------
    image
        ``(H, W, 3)`` uint8, the source image's size, holes filled.
    mask
        ``(H, W)`` bool, True where the pixel was carried over from the source
        (before hole filling).
    depth
        The ``(H, W)`` source depth map used, or None (no geometry used).
    viewpoint
        The camera move rendered (a :class:`~nvslib.synthesis.CameraMove`: a :class:`Viewpoint` or a ``Motion``).
    """

    image: np.ndarray
    mask: np.ndarray
    depth: np.ndarray | None
    viewpoint: CameraMove


def check_image(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ConfigError(f"image must be uint8 (0-255), got dtype {image.dtype}; convert with np.clip(x, 0, 255).astype(np.uint8)")
    if image.ndim != 3 or image.shape[2] != 3:
        raise ConfigError(f"image must have shape (H, W, 3), got {image.shape}")
    return image


def check_depth(depth: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    depth = np.asarray(depth, dtype=np.float64)
    if depth.shape != shape:
        raise ConfigError(f"depth map has shape {depth.shape}, the image is {shape}; give one depth per pixel")
    if not np.all(np.isfinite(depth)):
        raise ConfigError("depth map contains NaN or infinite values")
    if np.any(depth <= 0):
        raise ConfigError(f"depth must be positive everywhere (min {depth.min():.3g}); zero or negative depth has no 3-D point")
    return depth


class Synthesizer(Configurable):
    """Base class: ``synthesize(image, viewpoint, depth=None, seed=None) -> View``.

    ``stochastic`` synthesizers (diffusion models) draw random numbers; they must
    take them from ``seed`` alone, so the same (image, viewpoint, seed) gives the
    same view. :func:`nvslib.experiment.inject` passes every view its own seed,
    derived from the injection seed and the view's slot; deterministic
    synthesizers ignore it (and their cached views are shared across seeds).
    """

    summary: ClassVar[str] = ""
    stochastic: ClassVar[bool] = False
    # its view is a function of the source image alone (no viewpoint, no seed): every view of one source is the
    # same file content, so a descriptor describes it once (the feature cache is keyed by content); the plan counts so
    source_only: ClassVar[bool] = False

    def synthesize(self, image: np.ndarray, viewpoint: CameraMove, depth: np.ndarray | None = None,
                   seed: int | None = None) -> View:
        """The view of ``image`` (``(H, W, 3)`` uint8) from ``viewpoint`` (a :class:`~nvslib.synthesis.CameraMove`: an
        orbit or a robot's move); ``depth`` overrides the depth source, and
        every random number is drawn from ``seed`` alone, so the same call gives the same view."""
        raise NotImplementedError

    def real_view(self, paths: Sequence[Path], source: int, slot: int = 0) -> Path | None:
        """A real image to use as the view of ``paths[source]`` instead of synthesising one (a control that
        injects other real images; ``slot`` tells a place's views apart); ``None`` (the default): synthesise."""
        return None

    def with_frame(self, mask: np.ndarray | None, **options) -> Synthesizer:
        """A copy of this synthesizer (with ``options`` changed) bound to the camera frame ``mask``
        (``None``: no frame); the one place a synthesizer's frame is set."""
        bound = type(self)(**{**self.config, **options})
        bound._frame_mask = mask
        return bound

    def provenance(self) -> str:
        """One line for a chapter's provenance box: the synthesizer and the settings its views depend on."""
        return self.name

    def unavailable_reason(self) -> str | None:
        """Why this synthesizer cannot run on this machine (a missing install, no GPU), or ``None``."""
        return None

    def bound_state(self) -> dict[str, str]:
        """The camera frame this synthesizer was bound to (:meth:`with_frame`), by its hash."""
        mask = self.frame_mask
        if mask is None:
            return {}
        from .frame import mask_hash

        return {"frame_mask": mask_hash(mask)}

    @property
    def frame_mask(self) -> np.ndarray | None:
        """The picture area of the camera this synthesizer is configured for (None: no frame)."""
        return getattr(self, "_frame_mask", None)


SYNTHESIZERS.base = Synthesizer  # what a plugin of the group nvslib.synthesizers must subclass


def dataset_frame_mask(dataset) -> np.ndarray | None:
    """The picture area of ``dataset``'s camera, detected once over its images when its scene declares a
    frame; ``None`` when it declares none or the frame covers every pixel."""
    scene = getattr(dataset, "scene", None)
    if scene is None or not scene.frame:
        return None
    from .frame import dataset_frame

    mask = dataset_frame([*dataset.reference_paths, *dataset.query_paths])
    return None if mask.all() else mask


def save_view(view: View, path: str | Path) -> Path:
    """Write ``view.image`` atomically, in the format the suffix names (PNG, lossless and fast, unless it says
    ``.jpg``/``.jpeg`` (quality 95), ``.bmp``, ``.tif`` or ``.webp``)."""
    path = Path(path)
    formats = {".png": ("PNG", {"compress_level": 1}), ".jpg": ("JPEG", {"quality": 95}), ".jpeg": ("JPEG", {"quality": 95}),
               ".bmp": ("BMP", {}), ".tif": ("TIFF", {}), ".tiff": ("TIFF", {}), ".webp": ("WEBP", {"lossless": True})}
    fmt, options = formats.get(path.suffix.lower(), formats[".png"])
    return atomic_write(path, lambda tmp: Image.fromarray(view.image).save(tmp, format=fmt, **options))


@SYNTHESIZERS.register
class Identity(Synthesizer):
    """Returns the source unchanged: the 'exact duplicate' control of the experiments."""

    name = "identity"
    summary = "the source image itself (control)"
    source_only = True

    def synthesize(self, image, viewpoint, depth=None, seed=None) -> View:
        image = check_image(image)
        return View(image.copy(), np.ones(image.shape[:2], bool), None, viewpoint)


@SYNTHESIZERS.register
class FarPlace(Synthesizer):
    """Control: instead of a view of the source, a real image of a *different* place, labelled with the source's
    ground truth (:meth:`real_view`). It needs the dataset's images, so it works through the runners only
    (:func:`nvslib.experiment.inject`, :mod:`nvslib.augment`).

    ``pool``: ``"dataset"`` (default) takes another image of the set the view joins, half the route away
    (``(i + n // 2) % n``; the paper-protocol floor of the controls chapter: a mislabelled image); ``"held-out"``
    takes an image of a place in no database (the dataset's ``held_out_paths``: the rendered town's places beyond
    its traverses, or a real dataset's held-out half, :func:`nvslib.augment.hold_out`), so that as extra views of a
    place they are distractors, never another place's own image."""

    name = "far-place"
    summary = "control: a real image of another place (half the route away, or held out), given the source's ground truth"
    defaults = {"pool": "dataset"}
    choices = {"pool": ("dataset", "held-out")}

    @staticmethod
    def pick(n_images: int, source: int, slot: int = 0) -> int:
        """Half the route away from ``source``, shifted by ``slot`` (a place's several views: different places)."""
        return (source + n_images // 2 + slot) % n_images

    def for_dataset(self, dataset) -> FarPlace:
        if self.config["pool"] == "dataset":
            return self
        if not dataset.held_out_paths:
            raise ConfigError(f"far-place with pool='held-out' needs images of places in no database, and {dataset.name!r} "
                              "has none; hold some out first (nvslib.augment.hold_out) or use pool='dataset'")
        bound = type(self)(**self.config)
        bound._pool = list(dataset.held_out_paths)
        return bound

    def bound_state(self) -> dict[str, str]:
        """The held-out pool this control was bound to: its images' content, in order."""
        pool = getattr(self, "_pool", None)
        if not pool:
            return {}
        return {"pool": stable_hash([file_hash(p) for p in pool])}

    def real_view(self, paths, source, slot=0):
        if self.config["pool"] == "dataset":
            return paths[self.pick(len(paths), source, slot)]
        pool = getattr(self, "_pool", None)
        if not pool:
            raise ConfigError("far-place with pool='held-out' is not bound to a dataset; the runners bind it")
        return pool[(source * len(pool) // max(len(paths), 1) + slot) % len(pool)]

    def synthesize(self, image, viewpoint, depth=None, seed=None) -> View:
        raise ConfigError("'far-place' picks another image of the dataset; use it through nvslib.experiment.inject")
