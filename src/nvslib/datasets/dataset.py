"""The :class:`Dataset` value (image paths and ground truth) and the :class:`Scene` a synthesizer may assume."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..cache import stable_hash
from ..errors import ConfigError, DatasetError
from ..images import load_image
from .groundtruth import as_ground_truth, select, union


@dataclass(frozen=True)
class Scene:
    """What a geometric synthesizer may assume about a dataset's images.

    Attributes
    ----------
    depth
        A depth source of :mod:`nvslib.synthesis.depth` (``box`` or ``ground``).
    depth_options
        Its parameters, in metres.
    frame
        True when the camera has a fixed frame (vignette, fisheye circle) to
        detect once over the dataset's images (:mod:`nvslib.synthesis.frame`).
    note
        Why these values: what the images show.
    """

    depth: str = "ground"
    depth_options: dict = field(default_factory=dict)
    frame: bool = False
    note: str = ""

    def describe(self) -> str:
        """The scene prior in words, as the book's first page states it."""
        options = ", ".join(f"{k.replace('_', ' ')} {v:g} m" if isinstance(v, (int, float)) else f"{k.replace('_', ' ')}: open"
                            for k, v in self.depth_options.items())
        return f"{self.depth} ({options})" + ("; framed camera" if self.frame else "")


@dataclass
class Dataset:
    """Reference and query image paths with their ground truth.

    Images are decoded on access (:meth:`reference_image`, :meth:`query_image`),
    never all at once. An injected dataset (see :func:`nvslib.experiment.inject`)
    also records which original images its new images were made from.

    Attributes
    ----------
    name
        Dataset name, for example ``"corridor"``.
    reference_paths, query_paths
        Image files, in dataset order.
    gt_hard, gt_soft
        Boolean arrays of shape ``(len(reference_paths), len(query_paths))``.
    injected_target
        ``"query"`` or ``"reference"`` for an injected dataset, else ``None``.
    injected_sources
        For each appended image, the index of its source image in the target set.
    injected_viewpoints
        For each appended image, the :class:`~nvslib.synthesis.Viewpoint` used.
    scene
        The :class:`Scene` a geometric synthesizer assumes (registry datasets
        carry their own; ``None``: a generic ground plane, no frame).
    ground_truth_note
        Empty when the ground truth is the dataset's own; otherwise one line saying what was used
        instead and why (shown in every chapter's provenance box).
    origin
        Where the dataset came from, in words (the registry's title, or the folder it was read from).
    held_out_paths
        Images of places that are in neither set (the rendered town's places beyond its traverses): distractors
        that are in no database.
    """

    name: str
    reference_paths: list[Path]
    query_paths: list[Path]
    gt_hard: np.ndarray
    gt_soft: np.ndarray
    injected_target: str | None = None
    injected_sources: tuple[int, ...] = ()
    injected_viewpoints: tuple = field(default=())
    scene: Scene | None = None
    ground_truth_note: str = ""
    origin: str = ""
    held_out_paths: list = field(default_factory=list)

    def __post_init__(self) -> None:
        as_path = lambda p: p if isinstance(p, Path) else Path(p)  # Path(a path) costs 10 us, a grid cell makes thousands
        self.reference_paths = [as_path(p) for p in self.reference_paths]
        self.query_paths = [as_path(p) for p in self.query_paths]
        self.held_out_paths = [as_path(p) for p in self.held_out_paths]
        self.gt_hard = as_ground_truth(self.gt_hard)  # dense, or sparse positives at benchmark scale (groundtruth)
        self.gt_soft = as_ground_truth(self.gt_soft)
        expected = (len(self.reference_paths), len(self.query_paths))
        for label, gt in (("gt_hard", self.gt_hard), ("gt_soft", self.gt_soft)):
            if gt.shape != expected:
                raise DatasetError(
                    f"{self.name}: {label} has shape {gt.shape} but there are {expected[0]} "
                    f"reference and {expected[1]} query images (expected {expected}); "
                    "the ground-truth file does not match the image folders"
                )
        self.gt_soft = union(self.gt_hard, self.gt_soft)  # a hard match is always tolerated

    @property
    def n_reference(self) -> int:
        """The number of reference images."""
        return len(self.reference_paths)

    @property
    def n_query(self) -> int:
        """The number of query images."""
        return len(self.query_paths)

    @property
    def base_references(self) -> list[Path]:
        """The reference images before any injection (what a descriptor may learn from)."""
        n = len(self.injected_sources) if self.injected_target == "reference" else 0
        return self.reference_paths[: self.n_reference - n]

    @property
    def identity(self) -> str:
        """What a component bound to this dataset depends on: its name, its own (not injected) references, its
        held-out images and its scene (what :meth:`~nvslib.registry.Configurable.for_dataset` reads). An injected
        dataset has the identity of the dataset it extends."""
        return stable_hash({"name": self.name, "references": [str(p) for p in self.base_references],
                            "held_out": [str(p) for p in self.held_out_paths], "scene": repr(self.scene)})

    def base(self) -> Dataset:
        """The dataset an injected one extends (its own images and ground truth); the dataset itself otherwise."""
        n = len(self.injected_sources)
        if not self.injected_target or n == 0:
            return self
        ref, qry = self.n_reference - (n if self.injected_target == "reference" else 0), self.n_query - (
            n if self.injected_target == "query" else 0)
        return replace(self, reference_paths=self.reference_paths[:ref], query_paths=self.query_paths[:qry],
                       gt_hard=self.gt_hard[:ref, :qry], gt_soft=self.gt_soft[:ref, :qry], injected_target=None,
                       injected_sources=(), injected_viewpoints=())

    def paths(self, side: str) -> list[Path]:
        """``reference_paths`` or ``query_paths`` by name."""
        if side not in ("reference", "query"):
            raise ConfigError(f"side must be 'reference' or 'query', got {side!r}")
        return self.reference_paths if side == "reference" else self.query_paths

    def reference_image(self, index: int) -> np.ndarray:
        """Reference image ``index`` as an ``(H, W, 3)`` uint8 array."""
        return load_image(self.reference_paths[index])

    def query_image(self, index: int) -> np.ndarray:
        """Query image ``index`` as an ``(H, W, 3)`` uint8 array."""
        return load_image(self.query_paths[index])

    def images(self, side: str) -> Iterator[np.ndarray]:
        """Decode the images of one side lazily, in order."""
        return (load_image(p) for p in self.paths(side))

    def subset(self, reference: Sequence[int] | None = None, query: Sequence[int] | None = None) -> Dataset:
        """A dataset restricted to the given reference and query indices."""
        ref = np.arange(self.n_reference) if reference is None else np.asarray(reference)
        qry = np.arange(self.n_query) if query is None else np.asarray(query)
        return replace(
            self,
            reference_paths=[self.reference_paths[i] for i in ref],
            query_paths=[self.query_paths[i] for i in qry],
            gt_hard=select(self.gt_hard, ref, qry),
            gt_soft=select(self.gt_soft, ref, qry),
            injected_target=None,
            injected_sources=(),
            injected_viewpoints=(),
        )

    def validate(self) -> None:
        """Decode every image once; raise :class:`DatasetError` naming the first bad file."""
        for path in [*self.reference_paths, *self.query_paths]:
            load_image(path)

    def provenance(self) -> str:
        """One line for a chapter's provenance box: name and size, and what is not its own ground truth."""
        text = f"{self.name} ({self.n_reference}x{self.n_query})"
        return text + (f" [{self.ground_truth_note}]" if self.ground_truth_note else "")

    def __repr__(self) -> str:
        extra = f", injected={len(self.injected_sources)} {self.injected_target}" if self.injected_target else ""
        return f"Dataset({self.name!r}, reference={self.n_reference}, query={self.n_query}{extra})"
