"""Where nvslib reads datasets and weights and writes its cache.

Resolution order (first that applies wins):

* data root: the ``root=`` argument, else ``$NVSLIB_DATA``, else the ``data/``
  folder of a source checkout, else the platform's user data directory.
* cache: ``$NVSLIB_CACHE``, else ``data/cache`` of a source checkout, else the
  platform's user cache directory. The cache never lives under ``$NVSLIB_DATA``,
  which may be a read-only mirror.
* weights: ``$NVSLIB_WEIGHTS`` (an offline folder of checkpoint files), else the
  torch hub checkpoint directory.
"""

from __future__ import annotations

import os
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

import platformdirs

_APP = "nvslib"
_CACHE_OVERRIDE: ContextVar[Path | None] = ContextVar("nvslib_cache", default=None)


def _checkout_data_dir() -> Path | None:
    """Return ``<repo>/data`` when nvslib runs from a source checkout."""
    repo = Path(__file__).resolve().parents[2]
    if (repo / "pyproject.toml").is_file() and (repo / "src" / "nvslib").is_dir():
        return repo / "data"
    return None


def data_root(root: str | os.PathLike | None = None) -> Path:
    """Folder that holds one sub-folder per dataset."""
    if root is not None:
        return Path(root).expanduser()
    if os.environ.get("NVSLIB_DATA"):
        return Path(os.environ["NVSLIB_DATA"]).expanduser()
    checkout = _checkout_data_dir()
    if checkout is not None:
        return checkout
    return Path(platformdirs.user_data_dir(_APP))


def cache_dir() -> Path:
    """Folder for cached descriptors, synthesised views and grid results."""
    override = _CACHE_OVERRIDE.get()
    if override is not None:
        return override
    if os.environ.get("NVSLIB_CACHE"):
        return Path(os.environ["NVSLIB_CACHE"]).expanduser()
    checkout = _checkout_data_dir()
    if checkout is not None:
        return checkout / "cache"
    return Path(platformdirs.user_cache_dir(_APP))


def weights_dir() -> Path:
    """Folder where checkpoint files are looked for and downloaded to."""
    if os.environ.get("NVSLIB_WEIGHTS"):
        return Path(os.environ["NVSLIB_WEIGHTS"]).expanduser()
    torch_home = os.environ.get("TORCH_HOME")
    base = Path(torch_home) if torch_home else Path.home() / ".cache" / "torch"
    return base / "hub" / "checkpoints"


@contextmanager
def using_cache(folder: str | os.PathLike):
    """Use ``folder`` as the cache inside the ``with`` block, in this thread or task only.

    Grid tasks on other machines run under the cache folder of the process that
    started the grid (a shared file system), whatever their own environment says.
    """
    token = _CACHE_OVERRIDE.set(Path(folder))
    try:
        yield
    finally:
        _CACHE_OVERRIDE.reset(token)


def offline() -> bool:
    """True when ``$NVSLIB_OFFLINE`` forbids downloads (datasets, checkpoints, depth models)."""
    return os.environ.get("NVSLIB_OFFLINE", "") not in ("", "0")


def mirrored(url: str) -> str:
    """``url`` as served by ``$NVSLIB_MIRROR``, when that is set.

    ``$NVSLIB_MIRROR`` is a base URL (``http://proxy.example/nvslib``) or a folder
    (``/srv/mirror``, or ``file:///srv/mirror``) that stands in for every dataset
    and weights host: ``https://host/a/b.zip`` is read from ``$NVSLIB_MIRROR/host/a/b.zip``
    (the host as the first folder, the layout ``wget --mirror`` writes).
    """
    base = os.environ.get("NVSLIB_MIRROR", "").strip()
    if not base:
        return url
    from urllib.parse import urlsplit

    parts = urlsplit(url)
    tail = f"{parts.netloc}{parts.path}"
    if "://" not in base:
        base = Path(base).expanduser().resolve().as_uri()
    return f"{base.rstrip('/')}/{tail}"
