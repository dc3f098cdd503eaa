"""The descriptor interface and its registry.

A descriptor turns images into features (:meth:`Descriptor.describe`) and two
feature sets into a similarity matrix of shape ``(n_reference, n_query)``
(:meth:`Descriptor.similarity`). Every descriptor declares its options and their
defaults once (``defaults``); :func:`get` rejects unknown options with a clear
error, and :attr:`Descriptor.config_hash` identifies the exact configuration in
the cache.
"""

from __future__ import annotations

from typing import Any, ClassVar, Sequence

import numpy as np

from ..cache import stable_hash
from ..errors import ConfigError

REGISTRY: dict[str, type["Descriptor"]] = {}


def register(cls: type["Descriptor"]) -> type["Descriptor"]:
    """Class decorator: add ``cls`` to the registry under ``cls.name``."""
    if cls.name in REGISTRY:
        raise RuntimeError(f"descriptor {cls.name!r} registered twice")
    REGISTRY[cls.name] = cls
    return cls


def l2_normalize(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """Divide by the L2 norm along ``axis``; all-zero rows stay zero."""
    x = np.asarray(x, dtype=np.float32)
    norm = np.linalg.norm(x, axis=axis, keepdims=True)
    return x / np.maximum(norm, np.finfo(np.float32).tiny)


class Descriptor:
    """Base class of all descriptors.

    Subclasses set ``name``, ``defaults`` (option name -> default value), a
    one-line ``summary`` and ``reference`` (the paper that defines the method),
    and implement :meth:`describe`. Holistic descriptors keep the default cosine
    :meth:`similarity` on L2-normalised vectors.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    reference: ClassVar[str] = ""
    defaults: ClassVar[dict[str, Any]] = {}
    version: ClassVar[int] = 1  # bump when the computation changes, to invalidate caches
    weights: ClassVar[tuple[str, ...]] = ()  # keys of nvslib.descriptors.weights.WEIGHTS

    def __init__(self, **options: Any):
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            allowed = ", ".join(sorted(self.defaults)) or "none"
            raise ConfigError(f"descriptor {self.name!r} has no option {', '.join(unknown)}; allowed: {allowed}")
        self.config: dict[str, Any] = {**self.defaults, **options}

    @property
    def config_hash(self) -> str:
        """Stable hash of name, version and options (the cache key of this configuration)."""
        return stable_hash({"name": self.name, "version": self.version, "config": self.config})

    def describe(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """Features of ``images`` (a sequence of ``(H, W, 3)`` uint8 arrays), stacked on axis 0."""
        raise NotImplementedError

    def similarity(self, reference_features: np.ndarray, query_features: np.ndarray) -> np.ndarray:
        """Cosine similarity, shape ``(n_reference, n_query)``."""
        return l2_normalize(reference_features) @ l2_normalize(query_features).T

    def weights_present(self) -> bool:
        """True when every checkpoint this descriptor needs is on disk (or none is needed)."""
        from .weights import is_present

        return all(is_present(key) for key in self.weights)

    def __repr__(self) -> str:
        options = ", ".join(f"{k}={v!r}" for k, v in self.config.items())
        return f"{type(self).__name__}({options})"


def _canonical(name: str) -> str:
    return name.strip().lower().replace("_", "-")


def get(name: str, **options: Any) -> Descriptor:
    """Build the registered descriptor ``name`` (case-insensitive) with ``options``."""
    key = _canonical(name)
    if key not in REGISTRY:
        raise ConfigError(f"unknown descriptor {name!r}; choose one of {', '.join(available())}")
    return REGISTRY[key](**options)


def available() -> list[str]:
    """Names of all registered descriptors."""
    return list(REGISTRY)
