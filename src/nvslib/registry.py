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
    plugin: ClassVar[str] = ""  # "<distribution> <version>" of the plugin that registered it (nvslib.plugins)
    tags: ClassVar[tuple[str, ...]] = ()  # groups the book and the profiles select by (e.g. "paper", "quick")
    cache_irrelevant: ClassVar[tuple[str, ...]] = ()  # options that change speed or memory only

    @classmethod
    def all_tags(cls) -> tuple[str, ...]:
        """The tags this component is selected by: its declared ``tags`` (subclasses add derived ones)."""
        return tuple(cls.tags)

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
        fields = {"name": self.name, "version": self.version, "config": cfg}
        bound = self.bound_state()
        if bound:  # what binding set beyond the configuration (a frame mask, a held-out pool)
            fields["bound"] = bound
        if self.plugin:  # a plugin's results depend on its distribution's version
            fields["plugin"] = self.plugin
        return stable_hash(fields)

    def bound_state(self) -> dict[str, str]:
        """What binding (:meth:`for_dataset`) set in this component that shapes its results and that its ``config``
        does not already say: a name -> a hash of the content (a frame mask, a pool of held-out images). It is part
        of :attr:`config_hash`, so a view, feature or row cached for one binding is never read for another (what
        binding writes into ``config``, the warp's depth prior, is in the key already). The dataset a component is bound to (``_bound_to``) is a mark, not state: it
        shapes no result by itself."""
        return {}

    def for_dataset(self, dataset) -> Configurable:
        """This component configured for ``dataset`` (default: unchanged): a descriptor that learns from the data
        (DenseVLAD's vocabulary) learns here, from the reference images only; a synthesizer takes the dataset's
        scene prior and camera frame. Runners call :meth:`bind`, which calls this once per dataset."""
        return self

    @property
    def learns_from_data(self) -> bool:
        """True when :meth:`for_dataset` is this component's own: it configures itself from a dataset (a
        vocabulary learned from the references, a depth prior and camera frame), so it must be bound first."""
        return type(self).for_dataset is not Configurable.for_dataset

    def bind(self, dataset) -> Configurable:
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
    """A dict of component classes keyed by their (lower-case) ``name``; the plugins of the entry-point
    ``group`` (:mod:`nvslib.plugins`) join it on first use."""

    def __init__(self, kind: str, base: type | None = None, group: str | None = None):
        self.kind = kind
        self.base = base
        self.group = group
        self._classes: dict[str, type[T]] = {}
        self._plugins_loaded = group is None

    @property
    def classes(self) -> dict[str, type[T]]:
        """Name -> class, the installed plugins included."""
        if not self._plugins_loaded:
            self._plugins_loaded = True
            from .plugins import discover

            discover(self.group, self._register_plugin)
        return self._classes

    def register(self, cls: type[T]) -> type[T]:
        """Add ``cls`` under its ``name`` (a class decorator: ``@descriptors.register``); a name registered twice is
        an error."""
        if cls.name in self._classes:
            raise ConfigError(f"{self.kind} {cls.name!r} registered twice; give the second one another name")
        cls.kind = self.kind
        self._classes[cls.name] = cls
        return cls

    def _register_plugin(self, name: str, cls, origin: str) -> None:
        if not (isinstance(cls, type) and self.base is not None and issubclass(cls, self.base)):
            raise ConfigError(f"it is not a {self.base.__name__ if self.base else self.kind} subclass ({cls!r})")
        if self._classes.get(cls.name) is cls:  # the plugin's module registered it on import
            self._classes.pop(cls.name)
        if cls.name in self._classes:
            raise ConfigError(f"its name {cls.name!r} is already a registered {self.kind}")
        cls.plugin = origin
        self.register(cls)

    def get(self, name: str, **options: Any) -> T:
        """A new component ``name`` (case and ``_``/``-`` folded) with ``options`` over its defaults, e.g.
        ``descriptors.get("hog")`` or ``synthesis.get("warp", depth="zoedepth")``; an unknown name or option is one
        :class:`~nvslib.errors.ConfigError` naming the allowed ones."""
        return self.classes[self.key(name)](**options)

    def available(self) -> list[str]:
        """The registered names, installed plugins included, in registration order."""
        return list(self.classes)

    def with_tags(self, tags) -> list[str]:
        """The registered names carrying any of ``tags``, in registry order."""
        wanted = {tags} if isinstance(tags, str) else set(tags)
        unknown = wanted - self.known_tags()
        if unknown:
            raise ConfigError(f"unknown {self.kind} tag {', '.join(sorted(unknown))}; tags: {', '.join(sorted(self.known_tags()))}")
        return [name for name, cls in self.classes.items() if wanted & set(cls.all_tags())]

    def known_tags(self) -> set[str]:
        """Every tag a registered component carries."""
        return {t for cls in self.classes.values() for t in cls.all_tags()}

    def select(self, selection) -> list[str]:
        """Names from a selection as the book's chapter list writes it: a list of names (checked), ``{"tags": [...]}``
        (every registered name with one of the tags), ``{"tags": [...], "names": [...]}`` (both, tags first), or
        ``"all"``. Duplicates are dropped, order kept."""
        if selection == "all":
            return self.available()
        if isinstance(selection, dict):
            unknown = set(selection) - {"tags", "names"}
            if unknown:
                raise ConfigError(f"a {self.kind} selection takes 'tags' and 'names', got {', '.join(sorted(unknown))}")
            names = self.with_tags(selection.get("tags", [])) + list(selection.get("names", []))
        elif isinstance(selection, (list, tuple)):
            names = list(selection)
        else:
            raise ConfigError(f"a {self.kind} selection is a list of names or {{'tags': [...]}}, got {selection!r}")
        for name in names:
            self.key(name)
        return list(dict.fromkeys(self.key(n) for n in names))

    def key(self, name: str) -> str:
        """The registered name for ``name`` (case and ``_``/``-`` folded), or one clear error."""
        key = str(name).strip().lower().replace("_", "-")
        if key not in self.classes:
            raise ConfigError(f"unknown {self.kind} {name!r}; choose one of {', '.join(self.classes)}")
        return key

    def label(self, name: str) -> str:
        """The display label of a registered component (its ``label``, else its name); ``name`` when unregistered."""
        cls = self.classes.get(name)
        return (cls.label or cls.name) if cls is not None else name
