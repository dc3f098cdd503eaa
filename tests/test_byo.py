"""Bring your own data: dataset folders in VPR-methods-evaluation's layout and with an nvslib.yml, from the library
and the command line; the grid from the command line."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from nvslib import datasets, descriptors, experiment, metrics
from nvslib.errors import DatasetError


def nvslib(*args, env=None):
    return subprocess.run([sys.executable, "-m", "nvslib.cli", *args], capture_output=True, text=True, timeout=600, env=env)


def utm_name(i: int) -> str:
    """Place ``i`` 10 m east of place ``i - 1`` on a line: within 25 m of places i-2 .. i+2 (Corridor's own ±2 frames)."""
    return f"@{500000 + 10 * i:.2f}@{4100000:.2f}@33@S@{i:03d}@.jpg"


@pytest.fixture
def vpr_methods_folder(tmp_path, corridor) -> Path:
    """Corridor's images in VPR-methods-evaluation's layout, in sub-folders (found recursively), UTM in the names."""
    root = tmp_path / "corridor-utm"
    for side, paths in (("database", corridor.reference_paths), ("queries", corridor.query_paths)):
        for i, path in enumerate(paths):
            target = root / side / f"part{i // 50}" / utm_name(i)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, target)
    return root


def test_a_vpr_methods_folder_evaluates_with_the_ground_truth_its_utm_gives(vpr_methods_folder, corridor):
    """25 m on places 10 m apart is Corridor's own ±2-frame ground truth; soft = hard (nvslib's choice without a
    soft radius). The CLI's AUC is the library's for that ground truth on Corridor's own similarities."""
    ds = datasets.load(vpr_methods_folder)
    assert (ds.n_reference, ds.n_query) == (111, 111) and ds.name == "corridor-utm"
    order = [int(p.name.split("@")[5]) for p in ds.reference_paths]  # sorted by path, as upstream
    np.testing.assert_array_equal(ds.gt_hard, corridor.gt_hard[np.ix_(order, order)])
    np.testing.assert_array_equal(ds.gt_soft, ds.gt_hard)
    S = experiment.similarity_matrix(corridor, descriptors.get("sad"), progress=False)
    expected = metrics.summary(S, corridor.gt_hard, corridor.gt_hard)
    out = nvslib("evaluate", "--dataset", str(vpr_methods_folder), "--descriptor", "sad", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["auc"] == pytest.approx(expected["auc"], abs=1e-12) and result["recall@1"] == pytest.approx(expected["recall@1"])
    wider = datasets.load(vpr_methods_folder, positive_dist_threshold=10, soft_dist_threshold=30)
    assert wider.gt_hard.sum() == 111 + 2 * 110 and wider.gt_soft.sum() == 111 + 2 * (110 + 109 + 108)


def test_a_listing_beside_the_folder_is_honoured(vpr_methods_folder):
    database = vpr_methods_folder / "database"
    listed = sorted(str(p.relative_to(database)) for p in database.rglob("*.jpg"))[:40]
    (vpr_methods_folder / "database_images_paths.txt").write_text("\n".join(listed) + "\n")
    ds = datasets.load(vpr_methods_folder)
    assert ds.n_reference == 40 and [str(p.relative_to(database)) for p in ds.reference_paths] == listed
    (vpr_methods_folder / "database_images_paths.txt").write_text("part9/missing.jpg\n")
    with pytest.raises(DatasetError, match="missing.jpg"):
        datasets.load(vpr_methods_folder)


def test_a_broken_image_or_a_name_without_utm_is_one_line_naming_the_file(vpr_methods_folder):
    query = next((vpr_methods_folder / "queries").rglob("*.jpg"))
    query.write_bytes(b"not a jpeg")
    out = nvslib("evaluate", "--dataset", str(vpr_methods_folder), "--descriptor", "sad")
    assert out.returncode == 2 and out.stderr.count("\n") == 1 and query.name in out.stderr
    query.unlink()
    (query.parent / "no-coordinates.jpg").write_bytes((vpr_methods_folder / "database" / "part0" / utm_name(0)).read_bytes())
    out = nvslib("evaluate", "--dataset", str(vpr_methods_folder), "--descriptor", "sad")
    assert out.returncode == 2 and "no-coordinates.jpg" in out.stderr and "@utm_east@utm_north" in out.stderr
    assert "Traceback" not in out.stderr


def yaml_folder(tmp_path: Path, corridor, spec: dict) -> Path:
    root = tmp_path / "mine"
    for side, paths in (("ref", corridor.reference_paths), ("qry", corridor.query_paths)):
        (root / side).mkdir(parents=True)
        for path in paths:
            shutil.copyfile(path, root / side / path.name)
    (root / "nvslib.yml").write_text(yaml.safe_dump(spec))
    return root


def test_an_nvslib_yml_folder_evaluates_and_datasets_check_describes_it(tmp_path, corridor):
    root = yaml_folder(tmp_path, corridor, {"reference": "ref", "query": "qry", "ground_truth": {"frame-for-frame": {"soft_rows": 2}},
                                            "scene": {"depth": "box", "depth_options": {"width": 2.0, "height": 2.6}}})
    ds = datasets.load(root)
    np.testing.assert_array_equal(ds.gt_hard, np.eye(111, dtype=bool))
    assert ds.gt_soft.sum() == 111 + 2 * (110 + 109) and ds.scene.depth == "box"
    out = nvslib("evaluate", "--dataset", str(root), "--descriptor", "sad", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1])["auc"] == pytest.approx(experiment.evaluate(ds, descriptors.get("sad"), progress=False)["auc"])
    out = nvslib("datasets", "--check", str(root))
    assert out.returncode == 0, out.stderr
    assert "references: 111" in out.stdout and "image sizes: {'160x120': 222}" in out.stdout
    assert "queries without a match: 0" in out.stdout and "problems: none" in out.stdout
    print(out.stdout)


def test_vprbench_ground_truth_in_a_users_folder_is_read_only_when_trusted(tmp_path, corridor):
    spec = {"reference": "ref", "query": "qry", "ground_truth": {"vprbench": "ground_truth_new.npy", "soft_rows": 8}}
    root = yaml_folder(tmp_path, corridor, spec)
    shutil.copyfile(corridor.reference_paths[0].parent.parent / "ground_truth_new.npy", root / "ground_truth_new.npy")
    with pytest.raises(DatasetError, match="pickled.*trusted: true"):
        datasets.load(root)
    (root / "nvslib.yml").write_text(yaml.safe_dump({**spec, "trusted": True}))
    ds = datasets.load(root)
    np.testing.assert_array_equal(ds.gt_hard, corridor.gt_hard)
    np.testing.assert_array_equal(ds.gt_soft, corridor.gt_soft)


@pytest.mark.parametrize("spec, message", [
    ({"reference": "ref", "query": "qry", "ground_truth": {"matrix": "gt.npy"}}, "gt.npy"),
    ({"reference": "ref", "query": "qry", "ground_truth": {"guess": 1}}, "names one rule of frame-for-frame"),
    ({"reference": "nowhere", "query": "qry", "ground_truth": {"frame-for-frame": {}}}, "finds no image"),
    ({"reference": "ref", "query": "qry", "ground_truth": {"frame-for-frame": {}}, "scene": {"depth": "cave"}}, "scene"),
])
def test_a_bad_nvslib_yml_is_one_clear_error(tmp_path, corridor, spec, message):
    root = yaml_folder(tmp_path, corridor, spec)
    if "matrix" in spec["ground_truth"]:
        np.save(root / "gt.npy", np.eye(5, dtype=bool))  # the wrong shape
    with pytest.raises(DatasetError, match=message):
        datasets.load(root)


def test_a_folder_in_neither_layout_says_what_it_needs(tmp_path):
    (tmp_path / "photos").mkdir()
    with pytest.raises(DatasetError, match="neither layout.*nvslib.yml.*database/ and queries/"):
        datasets.load(tmp_path / "photos")
    out = nvslib("evaluate", "--dataset", str(tmp_path / "photos"), "--descriptor", "sad")
    assert out.returncode == 2 and "not a dataset folder" in out.stderr


def test_the_grid_from_the_command_line(tmp_path, corridor):
    """Two cells (two seeds) of SAD on Corridor: the summary printed, every row written as CSV and as Parquet,
    the rows the library's grid gives."""
    out = nvslib("grid", "--dataset", "corridor", "--descriptor", "sad", "--k", "10", "--level", "small", "--seed", "0", "1",
                 "--out", str(tmp_path / "grid.csv"))
    assert out.returncode == 0, out.stderr
    assert "AUC change against the base case" in out.stdout and "corridor" in out.stdout
    rows = pd.read_csv(tmp_path / "grid.csv")
    library = experiment.run_grid([corridor], [descriptors.get("sad")], __import__("nvslib").synthesis.get("warp"), ks=[10],
                                  levels=["small"], seeds=[0, 1], progress=False)
    np.testing.assert_allclose(rows.delta_auc, library.delta_auc)
    out = nvslib("grid", "--dataset", "corridor", "--descriptor", "sad", "--k", "10", "--level", "small", "--out",
                 str(tmp_path / "grid.parquet"))
    assert out.returncode == 0, out.stderr
    assert len(pd.read_parquet(tmp_path / "grid.parquet")) == 1


@pytest.mark.parametrize("args, message", [
    (["--dataset", "tokyo", "--descriptor", "sad"], "unknown dataset 'tokyo'"),
    (["--dataset", "corridor", "--descriptor", "vlad"], "unknown descriptor 'vlad'"),
    (["--dataset", "corridor", "--descriptor", "sad", "--level", "huge"], "unknown level 'huge'"),
    (["--dataset", "corridor", "--descriptor", "sad", "--k", "500"], "cannot inject k=500"),
    (["--dataset", "corridor", "--descriptor", "sad", "--target", "both"], "target must be"),
    (["--dataset", "corridor", "--descriptor", "sad", "--out", "grid.xlsx"], "CSV \\(.csv\\) or Parquet"),
])
def test_the_grid_command_checks_everything_first(args, message):
    out = nvslib("grid", *args)
    assert out.returncode == 2 and message and out.stderr.count("\n") == 1, out.stderr
    assert __import__("re").search(message, out.stderr), out.stderr


def test_a_folder_is_labelled_by_its_nvslib_yml_name_or_its_own_and_two_of_one_label_are_one_error(tmp_path, corridor,
                                                                                                     vpr_methods_folder,
                                                                                                     monkeypatch):
    """What a book build does with --dataset FOLDER (datasets.name_folder): the label its rows carry; a clash is one
    error naming both folders; a table asked for the folder's path finds the rows its results carry."""
    from nvslib import tables
    from nvslib.datasets.registry import FOLDERS_ENV
    from nvslib.errors import ConfigError

    monkeypatch.setenv(FOLDERS_ENV, "{}")  # what name_folder writes goes when the test ends
    named = yaml_folder(tmp_path / "a", corridor, {"name": "my-campus", "reference": "ref", "query": "qry",
                                                    "ground_truth": {"frame-for-frame": {}}})
    assert datasets.folder_label(named) == "my-campus" and datasets.folder_label(vpr_methods_folder) == "corridor-utm"
    assert datasets.name_folder(vpr_methods_folder) == "corridor-utm" == datasets.name_folder(vpr_methods_folder)
    loaded = datasets.load("corridor-utm")
    assert loaded.name == "corridor-utm" and loaded.n_reference == corridor.n_reference
    twin = tmp_path / "elsewhere" / "corridor-utm"
    shutil.copytree(vpr_methods_folder, twin)
    with pytest.raises(ConfigError, match=r"two dataset folders are labelled 'corridor-utm': .* and .*elsewhere/corridor-utm; give one another"):
        datasets.name_folder(twin)
    clash = tmp_path / "corridor"
    shutil.copytree(vpr_methods_folder, clash)
    with pytest.raises(ConfigError, match="the name of a registered dataset"):
        datasets.name_folder(clash)
    results = pd.DataFrame([{"dataset": "corridor-utm", "descriptor": "sad", "auc": 0.5}])
    assert tables.pivot(results, datasets=[str(vpr_methods_folder)], descriptors=["sad"]).loc["corridor-utm", "sad"] == 0.5
