"""One way to fetch a published file: through ``$NVSLIB_MIRROR`` when set, verified, written atomically.

Datasets (:mod:`nvslib.datasets`) and checkpoints (:mod:`nvslib.descriptors.weights`)
both fetch through :func:`retrieve`. HTTP(S) goes through pooch; a mirror folder
(``file://``) is copied. A file whose SHA-256 differs from the published one, a
truncated transfer, or an HTML page served in place of the file raises
:class:`DownloadError` naming the URL, and nothing is left at the destination.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import tempfile
from pathlib import Path
from urllib.parse import unquote, urlsplit

from .errors import DownloadError
from .paths import mirrored

__all__ = ["DownloadError", "retrieve", "sha256_of"]


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _looks_like_html(path: Path) -> bool:
    with open(path, "rb") as handle:
        head = handle.read(512).lstrip().lower()
    return head.startswith((b"<!doctype html", b"<html", b"<head", b"<?xml"))


def retrieve(url: str, dest: Path, sha256: str | None = None, progress: bool = False) -> Path:
    """Download ``url`` (or its ``$NVSLIB_MIRROR`` copy) to the file ``dest``; returns ``dest``.

    The file is written next to ``dest`` under a temporary name, checked (SHA-256
    when ``sha256`` is given; never an HTML page), and renamed into place.
    """
    source = mirrored(url)
    progress = progress and sys.stderr.isatty()  # a bar only on a terminal: logs and errors stay readable
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".part")
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        if source.startswith("file://"):
            local = Path(unquote(urlsplit(source).path))
            if not local.is_file():
                raise DownloadError(f"{url}: not in the mirror folder (looked for {local})")
            shutil.copyfile(local, tmp)
        else:
            _http_get(source, tmp, progress)
        if _looks_like_html(tmp) and not url.lower().endswith((".html", ".htm")):
            raise DownloadError(f"{source} returned a web page instead of the file (an error or login page?)")
        if sha256 is not None:
            found = sha256_of(tmp)
            if found != sha256.lower():
                raise DownloadError(f"{source}: SHA-256 {found} differs from the published {sha256} "
                                    "(a truncated or altered file); nothing was kept")
        os.replace(tmp, dest)
    except DownloadError:
        raise
    except Exception as exc:  # network, HTTP status, permissions
        raise DownloadError(f"{source}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from None
    finally:
        tmp.unlink(missing_ok=True)
    return dest


def _http_get(url: str, tmp: Path, progress: bool) -> None:
    """GET ``url`` into ``tmp`` with pooch's downloader (timeouts, progress bar); the length is checked."""
    import pooch

    downloader = pooch.HTTPDownloader(timeout=60, progressbar=progress)
    downloader(url, str(tmp), None)
