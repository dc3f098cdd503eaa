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
                         yaw_deg: float | None = None) -> Dataset:
    """Render (:func:`nvslib.scenes.write_street_images`) and load a two-traverse dataset of the rendered
    street in ``folder``: ``n`` places, the query traverse ``lateral`` metres right of the reference one and
    turned ``yaw_deg`` (default: the registered dataset's 0.25 m and 2 degrees). Ground truth: ``gt_hard``
    = same index, ``gt_soft`` = +/-8 rows (the rule used for the real datasets)."""
    from .. import scenes

    paths = scenes.write_street_images(folder, n, scenes.QUERY_LATERAL if lateral is None else lateral,
                                       scenes.QUERY_YAW if yaw_deg is None else yaw_deg)
    hard = np.eye(n, dtype=bool)
    return Dataset("rendered", paths["reference"], paths["query"], hard, dilate_rows(hard), scene=DATASETS["rendered"].scene)


def street_dataset(query_lateral: float = 0.25, n: int = 200) -> Dataset:
    """The rendered street with its query traverse ``query_lateral`` metres right of the centre line (turned
    2 degrees, as the registered dataset's), rendered once into the cache; the references are the
    registered dataset's own files."""
    from .. import scenes

    registered = load("rendered")
    if query_lateral == scenes.QUERY_LATERAL and n == registered.n_reference:
        return registered
    folder = cache_dir() / "datasets" / f"{registered.reference_paths[0].parent.parent.name}-query{query_lateral:g}m-{n}"
    if not (folder / "query" / f"{n - 1:04d}.png").is_file():
        folder.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=folder.parent, prefix=".render-") as tmp:
            tree = Path(tmp) / "tree"
            source = registered.reference_paths[0].parent.parent
            shutil.copytree(source / "reference", tree / "reference")
            shutil.copytree(source / "depth" / "reference", tree / "depth" / "reference")
            scenes.write_street_images(tree, n=n, lateral=query_lateral)
            shutil.rmtree(folder, ignore_errors=True)
            tree.rename(folder)
    return write_street_dataset(folder, n=n, lateral=query_lateral)
