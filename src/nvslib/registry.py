"""Name -> class registries for configurable components (descriptors, synthesizers).

A component declares its options and their defaults once (``defaults``); the
registry rejects unknown names and options with one clear error, and
``config_hash`` identifies the exact configuration in caches.
"""

from __future__ import annotations

import copy
from typing import Any, ClassVar, Generic, TypeVar

from .cache import stable_hash
from .errors import ConfigError


class Configurable:
    """Base of registered components: ``name``, ``defaults`` and a stable hash."""

    name: ClassVar[str] = ""
    label: ClassVar[str] = ""  # short display name (table columns); the name when empty
    kind: ClassVar[str] = "component"
    defaults: ClassVar[dict[str, Any]] = {}
    choices: ClassVar[dict[str, tuple]] = {}  # option -> its allowed values, checked on construction
    version: ClassVar[int] = 1  # bump when results change, to invalidate caches
    cache_irrelevant: ClassVar[tuple[str, ...]] = ()  # options that change speed or memory only

    def __init__(self, **options: Any):
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            allowed = ", ".join(sorted(self.defaults)) or "none"
            raise ConfigError(f"{self.kind} {self.name!r} has no option {', '.join(unknown)}; allowed: {allowed}")
        self.config: dict[str, Any] = {**self.defaults, **options}
        for option, allowed in self.choices.items():
            if self.config[option] not in allowed:
                raise ConfigError(f"{self.kind} {self.name!r}: {option} must be one of {', '.join(map(str, allowed))}, "
                                  f"got {self.config[option]!r}")

    @property
    def config_hash(self) -> str:
        """Stable hash of name, version and the options that affect results."""
        cfg = {k: v for k, v in self.config.items() if k not in self.cache_irrelevant}
        return stable_hash({"name": self.name, "version": self.version, "config": cfg})

    def for_dataset(self, dataset) -> "Configurable":
        """This component configured for ``dataset`` (default: unchanged): a descriptor that learns from the data
        (DenseVLAD's vocabulary) learns here, from the reference images only; a synthesizer takes the dataset's
        scene prior and camera frame. Runners call :meth:`bind`, which calls this once per dataset."""
        return self

    @property
    def learns_from_data(self) -> bool:
        """True when :meth:`for_dataset` is this component's own: it configures itself from a dataset (a
        vocabulary learned from the references, a depth prior and camera frame), so it must be bound first."""
        return type(self).for_dataset is not Configurable.for_dataset

    def bind(self, dataset) -> "Configurable":
        """This component configured for ``dataset`` and marked as bound to it: the one way the runners
        (:func:`nvslib.experiment.run_grid`, :func:`~nvslib.experiment.inject`, :func:`nvslib.augment.run_arms`, ...)
        configure a component, once per dataset. Binding a component already bound to ``dataset`` (or to a
        dataset it extends, such as an injected copy) returns it unchanged."""
        if getattr(self, "_bound_to", None) == dataset.identity:
            return self
        bound = self.for_dataset(dataset)
        bound = copy.copy(bound) if bound is self else bound  # the mark stays off the unbound original
        bound._bound_to = dataset.identity
        return bound

    def check_bound(self, dataset, where: str) -> None:
        """One clear error when a component that learns from data reaches ``where`` unbound to ``dataset``."""
        if self.learns_from_data and getattr(self, "_bound_to", None) != dataset.identity:
            raise ConfigError(f"{self.kind} {self.name!r} reached {where} without being configured for dataset "
                              f"{dataset.name!r}; pass {self.kind}.bind(dataset) (the runners bind it for you)")

    def __repr__(self) -> str:
        options = ", ".join(f"{k}={v!r}" for k, v in self.config.items())
        return f"{type(self).__name__}({options})"


T = TypeVar("T", bound=Configurable)


class Registry(Generic[T]):
    """A dict of component classes keyed by their (lower-case) ``name``."""

    def __init__(self, kind: str):
        self.kind = kind
        self.classes: dict[str, type[T]] = {}

    def register(self, cls: type[T]) -> type[T]:
        if cls.name in self.classes:
            raise RuntimeError(f"{self.kind} {cls.name!r} registered twice")
        cls.kind = self.kind
        self.classes[cls.name] = cls
        return cls

    def get(self, name: str, **options: Any) -> T:
        key = name.strip().lower().replace("_", "-")
        if key not in self.classes:
            raise ConfigError(f"unknown {self.kind} {name!r}; choose one of {', '.join(self.classes)}")
        return self.classes[key](**options)

    def available(self) -> list[str]:
        return list(self.classes)

    def label(self, name: str) -> str:
        """The display label of a registered component (its ``label``, else its name); ``name`` when unregistered."""
        cls = self.classes.get(name)
        return (cls.label or cls.name) if cls is not None else name
