"""Bad input and bad luck: one clear error each, and nothing already computed is lost."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import make_gardenspoint

from nvslib import cache, datasets, descriptors, experiment, synthesis
from nvslib.errors import CacheError, ConfigError, DatasetError, NvslibError

REPO = Path(__file__).resolve().parents[1]
GRID = dict(targets=["query"], ks=[3, 6], levels=["small", "large"], seeds=[0, 1, 2], progress=False)


def grid_script(root: Path, slow_write: bool = False) -> str:
    """A grid in a child process; with ``slow_write``, every grid entry's rename waits, announced on stdout."""
    return textwrap.dedent(f"""
        import os, sys, time
        from nvslib import cache, datasets, descriptors, experiment, synthesis
        if {slow_write}:
            real_replace = os.replace
            def slow_replace(src, dst):
                if "/grid/" in str(dst) and not str(dst).endswith("base"):
                    print("WRITING", flush=True)
                    time.sleep(30)
                real_replace(src, dst)
            cache.os.replace = slow_replace
        ds = datasets.load("gardenspoint", root={str(root)!r})
        table = experiment.run_grid([ds], [descriptors.get("hog")], synthesis.get("warp"), **{GRID!r})
        table.drop(columns="seconds").to_pickle(sys.argv[1])
    """)


def serial_table(root: Path, cache_folder: Path):
    from nvslib.paths import using_cache

    with using_cache(cache_folder):
        ds = datasets.load("gardenspoint", root=root)
        return experiment.run_grid([ds], [descriptors.get("hog")], synthesis.get("warp"), **GRID).drop(columns="seconds")


def test_grid_killed_mid_write_resumes_to_the_same_table(tmp_path):
    root = tmp_path / "data"
    make_gardenspoint(root)
    shared = tmp_path / "cache"
    env = {**os.environ, "NVSLIB_CACHE": str(shared)}
    child = subprocess.Popen([sys.executable, "-c", grid_script(root, slow_write=True), str(tmp_path / "out.json")],
                             stdout=subprocess.PIPE, text=True, env=env)
    assert child.stdout.readline().strip() == "WRITING"  # inside a cache write: the entry is a temporary file
    child.send_signal(signal.SIGKILL)
    child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    leftovers = list((shared / "grid").rglob(".tmp-*"))
    assert leftovers, "the kill should have left the half-written entry as a temporary file"
    resumed = serial_table(root, shared)  # the same cache: views and features already there are reused
    fresh = serial_table(root, tmp_path / "fresh-cache")
    assert resumed.equals(fresh)


def test_two_grids_writing_the_same_cache_at_once(tmp_path):
    root = tmp_path / "data"
    make_gardenspoint(root)
    shared = tmp_path / "cache"
    env = {**os.environ, "NVSLIB_CACHE": str(shared)}
    outs = [tmp_path / f"out{i}.pkl" for i in range(2)]
    children = [subprocess.Popen([sys.executable, "-c", grid_script(root), str(out)], env=env, stderr=subprocess.PIPE, text=True)
                for out in outs]
    for child in children:
        _, err = child.communicate(timeout=300)
        assert child.returncode == 0, err
    import pandas as pd

    a, b = (pd.read_pickle(out) for out in outs)
    assert a.equals(b)
    fresh = serial_table(root, tmp_path / "fresh-cache").reset_index(drop=True)
    assert a.reset_index(drop=True).equals(fresh)
    assert not list(shared.rglob(".tmp-*"))


def test_unwritable_cache_folder_is_one_clear_error(tmp_path, monkeypatch, fixture_root):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("NVSLIB_CACHE", str(blocker / "cache"))
    ds = datasets.load("gardenspoint", root=fixture_root)
    with pytest.raises(CacheError, match=rf"cannot write cache entry {blocker}/cache/.*set NVSLIB_CACHE to a writable folder"):
        experiment.evaluate(ds, descriptors.get("sad"), progress=False)


def test_disk_full_while_writing_keeps_what_was_written(tmp_path, monkeypatch):
    store = cache.ArrayCache("test", root=tmp_path)
    store.put("aaaa", np.arange(3))
    real_save = np.save

    def full_disk(file, array, **kwargs):
        Path(file).write_bytes(b"half an entry")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(cache.np, "save", full_disk)
    with pytest.raises(CacheError, match=r"cannot write cache entry .*bbbb\.npy: the disk is full"):
        store.put("bbbb", np.arange(5))
    monkeypatch.setattr(cache.np, "save", real_save)
    assert store.get("bbbb") is None  # no partial entry
    np.testing.assert_array_equal(store.get("aaaa"), np.arange(3))  # what was written survives
    assert not list(tmp_path.rglob(".tmp-*"))


def test_image_folder_with_a_non_image_file(tmp_path):
    root = tmp_path / "data"
    folder = make_gardenspoint(root, n=6)
    (folder / "night_right" / "notes.txt").write_text("not an image, and not named like one: ignored")
    assert datasets.load("gardenspoint", root=root).n_query == 6
    (folder / "night_right" / "Image006.jpg").write_bytes(b"\xff\xd8 this is not a JPEG")
    with pytest.raises(DatasetError, match=r"cannot read image .*night_right/Image006\.jpg.*Replace or remove this file"):
        datasets.load("gardenspoint", root=root)


@pytest.mark.parametrize("ks,message", [("ten", "ks must be a list of integers, got 'ten'"),
                                        ([10, -5], r"ks must be a list of integers >= 0"),
                                        ([2.5], "ks must be a list of integers")])
def test_run_grid_checks_every_option_before_work(ks, message, fixture_root):
    ds = datasets.load("gardenspoint", root=fixture_root)
    with pytest.raises(ConfigError, match=message):
        experiment.run_grid([ds], [descriptors.get("sad")], synthesis.get("warp"), ks=ks, progress=False)
    with pytest.raises(ConfigError, match=r"cannot inject k=50 views into the query set of gardenspoint: it has 12"):
        experiment.run_grid([ds], [descriptors.get("sad")], synthesis.get("warp"), ks=[10, 50], progress=False)
    for bad, said in (({"targets": "query"}, r"targets must be a list of 'query' and/or 'reference', got 'query'"),
                      ({"levels": ["huge"]}, r"unknown level 'huge'; choose one of small, medium, large"),
                      ({"preset": "genwarp"}, r"unknown preset 'genwarp'; choose one of paper"),
                      ({"n_jobs": 0}, r"n_jobs must be a non-zero integer"),
                      ({"backend": "spark"}, r"backend must be one of loky, .*got 'spark'")):
        with pytest.raises(ConfigError, match=said):
            experiment.run_grid([ds], [descriptors.get("sad")], synthesis.get("warp"), ks=[2], progress=False, **bad)


def test_a_chapter_parameter_of_the_wrong_type_is_one_clear_error(tmp_path):
    pytest.importorskip("papermill")
    from nvslib.book import build

    spec = tmp_path / "chapters.yml"
    spec.write_text(yaml.safe_dump({"chapters": [{
        "name": "grid", "notebook": "notebooks/04_grid.ipynb", "output": str(tmp_path / "out" / "04_grid.ipynb"),
        "parameters": {"datasets": [], "ks": "ten"}}]}))
    with pytest.raises(NvslibError, match="1 chapter\\(s\\) failed: grid"):
        build.run_chapters(build.chapters_of(spec), jobs=1, force=True)
    assert not (tmp_path / "out" / "04_grid.ipynb").exists()  # no half-executed chapter in the book


def test_cli_checks_names_before_loading_or_downloading(tmp_path):
    """An unknown descriptor is reported at once, without touching the (absent) dataset, even with
    downloads allowed."""
    env = {k: v for k, v in os.environ.items() if k != "NVSLIB_OFFLINE"}
    env["NVSLIB_DATA"] = str(tmp_path / "empty")
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "nvslib.cli", "evaluate", "--dataset", "corridor", "--descriptor", "vlad"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 2 and "unknown descriptor 'vlad'" in out.stderr, out.stderr
    assert not (tmp_path / "empty").exists() and time.perf_counter() - start < 60
    out = subprocess.run([sys.executable, "-m", "nvslib.cli", "evaluate", "--dataset", "tokio", "--descriptor", "sad"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 2 and "unknown dataset 'tokio'" in out.stderr
    json.dumps(out.stderr)  # one line of text, no traceback
    assert "Traceback" not in out.stderr
