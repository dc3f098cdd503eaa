"""Published checkpoints: where they come from, where they are looked for, how they load.

Lookup order for a checkpoint file: ``$NVSLIB_WEIGHTS/<file>`` (offline
installs), else the torch hub checkpoint cache (``$TORCH_HOME/hub/checkpoints``).
A missing file is downloaded there on first use (pooch, with the SHA-256 where
one is published), unless ``$NVSLIB_OFFLINE=1``; if that fails, one
:class:`~nvslib.errors.WeightsError` names the URL, the file name and the folder.
Checkpoints are read with ``torch.load(weights_only=True)``, allowing only the
numpy scalars that training scripts store beside the weights (of both numpy
generations: ``numpy.core`` and ``numpy._core``), and loaded with strict keys and
shapes; the ``module.`` that ``DataParallel`` leaves in keys (anywhere, e.g.
``encoder.module.0.weight``) is removed first.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import NvslibError, WeightsError
from ..paths import offline, weights_dir


@dataclass(frozen=True)
class Checkpoint:
    """One published weights file."""

    url: str
    filename: str
    sha256: str | None  # None: the authors publish no checksum
    licence: str
    source: str
    sha256_prefix: str | None = None  # torchvision encodes the first hex digits in the file name
    shapes: dict[str, str] = field(default_factory=dict)  # what is known of the file's tensors (checked on load)
    size_mib: int | None = None  # float32 size of the architecture's tensors (tests check it); the file may hold more
    size_bytes: int | None = None  # the published file's size, where its host states it
    tfhub: bool = False  # a TensorFlow Hub SavedModel (a folder), not a file


PNV_HF = "https://huggingface.co/TobiasRobotics/Patch-NetVLAD/resolve/main/"
# SHA-256 and sizes: the Git LFS pointers of the Hugging Face repository. Cluster counts: what the files' sizes
# fit (VGG16 conv layers + centroids + WPCA; the files hold about twice the float32 weights, optimiser state beside
# them): 16 for the Mapillary pair (Patch-NetVLAD's train.ini), 64 for Pittsburgh. The count is read from the file
# (pool.centroids), as VPR_Tutorial does, not assumed.
WEIGHTS: dict[str, Checkpoint] = {
    "alexnet": Checkpoint(
        "https://download.pytorch.org/models/alexnet-owt-7be5be79.pth", "alexnet-owt-7be5be79.pth", None,
        "BSD-3-Clause (torchvision)", "torchvision AlexNet_Weights.IMAGENET1K_V1", sha256_prefix="7be5be79", size_mib=233),
    "cosplace": Checkpoint(
        "https://github.com/gmberton/CosPlace/releases/download/v1.0/ResNet50_2048_cosplace.pth",
        "ResNet50_2048_cosplace.pth", None, "MIT (gmberton/CosPlace)", "CosPlace hubconf get_trained_model('ResNet50', 2048)", size_mib=106),
    "eigenplaces": Checkpoint(
        "https://github.com/gmberton/EigenPlaces/releases/download/v1.0/ResNet50_2048_eigenplaces.pth",
        "ResNet50_2048_eigenplaces.pth", None, "MIT (gmberton/EigenPlaces)", "EigenPlaces hubconf get_trained_model('ResNet50', 2048)", size_mib=106),
    "patchnetvlad-mapillary-512": Checkpoint(
        PNV_HF + "mapillary_WPCA512.pth.tar", "mapillary_WPCA512.pth.tar",
        "acbe2597c1c23c95482883c05969006a74bf7e68c4151dbb4ab5d67b69e8e346", "MIT (QVPR/Patch-NetVLAD)",
        "Patch-NetVLAD configs speed.ini and netvlad_extract.ini (resumePath mapillary_WPCA, num_pcs 512)",
        shapes={"pool.centroids": "(16, 512)", "WPCA.0.bias": "(512,)"}, size_mib=72, size_bytes=92_488_008),
    "patchnetvlad-mapillary-4096": Checkpoint(
        PNV_HF + "mapillary_WPCA4096.pth.tar", "mapillary_WPCA4096.pth.tar",
        "4b22ad1619bb7f085a5229d35f0f865740f2cdad2bced2ddbc7b28791c5b1542", "MIT (QVPR/Patch-NetVLAD)",
        "Patch-NetVLAD performance configuration", shapes={"pool.centroids": "(16, 512)", "WPCA.0.bias": "(4096,)"},
        size_mib=184, size_bytes=327_398_210),
    "patchnetvlad-pittsburgh-4096": Checkpoint(
        PNV_HF + "pitts_WPCA4096.pth.tar", "pittsburgh_WPCA4096.pth.tar",
        "2c3cf17de91974156cb6aee40a6f7a229825095273d7de87c0792084ae1bf4aa", "MIT (QVPR/Patch-NetVLAD)",
        "Patch-NetVLAD Pittsburgh-30k model", shapes={"pool.centroids": "(64, 512)", "WPCA.0.bias": "(4096,)"},
        size_mib=568, size_bytes=1_132_901_186),
    "megaloc": Checkpoint(
        "https://huggingface.co/gberton/MegaLoc/resolve/main/model.safetensors", "megaloc.safetensors", None,
        "MIT (gmberton/MegaLoc)", "MegaLoc hubconf get_trained_model (gberton/MegaLoc on Hugging Face)",
        shapes={"backbone.pos_embed": "(1, 1370, 768)", "aggregator.linear.weight": "(8448, 16640)",
                "aggregator.agg.score.3.weight": "(64, 512, 1, 1)"}, size_mib=872),
    "boq-dinov2": Checkpoint(
        "https://github.com/amaralibey/Bag-of-Queries/releases/download/v1.0/dinov2_12288.pth", "dinov2_12288.pth", None,
        "MIT (amaralibey/Bag-of-Queries)", "BoQ hubconf get_trained_boq('dinov2', 12288)",
        shapes={"backbone.dino.pos_embed": "(1, 1370, 768)", "aggregator.proj_c.weight": "(384, 768, 3, 3)",
                "aggregator.fc.weight": "(32, 128)"}, size_mib=363),
    "boq-resnet50": Checkpoint(
        "https://github.com/amaralibey/Bag-of-Queries/releases/download/v1.0/resnet50_16384.pth", "resnet50_16384.pth", None,
        "MIT (amaralibey/Bag-of-Queries)", "BoQ hubconf get_trained_boq('resnet50', 16384)",
        shapes={"aggregator.proj_c.weight": "(512, 1024, 3, 3)", "aggregator.fc.weight": "(32, 128)"}, size_mib=91),
    "salad": Checkpoint(
        "https://github.com/serizba/salad/releases/download/v1.0.0/dino_salad.ckpt", "dino_salad.ckpt", None,
        "GPL-3.0 (serizba/salad)", "SALAD hubconf dinov2_salad",
        shapes={"backbone.model.pos_embed": "(1, 1370, 768)", "aggregator.score.3.weight": "(64, 512, 1, 1)",
                "aggregator.cluster_features.3.weight": "(128, 512, 1, 1)"}, size_mib=336),
    "delf": Checkpoint(
        "https://tfhub.dev/google/delf/1", "delf_1", None, "Apache-2.0 (TensorFlow Hub)",
        "VPR_Tutorial feature_extractor_local.DELF (hub.load of this URL; a SavedModel folder, not a file)", tfhub=True),
}


def path_of(key: str) -> Path:
    """Where the checkpoint ``key`` is (or would be) on disk."""
    entry = WEIGHTS[key]
    if os.environ.get("NVSLIB_WEIGHTS"):
        return Path(os.environ["NVSLIB_WEIGHTS"]).expanduser() / entry.filename
    return weights_dir() / entry.filename


def is_present(key: str) -> bool:
    return path_of(key).exists()


def missing_message(key: str, reason: str = "") -> str:
    entry, path = WEIGHTS[key], path_of(key)
    return (f"weights '{entry.filename}' for {key} are not available{(' (' + reason + ')') if reason else ''}: "
            f"download {entry.url} and save it as {path} (or set NVSLIB_WEIGHTS to a folder holding '{entry.filename}')")


def fetch(key: str) -> Path:
    """Path of checkpoint ``key``, downloading it on first use (through ``$NVSLIB_MIRROR`` when set).

    A TensorFlow Hub model (``delf``) is fetched as TF Hub's compressed SavedModel
    (``<url>?tf-hub-format=compressed``, what ``tensorflow_hub.resolve`` downloads)
    and unpacked into a folder of that name, which ``tensorflow_hub.load`` reads offline.
    """
    path = path_of(key)
    if path.exists():
        return path
    entry = WEIGHTS[key]
    if offline():
        raise WeightsError(missing_message(key, "offline: NVSLIB_OFFLINE is set"))
    from ..download import retrieve

    try:
        if entry.tfhub:
            _fetch_tfhub(entry, path)
        else:
            retrieve(entry.url, path, entry.sha256, progress=True)
    except NvslibError as exc:
        raise WeightsError(missing_message(key, str(exc))) from None
    return path


def _fetch_tfhub(entry: Checkpoint, folder: Path) -> None:
    """Download TF Hub's ``.tar.gz`` of a SavedModel and unpack it into ``folder`` (atomically)."""
    import shutil
    import tarfile
    import tempfile

    from ..download import retrieve

    folder.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix=f".{folder.name}.") as tmp:
        archive = retrieve(entry.url + "?tf-hub-format=compressed", Path(tmp) / "model.tar.gz", entry.sha256)
        unpacked = Path(tmp) / "model"
        try:
            with tarfile.open(archive, "r:gz") as tar:
                tar.extractall(unpacked, filter="data")
        except (tarfile.TarError, OSError, EOFError) as exc:
            raise WeightsError(f"{entry.url}: the TF Hub archive cannot be unpacked ({exc})") from None
        if not (unpacked / "saved_model.pb").is_file():
            raise WeightsError(f"{entry.url}: the TF Hub archive holds no saved_model.pb")
        try:
            os.replace(unpacked, folder)
        except OSError:
            if not (folder / "saved_model.pb").is_file():
                raise
            shutil.rmtree(unpacked, ignore_errors=True)  # another process got there first


def strip_data_parallel(key: str) -> str:
    """``encoder.module.0.weight`` -> ``encoder.0.weight``: the ``module.`` DataParallel leaves, anywhere in a key."""
    return re.sub(r"(^|\.)module\.", r"\1", key)


def load_state_dict(key: str, path: str | os.PathLike | None = None) -> tuple[dict, Path]:
    """``(state dict, file)`` of checkpoint ``key`` (``weights_only=True``; a ``'state_dict'`` entry is unwrapped)."""
    import torch

    file = Path(path) if path is not None else fetch(key)
    entry = WEIGHTS[key]
    if not file.is_file():
        raise WeightsError(f"checkpoint {file} does not exist; " + missing_message(key))
    if entry.sha256_prefix and path is None:
        from ..cache import file_hash

        if not file_hash(file).startswith(entry.sha256_prefix):
            raise WeightsError(f"{file} does not match the published checksum prefix {entry.sha256_prefix}; delete it and download again")
    try:
        if file.suffix == ".safetensors":
            from safetensors.torch import load_file

            checkpoint = load_file(str(file))
        else:
            checkpoint = _load_weights_only(torch, file)
    except Exception as exc:
        fix = "" if path is not None else "; delete it to download it again (a file cut short on the way?)"
        raise WeightsError(f"cannot read checkpoint {file}: {str(exc).splitlines()[0]}{fix}") from None
    if isinstance(checkpoint, dict) and "state_dict" in checkpoint:
        checkpoint = checkpoint["state_dict"]
    if not isinstance(checkpoint, dict) or not all(isinstance(v, torch.Tensor) for v in checkpoint.values()):
        raise WeightsError(f"checkpoint {file} holds no state dict of tensors (found {type(checkpoint).__name__})")
    return {strip_data_parallel(k): v for k, v in checkpoint.items()}, file


def _numpy_scalar_globals() -> list:
    """The numpy globals a checkpoint may name for scalars stored beside the weights, under both names."""
    import numpy as np

    core = np._core.multiarray if hasattr(np, "_core") else np.core.multiarray
    dtype_classes = {type(np.dtype(t)) for t in ("float16", "float32", "float64", "int32", "int64", "bool")}
    allowed = [core.scalar, (core.scalar, "numpy.core.multiarray.scalar"), (core.scalar, "numpy._core.multiarray.scalar"),
               np.dtype]
    for cls in sorted(dtype_classes, key=lambda c: c.__name__):
        allowed.append(cls)
    return allowed


def _load_weights_only(torch, file: Path):
    """``torch.load(weights_only=True)`` with numpy's scalars and dtypes allowed (nothing else)."""
    with torch.serialization.safe_globals(_numpy_scalar_globals()):
        return torch.load(file, map_location="cpu", weights_only=True)
