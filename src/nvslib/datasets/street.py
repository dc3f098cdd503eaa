"""The rendered street's traverses as datasets (nvslib's own scene, :mod:`nvslib.scenes`; not in the paper)."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..paths import cache_dir
from .dataset import Dataset
from .groundtruth import dilate_rows
from .loading import load
from .registry import DATASETS


def write_street_dataset(folder: str | os.PathLike, n: int = 200, lateral: float | None = None,
                         strength: float | None = None, held_out: int = 0) -> Dataset:
    """Render (:func:`nvslib.street.write_images`) and load a two-traverse dataset of the rendered town in ``folder``:
    ``n`` places 3 m apart, the query traverse ``lateral`` metres right of the reference one with its yaw jitter,
    in the light of condition ``strength`` (defaults: the registered dataset's), and ``held_out`` places beyond them
    (``held_out_paths``). Ground truth: ``gt_hard`` = the same place, ``gt_soft`` = within 24 m (+/-8 places)."""
    from .. import street

    paths = street.write_images(folder, n, street.QUERY_LATERAL if lateral is None else lateral,
                                street.QUERY_STRENGTH if strength is None else strength, held_out)
    hard = np.eye(n, dtype=bool)
    return Dataset("rendered", paths["reference"], paths["query"], hard, dilate_rows(hard, street.SOFT_ROWS),
                   scene=DATASETS["rendered"].scene, origin=DATASETS["rendered"].title, held_out_paths=paths["held_out"])


def street_dataset(query_lateral: float | None = None, n: int | None = None, strength: float | None = None,
                   n_jobs: int = 1) -> Dataset:
    """The rendered town with its query traverse ``query_lateral`` metres right of the centre line, in the light of
    ``strength``, rendered once into the cache (in ``n_jobs`` processes); the references and held-out places are the
    registered dataset's own files (defaults: the registered dataset's traverse)."""
    from .. import street

    registered = load("rendered")
    lateral = street.QUERY_LATERAL if query_lateral is None else query_lateral
    strength = street.QUERY_STRENGTH if strength is None else strength
    n = registered.n_reference if n is None else n
    if (lateral, strength, n) == (street.QUERY_LATERAL, street.QUERY_STRENGTH, registered.n_reference):
        return registered
    source = registered.reference_paths[0].parent.parent
    folder = cache_dir() / "datasets" / f"{source.name}-query{lateral:g}m-light{strength:g}-{n}"
    if not (folder / "query" / f"{n - 1:04d}.png").is_file():
        folder.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder.parent, prefix=".render-") as tmp:
            tree = Path(tmp) / "tree"
            for side in ("reference", "held_out"):
                shutil.copytree(source / side, tree / side)
                shutil.copytree(source / "depth" / side, tree / "depth" / side)
            street.write_images(tree, n=n, lateral=lateral, strength=strength, held_out=len(registered.held_out_paths),
                                sides=("query",), n_jobs=n_jobs)
            shutil.rmtree(folder, ignore_errors=True)
            tree.rename(folder)
    return write_street_dataset(folder, n=n, lateral=lateral, strength=strength, held_out=len(registered.held_out_paths))
