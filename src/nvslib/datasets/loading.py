"""Loading a registered dataset: find it (data root, bundled copy, cache), download it when missing, check it."""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

from ..errors import ConfigError, DatasetError
from ..images import check_headers, list_images
from ..paths import data_root, mirrored, offline
from .dataset import Dataset
from .registry import DATASETS, DatasetSpec, folder_of, is_folder, spec


def load(name: str | os.PathLike, root: str | os.PathLike | None = None, download: bool = True, **options) -> Dataset:
    """Load a registered dataset (downloading it first when missing) or a dataset folder.

    Parameters
    ----------
    name
        One of :data:`DATASETS` (case-insensitive): ``gardenspoint``, ``sfu``,
        ``stlucia``, ``corridor``, ``essex3in1``, ``rendered``, or a plugin's; or the path
        of a folder in a layout of :mod:`nvslib.datasets.folders` (an ``nvslib.yml``, or
        VPR-methods-evaluation's ``database/`` and ``queries/``).
    root
        Data root; defaults to ``$NVSLIB_DATA`` (see :mod:`nvslib.paths`).
    download
        Fetch the dataset from its official source when it is not present.
        ``$NVSLIB_OFFLINE=1`` turns downloads off globally.
    options
        For a folder: :func:`~nvslib.datasets.folders.load_folder`'s options (``positive_dist_threshold``, ...).

    Raises
    ------
    ConfigError
        Unknown dataset name.
    DatasetError
        Missing dataset that could not be downloaded, ground truth that does not
        match the images, or an unreadable image; the message says what to do.
    """
    if is_folder(name):
        from .folders import load_folder

        return load_folder(folder_of(name), **options)
    if options:
        raise ConfigError(f"options {', '.join(sorted(options))} are for dataset folders; {name!r} is a registered dataset")
    s = spec(str(name))
    if s.factory is not None:  # a plugin's dataset, made by its own code
        return s.factory()
    folder = s.path(root)
    if not s.is_present(root):
        rendered = s.generated
        if not download or (offline() and not rendered):
            raise DatasetError(f"dataset {s.name!r} is not present: {s.manual_instructions(root)}")
        attempt = (s.name, str(folder), mirrored(s.url))  # one try per process, place and source: cells do not retry
        if not rendered and attempt in _FAILED_DOWNLOADS:
            raise DatasetError(_FAILED_DOWNLOADS[attempt])
        try:
            _download(s, folder, root)
        except DatasetError as exc:
            _FAILED_DOWNLOADS[attempt] = str(exc)
            raise
    if s.is_bundled_copy(root):
        verify_bundled(s)
    reference = list_images(folder / s.reference_dir)
    query = list_images(folder / s.query_dir)
    for side, files in (("reference", reference), ("query", query)):
        if not files:
            raise DatasetError(f"no images in {folder / (s.reference_dir if side == 'reference' else s.query_dir)}")
    check_headers(reference + query)
    fetch = getattr(s.ground_truth, "fetch", None)  # a ground-truth file published apart from the images
    if fetch is not None and download and not offline():
        fetch(folder)
    truth = s.ground_truth(folder, len(reference), len(query))
    held_out = list_images(folder / s.held_out_dir) if s.held_out_dir and (folder / s.held_out_dir).is_dir() else []
    return Dataset(s.name, reference, query, truth.hard, truth.soft, scene=s.scene, ground_truth_note=truth.note,
                   origin=s.title, held_out_paths=held_out)


_FAILED_DOWNLOADS: dict[tuple[str, str, str], str] = {}


def download(name: str, root: str | os.PathLike | None = None) -> Path:
    """Download a registered dataset into the data root from its official source (or ``$NVSLIB_MIRROR``),
    verified, even when a bundled copy exists; returns its folder. Nothing is done when it is already there."""
    s = spec(name)
    if s.generated:
        return load(name, root).reference_paths[0].parent.parent
    folder = data_root(root) / s.folder
    if not s._holds(folder):
        if offline():
            raise DatasetError(f"cannot download {s.name!r}: NVSLIB_OFFLINE is set; {s.manual_instructions(root)}")
        _download(s, folder, root)
    return folder


@cache
def _verified_bundle(name: str, folder: str) -> None:
    s = DATASETS[name]
    from ..download import sha256_of

    for relative, digest in s.source.registry().items():
        path = Path(folder) / relative
        if not path.is_file() or sha256_of(path) != digest:
            raise DatasetError(f"the {s.title} copy bundled with nvslib is damaged ({path} is missing or differs from its "
                               f"SHA-256 in corridor_sha256.txt); reinstall nvslib, or {s.manual_instructions()}")


def verify_bundled(s: DatasetSpec) -> None:
    """Check every file of the bundled copy against the package's SHA-256 list (once per process)."""
    _verified_bundle(s.name, str(s.bundled_path()))


def _download(s: DatasetSpec, folder: Path, root: str | os.PathLike | None) -> None:
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        if folder.exists() and not any(folder.iterdir()):
            folder.rmdir()
        if folder.exists():
            raise DatasetError(
                f"{folder} exists but lacks {s.reference_dir}/ or {s.query_dir}/; "
                f"remove it to re-download, or {s.manual_instructions(root)}"
            )
        s.source.fetch(folder, s)
    except DatasetError:
        raise
    except Exception as exc:  # network, checksum, permissions, bad archive
        raise DatasetError(
            f"could not download dataset {s.name!r} ({type(exc).__name__}: {exc}); "
            f"{s.manual_instructions(root)}"
        ) from None


def inspect(dataset: Dataset) -> dict:
    """What a dataset holds, for ``nvslib datasets --check``: counts, image sizes, ground-truth density, queries
    without a hard match, and the problems found (every image is decoded; one that does not is named)."""
    from collections import Counter

    from ..images import load_image

    sizes, problems = Counter(), []
    for path in [*dataset.reference_paths, *dataset.query_paths]:
        try:
            h, w = load_image(path).shape[:2]
            sizes[f"{w}x{h}"] += 1
        except DatasetError as exc:
            problems.append(str(exc))
    per_query = dataset.gt_hard.sum(axis=0)
    unmatched = int((per_query == 0).sum())
    if unmatched:
        problems.append(f"{unmatched} of {dataset.n_query} queries have no hard match (recall@K leaves them out; "
                        "they count only as false positives in the PR curve)")
    return {"name": dataset.name, "origin": dataset.origin, "references": dataset.n_reference, "queries": dataset.n_query,
            "image sizes": dict(sizes.most_common()), "hard matches per query": float(per_query.mean()),
            "tolerated matches per query": float(dataset.gt_soft.sum(axis=0).mean()), "queries without a match": unmatched,
            "ground truth": dataset.ground_truth_note or "the dataset's own", "problems": problems}
