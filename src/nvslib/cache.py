"""A content-addressed on-disk cache with atomic writes.

Keys are strings (usually hex digests); values are numpy arrays, PNG images or
pickled pandas objects. Every write goes to a temporary file in the target folder
and is renamed into place, so a run killed half-way never leaves a partial entry,
and what was already written survives.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import tempfile
from collections import OrderedDict
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from .errors import CacheError
from .paths import cache_dir


def stable_hash(obj: Any, length: int = 16) -> str:
    """SHA-256 of the canonical JSON form of ``obj`` (sorted keys), truncated."""
    text = json.dumps(obj, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def file_hash(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (memoised per path, size and modification time)."""
    stat = os.stat(path)
    return _file_hash(os.fspath(path), stat.st_size, stat.st_mtime_ns)


@lru_cache(maxsize=65536)
def _file_hash(path: str, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def atomic_write(path: Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp)`` on a temporary sibling of ``path``, then rename it into place.

    A reader never sees a partial entry, a writer killed half-way leaves only a
    ``.tmp-*`` file beside the entries, and two processes writing the same entry
    at once are harmless (each rename is atomic; the entries are equal). An
    ``OSError`` (no permission, a file where a folder should be, a full disk)
    becomes one :class:`~nvslib.errors.CacheError` naming the entry; the
    temporary file is removed and nothing already written is touched.
    """
    tmp_path = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
        os.close(fd)
        tmp_path = Path(tmp)
        write(tmp_path)
        os.replace(tmp_path, path)
    except OSError as exc:
        reason = "the disk is full" if exc.errno == errno.ENOSPC else (exc.strerror or str(exc))
        raise CacheError(f"cannot write cache entry {path}: {reason}; free some space or set NVSLIB_CACHE to a "
                         "writable folder (the cache can be deleted at any time)") from None
    finally:
        if tmp_path is not None and tmp_path.exists():
            tmp_path.unlink()
    return path


class ArrayCache:
    """Numpy arrays stored one file per key under ``<cache>/<namespace>/``.

    Parameters
    ----------
    namespace
        Sub-folder, for example ``"descriptors/sad-3f2a..."``.
    root
        Cache root; defaults to :func:`nvslib.paths.cache_dir` at call time.
    """

    def __init__(self, namespace: str, root: Path | None = None):
        self.folder = (root or cache_dir()) / namespace

    def path(self, key: str) -> Path:
        return self.folder / key[:2] / f"{key}.npy"

    def get(self, key: str) -> np.ndarray | None:
        path = self.path(key)
        if not path.is_file():
            return None
        return np.load(path, allow_pickle=False)

    def put(self, key: str, value: np.ndarray) -> None:
        atomic_write(self.path(key), lambda tmp: np.save(tmp, np.asarray(value), allow_pickle=False))


def distinct(keys: list) -> tuple[list[int], list[int]]:
    """Where each distinct key first occurs in ``keys``, and for every key the position of its own among those:
    ``[keys[i] for i in firsts][positions[j]] == keys[j]``. What computes each distinct image or row once."""
    index: dict = {}
    firsts, positions = [], []
    for i, key in enumerate(keys):
        if key not in index:
            index[key] = len(firsts)
            firsts.append(i)
        positions.append(index[key])
    return firsts, positions


class Recent:
    """The last ``size`` values made in this process, by key, their arrays read-only: what many calls in a row
    read (a grid's cells, each needing its dataset's base), kept in memory beside the files that hold them."""

    def __init__(self, size: int):
        self.size, self.values = size, OrderedDict()

    def get(self, key, make: Callable[[], tuple]) -> tuple:
        if key not in self.values:
            value = make()
            for array in value:
                array.flags.writeable = False
            self.values[key] = value
            while len(self.values) > self.size:
                self.values.popitem(last=False)
        self.values.move_to_end(key)
        return self.values[key]

