"""End-to-end evaluation on the real Corridor mirror, and the feature cache."""

from __future__ import annotations

import numpy as np
import pytest

from nvslib import descriptors, experiment
from nvslib.features import describe_paths, feature_cache
from nvslib.images import load_image


class CountingSAD(descriptors.get("sad").__class__):
    """SAD that counts how many images it had to describe."""

    calls = 0

    def describe(self, images):
        CountingSAD.calls += len(images)
        return super().describe(images)


def test_corridor_sad_matches_paper(corridor):
    result = experiment.evaluate(corridor, descriptors.get("sad"), progress=False)
    assert 0.292 <= result["auc"] <= 0.293  # paper Table I: 0.293
    assert set(experiment.METRIC_KEYS) <= set(result)
    assert 0 < result["recall@1"] <= result["recall@5"] <= result["recall@10"] <= 1


def test_warm_cache_describes_nothing_and_is_bit_identical(corridor):
    CountingSAD.calls = 0
    d = CountingSAD()
    cold = experiment.similarity_matrix(corridor, d, progress=False)
    assert CountingSAD.calls == 222
    warm = experiment.similarity_matrix(corridor, d, progress=False)
    assert CountingSAD.calls == 222
    np.testing.assert_array_equal(cold, warm)
    uncached = experiment.similarity_matrix(corridor, d, use_cache=False, progress=False)
    np.testing.assert_array_equal(cold, uncached)


def test_cache_is_keyed_by_content_not_path(fixture_root, tmp_path):
    from nvslib import datasets

    ds = datasets.load("essex3in1", root=fixture_root)
    CountingSAD.calls = 0
    d = CountingSAD()
    describe_paths(d, ds.reference_paths[:3], progress=False)
    copy = tmp_path / "copy.jpg"
    copy.write_bytes(ds.reference_paths[0].read_bytes())
    describe_paths(d, [copy], progress=False)
    assert CountingSAD.calls == 3
    ds.reference_paths[1].write_bytes(ds.reference_paths[2].read_bytes())  # content changed
    describe_paths(d, ds.reference_paths[:2], progress=False)
    assert CountingSAD.calls == 3  # image 1 now equals image 2, which is cached


def test_files_with_the_same_bytes_in_one_call_are_described_once(fixture_root, tmp_path):
    """A place's duplicates (the identity control's views) and a far place drawn twice are the same bytes."""
    from nvslib import datasets

    ds = datasets.load("essex3in1", root=fixture_root)
    copies = []
    for i, source in enumerate([ds.reference_paths[0]] * 3 + [ds.reference_paths[1]] * 2):
        copies.append(tmp_path / f"copy{i}.jpg")
        copies[-1].write_bytes(source.read_bytes())
    CountingSAD.calls = 0
    paths = [copies[0], ds.reference_paths[2], *copies[1:], ds.reference_paths[2]]
    features = describe_paths(CountingSAD(), paths, batch_size=2, progress=False)
    assert CountingSAD.calls == 3  # reference 0, reference 2, reference 1
    expected = descriptors.get("sad").describe([load_image(p) for p in paths])
    np.testing.assert_array_equal(features, expected)


def test_cache_writes_leave_no_temporary_files(fixture_root):
    from nvslib import datasets

    ds = datasets.load("corridor", root=fixture_root)
    d = descriptors.get("hog")
    describe_paths(d, ds.query_paths, progress=False)
    files = list(feature_cache(d).folder.rglob("*"))
    assert not [f for f in files if f.name.startswith(".tmp-")]
    assert len([f for f in files if f.suffix == ".npy"]) == 12


def test_interrupted_write_keeps_earlier_entries(fixture_root, monkeypatch):
    from nvslib import cache, datasets

    ds = datasets.load("corridor", root=fixture_root)
    d = descriptors.get("sad")
    real_save, count = np.save, {"n": 0}

    def failing_save(path, value, allow_pickle=False):
        count["n"] += 1
        if count["n"] == 5:
            raise KeyboardInterrupt("simulated kill")
        real_save(path, value, allow_pickle=allow_pickle)

    with monkeypatch.context() as patch, pytest.raises(KeyboardInterrupt):
        patch.setattr(cache.np, "save", failing_save)
        describe_paths(d, ds.query_paths, batch_size=2, progress=False)
    stored = list(feature_cache(d).folder.rglob("*.npy"))
    assert len(stored) == 4 and not list(feature_cache(d).folder.rglob(".tmp-*"))
    np.testing.assert_array_equal(describe_paths(d, ds.query_paths, progress=False), d.describe(list(ds.images("query"))))


def test_features_in_a_worker_process_are_bit_identical(fixture_root):
    """BLAS thread counts differ in joblib workers; describe_paths pins them so bits agree."""
    from joblib import Parallel, delayed

    from nvslib import datasets

    ds = datasets.load("corridor", root=fixture_root)
    d = descriptors.get("hdc-sift")
    here = describe_paths(d, ds.query_paths[:4], use_cache=False, progress=False)
    there = Parallel(n_jobs=2)(delayed(describe_paths)(d, [p], use_cache=False, progress=False) for p in ds.query_paths[:4])
    np.testing.assert_array_equal(here, np.concatenate(there))

def test_images_are_decoded_ahead_in_order_and_a_bad_file_says_which(tmp_path):
    import cv2

    from nvslib.errors import DatasetError
    from nvslib.features import decoded_ahead

    paths = []
    for i in range(5):
        paths.append(tmp_path / f"{i}.png")
        cv2.imwrite(str(paths[-1]), np.full((4, 6, 3), i * 40, np.uint8))
    batches = [paths[:2], paths[2:4], paths[4:]]
    out = list(decoded_ahead(batches))
    assert [[int(img[0, 0, 0]) for img in batch] for batch in out] == [[0, 40], [80, 120], [160]]
    (tmp_path / "3.png").write_bytes(b"not an image")
    with pytest.raises(DatasetError, match="3.png"):
        list(decoded_ahead(batches))
