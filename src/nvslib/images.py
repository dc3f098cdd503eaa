"""Reading images: the file listing and decoding every dataset, view and chapter shares."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from .errors import DatasetError

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".ppm")


def natural_key(path: Path) -> tuple:
    """Sort key that orders ``9.jpg`` before ``10.jpg`` (and ``Image9`` before ``Image10``)."""
    parts = re.split(r"(\d+)", path.stem)
    return tuple((0, int(p)) if p.isdigit() else (1, p) for p in parts if p) + (path.suffix,)


def list_images(folder: Path) -> list[Path]:
    """Image files directly inside ``folder``, in numeric-stem order."""
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES]
    return sorted(files, key=natural_key)


def load_image(path: str | os.PathLike, hint: str = "Re-download the dataset or replace this file.") -> np.ndarray:
    """Decode an image file to an ``(H, W, 3)`` uint8 RGB array.

    Decoding uses Pillow, as VPR_Tutorial does, so pixel values match upstream.
    ``hint`` ends the error message for a file that cannot be read.

    Raises
    ------
    DatasetError
        If the file is missing, not an image, or truncated; the message names it.
    """
    path = Path(path)
    try:
        with Image.open(path) as img:
            img.load()
            return np.asarray(img.convert("RGB"))
    except FileNotFoundError:
        raise DatasetError(f"image file not found: {path}") from None
    except (UnidentifiedImageError, OSError, SyntaxError, ValueError) as exc:
        raise DatasetError(f"cannot read image {path}: {exc}. {hint}".rstrip()) from None


def check_headers(paths) -> None:
    """Open every image header (cheap) so a non-image file is reported at load time."""
    for path in paths:
        try:
            with Image.open(path):
                pass
        except (UnidentifiedImageError, OSError) as exc:
            raise DatasetError(f"cannot read image {path}: {exc}. Replace or remove this file.") from None
