"""Datasets: the registry of the paper's five (and the rendered street), their ground-truth rules, sources and loading.

Conventions (the VPR_Tutorial ones): ground-truth matrices are boolean and shaped
``(n_reference, n_query)``; ``gt_hard`` marks the true matches, ``gt_soft`` the
matches that are tolerated (never counted as false positives).

One file per job: :mod:`~nvslib.datasets.groundtruth` (the rules),
:mod:`~nvslib.datasets.sources` (downloads), :mod:`~nvslib.datasets.registry`
(the table), :mod:`~nvslib.datasets.dataset` (the value), :mod:`~nvslib.datasets.loading`,
:mod:`~nvslib.datasets.vprbench` (the benchmark's matrices), :mod:`~nvslib.datasets.street`
(the rendered street's traverses).

Examples
--------
>>> import nvslib.datasets as ds
>>> corridor = ds.load("corridor")            # doctest: +SKIP
>>> corridor.gt_hard.shape                    # doctest: +SKIP
(111, 111)
"""

from ..images import IMAGE_SUFFIXES, list_images, load_image, natural_key
from ..paths import data_root
from .dataset import Dataset, Scene
from .folders import load_folder
from .groundtruth import (
                          SOFT_TOLERANCE_ROWS,
                          GroundTruth,
                          PublishedFile,
                          dilate_rows,
                          gt_identity,
                          gt_npz,
                          gt_npz_hard,
                          gt_vprbench,
)
from .loading import download, inspect, load, verify_bundled
from .registry import (
                          DATASETS,
                          ESSEX3IN1_GT_URL,
                          DatasetSpec,
                          available,
                          folder_label,
                          folder_of,
                          is_folder,
                          key_of,
                          name_folder,
                          name_of,
                          named_folders,
                          present,
                          registered,
                          spec,
)
from .sources import ArchiveSource, FileListSource, RenderedSource
from .street import street_dataset, write_street_dataset
from .vprbench import VPRBENCH_PRECOMPUTED, vprbench_matrix

__all__ = [
    "ArchiveSource", "DATASETS", "Dataset", "DatasetSpec", "ESSEX3IN1_GT_URL", "FileListSource", "GroundTruth",
    "IMAGE_SUFFIXES", "PublishedFile", "RenderedSource", "SOFT_TOLERANCE_ROWS", "Scene", "VPRBENCH_PRECOMPUTED",
    "available", "data_root", "dilate_rows", "download", "gt_identity", "gt_npz", "gt_npz_hard", "gt_vprbench",
    "inspect", "is_folder", "folder_label", "folder_of", "name_folder", "name_of", "named_folders", "key_of", "list_images", "load", "load_folder", "present", "registered", "load_image", "natural_key", "spec", "street_dataset", "verify_bundled",
    "vprbench_matrix", "write_street_dataset",
]
