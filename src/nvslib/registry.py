"""Name -> class registries for configurable components (descriptors, synthesizers).

A component declares its options and their defaults once (``defaults``); the
registry rejects unknown names and options with one clear error, and
``config_hash`` identifies the exact configuration in caches.
"""

from __future__ import annotations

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
