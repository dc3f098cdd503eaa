"""The five VPR datasets of the paper: registry, download, ground truth, lazy images.

Conventions (the VPR_Tutorial ones): ground-truth matrices are boolean and shaped
``(n_reference, n_query)``; ``gt_hard`` marks the true matches, ``gt_soft`` the
matches that are tolerated (never counted as false positives).

Examples
--------
>>> import nvslib.datasets as ds
>>> corridor = ds.load("corridor")            # doctest: +SKIP
>>> corridor.gt_hard.shape                    # doctest: +SKIP
(111, 111)
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass, field, replace
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
from PIL import Image, UnidentifiedImageError
from scipy.signal import convolve2d

from .errors import ConfigError, DatasetError
from .images import IMAGE_SUFFIXES, list_images, load_image, natural_key  # noqa: F401  (re-exported)
from .paths import cache_dir, data_root, mirrored, offline

SOFT_TOLERANCE_ROWS = 8  # gt_soft = gt_hard convolved with ones(17, 1): +/- 8 rows


# --------------------------------------------------------------------- ground truth


def dilate_rows(gt_hard: np.ndarray, rows: int = SOFT_TOLERANCE_ROWS) -> np.ndarray:
    """``gt_hard`` convolved with ``ones((2*rows+1, 1))``, as the paper's code builds GTsoft."""
    kernel = np.ones((2 * rows + 1, 1), dtype=int)
    return convolve2d(gt_hard.astype(int), kernel, mode="same").astype(bool)


def gt_identity(folder: Path, n_reference: int, n_query: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame-for-frame ground truth: ``gt_hard = eye``, ``gt_soft`` = +/-8 rows."""
    if n_reference != n_query:
        raise DatasetError(
            f"{folder}: frame-for-frame ground truth needs as many reference as query images, "
            f"found {n_reference} reference and {n_query} query images"
        )
    hard = np.eye(n_reference, dtype=bool)
    return hard, dilate_rows(hard)


def gt_npz(folder: Path, n_reference: int, n_query: int) -> tuple[np.ndarray, np.ndarray]:
    """VPR_Tutorial ``GT.npz`` with arrays ``GThard`` and ``GTsoft``."""
    path = folder / "GT.npz"
    if not path.is_file():
        raise DatasetError(f"ground-truth file missing: {path}")
    try:
        with np.load(path) as data:
            hard, soft = data["GThard"].astype(bool), data["GTsoft"].astype(bool)
    except KeyError as exc:
        raise DatasetError(f"{path} has no array {exc}; expected 'GThard' and 'GTsoft'") from None
    except (OSError, ValueError) as exc:
        raise DatasetError(f"cannot read ground truth {path}: {exc}") from None
    return hard, soft


def gt_npz_hard(folder: Path, n_reference: int, n_query: int) -> tuple[np.ndarray, np.ndarray]:
    """``GThard`` from ``GT.npz``; ``GTsoft`` recomputed as ``GThard`` dilated by +/-8 rows.

    The paper's own SFU loader (zawadsadat/nvs-vpr-eval ``datasets/load_dataset.py``,
    ``SFUDataset.load``) ignores the file's ``GTsoft`` and rebuilds it this way.
    """
    hard, _ = gt_npz(folder, n_reference, n_query)
    return hard, dilate_rows(hard)


def gt_vprbench(folder: Path, n_reference: int, n_query: int) -> tuple[np.ndarray, np.ndarray]:
    """VPR-Bench ``ground_truth_new.npy``: rows ``[query_index, [reference indices]]``."""
    path = folder / "ground_truth_new.npy"
    if not path.is_file():
        raise DatasetError(f"ground-truth file missing: {path}")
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
    return hard, dilate_rows(hard)


# ------------------------------------------------------------------------ downloads


def _move_into_place(folder: Path, target: Path, spec: "DatasetSpec") -> None:
    """Rename a finished dataset folder to ``target``; if another process got there first with a
    complete copy (parallel chapters fetching the same dataset), keep that one."""
    try:
        os.replace(folder, target)
    except OSError:
        if not ((target / spec.reference_dir).is_dir() and (target / spec.query_dir).is_dir()):
            raise


@dataclass(frozen=True)
class ArchiveSource:
    """One zip archive that unpacks to (a folder holding) the dataset's folders."""

    url: str
    sha256: str | None = None

    @property
    def checks(self) -> str:
        """What a download of this source verifies, in words."""
        digest = "the archive's SHA-256" if self.sha256 else "no checksum is published; the archive unpacked"
        return f"{digest}, the reference and query folders found"

    def fetch(self, target: Path, spec: "DatasetSpec") -> None:
        from .download import retrieve

        with tempfile.TemporaryDirectory(dir=target.parent, prefix=".download-") as tmp:
            archive = retrieve(self.url, Path(tmp) / Path(self.url).name, self.sha256, progress=True)
            unpacked = Path(tmp) / "unpacked"
            try:
                shutil.unpack_archive(archive, unpacked, format="zip")
            except Exception as exc:  # truncated or not a zip archive
                raise DatasetError(f"{self.url}: the downloaded archive cannot be unpacked ({type(exc).__name__}: {exc}); "
                                   f"nothing was kept; try again, or {spec.manual_instructions()}") from None
            found = spec.locate(unpacked)
            if found is None:
                raise DatasetError(
                    f"{self.url} unpacked without the folders {spec.reference_dir}/ and "
                    f"{spec.query_dir}/; place the dataset by hand in {target}"
                )
            _move_into_place(found, target, spec)


@dataclass(frozen=True)
class FileListSource:
    """Individual files under one base URL, each with a known SHA-256."""

    base_url: str
    registry_file: str  # "<relative path> <sha256>" per line; package data unless absolute

    def registry(self) -> dict[str, str]:
        path = Path(self.registry_file)
        source = path if path.is_absolute() else resources.files("nvslib").joinpath("data", self.registry_file)
        text = source.read_text()
        pairs = (line.split() for line in text.splitlines() if line and not line.startswith("#"))
        return {name: digest for name, digest in pairs}

    @property
    def checks(self) -> str:
        return f"the SHA-256 of each of its {len(self.registry())} files"

    def fetch(self, target: Path, spec: "DatasetSpec") -> None:
        from .download import retrieve
        from .progress import tqdm

        tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=".download-"))
        try:
            for name, digest in tqdm(sorted(self.registry().items()), desc=f"download {spec.name}", unit="file"):
                retrieve(self.base_url + name, tmp / name, digest)
            _move_into_place(tmp, target, spec)  # all files verified: move the folder into place at once
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@dataclass(frozen=True)
class RenderedSource:
    """No download: the dataset is rendered by :mod:`nvslib.scenes` (deterministic), once, into the cache.

    ``n = 200`` places, as GardensPoint and StLucia have, so that k = 10/50/100
    injected views are 5/25/50% of a set, as on the paper's datasets (Corridor's
    111 would make k = 100 nearly the whole set).
    """

    n: int = 200
    version: int = 3  # bump when the rendered images change: a new cache folder is rendered
    url: str = "rendered locally by nvslib.scenes (no download)"
    checks: str = "rendered here, nothing downloaded"

    def fetch(self, target: Path, spec: "DatasetSpec") -> None:
        from .scenes import write_street_images

        with tempfile.TemporaryDirectory(dir=target.parent, prefix=".render-") as tmp:
            write_street_images(Path(tmp) / "tree", n=self.n)
            _move_into_place(Path(tmp) / "tree", target, spec)


# ------------------------------------------------------------------------- registry


@dataclass(frozen=True)
class Scene:
    """What a geometric synthesizer may assume about a dataset's images.

    Attributes
    ----------
    depth
        A depth source of :mod:`nvslib.synthesis.depth` (``box`` or ``ground``).
    depth_options
        Its parameters, in metres.
    frame
        True when the camera has a fixed frame (vignette, fisheye circle) to
        detect once over the dataset's images (:mod:`nvslib.synthesis.frame`).
    note
        Why these values: what the images show.
    """

    depth: str = "ground"
    depth_options: dict = field(default_factory=dict)
    frame: bool = False
    note: str = ""

    def describe(self) -> str:
        options = ", ".join(f"{k.replace('_', ' ')} {v:g} m" if isinstance(v, (int, float)) else f"{k.replace('_', ' ')}: open"
                            for k, v in self.depth_options.items())
        return f"{self.depth} ({options})" + ("; framed camera" if self.frame else "")


@dataclass(frozen=True)
class DatasetSpec:
    """Everything needed to find, fetch and parse one dataset."""

    name: str
    title: str
    folder: str
    reference_dir: str
    query_dir: str
    ground_truth: Callable[[Path, int, int], tuple[np.ndarray, np.ndarray]]
    source: ArchiveSource | FileListSource | RenderedSource
    layout: str
    ground_truth_rule: str
    label: str
    citation: str = ""
    scene: Scene = Scene()
    in_paper: bool = True
    bundled: str | None = None  # folder under the package's data/ that ships a copy
    second_traverse: str | None = None  # a folder beside the reference: the same places from a lateral offset

    def _holds(self, folder: Path) -> bool:
        return (folder / self.reference_dir).is_dir() and (folder / self.query_dir).is_dir()

    def bundled_path(self) -> Path | None:
        """The copy shipped inside the package, when this dataset has one and it is installed."""
        if self.bundled is None:
            return None
        folder = Path(str(resources.files("nvslib").joinpath("data", self.bundled)))
        return folder if self._holds(folder) else None

    def path(self, root: str | os.PathLike | None = None) -> Path:
        """Where the dataset is read from: the data root's copy, else the bundled one, else where it will be fetched."""
        if isinstance(self.source, RenderedSource) and root is None:  # generated data: with the cache, not in a (read-only) mirror
            return cache_dir() / "datasets" / f"{self.folder}-v{self.source.version}-{self.source.n}"
        folder = data_root(root) / self.folder
        if not self._holds(folder) and self.bundled_path() is not None:
            return self.bundled_path()
        return folder

    def is_present(self, root: str | os.PathLike | None = None) -> bool:
        return self._holds(self.path(root))

    def is_bundled_copy(self, root: str | os.PathLike | None = None) -> bool:
        return self.bundled_path() is not None and self.path(root) == self.bundled_path()

    def locate(self, tree: Path) -> Path | None:
        """Folder at or up to three levels below ``tree`` that holds both image folders."""
        for depth in range(4):
            for candidate in sorted(tree.glob("/".join(["*"] * depth)) if depth else [tree]):
                if (candidate / self.reference_dir).is_dir() and (candidate / self.query_dir).is_dir():
                    return candidate
        return None

    @property
    def url(self) -> str:
        return getattr(self.source, "url", None) or self.source.base_url

    def manual_instructions(self, root: str | os.PathLike | None = None) -> str:
        url = self.url
        return (
            f"put the {self.title} dataset in {self.path(root)} with the layout {self.layout} "
            f"(official source: {url}), or set NVSLIB_DATA to the folder that holds "
            f"'{self.folder}/'"
        )


DATASETS: dict[str, DatasetSpec] = {
    spec.name: spec
    for spec in [
        DatasetSpec(
            name="gardenspoint",
            title="GardensPoint Walking",
            folder="GardensPoint",
            reference_dir="day_right",
            query_dir="night_right",
            second_traverse="day_left",
            ground_truth=gt_identity,
            source=ArchiveSource("https://www.tu-chemnitz.de/etit/proaut/datasets/GardensPoint_Walking.zip"),
            layout="day_left/, day_right/ (reference), night_right/ (query), Image000.jpg ...",
            ground_truth_rule="frame-for-frame: gt_hard = eye(200), gt_soft = gt_hard dilated by +/-8 rows "
                              "(the paper's code and VPR_Tutorial's demo.py)",
            label="GardensPoint",
            citation="Glover, Gardens Point Walking dataset (QUT), via VPR_Tutorial",
            scene=Scene("ground", {"camera_height": 1.6, "far": 30.0},
                        note="hand-held walk on campus paths: open ground, buildings and trees some 10-40 m away"),
        ),
        DatasetSpec(
            name="sfu",
            title="SFU Mountain",
            folder="SFU",
            reference_dir="dry",
            query_dir="jan",
            ground_truth=gt_npz_hard,
            source=ArchiveSource("https://www.tu-chemnitz.de/etit/proaut/datasets/SFU.zip"),
            layout="dry/ (reference), jan/ (query), GT.npz",
            ground_truth_rule="gt_hard = GT.npz's GThard; gt_soft = gt_hard dilated by +/-8 rows, not the file's GTsoft "
                              "(the paper's SFUDataset.load, zawadsadat/nvs-vpr-eval datasets/load_dataset.py)",
            label="SFU",
            citation="Bruce et al., SFU Mountain dataset, via VPR_Tutorial",
            scene=Scene("box", {"width": 8.0, "height": None, "camera_height": 1.0, "far": 40.0, "wall_height": 15.0},
                        note="a robot on forest trails: a path some 8 m wide between trees, open sky, camera about 1 m high"),
        ),
        DatasetSpec(
            name="stlucia",
            title="StLucia (small)",
            folder="StLucia_small",
            reference_dir="100909_0845",
            query_dir="180809_1545",
            ground_truth=gt_npz,
            source=ArchiveSource("https://www.tu-chemnitz.de/etit/proaut/datasets/StLucia_small.zip"),
            layout="100909_0845/ (reference), 180809_1545/ (query), GT.npz",
            ground_truth_rule="GT.npz as published: GThard and GTsoft (the paper's StLuciaDataset.load and VPR_Tutorial)",
            label="StLucia",
            citation="Glover et al., St Lucia multiple times of day, via VPR_Tutorial",
            scene=Scene("box", {"width": 20.0, "height": None, "camera_height": 1.5, "far": 50.0, "lateral": -2.0,
                                "wall_height": 8.0},
                        note="a car on suburban streets: a 20 m street between houses and trees, driving on the left (2 m left of centre), open sky"),
        ),
        DatasetSpec(
            name="corridor",
            title="Corridor",
            folder="Corridor",
            reference_dir="ref",
            query_dir="query",
            ground_truth=gt_vprbench,
            source=FileListSource(
                "https://raw.githubusercontent.com/MubarizZaffar/VPR-Bench/"
                "77ad30f3684476717188c67d7f3f66be19f832af/datasets/corridor/",
                "corridor_sha256.txt",
            ),
            layout="ref/, query/, ground_truth_new.npy (VPR-Bench)",
            ground_truth_rule="gt_hard = the matches listed in VPR-Bench's ground_truth_new.npy (+/-2 frames); "
                              "gt_soft = gt_hard dilated by +/-8 rows (the paper's evaluation code)",
            label="Corridor",
            bundled="corridor",
            citation="Milford, Vision-based place recognition: how low can you go?, IJRR 2013",
            scene=Scene("box", {"width": 2.0, "height": 2.6, "camera_height": 1.2, "far": 25.0}, frame=True,
                        note="an office corridor about 2 m wide and 2.6 m high, seen through a fisheye lens (dark circular frame)"),
        ),
        DatasetSpec(
            name="essex3in1",
            title="ESSEX3IN1",
            folder="ESSEX3IN1",
            reference_dir="reference_combined",
            query_dir="query_combined",
            ground_truth=gt_identity,
            source=ArchiveSource(
                "https://github.com/MubarizZaffar/ESSEX3IN1-Dataset/archive/HEAD.zip"
            ),
            layout="reference_combined/0..209.jpg, query_combined/0..209.jpg (frame-for-frame)",
            ground_truth_rule="frame-for-frame: gt_hard = eye(210) (VPR-Bench's ground truth), gt_soft = gt_hard dilated "
                              "by +/-8 rows (the rule the paper's code applies; its own GT.npz is not published)",
            label="ESSEX3IN1",
            citation="Zaffar et al., ESSEX3IN1, 2020",
            scene=Scene("box", {"width": 4.0, "height": 3.0, "camera_height": 1.5, "far": 15.0},
                        note="indoor and campus scenes at close range (treated as indoor): a 4 m wide, 3 m high room or passage"),
        ),
        DatasetSpec(
            name="rendered",
            title="Rendered street (nvslib)",
            folder="RenderedStreet",
            reference_dir="reference",
            query_dir="query",
            ground_truth=gt_identity,
            source=RenderedSource(),
            layout="reference/0000.png.., query/0000.png.. (frame-for-frame, rendered by nvslib.scenes)",
            ground_truth_rule="frame-for-frame by construction (query i is taken at reference i's position along the "
                              "street): gt_hard = eye, gt_soft = gt_hard dilated by +/-8 rows",
            label="Rendered street (not in the paper)",
            in_paper=False,
            citation="rendered by nvslib.scenes: a curved street with exact geometry, façades textured with "
                     "scikit-image's brick and gravel photographs; reference on the centre line, query 0.25 m right, "
                     "turned 2 deg",
            scene=Scene("box", {"width": 12.0, "height": None, "camera_height": 1.6, "far": 22.7, "wall_height": 13.6},
                        note="the rendered street's own geometry, straightened: façades 12 m apart and 13.6 m high, "
                             "the bend closing the view about 23 m ahead"),
        ),
    ]
}


def spec(name: str) -> DatasetSpec:
    """The registered :class:`DatasetSpec` for ``name`` (case-insensitive)."""
    key = name.strip().lower().replace("_", "").replace("-", "")
    aliases = {"gardenspointwalking": "gardenspoint", "stluciasmall": "stlucia", "essex": "essex3in1",
               "renderedstreet": "rendered", "renderedcanyon": "rendered", "renderedcorridor": "rendered"}
    key = aliases.get(key, key)
    if key not in DATASETS:
        raise ConfigError(f"unknown dataset {name!r}; choose one of {', '.join(DATASETS)}")
    return DATASETS[key]


def available(root: str | os.PathLike | None = None) -> dict[str, bool]:
    """Map each registered dataset name to whether it is present under the data root."""
    return {name: s.is_present(root) for name, s in DATASETS.items()}


# -------------------------------------------------------------------------- dataset


@dataclass
class Dataset:
    """Reference and query image paths with their ground truth.

    Images are decoded on access (:meth:`reference_image`, :meth:`query_image`),
    never all at once. An injected dataset (see :func:`nvslib.experiment.inject`)
    also records which original images its new images were made from.

    Attributes
    ----------
    name
        Dataset name, for example ``"corridor"``.
    reference_paths, query_paths
        Image files, in dataset order.
    gt_hard, gt_soft
        Boolean arrays of shape ``(len(reference_paths), len(query_paths))``.
    injected_target
        ``"query"`` or ``"reference"`` for an injected dataset, else ``None``.
    injected_sources
        For each appended image, the index of its source image in the target set.
    injected_viewpoints
        For each appended image, the :class:`~nvslib.synthesis.Viewpoint` used.
    scene
        The :class:`Scene` a geometric synthesizer assumes (registry datasets
        carry their own; ``None``: a generic ground plane, no frame).
    """

    name: str
    reference_paths: list[Path]
    query_paths: list[Path]
    gt_hard: np.ndarray
    gt_soft: np.ndarray
    injected_target: str | None = None
    injected_sources: tuple[int, ...] = ()
    injected_viewpoints: tuple = field(default=())
    scene: Scene | None = None

    def __post_init__(self) -> None:
        self.reference_paths = [Path(p) for p in self.reference_paths]
        self.query_paths = [Path(p) for p in self.query_paths]
        self.gt_hard = np.asarray(self.gt_hard).astype(bool)
        self.gt_soft = np.asarray(self.gt_soft).astype(bool)
        expected = (len(self.reference_paths), len(self.query_paths))
        for label, gt in (("gt_hard", self.gt_hard), ("gt_soft", self.gt_soft)):
            if gt.shape != expected:
                raise DatasetError(
                    f"{self.name}: {label} has shape {gt.shape} but there are {expected[0]} "
                    f"reference and {expected[1]} query images (expected {expected}); "
                    "the ground-truth file does not match the image folders"
                )
        if np.any(self.gt_hard & ~self.gt_soft):
            self.gt_soft = self.gt_soft | self.gt_hard  # a hard match is always tolerated

    @property
    def n_reference(self) -> int:
        return len(self.reference_paths)

    @property
    def n_query(self) -> int:
        return len(self.query_paths)

    def paths(self, side: str) -> list[Path]:
        """``reference_paths`` or ``query_paths`` by name."""
        if side not in ("reference", "query"):
            raise ConfigError(f"side must be 'reference' or 'query', got {side!r}")
        return self.reference_paths if side == "reference" else self.query_paths

    def reference_image(self, index: int) -> np.ndarray:
        return load_image(self.reference_paths[index])

    def query_image(self, index: int) -> np.ndarray:
        return load_image(self.query_paths[index])

    def images(self, side: str) -> Iterator[np.ndarray]:
        """Decode the images of one side lazily, in order."""
        return (load_image(p) for p in self.paths(side))

    def subset(self, reference: Sequence[int] | None = None, query: Sequence[int] | None = None) -> "Dataset":
        """A dataset restricted to the given reference and query indices."""
        ref = np.arange(self.n_reference) if reference is None else np.asarray(reference)
        qry = np.arange(self.n_query) if query is None else np.asarray(query)
        return replace(
            self,
            reference_paths=[self.reference_paths[i] for i in ref],
            query_paths=[self.query_paths[i] for i in qry],
            gt_hard=self.gt_hard[np.ix_(ref, qry)],
            gt_soft=self.gt_soft[np.ix_(ref, qry)],
            injected_target=None,
            injected_sources=(),
            injected_viewpoints=(),
        )

    def validate(self) -> None:
        """Decode every image once; raise :class:`DatasetError` naming the first bad file."""
        for path in [*self.reference_paths, *self.query_paths]:
            load_image(path)

    def __repr__(self) -> str:
        extra = f", injected={len(self.injected_sources)} {self.injected_target}" if self.injected_target else ""
        return f"Dataset({self.name!r}, reference={self.n_reference}, query={self.n_query}{extra})"


def _check_headers(paths: Sequence[Path]) -> None:
    """Open every image header (cheap) so a non-image file is reported at load time."""
    for path in paths:
        try:
            with Image.open(path):
                pass
        except (UnidentifiedImageError, OSError) as exc:
            raise DatasetError(f"cannot read image {path}: {exc}. Replace or remove this file.") from None


def load(name: str, root: str | os.PathLike | None = None, download: bool = True) -> Dataset:
    """Load a registered dataset, downloading it first when missing.

    Parameters
    ----------
    name
        One of :data:`DATASETS` (case-insensitive): ``gardenspoint``, ``sfu``,
        ``stlucia``, ``corridor``, ``essex3in1``.
    root
        Data root; defaults to ``$NVSLIB_DATA`` (see :mod:`nvslib.paths`).
    download
        Fetch the dataset from its official source when it is not present.
        ``$NVSLIB_OFFLINE=1`` turns downloads off globally.

    Raises
    ------
    ConfigError
        Unknown dataset name.
    DatasetError
        Missing dataset that could not be downloaded, ground truth that does not
        match the images, or an unreadable image; the message says what to do.
    """
    s = spec(name)
    folder = s.path(root)
    if not s.is_present(root):
        rendered = isinstance(s.source, RenderedSource)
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
    _check_headers(reference + query)
    gt_hard, gt_soft = s.ground_truth(folder, len(reference), len(query))
    return Dataset(s.name, reference, query, gt_hard, gt_soft, scene=s.scene)


_FAILED_DOWNLOADS: dict[tuple[str, str, str], str] = {}


def download(name: str, root: str | os.PathLike | None = None) -> Path:
    """Download a registered dataset into the data root from its official source (or ``$NVSLIB_MIRROR``),
    verified, even when a bundled copy exists; returns its folder. Nothing is done when it is already there."""
    s = spec(name)
    if isinstance(s.source, RenderedSource):
        return load(name, root).reference_paths[0].parent.parent
    folder = data_root(root) / s.folder
    if not s._holds(folder):
        if offline():
            raise DatasetError(f"cannot download {s.name!r}: NVSLIB_OFFLINE is set; {s.manual_instructions(root)}")
        _download(s, folder, root)
    return folder


@lru_cache(maxsize=None)
def _verified_bundle(name: str, folder: str) -> None:
    s = DATASETS[name]
    from .download import sha256_of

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


# ------------------------------------------------------------------ VPR-Bench's precomputed matches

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


# ------------------------------------------------------------------ the rendered street's traverses


def write_street_dataset(folder: str | os.PathLike, n: int = 200, lateral: float | None = None,
                         yaw_deg: float | None = None) -> Dataset:
    """Render (:func:`nvslib.scenes.write_street_images`) and load a two-traverse dataset of the rendered
    street in ``folder``: ``n`` places, the query traverse ``lateral`` metres right of the reference one and
    turned ``yaw_deg`` (default: the registered dataset's 0.25 m and 2 degrees). Ground truth: ``gt_hard``
    = same index, ``gt_soft`` = +/-8 rows (the rule used for the real datasets)."""
    from . import scenes

    paths = scenes.write_street_images(folder, n, scenes.QUERY_LATERAL if lateral is None else lateral,
                                       scenes.QUERY_YAW if yaw_deg is None else yaw_deg)
    hard = np.eye(n, dtype=bool)
    return Dataset("rendered", paths["reference"], paths["query"], hard, dilate_rows(hard), scene=DATASETS["rendered"].scene)


def street_dataset(query_lateral: float = 0.25, n: int = 200) -> Dataset:
    """The rendered street with its query traverse ``query_lateral`` metres right of the centre line (turned
    2 degrees, as the registered dataset's), rendered once into the cache; the references are the
    registered dataset's own files."""
    from . import scenes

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
