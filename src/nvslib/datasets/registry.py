"""The registry of datasets: one :class:`DatasetSpec` per name, with its source, layout, ground-truth
rule and scene prior, declared once and read by the loaders, the CLI, the tables and the book."""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from ..errors import ConfigError
from ..paths import cache_dir, data_root
from .dataset import Scene
from .groundtruth import GroundTruth, PublishedFile, gt_identity, gt_npz, gt_npz_hard, gt_vprbench, rendered_truth
from .sources import ArchiveSource, FactorySource, FileListSource, RenderedSource

PAPER_REPOSITORY = "https://raw.githubusercontent.com/zawadsadat/nvs-vpr-eval/692e87101fd6d065682bdba51743f5ef33d3a8ba/"
ESSEX3IN1_GT_URL = PAPER_REPOSITORY + "images/ESSEX3IN1/GT_original.npz"  # the paper's base-set ground truth


@dataclass(frozen=True)
class DatasetSpec:
    """Everything needed to find, fetch and parse one dataset."""

    name: str
    title: str
    folder: str
    reference_dir: str
    query_dir: str
    ground_truth: Callable[[Path, int, int], GroundTruth]
    source: ArchiveSource | FileListSource | RenderedSource | FactorySource
    layout: str
    ground_truth_rule: str
    label: str
    citation: str = ""
    scene: Scene = Scene()
    in_paper: bool = True
    bundled: str | None = None  # folder under the package's data/ that ships a copy
    second_traverse: str | None = None  # a folder beside the reference: the same places from a lateral offset
    extra_view_moves: dict = field(default_factory=dict)  # nvslib.augment.MotionSpec fields for this dataset's places
    held_out_dir: str | None = None  # a folder of images of places in neither set (distractors)
    factory: Callable[[], object] | None = None  # a plugin's function that returns the Dataset (no files to find)
    plugin: str = ""  # the distribution that registered it ("name version"), for a plugin's dataset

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
        if self.generated and root is None:  # generated data: with the cache, not in a (read-only) mirror
            return cache_dir() / "datasets" / f"{self.folder}-v{self.source.version}-{self.source.n}"
        folder = data_root(root) / self.folder
        if not self._holds(folder) and self.bundled_path() is not None:
            return self.bundled_path()
        return folder

    def is_present(self, root: str | os.PathLike | None = None) -> bool:
        """True when the dataset's folder (under ``root``, else the data root) holds both image folders, or a plugin makes it."""
        return self.factory is not None or self._holds(self.path(root))

    def is_bundled_copy(self, root: str | os.PathLike | None = None) -> bool:
        """True when the dataset is read from the copy bundled with the package (Corridor), not the data root."""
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
        """Where the dataset comes from (its source's URL, or how it is made)."""
        return self.source.url

    @property
    def generated(self) -> bool:
        """True for a dataset nvslib renders itself (nothing to download)."""
        return isinstance(self.source, RenderedSource)

    def manual_instructions(self, root: str | os.PathLike | None = None) -> str:
        """One line saying where to put the dataset by hand and where it comes from."""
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
            extra_view_moves={"lateral": (0.5, 2.0)},  # the walk's two sides are a few metres apart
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
            extra_view_moves={"lateral": (0.1, 0.5), "forward": 0.25},  # a 2 m wide corridor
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
            ground_truth=PublishedFile(ESSEX3IN1_GT_URL, "GT_original.npz"),
            source=ArchiveSource(
                "https://github.com/MubarizZaffar/ESSEX3IN1-Dataset/archive/HEAD.zip"
            ),
            layout="reference_combined/0..209.jpg, query_combined/0..209.jpg (VPR-Bench), GT_original.npz (the paper's)",
            ground_truth_rule="GThard and GTsoft as stored in the paper's images/ESSEX3IN1/GT_original.npz "
                              "(zawadsadat/nvs-vpr-eval at 692e871, read as its ESSEX3IN1Dataset.load reads GT.npz: rows "
                              "= the references, columns cut to the queries), downloaded on first use; the commit pins "
                              "the file (no SHA-256 is published). Without it: VPR-Bench's identity with +/-8 rows, "
                              "marked as not the paper's ground truth",
            label="ESSEX3IN1",
            citation="Zaffar et al., ESSEX3IN1, 2020",
            scene=Scene("box", {"width": 4.0, "height": 3.0, "camera_height": 1.5, "far": 15.0},
                        note="indoor and campus scenes at close range (treated as indoor): a 4 m wide, 3 m high room or passage"),
        ),
        DatasetSpec(
            name="rendered",
            title="Rendered town (nvslib)",
            folder="RenderedTown",
            reference_dir="reference",
            query_dir="query",
            held_out_dir="held_out",
            ground_truth=rendered_truth,
            source=RenderedSource(),
            layout="reference/0000.png.., query/0000.png.., held_out/0000.png.. (rendered by nvslib.street)",
            ground_truth_rule="by construction: query i is taken at reference i's place (places 3 m apart); gt_hard = the "
                              "same place, gt_soft = the places within 24 m (+/-8 places: the paper's +/-8 rows at this "
                              "spacing, about the 25 m of VPR benchmarks)",
            label="Rendered town (not in the paper)",
            in_paper=False,
            citation="rendered by nvslib.street: a town of streets with bends both ways and side streets, buildings of "
                     "varied height and setback, trees, posts, signs and parked cars, textured with scikit-image's "
                     "photographs; references on the centre line by day, queries 1 m to the right towards dusk, "
                     "with a yaw jitter",
            scene=Scene("box", {"width": 15.5, "height": None, "camera_height": 1.6, "far": 40.0, "wall_height": 13.5},
                        note="the town's streets straightened: façades about 15.5 m apart (road, sidewalks, setbacks) and "
                             "13.5 m high on average, the view closed some 40 m ahead by bends and side streets' ends"),
        ),
    ]
}


_PLUGINS_LOADED = False


def registered() -> dict[str, DatasetSpec]:
    """:data:`DATASETS`, with the datasets of installed plugins (entry point group ``nvslib.datasets``) added on
    first use."""
    global _PLUGINS_LOADED
    if not _PLUGINS_LOADED:
        _PLUGINS_LOADED = True
        from ..plugins import discover

        discover("nvslib.datasets", _register_plugin)
    return DATASETS


def _register_plugin(name: str, found, origin: str) -> None:
    from dataclasses import replace

    if isinstance(found, DatasetSpec):
        entry = replace(found, plugin=origin, in_paper=False)
    elif callable(found):
        entry = DatasetSpec(name=name, title=name, folder=name, reference_dir="", query_dir="", ground_truth=None,
                            source=FactorySource(), layout="made by the plugin", ground_truth_rule="the plugin's own",
                            label=name, in_paper=False, factory=found, plugin=origin, citation=f"plugin {origin}")
    else:
        raise ConfigError(f"it is neither a DatasetSpec nor a function returning a Dataset ({found!r})")
    if entry.name in DATASETS:
        raise ConfigError(f"its name {entry.name!r} is already a registered dataset")
    DATASETS[entry.name] = entry


FOLDERS_ENV = "NVSLIB_DATASET_FOLDERS"  # JSON {label: folder}: dataset folders named by their label (name_folder)


def named_folders() -> dict[str, str]:
    """The dataset folders this process knows by their label (:func:`name_folder`, inherited by the processes it
    starts: a book build's chapters)."""
    return json.loads(os.environ.get(FOLDERS_ENV) or "{}")


def folder_of(name) -> Path:
    """The folder that ``name`` (a dataset folder's path, or the label :func:`name_folder` gave it) stands for."""
    return Path(named_folders().get(str(name), name)).expanduser().resolve()


def folder_label(path) -> str:
    """A dataset folder's label, the name its results carry: its ``nvslib.yml``'s ``name``, else the folder's name."""
    from .folders import SPEC_FILE, layout_of

    folder = checked_folder(path)
    if layout_of(folder) == SPEC_FILE:
        import yaml

        spec = yaml.safe_load((folder / SPEC_FILE).read_text()) or {}
        if isinstance(spec, dict) and spec.get("name"):
            return str(spec["name"])
    return folder.name


def checked_folder(name) -> Path:
    """The resolved folder of ``name``, checked to be in a layout nvslib reads (one clear error if not)."""
    from .folders import layout_of

    path = folder_of(name)
    if not path.is_dir() or layout_of(path) is None:
        from ..errors import DatasetError

        raise DatasetError(f"{path} is not a dataset folder: it needs an nvslib.yml, or VPR-methods-evaluation's "
                           "database/ and queries/ (see nvslib.datasets.folders)")
    return path


def name_folder(path) -> str:
    """Name the dataset folder ``path`` by its label (:func:`folder_label`) in this process and the processes it
    starts, and return the label: a book build's ``--dataset FOLDER`` gives the chapters the label, so that their
    parameters, tables and pages show it and never the builder's path. Two folders with one label, or a folder
    labelled as a registered dataset, are one error saying how to tell them apart."""
    folder = checked_folder(path)
    label = folder_label(folder)
    if _registered_key(label) in registered():
        raise ConfigError(f"the dataset folder {folder} is labelled {label!r}, the name of a registered dataset: give it "
                          "another (`name:` in its nvslib.yml, or rename the folder)")
    named = named_folders()
    if named.get(label, str(folder)) != str(folder):
        raise ConfigError(f"two dataset folders are labelled {label!r}: {named[label]} and {folder}; give one another "
                          "label (`name:` in its nvslib.yml, or rename the folder)")
    named[label] = str(folder)
    os.environ[FOLDERS_ENV] = json.dumps(named, sort_keys=True)
    return label


def name_of(name) -> str:
    """The name a dataset's results carry (their ``dataset`` column): a registered dataset's canonical name, a dataset
    folder's label (:func:`folder_label`); anything else as given."""
    if is_folder(name):
        return folder_label(name)
    try:
        return spec(str(name)).name
    except ConfigError:
        return str(name)


def is_folder(name) -> bool:
    """True when ``name`` is the path of a folder, or a folder's label (:func:`name_folder`), rather than a
    registered name (a registered name wins; a path that names a folder that does not exist is a folder too, so that
    its error says so)."""
    text = str(name)
    if text in named_folders():
        return True
    if isinstance(name, os.PathLike) or any(c in text for c in "/\\") or text.startswith((".", "~")):
        return True
    return _registered_key(text) not in registered() and Path(text).is_dir()


def _registered_key(name: str) -> str:
    key = name.strip().lower().replace("_", "").replace("-", "")
    aliases = {"gardenspointwalking": "gardenspoint", "stluciasmall": "stlucia", "essex": "essex3in1",
               "renderedstreet": "rendered", "renderedtown": "rendered", "town": "rendered"}
    key = aliases.get(key, key)
    return next((n for n in DATASETS if n.replace("-", "").replace("_", "") == key), key)


def spec(name: str) -> DatasetSpec:
    """The registered :class:`DatasetSpec` for ``name`` (case-insensitive)."""
    key = _registered_key(name)
    if key not in registered():
        raise ConfigError(f"unknown dataset {name!r}; choose one of {', '.join(DATASETS)}, or give the path of a "
                          "dataset folder (an nvslib.yml, or database/ and queries/)")
    return DATASETS[key]


def available() -> list[str]:
    """The registered dataset names, in registration order (as ``descriptors.available()`` and
    ``synthesis.available()`` list theirs); :func:`present` says which are on disk."""
    return list(registered())


def present(root: str | os.PathLike | None = None) -> dict[str, bool]:
    """Each registered dataset name -> whether it is present under the data root (``root``, default
    :func:`nvslib.paths.data_root`; Corridor is bundled, so always present)."""
    return {name: s.is_present(root) for name, s in registered().items()}


def key_of(name) -> str:
    """The canonical name of a registered dataset, or the resolved path of a dataset folder (checked: an unknown
    name, or a folder in neither layout, is one clear error)."""
    if is_folder(name):
        return str(checked_folder(name))
    return spec(name).name
