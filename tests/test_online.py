"""A user's first online run, rehearsed on loopback: every dataset source and the weights paths through
``$NVSLIB_MIRROR``, from nvslib installed as a wheel (not editable, no source tree on the path).

The mirror serves, at the real URL paths of the registry (``<mirror>/<host>/<path>``): the three TU Chemnitz
archives and ESSEX3IN1's GitHub archive as zips of fixture trees in their native layouts, Corridor's raw files
(the real ones: their SHA-256 are pinned), a self-made CosPlace checkpoint with gmberton's key names, a
self-made AlexNet file under torchvision's name (its pinned checksum prefix must reject it), and a TF Hub
compressed SavedModel for DELF.
"""

from __future__ import annotations

import functools
import http.server
import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
import threading
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest

from conftest import make_essex, make_gardenspoint, make_npz_dataset, zip_tree
from nvslib import datasets
from nvslib.descriptors.weights import WEIGHTS
from nvslib.errors import DatasetError, WeightsError

REPO = Path(__file__).resolve().parents[1]
N = 4  # places per fixture dataset


def mirror_path(www: Path, url: str) -> Path:
    parts = urlsplit(url)
    return www / parts.netloc / parts.path.lstrip("/")


def build_mirror(www: Path, scratch: Path) -> None:
    """Every dataset source of the registry, at its URL's path under ``www``."""
    makers = {"gardenspoint": lambda r: make_gardenspoint(r, N), "sfu": lambda r: make_npz_dataset(r, "SFU", "dry", "jan", N),
              "stlucia": lambda r: make_npz_dataset(r, "StLucia_small", "100909_0845", "180809_1545", N),
              "essex3in1": lambda r: make_essex(r, N)}
    tops = {"essex3in1": "ESSEX3IN1-Dataset-master"}  # GitHub archives unpack to <repo>-<branch>/
    for name, make in makers.items():
        spec = datasets.DATASETS[name]
        tree = make(scratch / name)
        target = mirror_path(www, spec.url)
        target.parent.mkdir(parents=True, exist_ok=True)
        zip_tree(tree, target, tops.get(name, spec.folder))
    corridor = datasets.DATASETS["corridor"]
    for relative in corridor.source.registry():
        target = mirror_path(www, corridor.url + relative)
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(corridor.bundled_path() / relative, target)


@pytest.fixture
def mirror(tmp_path, allow_downloads, monkeypatch):
    www = tmp_path / "www"
    build_mirror(www, tmp_path / "trees")
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(www))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    url = f"http://127.0.0.1:{server.server_address[1]}"
    monkeypatch.setenv("NVSLIB_MIRROR", url)
    yield www, url
    server.shutdown()
    server.server_close()


def test_mirror_maps_every_host_to_a_folder(monkeypatch, tmp_path):
    from nvslib.paths import mirrored

    url = datasets.DATASETS["sfu"].url
    assert mirrored(url) == url
    monkeypatch.setenv("NVSLIB_MIRROR", "http://proxy.local/nv/")
    assert mirrored(url) == "http://proxy.local/nv/www.tu-chemnitz.de/etit/proaut/datasets/SFU.zip"
    monkeypatch.setenv("NVSLIB_MIRROR", str(tmp_path))
    assert mirrored(url) == f"{tmp_path.as_uri()}/www.tu-chemnitz.de/etit/proaut/datasets/SFU.zip"


def test_every_dataset_downloads_through_the_mirror(mirror, tmp_path):
    root = tmp_path / "data"
    for name in ("gardenspoint", "sfu", "stlucia", "corridor", "essex3in1"):
        folder = datasets.download(name, root=root)
        ds = datasets.load(name, root=root, download=False)
        assert folder == root / datasets.DATASETS[name].folder and ds.reference_paths[0].is_relative_to(root), name
    assert datasets.load("corridor", root=root).gt_hard.shape == (111, 111)
    assert not list(root.glob(".download-*"))  # no temporary folder left behind


def test_a_mirror_folder_works_like_a_server(mirror, tmp_path, monkeypatch):
    www, _ = mirror
    monkeypatch.setenv("NVSLIB_MIRROR", str(www))
    assert datasets.load("sfu", root=tmp_path / "data").n_query == N


@pytest.mark.parametrize("damage, message", [
    ("checksum", "SHA-256 .* differs from the published"),
    ("truncated", "cannot be unpacked"),
    ("html", "returned a web page instead of the file"),
])
def test_bad_downloads_give_one_clear_error_and_leave_nothing(mirror, tmp_path, damage, message):
    www, _ = mirror
    name = "corridor" if damage == "checksum" else "gardenspoint"
    spec = datasets.DATASETS[name]
    if damage == "checksum":
        path = mirror_path(www, spec.url + "query/0000005.jpg")
        path.write_bytes(path.read_bytes()[:-10])
    elif damage == "truncated":
        path = mirror_path(www, spec.url)
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    else:
        mirror_path(www, spec.url).write_text("<!DOCTYPE html><html><body>Service unavailable</body></html>")
    root = tmp_path / "data"
    with pytest.raises(DatasetError, match=message) as info:
        datasets.download(name, root=root)
    assert "\n" not in str(info.value)
    assert not (root / spec.folder).exists() and not [p for p in root.iterdir() if p.name.startswith(".")]


def test_a_pinned_checkpoint_rejects_a_wrong_file_and_keeps_nothing(mirror, tmp_path, monkeypatch):
    www, _ = mirror
    key = "patchnetvlad-mapillary-512"
    target = mirror_path(www, WEIGHTS[key].url)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(b"\x80\x02not the published file" * 100)
    monkeypatch.setenv("NVSLIB_WEIGHTS", str(tmp_path / "weights"))
    from nvslib.descriptors.weights import fetch

    with pytest.raises(WeightsError, match="SHA-256 .* differs from the published acbe2597"):
        fetch(key)
    assert not any((tmp_path / "weights").iterdir())


def test_delf_downloads_as_tf_hubs_compressed_saved_model(mirror, tmp_path, monkeypatch):
    """``hdc-delf`` fetches ``tfhub.dev/google/delf/1?tf-hub-format=compressed`` (what tensorflow_hub.resolve does)
    and unpacks it into the folder ``tensorflow_hub.load`` reads offline. (TensorFlow itself is not installed here:
    the SavedModel's contents are stand-ins; loading them needs ``pip install 'nvslib[tf]'``.)"""
    www, _ = mirror
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
        for name, data in {"saved_model.pb": b"stand-in graph", "variables/variables.index": b"idx"}.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    target = mirror_path(www, WEIGHTS["delf"].url)  # the query string is not part of the path
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(buffer.getvalue())
    monkeypatch.setenv("NVSLIB_WEIGHTS", str(tmp_path / "weights"))
    from nvslib import descriptors
    from nvslib.descriptors.weights import fetch

    assert not descriptors.get("hdc-delf").weights_present()
    folder = fetch("delf")
    assert (folder / "saved_model.pb").read_bytes() == b"stand-in graph" and (folder / "variables" / "variables.index").is_file()
    assert descriptors.get("hdc-delf").weights_present()


# ------------------------------------------------------------------ from the built wheel


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory):
    """A fresh virtual environment holding nvslib from ``pip wheel .``; its dependencies come from the test
    environment's site-packages (a path file), but not the editable nvslib, and it runs outside the source tree."""
    import sysconfig
    import zipfile

    work = tmp_path_factory.mktemp("wheel")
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


def run_installed(wheel_venv, *args, env=None):
    environment = {k: v for k, v in os.environ.items() if not k.startswith("NVSLIB_") and k != "PYTHONPATH"}
    environment.update(env or {})
    return subprocess.run([str(wheel_venv["bin"] / "nvslib"), *args], capture_output=True, text=True, timeout=600,
                          cwd=wheel_venv["cwd"], env=environment)


def test_the_wheel_carries_every_data_file_the_package_reads(wheel_venv):
    names = set(wheel_venv["names"])
    assert {"nvslib/data/corridor_sha256.txt", "nvslib/data/paper_auc.csv", "nvslib/data/corridor/LICENSE",
            "nvslib/data/corridor/README.md", "nvslib/data/corridor/ground_truth_new.npy",
            "nvslib/data/vprbench_precomputed/corridor/HOG/precomputed_data_corrected.npy"} <= names
    assert sum(n.startswith("nvslib/data/corridor/ref/") for n in names) == 111
    assert sum(n.startswith("nvslib/data/corridor/query/") for n in names) == 111


def test_the_installed_wheel_loads_the_bundled_corridor_offline(wheel_venv, tmp_path):
    where = subprocess.run([str(wheel_venv["python"]), "-c", "import nvslib; print(nvslib.__file__)"], capture_output=True,
                           text=True, cwd=wheel_venv["cwd"], check=True).stdout.strip()
    assert not Path(where).is_relative_to(REPO)  # the wheel's copy, not the source tree
    out = run_installed(wheel_venv, "evaluate", "--dataset", "corridor", "--descriptor", "sad", "--json",
                        env={"NVSLIB_OFFLINE": "1", "NVSLIB_DATA": str(tmp_path / "empty"), "NVSLIB_CACHE": str(tmp_path / "c")})
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert round(result["auc"], 4) == 0.2925 and result["n_query"] == 111


@pytest.mark.torch
def test_first_online_run_from_the_wheel(wheel_venv, mirror, tmp_path):
    """Datasets downloaded and verified through the mirror, ``evaluate`` on each with SAD, and CosPlace whose
    self-made checkpoint (gmberton's key names) downloads into the torch hub cache and loads strictly."""
    import torch

    from nvslib.descriptors.nets.geolocalization import GeoLocalizationNet

    www, url = mirror
    torch.manual_seed(0)
    net = GeoLocalizationNet(2048)
    state = net.state_dict()
    state["aggregation.1.p"].fill_(3.0)
    target = mirror_path(www, WEIGHTS["cosplace"].url)
    target.parent.mkdir(parents=True, exist_ok=True)
    torch.save(state, target)
    env = {"NVSLIB_MIRROR": url, "NVSLIB_DATA": str(tmp_path / "data"), "NVSLIB_CACHE": str(tmp_path / "cache"),
           "TORCH_HOME": str(tmp_path / "torch"), "HF_HUB_OFFLINE": "1"}
    names = ["gardenspoint", "sfu", "stlucia", "corridor", "essex3in1"]
    out = run_installed(wheel_venv, "datasets", "--download", *names, env=env)
    assert out.returncode == 0, out.stderr
    assert all(f"downloaded {n} into {tmp_path / 'data'}" in out.stdout for n in names), out.stdout
    for name in names:
        out = run_installed(wheel_venv, "evaluate", "--dataset", name, "--descriptor", "sad", "--json", env=env)
        assert out.returncode == 0, (name, out.stderr)
        assert json.loads(out.stdout.strip().splitlines()[-1])["n_query"] == (111 if name == "corridor" else N)
    out = run_installed(wheel_venv, "evaluate", "--dataset", "essex3in1", "--descriptor", "cosplace", "--json", env=env)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "torch" / "hub" / "checkpoints" / WEIGHTS["cosplace"].filename).is_file()
    assert 0.0 <= json.loads(out.stdout.strip().splitlines()[-1])["auc"] <= 1.0
    np.testing.assert_equal(out.stderr.count("Traceback"), 0)


@pytest.mark.torch
def test_hdc_delf_from_the_wheel_downloads_and_loads_through_tensorflow_hub(wheel_venv, mirror, tmp_path):
    """The mirror serves a self-made SavedModel with DELF's signature as TF Hub's compressed archive at
    ``tfhub.dev/google/delf/1``; the installed wheel's ``evaluate --descriptor hdc-delf`` downloads it, unpacks
    it into the weights folder and runs it through ``tensorflow_hub.load``."""
    pytest.importorskip("tensorflow_hub", reason="the tf extra (make setup installs it)")
    from delf_standin import delf_standin_archive

    www, url = mirror
    target = mirror_path(www, WEIGHTS["delf"].url)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(delf_standin_archive(tmp_path / "scratch"))
    env = {"NVSLIB_MIRROR": url, "NVSLIB_DATA": str(tmp_path / "data"), "NVSLIB_CACHE": str(tmp_path / "cache"),
           "NVSLIB_WEIGHTS": str(tmp_path / "weights"), "TF_CPP_MIN_LOG_LEVEL": "2"}
    out = run_installed(wheel_venv, "evaluate", "--dataset", "essex3in1", "--descriptor", "hdc-delf", "--json", env=env)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "weights" / WEIGHTS["delf"].filename / "saved_model.pb").is_file()
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["n_query"] == N and 0.0 <= result["auc"] <= 1.0
    assert "Traceback" not in out.stderr
