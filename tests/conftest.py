"""Shared fixtures: an isolated cache, and dataset trees in each native layout."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image


def pytest_sessionfinish(session, exitstatus):
    """Under CI (``$CI`` set, as ``.ci/run`` sets it) a skipped test fails the run: CI installs everything the
    suite needs (torch, papermill, Chromium, the IJG decoder, actionlint), so a skip there means a check that did
    not run while the run looked green."""
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    skipped = reporter.stats.get("skipped", []) if reporter is not None else []
    if os.environ.get("CI") and skipped and exitstatus == pytest.ExitCode.OK:
        reporter.write_line(f"{len(skipped)} test(s) skipped under CI, which installs what every test needs: "
                            + "; ".join(str(r.longrepr[-1]) if isinstance(r.longrepr, tuple) else str(r.longrepr)
                                        for r in skipped[:5]), red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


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


@pytest.fixture(scope="session")
def rendered_town(tmp_path_factory) -> Path:
    """The registered rendered town (its 200 places, both traverses and the held-out places), rendered once per
    test session into a folder of its own."""
    from nvslib import datasets

    root = tmp_path_factory.mktemp("town-cache")
    saved = os.environ.get("NVSLIB_CACHE")
    os.environ["NVSLIB_CACHE"] = str(root)
    try:
        return datasets.load("rendered").reference_paths[0].parent.parent
    finally:
        if saved is None:
            os.environ.pop("NVSLIB_CACHE")
        else:
            os.environ["NVSLIB_CACHE"] = saved


@pytest.fixture
def town(rendered_town):
    """The registered rendered town as ``datasets.load("rendered")`` gives it, from the session's rendering (linked
    into this test's cache)."""
    from nvslib import datasets
    from nvslib.paths import cache_dir

    link = cache_dir() / "datasets" / rendered_town.name
    link.parent.mkdir(parents=True, exist_ok=True)
    if not link.exists():
        link.symlink_to(rendered_town, target_is_directory=True)
    return datasets.load("rendered")


@pytest.fixture
def corridor():
    """The real Corridor dataset, as the library finds it: ``$NVSLIB_DATA``'s copy, else the one bundled with nvslib."""
    from nvslib import datasets

    return datasets.load("corridor", download=False)


REPO = Path(__file__).resolve().parents[1]


def copy_book_sources(dest: Path, *files: str) -> Path:
    """The book's sources as a build reads them, copied to ``dest``: ``book/`` (without its results), ``notebooks/``,
    ``_config.yml``, ``_toc.yml`` and the checkout's ``files``, their times kept (so ``make`` finds a set-up
    ``.venv`` as it does in the checkout)."""
    for part in ("book", "notebooks"):
        shutil.copytree(REPO / part, dest / part, ignore=shutil.ignore_patterns("results"))
    for part in ("_config.yml", "_toc.yml", *files):
        shutil.copy2(REPO / part, dest / part)
    return dest


def build_wheel_venv(work: Path) -> dict:
    """A fresh virtual environment holding nvslib from ``pip wheel .``; its dependencies come from the test
    environment's site-packages (a path file), but not the editable nvslib, and it runs outside the source tree."""
    import sysconfig
    import zipfile

    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(work), str(REPO)],
                   check=True, capture_output=True, timeout=600)
    wheel = next(work.glob("nvslib-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    venv = work / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    purelib = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                  capture_output=True, text=True, check=True).stdout.strip())
    (purelib / "_test_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps", "--no-index", str(wheel)],
                   check=True, capture_output=True, timeout=300)
    return {"python": python, "bin": venv / "bin", "names": names, "cwd": work}


def run_installed(wheel_venv, *args, env=None, program=None, timeout=600):
    """``program`` (default: the wheel's ``nvslib`` command) with ``args``, outside the source tree, with none of
    this environment's ``NVSLIB_*`` variables or ``PYTHONPATH``, and ``env`` added."""
    environment = {k: v for k, v in os.environ.items() if not k.startswith("NVSLIB_") and k != "PYTHONPATH"}
    environment.update(env or {})
    command = program or [str(wheel_venv["bin"] / "nvslib")]
    return subprocess.run([*command, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=wheel_venv["cwd"], env=environment)


def executed_tables(root: Path) -> dict:
    """Every HTML table of a book folder's executed chapters (``book/results/*.ipynb``), in page order, by chapter
    (the provenance box, which names the machine and cluster, is not a table)."""
    out = {}
    for name in sorted((root / "book" / "results").glob("*.ipynb")):
        nb = json.loads(name.read_text())
        out[name.stem] = ["".join(o["data"]["text/html"]) for c in nb["cells"] for o in c.get("outputs", [])
                          if "<table" in "".join(o.get("data", {}).get("text/html", ""))]
    return out


# The shared book of tests/test_your_data_in_the_book.py and tests/test_browser.py.
LABEL = "campus-walk"  # the folder's name: the label its rows carry
PLUGIN = REPO / "examples" / "nvslib-example-plugin"
GRID = {"ks": [10], "levels": ["large"], "seeds": [0]}


def utm_name(i: int) -> str:
    return f"@{500000 + 10 * i:.2f}@{4100000:.2f}@33@S@{i:03d}@.jpg"


def run(*args, env, timeout=1200) -> subprocess.CompletedProcess:
    out = subprocess.run([*args], env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return out


@pytest.fixture(scope="session")
def book_with_your_data(tmp_path_factory, rendered_town):
    """The whole book, built once per session from a cold cache (the quick profile, its grids cut to one cell) with a
    dataset folder given by ``--dataset`` (VPR-methods-evaluation's layout, Corridor's images under UTM names) and the
    example plugin installed as a distribution given by ``--descriptor``; every chapter with a dataset list runs
    Corridor beside the folder. ``chapters`` names those; the HTML is ``root / "_build" / "html"``.
    (``tests/test_your_data_in_the_book.py`` reads its tables, ``tests/test_browser.py`` opens its pages.)"""
    import yaml

    from nvslib import datasets

    work = tmp_path_factory.mktemp("your-data")
    corridor = datasets.load("corridor", download=False)
    folder = work / "data of mine" / LABEL
    for side, paths in (("database", corridor.reference_paths), ("queries", corridor.query_paths)):
        for i, path in enumerate(paths):
            target = folder / side / utm_name(i)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)
    site = work / "site-packages"  # the plugin installed as a distribution (its dist-info and entry point)
    run(sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index", "--target",
        str(site), str(PLUGIN), env=os.environ)
    root = copy_book_sources(work / "book-root")
    spec = yaml.safe_load((REPO / "book" / "chapters.yml").read_text())
    chapters = [c | {"parameters": c["parameters"] | {"datasets": ["corridor"]} | ({k: GRID[k] for k in GRID if k in c["parameters"]}
                                                                                   if c["name"] in ("grid", "reference_grid") else {})}
                for c in spec["chapters"] if "datasets" in c["parameters"]]
    others = [c for c in spec["chapters"] if "datasets" not in c["parameters"]]  # the whole book: every page has its chapter
    (root / "book" / "chapters.yml").write_text(yaml.safe_dump({"chapters": chapters + others}))
    cache = work / "cache"
    (cache / "datasets").mkdir(parents=True)
    (cache / "datasets" / rendered_town.name).symlink_to(rendered_town, target_is_directory=True)
    env = {k: v for k, v in os.environ.items() if k not in ("NVSLIB_SCHEDULER", "NVSLIB_BOOK_ROOT")} | {
        "NVSLIB_CACHE": str(cache), "NVSLIB_DATA": str(work / "data"), "NVSLIB_OFFLINE": "1", "HF_HUB_OFFLINE": "1",
        "MPLBACKEND": "Agg", "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    out = run(sys.executable, "-m", "nvslib.book", "--root", str(root), "--profile", "quick", "--jobs", "2",
              "--descriptor", "gradient-thumbnail", "--dataset", str(folder), env=env, timeout=1800)
    return {"root": root, "folder": folder, "env": env, "work": work, "chapters": [c["name"] for c in chapters],
            "log": out.stdout}


