"""Dataset loaders on fixture trees in each native layout, downloads over loopback."""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import http.server
import threading

import numpy as np
import pytest
from conftest import make_corridor, make_gardenspoint, write_images, zip_tree

from nvslib import datasets
from nvslib.errors import ConfigError, DatasetError


@pytest.mark.parametrize(
    "name,n_ref_dir",
    [("gardenspoint", "day_right"), ("sfu", "dry"), ("stlucia", "100909_0845"), ("corridor", "ref"), ("essex3in1", "reference_combined")],
)
def test_every_layout_loads(fixture_root, name, n_ref_dir):
    ds = datasets.load(name, root=fixture_root, download=False)
    assert ds.n_reference == ds.n_query == 12
    assert ds.gt_hard.shape == ds.gt_soft.shape == (12, 12)
    assert ds.gt_hard.dtype == bool and ds.gt_soft.dtype == bool
    assert ds.reference_paths[0].parent.name == n_ref_dir
    img = ds.query_image(3)
    assert img.dtype == np.uint8 and img.shape == (48, 64, 3)


def test_names_are_case_insensitive(fixture_root):
    assert datasets.load("GardensPoint", root=fixture_root).name == "gardenspoint"
    assert datasets.load("ESSEX3IN1", root=fixture_root).name == "essex3in1"


def test_identity_ground_truth_with_8_row_tolerance(fixture_root):
    ds = datasets.load("gardenspoint", root=fixture_root)
    assert np.array_equal(ds.gt_hard, np.eye(12, dtype=bool))
    # column 5 tolerates rows 0..11 within +/-8 -> rows 0..11 clipped: 0..11 (all); column 0 -> rows 0..8
    assert ds.gt_soft[:, 0].tolist() == [True] * 9 + [False] * 3
    assert ds.gt_soft[:, 11].tolist() == [False] * 3 + [True] * 9


def test_gt_npz_is_read_not_recomputed(fixture_root):
    ds = datasets.load("stlucia", root=fixture_root)
    assert ds.gt_soft.sum() == 12 + 2 * 11  # the fixture's +/-1 band, not the +/-8 rule


def test_vprbench_ground_truth(fixture_root):
    ds = datasets.load("corridor", root=fixture_root)
    assert ds.gt_hard[:, 0].tolist() == [True, True, True] + [False] * 9  # matches [0, 1, 2]
    assert ds.gt_hard[:, 6].sum() == 5
    assert ds.gt_soft[:, 0].sum() == 11  # rows 0..2 dilated by 8 -> 0..10


def test_numeric_stems_sort_by_value(tmp_path):
    folder = tmp_path / "ESSEX3IN1"
    names = [f"{i}.jpg" for i in (0, 1, 2, 9, 10, 11)]
    write_images(folder / "reference_combined", names, seed=1)
    write_images(folder / "query_combined", names, seed=2)
    ds = datasets.load("essex3in1", root=tmp_path)
    assert [p.stem for p in ds.reference_paths] == ["0", "1", "2", "9", "10", "11"]


def test_available_names_and_present_says_which_are_on_disk(fixture_root, tmp_path):
    """``available()`` is the registered names, as the descriptor and synthesizer registries' are; ``present()``
    maps each to whether it is on disk."""
    from nvslib import descriptors, synthesis

    for registry in (datasets, descriptors, synthesis):
        names = registry.available()
        assert isinstance(names, list) and names and all(isinstance(n, str) for n in names)
    assert datasets.available() == list(datasets.present(fixture_root))
    present = datasets.present(fixture_root)
    assert all(present[name] for name in ("gardenspoint", "sfu", "stlucia", "corridor", "essex3in1"))
    assert not present["rendered"]  # generated on first load, not part of the fixture tree
    empty = datasets.present(tmp_path / "empty")
    assert empty["corridor"]  # bundled with the package
    assert not any(v for k, v in empty.items() if k != "corridor")


def test_data_root_copy_wins_over_the_bundled_one(fixture_root):
    ds = datasets.load("corridor", root=fixture_root)
    assert ds.n_query == 12 and ds.reference_paths[0].is_relative_to(fixture_root)
    assert not datasets.DATASETS["corridor"].is_bundled_copy(fixture_root)


def test_unknown_dataset_name():
    with pytest.raises(ConfigError, match="unknown dataset 'tokyo'.*gardenspoint"):
        datasets.load("tokyo")


def test_missing_dataset_without_download(tmp_path):
    with pytest.raises(DatasetError, match=r"not present: put the .*GardensPoint.*tu-chemnitz"):
        datasets.load("gardenspoint", root=tmp_path, download=False)


def test_offline_environment_blocks_download(tmp_path, monkeypatch):
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    with pytest.raises(DatasetError, match="not present"):
        datasets.load("essex3in1", root=tmp_path)


def test_non_image_file_is_named(fixture_root):
    bad = fixture_root / "Corridor" / "query" / "0000004.jpg"
    bad.write_bytes(b"this is not a jpeg")
    with pytest.raises(DatasetError, match="0000004.jpg"):
        datasets.load("corridor", root=fixture_root)


def test_truncated_image_is_named_on_access(fixture_root):
    path = fixture_root / "Corridor" / "ref" / "0000007.jpg"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) * 2 // 3])
    ds = datasets.load("corridor", root=fixture_root)  # header is intact
    with pytest.raises(DatasetError, match="0000007.jpg"):
        ds.reference_image(7)
    with pytest.raises(DatasetError, match="0000007.jpg"):
        ds.validate()


def test_ground_truth_of_wrong_shape(fixture_root):
    folder = fixture_root / "SFU"
    np.savez(folder / "GT.npz", GThard=np.eye(11, dtype=bool), GTsoft=np.eye(11, dtype=bool))
    with pytest.raises(DatasetError, match=r"gt_hard has shape \(11, 11\).*12 reference and 12 query"):
        datasets.load("sfu", root=fixture_root)


def test_vprbench_index_out_of_range(fixture_root):
    folder = fixture_root / "Corridor"
    rows = np.load(folder / "ground_truth_new.npy", allow_pickle=True)
    rows[3, 1] = [40]
    np.save(folder / "ground_truth_new.npy", rows, allow_pickle=True)
    with pytest.raises(DatasetError, match="ground_truth_new.npy.*outside"):
        datasets.load("corridor", root=fixture_root)


def test_identity_needs_equal_counts(fixture_root):
    (fixture_root / "GardensPoint" / "night_right" / "Image011.jpg").unlink()
    with pytest.raises(DatasetError, match="12 reference and 11 query"):
        datasets.load("gardenspoint", root=fixture_root)


# ------------------------------------------------------------------ downloads


@pytest.fixture
def http_server(tmp_path, allow_downloads):
    """Serve ``tmp_path / 'www'`` on a loopback port for the duration of a test."""
    www = tmp_path / "www"
    www.mkdir()
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(www))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield www, f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def _register(monkeypatch, name, **changes):
    spec = dataclasses.replace(datasets.DATASETS[name], **changes)
    monkeypatch.setitem(datasets.DATASETS, name, spec)
    return spec


def test_archive_download_unpacks_and_loads(tmp_path, http_server, monkeypatch):
    www, url = http_server
    source_tree = make_gardenspoint(tmp_path / "src", n=10)
    archive = zip_tree(source_tree, www / "GardensPoint_Walking.zip", top="GardensPoint_Walking")
    digest = hashlib.sha256(archive.read_bytes()).hexdigest()
    _register(monkeypatch, "gardenspoint", source=datasets.ArchiveSource(f"{url}/GardensPoint_Walking.zip", digest))
    root = tmp_path / "data"
    ds = datasets.load("gardenspoint", root=root)
    assert ds.n_query == 10 and (root / "GardensPoint" / "day_left").is_dir()
    assert not [p for p in root.iterdir() if p.name.startswith(".download-")]


def test_archive_checksum_mismatch_is_reported(tmp_path, http_server, monkeypatch):
    www, url = http_server
    zip_tree(make_gardenspoint(tmp_path / "src", n=4), www / "gp.zip", top="x")
    _register(monkeypatch, "gardenspoint", source=datasets.ArchiveSource(f"{url}/gp.zip", "0" * 64))
    with pytest.raises(DatasetError, match="could not download dataset 'gardenspoint'.*put the"):
        datasets.load("gardenspoint", root=tmp_path / "data")
    assert not (tmp_path / "data" / "GardensPoint").exists()


def test_unreachable_server_gives_manual_instructions(tmp_path, monkeypatch):
    monkeypatch.delenv("NVSLIB_OFFLINE", raising=False)
    _register(monkeypatch, "sfu", source=datasets.ArchiveSource("http://127.0.0.1:9/SFU.zip"))
    with pytest.raises(DatasetError, match=r"could not download dataset 'sfu'.*dry/ \(reference\)"):
        datasets.load("sfu", root=tmp_path / "data")


def test_file_list_download_verifies_each_file(tmp_path, http_server, monkeypatch):
    www, url = http_server
    tree = make_corridor(www, n=6)  # www/Corridor/...
    registry = tmp_path / "registry.txt"
    lines = [f"{p.relative_to(tree)} {hashlib.sha256(p.read_bytes()).hexdigest()}" for p in sorted(tree.rglob("*")) if p.is_file()]
    registry.write_text("# test registry\n" + "\n".join(lines) + "\n")
    _register(monkeypatch, "corridor", bundled=None, source=datasets.FileListSource(f"{url}/Corridor/", str(registry)))
    ds = datasets.load("corridor", root=tmp_path / "data")
    assert ds.gt_hard.shape == (6, 6)


def test_bundled_corridor_matches_the_shipped_sha256_list(monkeypatch, tmp_path):
    """Corridor ships with the package, every file as its SHA-256 list says, and loads with no data root."""
    monkeypatch.setenv("NVSLIB_DATA", str(tmp_path / "empty"))
    spec = datasets.DATASETS["corridor"]
    folder = spec.bundled_path()
    assert folder is not None and spec.path() == folder and spec.is_bundled_copy()
    assert (folder / "LICENSE").read_text().startswith("MIT License") and "Milford" in (folder / "README.md").read_text()
    assert datasets.load("corridor").gt_hard.shape == (111, 111)
    registry = datasets.DATASETS["corridor"].source.registry()
    assert len(registry) == 223
    for name, digest in registry.items():
        assert hashlib.sha256((folder / name).read_bytes()).hexdigest() == digest, name


def test_real_corridor_shape_and_rule(corridor):
    assert corridor.gt_hard.shape == (111, 111)
    assert corridor.gt_hard[:, 0].nonzero()[0].tolist() == [0, 1, 2]
    assert corridor.gt_soft[:, 0].nonzero()[0].tolist() == list(range(11))
    assert [p.name for p in corridor.reference_paths[:2]] == ["0000000.jpg", "0000001.jpg"]


def test_sfu_soft_ground_truth_follows_the_papers_loader(fixture_root):
    """SFU: GThard from GT.npz, GTsoft recomputed as GThard dilated by +/-8 rows (the paper's SFUDataset.load),
    although the file's GTsoft (+/-1 row in the fixture) differs; StLucia keeps its file's GTsoft."""
    with np.load(fixture_root / "SFU" / "GT.npz") as data:
        file_soft = data["GTsoft"].astype(bool)
    sfu = datasets.load("sfu", root=fixture_root)
    assert not np.array_equal(file_soft, sfu.gt_soft)
    assert np.array_equal(sfu.gt_soft, datasets.dilate_rows(sfu.gt_hard))
    assert sfu.gt_soft[:, 0].nonzero()[0].tolist() == list(range(9))  # rows 0..8 for query 0
    stlucia = datasets.load("stlucia", root=fixture_root)
    with np.load(fixture_root / "StLucia_small" / "GT.npz") as data:
        assert np.array_equal(stlucia.gt_soft, data["GTsoft"].astype(bool))


def test_every_dataset_states_its_ground_truth_rule_and_source():
    for spec in datasets.DATASETS.values():
        assert spec.ground_truth_rule and spec.label and spec.url, spec.name
    assert "SFUDataset.load" in datasets.DATASETS["sfu"].ground_truth_rule
