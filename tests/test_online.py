"""A user's first online run, rehearsed on loopback: every dataset source and every weights file of the registry
through ``$NVSLIB_MIRROR``, from nvslib installed as a wheel (not editable, no source tree on the path).

The mirror serves, at the real URL paths of the registry (``<mirror>/<host>/<path>``): the three TU Chemnitz
archives and ESSEX3IN1's GitHub archive as zips of fixture trees in their native layouts, Corridor's raw files
(the real ones: their SHA-256 are pinned), and self-made checkpoints in the upstream layouts and picklings for
every learned descriptor (torchvision's AlexNet file, gmberton's GeoLocalizationNet files, Patch-NetVLAD's three
training-script checkpoints, MegaLoc's safetensors, BoQ's two files, SALAD's Lightning checkpoint, DELF as TF
Hub's compressed SavedModel). Damaged downloads (a wrong checksum, a truncated archive, an HTML page) each give
one clear error and leave nothing behind.
"""

from __future__ import annotations

import functools
import http.server
import io
import json
import shutil
import subprocess
import tarfile
import threading
from pathlib import Path
from urllib.parse import urlsplit

import numpy as np
import pytest
from conftest import build_wheel_venv, make_essex, make_gardenspoint, make_npz_dataset, run_installed, zip_tree

from nvslib import datasets
from nvslib.descriptors.weights import WEIGHTS
from nvslib.errors import DatasetError, WeightsError

REPO = Path(__file__).resolve().parents[1]
N = 4  # places per fixture dataset


def mirror_path(www: Path, url: str) -> Path:
    parts = urlsplit(url)
    return www / parts.netloc / parts.path.lstrip("/")


def essex_paper_gt() -> dict[str, np.ndarray]:
    """A stand-in for the paper's images/ESSEX3IN1/GT_original.npz at the fixture's size: more columns than queries
    (the loader cuts them) and a GTsoft that is not +/-8 rows (so reading it as stored is visible)."""
    hard = np.zeros((N, N + 2), bool)
    hard[np.arange(N), np.arange(N)] = True
    soft = np.abs(np.arange(N)[:, None] - np.arange(N + 2)[None]) <= 1
    return {"GThard": hard, "GTsoft": soft}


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
    gt = mirror_path(www, datasets.ESSEX3IN1_GT_URL)  # the paper's ESSEX3IN1 ground truth, at its raw-file URL's path
    gt.parent.mkdir(parents=True, exist_ok=True)
    np.savez(gt, **essex_paper_gt())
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


def test_essex3in1_reads_the_papers_ground_truth_as_stored_and_says_so_when_it_cannot(mirror, tmp_path, monkeypatch):
    """Online: the paper's GT_original.npz is downloaded beside the images and read as its loader reads it (rows the
    references, columns cut to the queries, GThard and GTsoft as stored). Offline: one line, VPR-Bench's identity
    with +/-8 rows, and a note for the provenance box."""
    import warnings

    root = tmp_path / "data"
    datasets.download("essex3in1", root=root)
    ds = datasets.load("essex3in1", root=root)
    stored = essex_paper_gt()
    assert (root / "ESSEX3IN1" / "GT_original.npz").is_file() and ds.ground_truth_note == ""
    np.testing.assert_array_equal(ds.gt_hard, stored["GThard"][:, :N])
    np.testing.assert_array_equal(ds.gt_soft, stored["GTsoft"][:, :N])
    (root / "ESSEX3IN1" / "GT_original.npz").unlink()
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        offline = [datasets.load("essex3in1", root=root) for _ in range(3)]
    said = [str(w.message) for w in caught if "ground truth" in str(w.message)]
    assert len(said) == 1 and "not the paper's ground truth" in said[0], said
    assert offline[0].gt_soft.all() and "not the paper's ground truth" in offline[0].ground_truth_note  # +/-8 rows of 4
    from nvslib import book

    assert "not the paper&#x27;s ground truth" in book.what_made_this(offline[:1], {}, None, {}).data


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


@pytest.mark.torch
@pytest.mark.parametrize("damage, message", [
    ("html", "returned a web page instead of the file"),
    ("truncated", "cannot read checkpoint .*ResNet50_2048_cosplace.pth: .*delete it to download it again"),
])
def test_a_damaged_checkpoint_without_a_published_checksum_gets_one_clear_error(mirror, tmp_path, monkeypatch, damage,
                                                                               message):
    """CosPlace publishes no checksum: an HTML page in place of the file is refused on download (nothing is kept),
    and a file cut short is refused on loading, with the file named and what to do."""
    import torch

    from nvslib import descriptors
    from nvslib.descriptors.nets.geolocalization import GeoLocalizationNet

    www, _ = mirror
    target = mirror_path(www, WEIGHTS["cosplace"].url)
    target.parent.mkdir(parents=True, exist_ok=True)
    if damage == "html":
        target.write_text("<!DOCTYPE html><html><body>Rate limit exceeded</body></html>")
    else:
        buffer = io.BytesIO()
        torch.save(GeoLocalizationNet(2048).state_dict(), buffer)
        target.write_bytes(buffer.getvalue()[: len(buffer.getvalue()) // 3])
    monkeypatch.setenv("NVSLIB_WEIGHTS", str(tmp_path / "weights"))
    with pytest.raises(WeightsError, match=message) as info:
        descriptors.get("cosplace").describe([np.zeros((48, 64, 3), np.uint8)])
    assert "\n" not in str(info.value)
    kept = sorted(p.name for p in (tmp_path / "weights").iterdir()) if (tmp_path / "weights").exists() else []
    assert kept == ([] if damage == "html" else [WEIGHTS["cosplace"].filename])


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
    return build_wheel_venv(tmp_path_factory.mktemp("wheel"))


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


def test_first_online_run_from_the_wheel(wheel_venv, mirror, tmp_path):
    """Every dataset downloaded and verified through the mirror by the installed wheel, and ``evaluate`` on each with SAD."""
    www, url = mirror
    env = {"NVSLIB_MIRROR": url, "NVSLIB_DATA": str(tmp_path / "data"), "NVSLIB_CACHE": str(tmp_path / "cache")}
    names = ["gardenspoint", "sfu", "stlucia", "corridor", "essex3in1"]
    out = run_installed(wheel_venv, "datasets", "--download", *names, env=env)
    assert out.returncode == 0, out.stderr
    assert all(f"downloaded {n} into {tmp_path / 'data'}" in out.stdout for n in names), out.stdout
    print(out.stdout)
    for name in names:
        out = run_installed(wheel_venv, "evaluate", "--dataset", name, "--descriptor", "sad", "--json", env=env)
        assert out.returncode == 0, (name, out.stderr)
        assert "not the paper's ground truth" not in out.stderr, out.stderr  # ESSEX3IN1: the paper's file, downloaded
        result = json.loads(out.stdout.strip().splitlines()[-1])
        assert result["n_query"] == (111 if name == "corridor" else N)
        print(f"{name}: sad AUC {result['auc']:.4f} over {result['n_query']} queries")
    assert (tmp_path / "data" / "ESSEX3IN1" / "GT_original.npz").read_bytes() == mirror_path(www, datasets.ESSEX3IN1_GT_URL).read_bytes()


# ------------------------------------------------------------------ every learned descriptor, from the wheel

# (descriptor, options, checkpoint, dataset). The descriptors whose backbones run at 480x640 or 384x384 (ResNet-50,
# VGG-16: 2-4 s an image on 2 cores) are evaluated on the 4-place ESSEX3IN1 fixture; the others on Corridor.
LEARNED_RUNS = [
    ("alexnet", {}, "alexnet", "corridor"),
    ("cosplace", {}, "cosplace", "essex3in1"),
    ("eigenplaces", {}, "eigenplaces", "essex3in1"),
    ("netvlad", {}, "patchnetvlad-mapillary-512", "essex3in1"),
    ("netvlad", {"model": "mapillary-4096"}, "patchnetvlad-mapillary-4096", "essex3in1"),
    ("netvlad", {"model": "pittsburgh-4096"}, "patchnetvlad-pittsburgh-4096", "essex3in1"),
    ("patchnetvlad", {}, "patchnetvlad-mapillary-512", "essex3in1"),
    ("megaloc", {}, "megaloc", "corridor"),
    ("boq", {"backbone": "dinov2"}, "boq-dinov2", "corridor"),
    ("boq", {"backbone": "resnet50"}, "boq-resnet50", "essex3in1"),
    ("salad", {}, "salad", "corridor"),
    ("hdc-delf", {}, "delf", "corridor"),
]

# The installed wheel's CLI, with the registry's expected digests (and, for the ViT checkpoints made at reduced
# width, the expected release shapes) set to the stand-in files': a self-made file cannot have the published
# SHA-256. Everything else is the wheel's own path: the mirror URL, the download and its digest check (pooch),
# the file's place, strict loading, evaluation.
DRIVER = """
import dataclasses, json, os, sys
from nvslib.descriptors import weights
for key, change in json.loads(os.environ["STAND_IN_ENTRIES"]).items():
    weights.WEIGHTS[key] = dataclasses.replace(weights.WEIGHTS[key], **change)
from nvslib.cli import main
sys.exit(main(sys.argv[1:]))
"""


def stand_in_checkpoints(www: Path, scratch: Path) -> dict[str, dict]:
    """Self-made checkpoints at the real URL paths, in the upstream layouts and picklings: torchvision's AlexNet
    state dict; gmberton's GeoLocalizationNet state dicts; Patch-NetVLAD's training-script checkpoints (16 clusters
    for the Mapillary pair, 64 for Pittsburgh); MegaLoc's safetensors; BoQ's state dicts; SALAD's Lightning
    ``.ckpt``; DELF as TF Hub's compressed SavedModel. The ViTs are at width 128 with 2 blocks (the networks read
    their shapes from the file); every other network is full size. Returns the registry changes each needs."""
    import torch
    import torchvision
    from delf_standin import delf_standin_archive
    from safetensors.torch import save_file
    from test_modern import tiny_state
    from test_upstream import random_pnv_state, save_checkpoint

    from nvslib.cache import file_hash
    from nvslib.descriptors.nets.geolocalization import GeoLocalizationNet

    def target(key):
        path = mirror_path(www, WEIGHTS[key].url)
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    torch.manual_seed(0)
    torch.save(torchvision.models.alexnet(weights=None).state_dict(), target("alexnet"))
    for seed, key in enumerate(("cosplace", "eigenplaces")):
        torch.manual_seed(seed)
        state = GeoLocalizationNet(2048).state_dict()
        state["aggregation.1.p"].fill_(3.0)
        torch.save(state, target(key))
    for key, clusters, pcs in (("patchnetvlad-mapillary-512", 16, 512), ("patchnetvlad-mapillary-4096", 16, 4096),
                               ("patchnetvlad-pittsburgh-4096", 64, 4096)):
        save_checkpoint(random_pnv_state(clusters, pcs), target(key))
    tiny = {key: tiny_state(key) for key in ("megaloc", "boq-dinov2", "boq-resnet50", "salad")}
    save_file({k: v.contiguous() for k, v in tiny["megaloc"].items()}, str(target("megaloc")))
    torch.save(tiny["boq-dinov2"], target("boq-dinov2"))
    torch.save(tiny["boq-resnet50"], target("boq-resnet50"))
    torch.save({"epoch": 3, "global_step": 1200, "pytorch-lightning_version": "2.1.0", "state_dict": tiny["salad"]},
               target("salad"))
    target("delf").write_bytes(delf_standin_archive(scratch / "delf"))
    changes = {}
    for key, entry in WEIGHTS.items():
        change = {}
        digest = file_hash(target(key))
        if entry.sha256:
            change["sha256"] = digest
        if entry.sha256_prefix:
            change["sha256_prefix"] = digest[: len(entry.sha256_prefix)]
        if key in tiny:
            change["shapes"] = {name: str(tuple(tiny[key][name].shape)) for name in entry.shapes}
        if change:
            changes[key] = change
    return changes


@pytest.mark.torch
def test_every_learned_descriptor_downloads_and_evaluates_from_the_wheel(wheel_venv, mirror, tmp_path):
    """The rehearsal of a user's first run with every learned descriptor: the installed wheel downloads each
    checkpoint through the mirror into the torch hub cache, checks its digest, loads it strictly (a checkpoint
    that does not fit is one error, a failure here) and ``evaluate`` prints the result."""
    pytest.importorskip("tensorflow_hub", reason="the tf extra (make setup installs it)")
    www, url = mirror
    changes = stand_in_checkpoints(www, tmp_path / "scratch")
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    env = {"NVSLIB_MIRROR": url, "NVSLIB_DATA": str(tmp_path / "data"), "NVSLIB_CACHE": str(tmp_path / "cache"),
           "TORCH_HOME": str(tmp_path / "torch"), "HF_HUB_OFFLINE": "1", "TF_CPP_MIN_LOG_LEVEL": "2",
           "STAND_IN_ENTRIES": json.dumps(changes)}
    checkpoints = tmp_path / "torch" / "hub" / "checkpoints"
    report = []
    for name, options, key, dataset in LEARNED_RUNS:
        args = ["evaluate", "--dataset", dataset, "--descriptor", name, "--json"]
        for option, value in options.items():
            args += ["--descriptor-option", f"{option}={value}"]
        out = run_installed(wheel_venv, *args, env=env, program=[str(wheel_venv["python"]), str(driver)], timeout=900)
        assert out.returncode == 0, (name, options, out.stderr[-3000:])
        assert "Traceback" not in out.stderr
        result = json.loads(out.stdout.strip().splitlines()[-1])
        assert result["n_query"] == (111 if dataset == "corridor" else N) and 0.0 <= result["auc"] <= 1.0
        landed = checkpoints / WEIGHTS[key].filename
        assert landed.exists(), (key, sorted(p.name for p in checkpoints.iterdir()))
        size = sum(f.stat().st_size for f in landed.rglob("*")) if landed.is_dir() else landed.stat().st_size
        entry = WEIGHTS[key]
        digest = ("published SHA-256" if entry.sha256 else "published prefix" if entry.sha256_prefix else "none published")
        where = urlsplit(entry.url)
        report.append(f"{name} {options or ''} <- {where.netloc}{where.path} ({size / 2**20:.1f} MiB; digest: {digest}): "
                      f"{dataset} AUC {result['auc']:.4f}, {result['n_query']} queries, {result['seconds']:.1f} s")
    print("\n".join(report))
    assert {run[2] for run in LEARNED_RUNS} == set(WEIGHTS)  # every checkpoint of the registry was served and loaded
