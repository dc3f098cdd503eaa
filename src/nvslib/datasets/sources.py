"""Where a registered dataset comes from: an archive, a list of checksummed files, or nvslib's own renderer."""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from ..errors import DatasetError


def move_into_place(folder: Path, target: Path, spec) -> None:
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

    def fetch(self, target: Path, spec) -> None:
        """Download this source's archive, verify it and unpack it into ``target`` (atomically: nothing half-written stays)."""
        from ..download import retrieve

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
            move_into_place(found, target, spec)


@dataclass(frozen=True)
class FileListSource:
    """Individual files under one base URL, each with a known SHA-256."""

    base_url: str
    registry_file: str  # "<relative path> <sha256>" per line; package data unless absolute

    def registry(self) -> dict[str, str]:
        """Relative path -> SHA-256 of every file of the source."""
        path = Path(self.registry_file)
        source = path if path.is_absolute() else resources.files("nvslib").joinpath("data", self.registry_file)
        text = source.read_text()
        pairs = (line.split() for line in text.splitlines() if line and not line.startswith("#"))
        return {name: digest for name, digest in pairs}

    @property
    def url(self) -> str:
        """The base URL the files are read from."""
        return self.base_url

    @property
    def checks(self) -> str:
        """What a download of this source verifies, in words."""
        return f"the SHA-256 of each of its {len(self.registry())} files"

    def fetch(self, target: Path, spec) -> None:
        """Download every file of the source into ``target``, each checked against its SHA-256."""
        from ..download import retrieve
        from ..progress import tqdm

        tmp = Path(tempfile.mkdtemp(dir=target.parent, prefix=".download-"))
        try:
            for name, digest in tqdm(sorted(self.registry().items()), desc=f"download {spec.name}", unit="file"):
                retrieve(self.base_url + name, tmp / name, digest)
            move_into_place(tmp, target, spec)  # all files verified: move the folder into place at once
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


@dataclass(frozen=True)
class RenderedSource:
    """No download: the dataset is rendered by :mod:`nvslib.street` (deterministic), once, into the cache.

    ``n = 200`` places, as GardensPoint and StLucia have, so that k = 10/50/100
    injected views are 5/25/50% of a set, as on the paper's datasets (Corridor's
    111 would make k = 100 nearly the whole set); ``held_out`` more places beyond
    them, in no database (distractors).
    """

    n: int = 200
    held_out: int = 100
    version: int = 5  # nvslib.street.VERSION: bump when the rendered images change (a new cache folder is rendered)
    url: str = "rendered locally by nvslib.street (no download)"
    checks: str = "rendered here, nothing downloaded"

    def fetch(self, target: Path, spec) -> None:
        """Render the town's images and depths into ``target`` (nothing is downloaded)."""
        from ..street import write_images

        with tempfile.TemporaryDirectory(dir=target.parent, prefix=".render-") as tmp:
            write_images(Path(tmp) / "tree", n=self.n, held_out=self.held_out, n_jobs=os.cpu_count() or 1)
            move_into_place(Path(tmp) / "tree", target, spec)


@dataclass(frozen=True)
class FactorySource:
    """No files: a plugin's function makes the dataset (``DatasetSpec.factory``)."""

    url: str = "made by a plugin (nvslib.datasets entry point)"
    checks: str = "made by the plugin's own code"

    def fetch(self, target: Path, spec) -> None:
        """Nothing to fetch: one clear error (a plugin's function makes the dataset)."""
        raise DatasetError(f"dataset {spec.name!r} is made by its plugin ({spec.plugin}); there is nothing to download")
