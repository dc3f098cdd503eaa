"""Plugins: components other packages register by entry point, found on first use of a registry.

A distribution declares, in its ``pyproject.toml``::

    [project.entry-points."nvslib.descriptors"]
    my-descriptor = "my_package.module:MyDescriptor"      # a Descriptor subclass
    [project.entry-points."nvslib.synthesizers"]
    my-synthesizer = "my_package.module:MySynthesizer"    # a Synthesizer subclass
    [project.entry-points."nvslib.datasets"]
    my-dataset = "my_package.module:MY_DATASET"           # a DatasetSpec, or a function returning a Dataset

Installed, its components are listed (``nvslib descriptors`` marks them with the distribution's name and
version), run in ``nvslib evaluate``, the grid and the book, and their cache keys include the distribution's
version. A plugin that fails to import, is not what its group takes, or collides with a name already
registered gives one warning line naming it and is skipped; nothing else breaks.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from importlib.metadata import entry_points

GROUPS = ("nvslib.descriptors", "nvslib.synthesizers", "nvslib.datasets")


class PluginWarning(UserWarning):
    """A plugin was skipped (it failed to import, is the wrong kind, or its name is taken)."""


def _origin(entry) -> str:
    dist = getattr(entry, "dist", None)
    return f"{dist.name} {dist.version}" if dist is not None else entry.value


def discover(group: str, register: Callable[[str, object, str], None]) -> None:
    """Load every entry point of ``group`` and hand it to ``register(name, loaded, origin)``; any failure is one
    warning line naming the plugin and its distribution, and the plugin is skipped."""
    for entry in sorted(entry_points(group=group), key=lambda e: e.name):
        origin = _origin(entry)
        try:
            register(entry.name, entry.load(), origin)
        except Exception as exc:  # a plugin's own code: whatever it raises, it is skipped with one line
            reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            warnings.warn(f"nvslib: plugin {entry.name!r} ({origin}, entry point {group}) skipped: "
                          f"{type(exc).__name__}: {reason}", PluginWarning, stacklevel=2)
