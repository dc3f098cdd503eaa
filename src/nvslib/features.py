"""Describe image files with a descriptor, through the on-disk cache.

Features are cached one file per image, keyed by the descriptor's configuration
hash and the SHA-256 of the image file, so a warm rerun decodes and describes
nothing, and an image shared by two experiments is described once.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from .cache import ArrayCache, distinct, file_hash
from .descriptors.base import Descriptor
from .determinism import fixed_threads
from .errors import ConfigError
from .images import load_image
from .progress import tqdm

log = logging.getLogger(__name__)


def feature_cache(descriptor: Descriptor) -> ArrayCache:
    """The cache folder of one descriptor configuration."""
    return ArrayCache(f"descriptors/{descriptor.name}-{descriptor.config_hash}")


def describe_paths(
    descriptor: Descriptor,
    paths: Sequence[str | os.PathLike],
    batch_size: int = 16,
    use_cache: bool = True,
    progress: bool = True,
    label: str = "",
    n_jobs: int = 1,
) -> np.ndarray:
    """Features of the images at ``paths``, stacked on axis 0. Files with the same bytes (a duplicate, a
    far-place control's real image drawn twice) are decoded and described once.

    Parameters
    ----------
    descriptor
        Any registered or user :class:`~nvslib.descriptors.Descriptor`.
    paths
        Image files.
    batch_size
        Images decoded and described at once (bounds memory).
    use_cache
        Read and write the feature cache (see :mod:`nvslib.paths` for where).
    progress
        Show a tqdm bar while describing images that are not cached.
    n_jobs
        Worker processes (joblib) that describe the missing images, each a contiguous share of them; every image
        is described on its own, so the features are the same bits as with one process.
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise ConfigError("describe_paths needs at least one image path; pass a non-empty list of image files")
    store = feature_cache(descriptor) if use_cache else None
    keys = [file_hash(p) for p in paths] if use_cache else list(range(len(paths)))
    found = [store.get(k) if store else None for k in keys]
    absent = [i for i, feat in enumerate(found) if feat is None]
    firsts, positions = distinct([keys[i] for i in absent])  # files with the same bytes are described once
    missing = [absent[j] for j in firsts]
    if missing:
        _describe_missing(descriptor, paths, keys, found, missing, store, batch_size, progress, label, n_jobs)
        for i, position in zip(absent, positions):
            found[i] = found[missing[position]]
    return np.stack(found)


def _describe_missing(descriptor: Descriptor, paths: list[Path], keys: list, found: list, missing: list[int], store,
                      batch_size: int, progress: bool, label: str, n_jobs: int) -> None:
    """Describe ``paths[i]`` for every ``i`` in ``missing`` into ``found[i]``, writing each to ``store``."""
    log.info("%s: describing %d of %d images", descriptor.name, len(missing), len(paths))

    def keep(batch, feats):
        for i, feat in zip(batch, feats):
            found[i] = feat
            if store:
                store.put(keys[i], feat)

    if n_jobs > 1 and len(missing) >= 4 * n_jobs:
        keep(missing, _described_in_processes(descriptor, [paths[i] for i in missing], batch_size, n_jobs))
        return
    bar = tqdm(total=len(missing), desc=f"{descriptor.name} {label}".strip(), unit="img", disable=not progress)
    batches = [missing[start : start + batch_size] for start in range(0, len(missing), batch_size)]
    for batch, images in zip(batches, decoded_ahead([[paths[i] for i in b] for b in batches])):
        with fixed_threads():
            keep(batch, descriptor.describe(images))
        bar.update(len(batch))
    bar.close()


def _described_in_processes(descriptor: Descriptor, paths: list[Path], batch_size: int, n_jobs: int) -> np.ndarray:
    """Features of ``paths`` described in ``n_jobs`` joblib processes, a contiguous share each, in order."""
    from joblib import Parallel, delayed

    shares = [share for share in np.array_split(np.arange(len(paths)), n_jobs) if len(share)]
    parts = Parallel(n_jobs=len(shares))(delayed(describe_paths)(descriptor, [paths[i] for i in share], batch_size,
                                                                 use_cache=False, progress=False) for share in shares)
    return np.concatenate(parts)


def decoded_ahead(batches: Sequence[Sequence[Path]]) -> Iterator[list[np.ndarray]]:
    """The images of each batch of paths, in order; the next batch is decoded on a worker thread while the
    caller works on this one (JPEG and PNG decoding release the GIL). A file that cannot be read raises
    its error when its batch is reached."""
    if not batches:
        return
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="nvslib-decode") as pool:
        pending = pool.submit(_decode, batches[0])
        for k in range(len(batches)):
            images = pending.result()
            if k + 1 < len(batches):
                pending = pool.submit(_decode, batches[k + 1])
            yield images


def _decode(paths: Sequence[Path]) -> list[np.ndarray]:
    return [load_image(p) for p in paths]
