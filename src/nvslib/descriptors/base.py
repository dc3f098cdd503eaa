"""The descriptor interface and its registry.

A descriptor turns images into features (:meth:`Descriptor.describe`) and two
feature sets into a similarity matrix of shape ``(n_reference, n_query)``
(:meth:`Descriptor.similarity`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import ClassVar

import numpy as np

from ..registry import Configurable, Registry

DESCRIPTORS: Registry[Descriptor] = Registry("descriptor", group="nvslib.descriptors")
register = DESCRIPTORS.register
get = DESCRIPTORS.get
available = DESCRIPTORS.available
select = DESCRIPTORS.select
with_tags = DESCRIPTORS.with_tags

GROUPS = {"paper": "the paper's", "vprbench": "VPR-Bench's baselines", "modern": "today's learned",
          "stand-in": "nvslib's stand-in", "plugin": "plugins"}
"""The tags that name a group of descriptors in the book's tables, with the group's title."""


def l2_normalize(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Divide by the L2 norm along ``axis``; all-zero rows stay zero."""
    x = np.asarray(x, dtype=np.float32)
    norm = np.linalg.norm(x, axis=axis, keepdims=True)
    return x / np.maximum(norm, np.finfo(np.float32).tiny)


class Descriptor(Configurable):
    """Base class of all descriptors.

    Subclasses set ``name``, ``defaults`` (option -> default), a one-line
    ``summary`` and ``reference`` (the paper that defines the method), and
    implement :meth:`describe`. Holistic descriptors keep the default cosine
    :meth:`similarity` on L2-normalised vectors.
    """

    summary: ClassVar[str] = ""
    reference: ClassVar[str] = ""
    weights: ClassVar[tuple[str, ...]] = ()  # keys of nvslib.descriptors.weights.WEIGHTS

    @classmethod
    def all_tags(cls) -> tuple[str, ...]:
        """The declared tags, and ``learned`` (published weights needed) or ``weight-free``."""
        return (*cls.tags, "learned" if cls.weights else "weight-free")

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """Features of ``images`` (a sequence of ``(H, W, 3)`` uint8 arrays), stacked on axis 0."""
        raise NotImplementedError

    def similarity(self, reference_features: np.ndarray, query_features: np.ndarray) -> np.ndarray:
        """Similarity matrix, shape ``(n_reference, n_query)``, higher = more similar."""
        return self.finalize_similarity(self.pairwise_similarity(reference_features, query_features))

    def pairwise_similarity(self, reference_features: np.ndarray, query_features: np.ndarray) -> np.ndarray:
        """Scores that depend on one (reference, query) pair each (default: cosine).

        Because each entry depends on one pair only, new rows or columns can be
        computed alone and appended (what the injection grid does).
        """
        return l2_normalize(reference_features) @ l2_normalize(query_features).T

    def query_scorer(self, query_features: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        """A function of reference features ``(n, D)`` that returns their :meth:`pairwise_similarity` against
        ``query_features``, the queries' own part of the work done once, here (what scoring one image at a time
        against the same queries needs: the default cosine normalises the queries once, not once per image). The
        same bits as :meth:`pairwise_similarity`. A descriptor with its own pairwise scoring gets that scoring as it
        is, unless it overrides this too."""
        if type(self).pairwise_similarity is not Descriptor.pairwise_similarity:
            return lambda reference_features: self.pairwise_similarity(reference_features, query_features)
        normalised = l2_normalize(query_features).T
        return lambda reference_features: l2_normalize(reference_features) @ normalised

    def finalize_similarity(self, S: np.ndarray) -> np.ndarray:
        """Whole-matrix step after pairwise scoring (default: none; PatchNetVLAD z-scores each query)."""
        return S

    def provenance(self) -> str:
        """One line for a chapter's provenance box: the descriptor's name (and, for a plugin, its distribution)."""
        return self.name

    def weights_present(self) -> bool:
        """True when every checkpoint this descriptor needs is on disk (or none is needed)."""
        from .weights import is_present

        return all(is_present(key) for key in self.weights)


DESCRIPTORS.base = Descriptor  # what a plugin of the group nvslib.descriptors must subclass
