"""Shared fixtures: an isolated cache, and dataset trees in each native layout."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image



@pytest.fixture(autouse=True)
def isolated_cache(tmp_path_factory, monkeypatch):
    """Every test writes its cache to a fresh folder and never touches the network: datasets and
    weights are never downloaded (tests of the download code use :func:`allow_downloads` and a
    server on loopback)."""
    monkeypatch.setenv("NVSLIB_CACHE", str(tmp_path_factory.mktemp("cache")))
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")


@pytest.fixture
def allow_downloads(monkeypatch):
    """For the tests of the download code, which serve files on 127.0.0.1."""
    monkeypatch.delenv("NVSLIB_OFFLINE", raising=False)


def place_image(rng: np.random.Generator, size=(48, 64)) -> np.ndarray:
    """A smooth random texture, different for every call (a stand-in for a photo)."""
    small = rng.integers(0, 256, (size[0] // 8, size[1] // 8, 3)).astype(np.uint8)
    big = np.asarray(Image.fromarray(small).resize((size[1], size[0]), Image.BICUBIC))
    noise = rng.integers(-12, 13, big.shape)
    return np.clip(big.astype(int) + noise, 0, 255).astype(np.uint8)


def write_images(folder: Path, names, seed: int, size=(48, 64)) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    paths = []
    for name in names:
        path = folder / name
        Image.fromarray(place_image(rng, size)).save(path, quality=95)
        paths.append(path)
    return paths


def write_pair(root: Path, ref_dir: str, query_dir: str, names, size=(48, 64)) -> None:
    """Reference and query folders where query i is a noisy copy of reference i."""
    ref = write_images(root / ref_dir, names, seed=1, size=size)
    (root / query_dir).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(2)
    for path in ref:
        img = np.asarray(Image.open(path)).astype(int)
        noisy = np.clip(img + rng.integers(-20, 21, img.shape), 0, 255).astype(np.uint8)
        Image.fromarray(noisy).save(root / query_dir / path.name, quality=95)


def make_gardenspoint(root: Path, n: int = 12) -> Path:
    folder = root / "GardensPoint"
    names = [f"Image{i:03d}.jpg" for i in range(n)]
    write_pair(folder, "day_right", "night_right", names)
    write_images(folder / "day_left", names, seed=3)
    return folder


def make_npz_dataset(root: Path, folder_name: str, ref_dir: str, query_dir: str, n: int = 12) -> Path:
    folder = root / folder_name
    write_pair(folder, ref_dir, query_dir, [f"image{i:05d}.jpg" for i in range(n)])
    hard = np.eye(n, dtype=bool)
    soft = hard | np.eye(n, k=1, dtype=bool) | np.eye(n, k=-1, dtype=bool)
    np.savez(folder / "GT.npz", GThard=hard, GTsoft=soft)
    return folder


def make_corridor(root: Path, n: int = 12) -> Path:
    folder = root / "Corridor"
    write_pair(folder, "ref", "query", [f"{i:07d}.jpg" for i in range(n)])
    rows = np.empty((n, 2), dtype=object)
    for q in range(n):
        rows[q, 0] = q
        rows[q, 1] = list(range(max(0, q - 2), min(n, q + 3)))
    np.save(folder / "ground_truth_new.npy", rows, allow_pickle=True)
    return folder


def make_essex(root: Path, n: int = 12) -> Path:
    folder = root / "ESSEX3IN1"
    write_pair(folder, "reference_combined", "query_combined", [f"{i}.jpg" for i in range(n)])
    return folder


def make_all(root: Path, n: int = 12) -> Path:
    make_gardenspoint(root, n)
    make_npz_dataset(root, "SFU", "dry", "jan", n)
    make_npz_dataset(root, "StLucia_small", "100909_0845", "180809_1545", n)
    make_corridor(root, n)
    make_essex(root, n)
    return root


@pytest.fixture
def fixture_root(tmp_path) -> Path:
    """A data root holding all five datasets in their native layouts (12 places each)."""
    return make_all(tmp_path / "data")


def zip_tree(folder: Path, archive: Path, top: str) -> Path:
    """Zip ``folder`` so that it unpacks to ``top/<contents of folder>``."""
    with zipfile.ZipFile(archive, "w") as zf:
        for path in sorted(folder.rglob("*")):
            zf.write(path, Path(top) / path.relative_to(folder))
    return archive


@pytest.fixture
def corridor():
    """The real Corridor dataset, as the library finds it: ``$NVSLIB_DATA``'s copy, else the one bundled with nvslib."""
    from nvslib import datasets

    return datasets.load("corridor", download=False)
