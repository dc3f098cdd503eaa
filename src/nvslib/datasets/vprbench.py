"""VPR-Bench's own precomputed Corridor score matrices (the benchmark's files, bundled; MIT licence)."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..paths import data_root

VPRBENCH_PRECOMPUTED = ("https://github.com/MubarizZaffar/VPR-Bench/tree/77ad30f3684476717188c67d7f3f66be19f832af/"
                        "precomputed_matches/corridor/")


def vprbench_matrix(method: str, root: str | os.PathLike | None = None) -> np.ndarray:
    """VPR-Bench's own Corridor score matrix for ``method`` (``HOG``, ``CoHOG``, ``denseVLAD``), as reference x query.

    Read from ``<data root>/vprbench_precomputed/corridor/<method>/precomputed_data_corrected.npy`` when there,
    else from the copy bundled with nvslib (the benchmark's files at the pinned commit, MIT licence; see
    ``nvslib/data/vprbench_precomputed/corridor/README.md``). Element 3 holds one score row per query
    (written by Python 2).
    """
    relative = Path("vprbench_precomputed") / "corridor" / method / "precomputed_data_corrected.npy"
    path = data_root(root) / relative
    if not path.is_file() and root is None:
        path = Path(str(resources.files("nvslib").joinpath("data"))) / relative
    if not path.is_file():
        raise DatasetError(f"VPR-Bench's precomputed {method} matrix is not at {path}; download "
                           f"{VPRBENCH_PRECOMPUTED}{method}/precomputed_data_corrected.npy into that folder")
    data = np.load(path, allow_pickle=True, encoding="latin1")
    return np.array([np.asarray(row, float).ravel() for row in data[3]]).T
