"""Ground-truth rules: how each dataset format's files become ``gt_hard`` and ``gt_soft``.

Every rule is called as ``rule(folder, n_reference, n_query)`` and returns a
:class:`GroundTruth`: boolean matrices of shape ``(n_reference, n_query)`` and,
where the rule had to fall back to something that is not the dataset's own
ground truth, a one-line ``note`` saying so (it reaches each chapter's
provenance box through :attr:`nvslib.datasets.Dataset.ground_truth_note`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import convolve2d

from ..errors import DatasetError

SOFT_TOLERANCE_ROWS = 8  # gt_soft = gt_hard convolved with ones(17, 1): +/- 8 rows
LARGE_PAIRS = 4_000_000  # benchmark scale: a dataset of more (reference, query) pairs is scored in blocks
# (nvslib.blocks, which takes this value) and a folder's ground truth is kept as sparse positives (the paper's largest: 0.2 M)


@dataclass(frozen=True)
class GroundTruth:
    """What a rule read: the hard and soft matrices, and a note when they are a fallback."""

    hard: np.ndarray
    soft: np.ndarray
    note: str = ""


def dilate_rows(gt_hard: np.ndarray, rows: int = SOFT_TOLERANCE_ROWS) -> np.ndarray:
    """``gt_hard`` convolved with ``ones((2*rows+1, 1))``, as the paper's code builds GTsoft."""
    kernel = np.ones((2 * rows + 1, 1), dtype=int)
    return convolve2d(gt_hard.astype(int), kernel, mode="same").astype(bool)


def frame_for_frame(n_reference: int, n_query: int, where: str, rows: int = SOFT_TOLERANCE_ROWS) -> GroundTruth:
    """``gt_hard = eye``, ``gt_soft`` = +/- ``rows`` rows; ``where`` names the dataset in the error."""
    if n_reference != n_query:
        raise DatasetError(
            f"{where}: frame-for-frame ground truth needs as many reference as query images, "
            f"found {n_reference} reference and {n_query} query images"
        )
    hard = np.eye(n_reference, dtype=bool)
    return GroundTruth(hard, dilate_rows(hard, rows))


def gt_identity(folder: Path, n_reference: int, n_query: int) -> GroundTruth:
    """Frame-for-frame ground truth: ``gt_hard = eye``, ``gt_soft`` = +/-8 rows."""
    return frame_for_frame(n_reference, n_query, str(folder))


def rendered_truth(folder: Path, n_reference: int, n_query: int) -> GroundTruth:
    """The rendered town's: the same place is the true match, the places within 24 m (+/-8, 3 m apart) tolerated."""
    return frame_for_frame(n_reference, n_query, str(folder), rows=8)


def read_npz(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``GThard`` and ``GTsoft`` of a VPR_Tutorial ``GT.npz`` (plain arrays: never unpickled)."""
    if not path.is_file():
        raise DatasetError(f"ground-truth file missing: {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            return data["GThard"].astype(bool), data["GTsoft"].astype(bool)
    except KeyError as exc:
        raise DatasetError(f"{path} has no array {exc}; expected 'GThard' and 'GTsoft'") from None
    except (OSError, ValueError) as exc:
        raise DatasetError(f"cannot read ground truth {path}: {exc}") from None


def gt_npz(folder: Path, n_reference: int, n_query: int) -> GroundTruth:
    """VPR_Tutorial ``GT.npz`` with arrays ``GThard`` and ``GTsoft``, as stored."""
    return GroundTruth(*read_npz(folder / "GT.npz"))


def gt_npz_hard(folder: Path, n_reference: int, n_query: int) -> GroundTruth:
    """``GThard`` from ``GT.npz``; ``GTsoft`` recomputed as ``GThard`` dilated by +/-8 rows.

    The paper's own SFU loader (zawadsadat/nvs-vpr-eval ``datasets/load_dataset.py``,
    ``SFUDataset.load``) ignores the file's ``GTsoft`` and rebuilds it this way.
    """
    hard, _ = read_npz(folder / "GT.npz")
    return GroundTruth(hard, dilate_rows(hard))


def vprbench_matches(path: Path, n_reference: int, n_query: int, trusted: bool) -> np.ndarray:
    """``gt_hard`` from VPR-Bench's ``ground_truth_new.npy``: rows ``[query_index, [reference indices]]``.

    The file is a NumPy object array, which ``np.load`` reads only with ``allow_pickle=True``: that runs
    code stored in the file. It is read only when ``trusted`` (a checksummed copy such as the bundled
    Corridor, or a folder its owner declared trusted); otherwise one error says why and how to trust it.
    """
    if not path.is_file():
        raise DatasetError(f"ground-truth file missing: {path}")
    if not trusted:
        raise DatasetError(f"{path} is a pickled NumPy object array (VPR-Bench's format); reading it would run code "
                           "from the file, so nvslib does not unpickle it unless the folder is trusted: add "
                           "'trusted: true' to the folder's nvslib.yml (or pass trusted=True) if you trust its source")
    try:
        rows = np.load(path, allow_pickle=True)
    except (OSError, ValueError) as exc:
        raise DatasetError(f"cannot read ground truth {path}: {exc}") from None
    hard = np.zeros((n_reference, n_query), dtype=bool)
    for row in rows:
        query_index, matches = int(row[0]), np.atleast_1d(np.asarray(row[1], dtype=int))
        if not 0 <= query_index < n_query or np.any((matches < 0) | (matches >= n_reference)):
            raise DatasetError(
                f"{path}: entry for query {query_index} points outside the "
                f"{n_reference} reference x {n_query} query images; the ground truth does not "
                "belong to these image folders"
            )
        hard[matches, query_index] = True
    return hard


def gt_vprbench(folder: Path, n_reference: int, n_query: int) -> GroundTruth:
    """VPR-Bench ``ground_truth_new.npy`` (a registered, checksummed copy: trusted), ``gt_soft`` = +/-8 rows."""
    hard = vprbench_matches(folder / "ground_truth_new.npy", n_reference, n_query, trusted=True)
    return GroundTruth(hard, dilate_rows(hard))


_SAID: set[str] = set()
_FETCH_FAILED: dict[str, str] = {}  # file -> why its download failed (one try per process)


def say_once(message: str) -> None:
    """One warning line per message and process (a fallback is said once, not once per chapter cell)."""
    if message not in _SAID:
        _SAID.add(message)
        warnings.warn(message, UserWarning, stacklevel=3)


@dataclass(frozen=True)
class PublishedFile:
    """Ground truth from a file published beside the code that produced a paper's numbers, read as that code
    reads it: ``GThard`` and ``GTsoft`` as stored, rows equal to the references, columns cut to the queries
    (the paper's ``ESSEX3IN1Dataset.load``). :func:`nvslib.datasets.load` downloads it into the dataset's
    folder as ``filename`` on first use; where it cannot be had, or its shape does not fit the images, one
    line says so and the ``fallback`` rule is used, with a note that it is not the paper's ground truth."""

    url: str
    filename: str
    fallback: object = gt_identity
    fallback_text: str = "VPR-Bench's frame-for-frame identity with +/-8 rows"

    def fetch(self, folder: Path) -> None:
        """Download the file into ``folder`` when it is not there, once per process and folder; a failure is
        kept for :meth:`__call__`, which falls back and says why."""
        from ..download import retrieve
        from ..errors import NvslibError

        path = folder / self.filename
        if path.is_file() or str(path) in _FETCH_FAILED:
            return
        try:
            retrieve(self.url, path)
        except NvslibError as exc:
            _FETCH_FAILED[str(path)] = str(exc)

    def __call__(self, folder: Path, n_reference: int, n_query: int) -> GroundTruth:
        path = folder / self.filename
        problem = ""
        if not path.is_file():
            why = _FETCH_FAILED.get(str(path))
            problem = (f"{self.filename} could not be downloaded into {folder} ({why})" if why else
                       f"{self.filename} is not in {folder} (it downloads from {self.url} on first use with network access)")
        else:
            try:
                hard, soft = read_npz(path)
            except DatasetError as exc:
                problem = str(exc)
            else:
                if hard.shape != soft.shape or hard.shape[0] != n_reference or hard.shape[1] < n_query:
                    problem = (f"{path} holds a {hard.shape[0]} x {hard.shape[1]} ground truth, the images need "
                               f"{n_reference} references x {n_query} queries")
                else:
                    return GroundTruth(hard[:, :n_query], soft[:, :n_query])
        note = f"not the paper's ground truth: {self.fallback_text}, because {problem}"
        say_once(f"nvslib: {problem}; using {self.fallback_text} instead (not the paper's ground truth)")
        found = self.fallback(folder, n_reference, n_query)
        return GroundTruth(found.hard, found.soft, note)


# ------------------------------------------------------------------ sparse positives (benchmark-scale folders)
# A folder dataset of more than LARGE_PAIRS pairs keeps its ground truth as a SciPy sparse array (its
# positives only: memory grows with the matches, not with references x queries); every other dataset's is a dense
# boolean matrix. These are the few operations a dataset's ground truth takes, for either form.


def is_sparse(gt) -> bool:
    """True for a SciPy sparse ground truth."""
    from scipy import sparse

    return sparse.issparse(gt)


def as_ground_truth(gt):
    """``gt`` as a dense boolean matrix, or, given sparse and of more than :data:`LARGE_PAIRS` pairs, as
    a boolean CSR array (a sparse one that is small becomes dense: the dense metrics read it)."""
    from scipy import sparse

    if not is_sparse(gt):
        return np.asarray(gt).astype(bool)
    return sparse.csr_array(gt, dtype=bool) if gt.shape[0] * gt.shape[1] > LARGE_PAIRS else gt.toarray().astype(bool)


def union(hard, soft):
    """``soft`` with every hard match tolerated too (a hard match always is)."""
    if is_sparse(hard) or is_sparse(soft):
        from scipy import sparse

        return sparse.csr_array((sparse.csr_array(soft, dtype=bool) + sparse.csr_array(hard, dtype=bool)).astype(bool))
    return soft | hard if np.any(hard & ~soft) else soft


def dense_rows(gt, start: int, stop: int) -> np.ndarray:
    """Rows ``start:stop`` (references) as a dense boolean block."""
    return gt[start:stop].toarray() if is_sparse(gt) else gt[start:stop]


def select(gt, references, queries):
    """The ground truth of the given reference and query indices (a subset; dense when it is small)."""
    if is_sparse(gt):
        return as_ground_truth(gt[np.asarray(references, dtype=np.intp)][:, np.asarray(queries, dtype=np.intp)])
    return gt[np.ix_(references, queries)]


def has_positive(gt) -> bool:
    """True when any reference matches any query."""
    return bool(gt.nnz) if is_sparse(gt) else bool(np.any(gt))


def matched_queries(gt) -> np.ndarray:
    """Per query: does it have a positive?"""
    if is_sparse(gt):
        return np.bincount(positives(gt)[1], minlength=gt.shape[1]) > 0
    return gt.any(axis=0)


def hits(gt, rows: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """``gt[rows, columns[None, :]]`` for ``rows`` of shape ``(k, len(columns))``: is each ranked reference a positive
    of its query (a sparse ground truth looks its positives up by their row-major keys)."""
    if not is_sparse(gt):
        return gt[rows, columns[None, :]]
    n_query = gt.shape[1]
    pos_rows, pos_cols = positives(gt)
    keys = pos_rows.astype(np.int64) * n_query + pos_cols  # sorted: row-major
    asked = np.asarray(rows, np.int64) * n_query + np.asarray(columns, np.int64)[None, :]
    at = np.minimum(np.searchsorted(keys, asked), max(len(keys) - 1, 0))
    return (keys[at] == asked) if len(keys) else np.zeros(asked.shape, bool)


def extended(gt, sources, axis: int):
    """``gt`` with copies of its ``sources`` columns (``axis=1``: new queries) or rows (``axis=0``: new references)
    appended: injected views take their source's ground truth."""
    sources = np.asarray(sources, dtype=np.intp)
    if is_sparse(gt):
        from scipy import sparse

        new = gt[:, sources] if axis == 1 else gt[sources]
        return as_ground_truth((sparse.hstack if axis == 1 else sparse.vstack)([gt, new], format="csr"))
    return np.concatenate([gt, gt[:, sources] if axis == 1 else gt[sources, :]], axis=axis)


def positives(gt) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, columns)`` of every positive, row-major: the same for a dense and a sparse ground truth."""
    if is_sparse(gt):
        coo = gt.tocoo()
        order = np.lexsort((coo.col, coo.row))
        return coo.row[order].astype(np.intp), coo.col[order].astype(np.intp)
    return np.nonzero(gt)


def digest(gt) -> bytes:
    """Bytes that identify a ground truth's positives and shape, whichever its form (cache keys)."""
    if not is_sparse(gt):
        return np.packbits(gt).tobytes()
    rows, cols = positives(gt)
    return np.asarray(gt.shape, np.int64).tobytes() + rows.astype(np.int64).tobytes() + cols.astype(np.int64).tobytes()
