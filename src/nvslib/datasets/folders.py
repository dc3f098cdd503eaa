"""Datasets from a folder, in the layouts VPR datasets already ship in; no code needed.

* **VPR-methods-evaluation** (gmberton/VPR-methods-evaluation, ``test_dataset.py`` at 43f7450; the layout
  gmberton/VPR-datasets-downloader writes, whose test split is ``images/test/``): ``database/`` and ``queries/``;
  the images of each are read from ``database_images_paths.txt`` / ``queries_images_paths.txt`` beside the folder
  when present (paths relative to the folder, as upstream's ``read_images_paths``), else found recursively and
  sorted by path; every file is named ``@utm_east@utm_north@...@.jpg``. A reference is a true match of a query
  when it lies within ``positive_dist_threshold`` metres (default 25, upstream's; the boundary included, as
  scikit-learn's ``radius_neighbors``). The UTM fields are read from the file's path inside the dataset folder
  (upstream splits the whole path, which breaks on a parent folder with ``@`` in its name). nvslib's choice for
  the tolerated matches, which upstream does not have: ``gt_soft = gt_hard`` unless ``soft_dist_threshold`` (metres,
  larger) is given. A folder of more than :data:`~nvslib.datasets.groundtruth.LARGE_PAIRS` (reference, query) pairs
  keeps its ground truth as sparse positives (a SciPy CSR array: memory that grows with the matches).
* **nvslib.yml**: a folder holding an ``nvslib.yml`` that names the reference and query folders (or globs), the
  ground truth (one of :data:`FOLDER_RULES`: ``frame-for-frame``, ``matrix`` (a ``.npy`` boolean matrix or a
  ``.npz`` with ``GThard`` and optionally ``GTsoft``), ``vprbench`` (VPR-Bench's ``ground_truth_new.npy``, read only
  when the folder is ``trusted``: it is pickled) or ``pairs`` (a CSV of ``reference,query`` indices or file names)),
  and the scene prior of the warp synthesizer (one of its registered depth priors with its parameters)::

      name: my-campus              # optional: the folder's name
      reference: day/               # a folder, or a glob such as "day/*.png"
      query: night/
      ground_truth:
        frame-for-frame: {hard_rows: 0, soft_rows: 2}
      scene: {depth: box, depth_options: {width: 6.0, camera_height: 1.5}, frame: false}
      trusted: false               # true: allow unpickling (VPR-Bench's ground_truth_new.npy)
"""

from __future__ import annotations

import csv
import glob
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..errors import DatasetError
from ..images import IMAGE_SUFFIXES, check_headers, natural_key
from .dataset import Dataset, Scene
from .groundtruth import LARGE_PAIRS, dilate_rows, vprbench_matches

POSITIVE_DIST_THRESHOLD = 25.0  # metres: VPR-methods-evaluation's default positive_dist_threshold
SPEC_FILE = "nvslib.yml"


# ------------------------------------------------------------------ the VPR-methods-evaluation layout


def images_paths(folder: Path) -> list[Path]:
    """The images of ``folder`` as upstream's ``read_images_paths`` finds them: listed in ``<folder>_images_paths.txt``
    (relative paths) when that file exists, else every ``.jpg`` below ``folder``, sorted by path."""
    listing = folder.parent / f"{folder.name}_images_paths.txt"
    if listing.is_file():
        paths = [folder / line for line in listing.read_text().splitlines() if line.strip()]
        missing = next((p for p in paths if not p.is_file()), None)
        if missing is not None:
            raise DatasetError(f"{listing} lists {missing}, which does not exist; fix the listing or delete it "
                               "(then the images are found in the folder)")
        return paths
    paths = sorted(folder.rglob("*.jpg"), key=lambda p: str(p))
    if not paths:
        raise DatasetError(f"{folder} holds no .jpg image (searched recursively, as VPR-methods-evaluation does)")
    return paths


def utm_of(path: Path, root: Path) -> tuple[float, float]:
    """The UTM easting and northing in a file name ``@utm_east@utm_north@...@.jpg``, or one error naming the file."""
    fields = str(path.relative_to(root)).split("@")
    try:
        return float(fields[1]), float(fields[2])
    except (IndexError, ValueError):
        raise DatasetError(f"{path}: the file name holds no UTM coordinates; VPR-methods-evaluation's layout names "
                           "every image @utm_east@utm_north@...@.jpg (rename the files, or describe the folder with an "
                           f"{SPEC_FILE})") from None


def within(references: np.ndarray, queries: np.ndarray, radius: float, sparse: bool = False):
    """``(n_reference, n_query)``: is the reference within ``radius`` metres of the query (boundary included); a SciPy
    sparse CSR array of the positives with ``sparse``, else a dense boolean matrix.

    The candidates come from a k-d tree over the references (radius neighbours, as VPR-methods-evaluation finds its
    positives), so memory grows with the matches, not with references x queries; each candidate is then kept by the
    distance ``sqrt(sum((r - q) ** 2)) <= radius``, the same arithmetic as the dense comparison, so the boundary is
    decided exactly as before."""
    from scipy import sparse as scipy_sparse
    from scipy.spatial import cKDTree

    references, queries = np.asarray(references, dtype=float), np.asarray(queries, dtype=float)
    shape = (len(references), len(queries))
    rows, cols = [], []
    if len(references) and len(queries):
        candidates = cKDTree(references).query_ball_point(queries, r=radius * (1 + 1e-9) + 1e-9)
        for j, found in enumerate(candidates):
            found = np.asarray(found, dtype=np.intp)
            kept = found[np.sqrt(((references[found] - queries[j]) ** 2).sum(axis=1)) <= radius] if len(found) else found
            rows.append(kept)
            cols.append(np.full(len(kept), j, dtype=np.intp))
    rows = np.concatenate(rows) if rows else np.zeros(0, np.intp)
    cols = np.concatenate(cols) if cols else np.zeros(0, np.intp)
    if sparse:
        return scipy_sparse.csr_array((np.ones(len(rows), bool), (rows, cols)), shape=shape)
    out = np.zeros(shape, dtype=bool)
    out[rows, cols] = True
    return out


def vpr_methods_root(path: Path) -> Path | None:
    """The folder holding ``database/`` and ``queries/``: ``path`` itself, or its ``images/test/`` (a dataset written
    by VPR-datasets-downloader)."""
    for candidate in (path, path / "images" / "test"):
        if (candidate / "database").is_dir() and (candidate / "queries").is_dir():
            return candidate
    return None


def load_vpr_methods(path: Path, positive_dist_threshold: float = POSITIVE_DIST_THRESHOLD,
                     soft_dist_threshold: float | None = None, name: str | None = None) -> Dataset:
    """A dataset in VPR-methods-evaluation's layout (see the module's docstring)."""
    root = vpr_methods_root(path)
    references, queries = images_paths(root / "database"), images_paths(root / "queries")
    ref_utm = np.array([utm_of(p, root) for p in references])
    query_utm = np.array([utm_of(p, root) for p in queries])
    sparse = len(references) * len(queries) > LARGE_PAIRS  # benchmark scale: the positives alone
    hard = within(ref_utm, query_utm, positive_dist_threshold, sparse)
    soft = hard if soft_dist_threshold is None else within(ref_utm, query_utm, max(soft_dist_threshold, positive_dist_threshold),
                                                          sparse)
    rule = f"references within {positive_dist_threshold:g} m of the query (UTM in the file names)"
    return Dataset(name or path.name, references, queries, hard, soft, origin=f"{path} ({rule})")


# ------------------------------------------------------------------ the nvslib.yml layout


def _side(folder: Path, pattern: str, side: str) -> list[Path]:
    target = folder / pattern
    if target.is_dir():
        paths = [p for p in target.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    else:
        paths = [Path(p) for p in glob.glob(str(target), recursive=True) if Path(p).suffix.lower() in IMAGE_SUFFIXES]
    if not paths:
        raise DatasetError(f"{folder / SPEC_FILE}: {side} {pattern!r} finds no image in {folder}; give a folder or a glob "
                           f"relative to {folder}")
    return sorted(paths, key=lambda p: (natural_key(p.relative_to(folder).parent), natural_key(p)))


def _frame_for_frame(folder, option, n_ref, n_query, spec):
    if n_ref != n_query:
        raise DatasetError(f"{folder / SPEC_FILE}: frame-for-frame needs as many references as queries, found "
                           f"{n_ref} and {n_query}")
    option = option if isinstance(option, dict) else {}
    hard = dilate_rows(np.eye(n_ref, dtype=bool), int(option.get("hard_rows", 0)))
    return hard, dilate_rows(hard, int(option.get("soft_rows", 0)))


def _matrix(folder, option, n_ref, n_query, spec):
    path = folder / str(option)
    if not path.is_file():
        raise DatasetError(f"ground-truth file missing: {path}")
    try:
        if path.suffix != ".npz":
            return np.load(path, allow_pickle=False).astype(bool), None  # a plain array only: nothing is unpickled
        with np.load(path, allow_pickle=False) as data:
            if "GThard" not in data:
                raise DatasetError(f"{path} has no array GThard; save the reference x query matrix as GThard "
                                   "(and the tolerated matches as GTsoft)")
            return data["GThard"].astype(bool), data["GTsoft"].astype(bool) if "GTsoft" in data else None
    except (OSError, ValueError) as exc:
        raise DatasetError(f"cannot read the ground-truth matrix {path}: {exc} (a .npy of a boolean reference x "
                           "query matrix, or an .npz with GThard)") from None


def _vprbench(folder, option, n_ref, n_query, spec):
    return vprbench_matches(folder / str(option), n_ref, n_query, trusted=bool(spec.get("trusted", False))), None


def _pairs(folder, option, n_ref, n_query, spec, references=(), queries=()):
    path = folder / str(option)
    if not path.is_file():
        raise DatasetError(f"ground-truth file missing: {path}")
    by_name = {"reference": {p.name: i for i, p in enumerate(references)}, "query": {p.name: i for i, p in enumerate(queries)}}
    hard = np.zeros((n_ref, n_query), bool)
    with open(path, newline="") as handle:
        for line, row in enumerate(csv.DictReader(handle), start=2):
            try:
                r, q = (int(row[s]) if row[s].strip().lstrip("-").isdigit() else by_name[s][row[s].strip()]
                        for s in ("reference", "query"))
                hard[r, q] = True
            except (KeyError, IndexError, TypeError):
                raise DatasetError(f"{path}, line {line}: {row} is not a (reference, query) pair of these folders; "
                                   "the CSV has the columns reference,query holding indices or file names") from None
    return hard, None


FOLDER_RULES: dict[str, Callable] = {"frame-for-frame": _frame_for_frame, "matrix": _matrix, "vprbench": _vprbench,
                                     "pairs": _pairs}
"""The ground-truth rules an ``nvslib.yml`` can name, each ``rule(folder, option, n_ref, n_query, spec) -> (hard, soft or None)``."""


def _scene(folder: Path, scene: dict | None) -> Scene | None:
    if scene is None:
        return None
    from ..synthesis.depth import check_source

    if not isinstance(scene, dict) or "depth" not in scene:
        raise DatasetError(f"{folder / SPEC_FILE}: scene takes {{depth: <prior>, depth_options: {{...}}, frame: false}}")
    try:
        check_source(scene["depth"])
    except Exception as exc:
        raise DatasetError(f"{folder / SPEC_FILE}: scene: {exc}") from None
    return Scene(scene["depth"], dict(scene.get("depth_options", {})), bool(scene.get("frame", False)), scene.get("note", ""))


@dataclass(frozen=True)
class FolderSpec:
    """A folder's ``nvslib.yml``, read and checked."""

    folder: Path
    spec: dict

    @classmethod
    def read(cls, folder: Path) -> FolderSpec:
        path = folder / SPEC_FILE
        try:
            spec = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise DatasetError(f"{path} is not valid YAML: {str(exc).splitlines()[0]}") from None
        allowed = {"name", "reference", "query", "ground_truth", "scene", "trusted", "note"}
        unknown = set(spec) - allowed
        if unknown or not {"reference", "query", "ground_truth"} <= set(spec):
            raise DatasetError(f"{path}: needs reference, query and ground_truth (and may give name, scene, trusted, note)"
                               + (f"; unknown keys: {', '.join(sorted(unknown))}" if unknown else ""))
        truth = spec["ground_truth"]
        rules = [k for k in (truth if isinstance(truth, dict) else {}) if k in FOLDER_RULES]
        if len(rules) != 1 or set(truth) - {rules[0], "soft_rows"}:
            raise DatasetError(f"{path}: ground_truth names one rule of {', '.join(FOLDER_RULES)} (and may give soft_rows), "
                               f"got {truth!r}")
        return cls(folder, spec)

    def load(self) -> Dataset:
        folder, spec = self.folder, self.spec
        references, queries = _side(folder, str(spec["reference"]), "reference"), _side(folder, str(spec["query"]), "query")
        truth = spec["ground_truth"]
        rule = next(k for k in truth if k in FOLDER_RULES)
        extra = {"references": references, "queries": queries} if rule == "pairs" else {}
        hard, soft = FOLDER_RULES[rule](folder, truth[rule], len(references), len(queries), spec, **extra)
        if hard.shape != (len(references), len(queries)):
            raise DatasetError(f"{folder / SPEC_FILE}: the ground truth ({rule}: {truth[rule]}) is {hard.shape[0]} x {hard.shape[1]}, the "
                               f"folders hold {len(references)} references x {len(queries)} queries; it does not belong "
                               "to these images")
        if soft is None or "soft_rows" in truth:
            soft = dilate_rows(hard, int(truth.get("soft_rows", 0)))
        return Dataset(spec.get("name") or folder.name, references, queries, hard, soft, scene=_scene(folder, spec.get("scene")),
                       origin=f"{folder} ({SPEC_FILE}: {rule})")


# ------------------------------------------------------------------ which layout


def layout_of(path: Path) -> str | None:
    """``"nvslib.yml"``, ``"vpr-methods-evaluation"`` or ``None`` (neither layout)."""
    if (path / SPEC_FILE).is_file():
        return SPEC_FILE
    return "vpr-methods-evaluation" if vpr_methods_root(path) is not None else None


def load_folder(path, positive_dist_threshold: float = POSITIVE_DIST_THRESHOLD,
                soft_dist_threshold: float | None = None) -> Dataset:
    """The dataset in folder ``path`` (an ``nvslib.yml`` folder, or VPR-methods-evaluation's layout)."""
    path = Path(path).expanduser().resolve()
    if not path.is_dir():
        raise DatasetError(f"{path} is not a folder")
    layout = layout_of(path)
    if layout is not None:
        dataset = FolderSpec.read(path).load() if layout == SPEC_FILE else load_vpr_methods(path, positive_dist_threshold,
                                                                                            soft_dist_threshold)
        check_headers([*dataset.reference_paths, *dataset.query_paths])
        return dataset
    raise DatasetError(f"{path} is in neither layout nvslib reads: an {SPEC_FILE} naming its reference and query folders "
                       "and its ground truth, or VPR-methods-evaluation's database/ and queries/ (or images/test/) with "
                       "@utm_east@utm_north@...@.jpg file names; see nvslib.datasets.folders")
