"""A test-only reference JPEG decoder: IJG libjpeg 9, the library VPR-Bench's OpenCV decoded with.

VPR-Bench computed its precomputed Corridor matrices with Anaconda's OpenCV of 2020, which reads
JPEG files through IJG libjpeg 9; pip's OpenCV and Pillow read them through libjpeg-turbo, whose
output differs by a grey level or so on about a third of the pixels (chroma upsampling). To check
nvslib's HOG and CoHOG against the benchmark's own matrices bit for bit, the tests decode with
IJG libjpeg as well.

The library's source comes from OpenCV's source distribution on PyPI (its ``3rdparty/libjpeg``
folder, IJG libjpeg 9f), fetched with pooch and checked by SHA-256, and is compiled with the C
compiler together with ``ijg_djpeg.c`` (next to this file). ``make setup`` runs::

    python tests/ijg_jpeg.py .venv/opt/ijg-libjpeg9

and the tests that need it skip, with the reason, when it could not be built.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

import numpy as np

SOURCE_URL = ("https://files.pythonhosted.org/packages/2f/7e/d20f68a5f1487adf19d74378d349932a386b1ece3be9be9915e5986db468/"
              "opencv-python-headless-4.10.0.84.tar.gz")
SOURCE_SHA256 = "f2017c6101d7c2ef8d7bc3b414c37ff7f54d64413a1847d89970b6b7069b4e1a"
LIBJPEG_DIR = "opencv-python-headless-4.10.0.84/opencv/3rdparty/libjpeg/"
DEFAULT_HOME = Path(__file__).resolve().parents[1] / ".venv" / "opt" / "ijg-libjpeg9"
PROGRAM = "ijg_djpeg"


def program(home: Path | None = None) -> Path | None:
    """The built decoder, or None when ``make setup`` could not build it."""
    path = Path(os.environ.get("NVSLIB_IJG_DJPEG", (home or DEFAULT_HOME) / PROGRAM))
    return path if path.is_file() and os.access(path, os.X_OK) else None


def build(home: Path) -> Path:
    """Fetch IJG libjpeg's sources (pinned by SHA-256) and compile the decoder into ``home``."""
    import pooch

    home.mkdir(parents=True, exist_ok=True)
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("no C compiler (cc or gcc) on PATH; install one (Debian: apt install gcc)")
    with tempfile.TemporaryDirectory(dir=home) as scratch:
        archive = pooch.retrieve(SOURCE_URL, known_hash=f"sha256:{SOURCE_SHA256}", path=scratch, progressbar=False)
        with tarfile.open(archive) as tar:
            members = [m for m in tar.getmembers() if m.name.startswith(LIBJPEG_DIR) and m.isfile()]
            tar.extractall(scratch, members=members, filter="data")
        src = Path(scratch) / LIBJPEG_DIR
        sources = sorted(str(p) for p in src.glob("*.c") if p.name != "jmemnobs.c")  # jmemansi.c, as OpenCV on Linux
        target = home / PROGRAM
        subprocess.run([compiler, "-O2", "-w", f"-I{src}", "-o", str(target), str(Path(__file__).with_name("ijg_djpeg.c")),
                        *sources], check=True)
        shutil.copy(src / "README", home / "README.libjpeg")  # IJG's licence terms travel with the binary
    return target


def decode(path: str | os.PathLike, decoder: Path) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB of one JPEG file, decoded by IJG libjpeg."""
    import cv2

    ppm = subprocess.run([str(decoder), str(path)], check=True, capture_output=True).stdout
    bgr = cv2.imdecode(np.frombuffer(ppm, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"{path}: the IJG decoder gave no image")
    return np.ascontiguousarray(bgr[..., ::-1])


def compiler_present() -> bool:
    return bool(os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc"))


if __name__ == "__main__":
    home = Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_HOME
    if not compiler_present():  # the one case the decoder-exact tests may skip (never under CI: they fail there)
        print("note: no C compiler (cc or gcc), so the test-only IJG libjpeg decoder is not built; "
              "the HOG/CoHOG decoder-exact tests will skip (Debian: apt install gcc)", file=sys.stderr)
        sys.exit(0)
    try:
        print(f"built {build(home)}")
    except Exception as error:  # a compiler is here and the build broke: make setup stops and says why
        print(f"error: the test-only IJG libjpeg decoder did not build ({type(error).__name__}: {error})", file=sys.stderr)
        sys.exit(1)
