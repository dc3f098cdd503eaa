"""What a chapter's page depends on (its notebook, parameters, the library's code, the data and weights present):
a chapter whose fingerprint is that of its last build is not run again."""

from __future__ import annotations

import json
import os
from pathlib import Path

from .. import datasets as datasets_module


def source_fingerprint() -> str:
    """Hash of the library's code and package data: a chapter is re-run when nvslib changes."""
    import hashlib

    from .. import __version__

    digest = hashlib.sha256(__version__.encode())
    package = Path(__file__).resolve().parents[1]
    for path in sorted(package.rglob("*")):
        if path.is_file() and path.suffix in (".py", ".csv", ".txt", ".yml") and "__pycache__" not in path.parts:
            digest.update(str(path.relative_to(package)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def data_fingerprint(names) -> dict[str, str]:
    """Per dataset (a registered name or a folder): the listing (names, sizes, modification times) of its folder,
    or 'absent'; a plugin's dataset: its distribution and version."""
    import hashlib

    out = {}
    for name in names:
        if datasets_module.is_folder(name):
            folder = datasets_module.folder_of(name)
            key, present = str(folder), folder.is_dir()
        else:
            spec = datasets_module.spec(name)
            if spec.factory is not None:
                out[spec.name] = spec.plugin
                continue
            folder, key, present = spec.path(), spec.name, spec.is_present()
        if not present:
            out[key] = "absent"
            continue
        digest = hashlib.sha256()
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                stat = path.stat()
                digest.update(f"{path.relative_to(folder)} {stat.st_size} {stat.st_mtime_ns}".encode())
        out[key] = digest.hexdigest()
    return out


def chapter_fingerprint(chapter: dict, code: str, data: dict[str, str], weights: dict[str, bool], root: Path) -> str:
    """What a chapter's output depends on: its notebook, parameters, the library, data and weights present."""
    import hashlib

    payload = {"notebook": hashlib.sha256((root / chapter["notebook"]).read_bytes()).hexdigest(),
               "parameters": chapter.get("parameters", {}), "code": code, "data": data, "weights": weights,
               "env": {k: os.environ.get(k, "") for k in ("NVSLIB_GENWARP", "NVSLIB_OFFLINE")}}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()
