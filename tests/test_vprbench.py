"""VPR-Bench's classical baselines (HOG, CoHOG, DenseVLAD) against the benchmark's own Corridor output.

``nvslib/data/vprbench_precomputed/corridor/<method>/precomputed_data_corrected.npy`` (bundled) holds
VPR-Bench's score matrices (element 3: query x reference). Both are scored here with this
project's metric and ground truth. Measured (this machine):

* HOG: nvslib runs VPR-Bench's HOG_VPR code path exactly (same OpenCV HOG parameters, colour
  image, default bilinear resize). On images decoded as VPR-Bench decoded them (IJG libjpeg 9,
  the decoder of Anaconda's OpenCV of 2020; see ``ijg_jpeg.py``) S equals the benchmark's matrix
  to 4e-7 and the AUC is 0.3093 against its 0.3095. On images decoded as pip's OpenCV and Pillow
  decode them (libjpeg-turbo: a grey level or so off on a third of the pixels) it is 0.3161: HOG
  on these 160x120 images upsampled to 512x512 is that sensitive. Bounds: 0.002 with the
  benchmark's decoder, 0.01 with pip's.
* CoHOG: with IJG decoding 0.2532 (S to 8e-5), with pip's decoder 0.2535; VPR-Bench 0.2531.
* DenseVLAD: nvslib 0.823 (a 128-word vocabulary learned from Corridor's own references, no PCA
  whitening), VPR-Bench 0.755 (the authors' MATLAB code and vocabulary). A vocabulary of the
  evaluated dataset is an advantage the benchmark's did not have; the test bounds the gap from below.
"""

from __future__ import annotations

import functools
import os

import numpy as np
import pytest
from conftest import place_image

from nvslib import descriptors, experiment, metrics


def benchmark_matrix(method: str) -> np.ndarray:
    from nvslib.datasets import vprbench_matrix

    return vprbench_matrix(method)  # reference x query: the data root's copy, else the one bundled with nvslib


def compare(corridor, name: str, method: str):
    S_bench = benchmark_matrix(method)
    S = experiment.similarity_matrix(corridor, descriptors.get(name), progress=False)
    return (metrics.auc(S, corridor.gt_hard, corridor.gt_soft), metrics.auc(S_bench, corridor.gt_hard, corridor.gt_soft),
            np.abs(S - S_bench))


@functools.cache
def decode_with_ijg(paths: tuple) -> list[np.ndarray]:
    import ijg_jpeg

    decoder = ijg_jpeg.program()
    return [ijg_jpeg.decode(p, decoder) for p in paths]


@pytest.fixture
def corridor_as_vprbench_decoded(corridor):
    """Corridor's reference and query images decoded by IJG libjpeg 9 (VPR-Bench's decoder)."""
    import ijg_jpeg

    if ijg_jpeg.program() is None:
        reason = (f"the reference IJG libjpeg decoder is not built under {ijg_jpeg.DEFAULT_HOME} "
                  "(make setup builds it; it needs a C compiler)")
        if os.environ.get("CI"):  # CI runs the decoder-exact tests: a missing decoder is a failure there
            pytest.fail(reason)
        pytest.skip(reason)
    return decode_with_ijg(tuple(corridor.reference_paths)), decode_with_ijg(tuple(corridor.query_paths))


@pytest.mark.parametrize("name, method, s_bound", [("hog", "HOG", 1e-5), ("cohog", "CoHOG", 2e-4)])
def test_equals_vprbench_on_images_decoded_as_vprbench_decoded_them(corridor, corridor_as_vprbench_decoded,
                                                                     name, method, s_bound):
    references, queries = corridor_as_vprbench_decoded
    d = descriptors.get(name)
    S = np.asarray(d.finalize_similarity(d.similarity(d.describe(references), d.describe(queries))), np.float64)
    S_bench = benchmark_matrix(method)
    assert np.abs(S - S_bench).max() <= s_bound, np.abs(S - S_bench).max()
    ours, bench = (metrics.auc(M, corridor.gt_hard, corridor.gt_soft) for M in (S, S_bench))
    assert abs(ours - bench) <= 0.002, (ours, bench)


def test_the_reference_decoder_differs_from_pips(corridor, corridor_as_vprbench_decoded):
    """What the decoder-exact test guards against: the two libraries' pixels really differ."""
    from nvslib.datasets import load_image

    ijg, pip = corridor_as_vprbench_decoded[1][0].astype(int), load_image(corridor.query_paths[0]).astype(int)
    assert ijg.shape == pip.shape and 0.05 < (ijg != pip).mean() < 0.9 and np.abs(ijg - pip).mean() < 1.0


def test_hog_equals_vprbench_up_to_the_jpeg_decoder(corridor):
    ours, bench, diff = compare(corridor, "hog", "HOG")
    assert abs(bench - 0.3095) < 5e-4
    assert abs(ours - bench) <= 0.01, (ours, bench)
    assert diff.max() <= 0.01 and diff.mean() <= 0.003, (diff.max(), diff.mean())


def test_cohog_equals_vprbench(corridor):
    ours, bench, diff = compare(corridor, "cohog", "CoHOG")
    assert abs(ours - bench) <= 0.002, (ours, bench)
    assert diff.mean() <= 2e-4, diff.mean()


def test_densevlad_against_vprbench(corridor):
    ours, bench, _ = compare(corridor, "densevlad", "denseVLAD")
    assert abs(bench - 0.7549) < 5e-4
    assert ours >= bench - 0.05, (ours, bench)  # the weight-free method VPR-Bench ranks first on Corridor stays strong


# ------------------------------------------------------------------ CoHOG's HOG, loop for loop


def cohog_hog_upstream(image: np.ndarray, size: int, cell: int = 16, bins: int = 8) -> np.ndarray:
    """VPR-Bench's Hog_feature/hog.pyx (initialize + extract), transcribed loop for loop,
    with its C types (float32 pixel values and weights, float64 histograms)."""
    import math

    import cv2

    grey = cv2.resize(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY), (size, size))
    img = np.sqrt(grey / float(np.max(grey))) * 255
    gx = cv2.Sobel(img, cv2.CV_64F, 1, 0, ksize=5)
    gy = cv2.Sobel(img, cv2.CV_64F, 0, 1, ksize=5)
    magnitude = abs(cv2.addWeighted(gx, 0.5, gy, 0.5, 0))
    angle = cv2.phase(gx, gy, angleInDegrees=True)
    unit = 360 // bins
    n = size // cell
    cells = np.zeros((n, n, bins))
    for i in range(n):
        for j in range(n):
            centres = np.zeros(bins)
            for a in range(cell):
                for b in range(cell):
                    strength = np.float32(magnitude[i * cell + a, j * cell + b])
                    theta = np.float32(angle[i * cell + a, j * cell + b])
                    idx = int(theta / np.float32(unit))
                    mod = np.float32(np.fmod(theta, np.float32(unit)))
                    low, high = (idx - 1, idx % bins) if idx == bins else (idx, (idx + 1) % bins)
                    share = np.float32(mod / np.float32(unit))
                    centres[low] += float(strength * np.float32(1 - share))
                    centres[high] += float(strength * share)
            cells[i, j] = centres
    out = []
    for i in range(n - 1):
        for j in range(n - 1):
            block = list(cells[i][j]) + list(cells[i][j + 1]) + list(cells[i + 1][j]) + list(cells[i + 1][j + 1])
            mag = float(np.float32(math.sqrt(sum(v**2 for v in block))))
            out.append([v / mag for v in block] if mag != 0 else block)
    return np.asarray(out, np.float32)


def test_cohog_regions_equal_the_upstream_loops():
    from nvslib.descriptors.cohog import cohog_regions

    image = place_image(np.random.default_rng(3), (60, 80))
    regions, goodness = cohog_regions(image, size=64)
    np.testing.assert_allclose(regions, cohog_hog_upstream(image, 64), rtol=1e-6, atol=1e-7)
    assert regions.shape == (9, 32) and set(np.unique(goodness)) <= {0.0, 1.0}


def test_cohog_score_is_the_goodness_weighted_best_region_match():
    d = descriptors.get("cohog", size=64)
    imgs = [place_image(np.random.default_rng(s), (60, 80)) for s in range(3)]
    f = d.describe(imgs)
    S = d.similarity(f, f)
    regions = f[:, : 9 * 32].reshape(3, 9, 32).astype(np.float64)
    good = f[:, 9 * 32:]
    for r in range(3):
        for q in range(3):
            w = good[q] if good[q].any() else np.ones(9)
            expected = (w * (regions[q] @ regions[r].T).max(axis=1)).sum() / w.sum()
            assert S[r, q] == pytest.approx(expected, abs=1e-6)
    assert np.all(np.argmax(S, axis=0) == np.arange(3))


# ------------------------------------------------------------------ DenseVLAD's vocabulary


def test_densevlad_vocabulary_is_deterministic_and_learned_from_references_only(fixture_root):
    from nvslib import datasets

    ds = datasets.load("gardenspoint", root=fixture_root)
    d = descriptors.get("densevlad", n_words=16)
    a, b = d.for_dataset(ds), descriptors.get("densevlad", n_words=16).for_dataset(ds)
    np.testing.assert_array_equal(a._centroids, b._centroids)
    other_queries = ds.subset(query=[0, 1])
    np.testing.assert_array_equal(a._centroids, d.for_dataset(other_queries)._centroids)
    assert a.config_hash == d.for_dataset(other_queries).config_hash
    seeded = descriptors.get("densevlad", n_words=16, seed=1).for_dataset(ds)
    assert not np.array_equal(a._centroids, seeded._centroids) and a.config_hash != seeded.config_hash
    f = a.describe([ds.query_image(0), ds.query_image(1)])
    assert f.shape == (2, 16 * 128)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-5)


def test_densevlad_needs_a_vocabulary_and_loads_one_from_a_file(tmp_path):
    from nvslib.errors import ConfigError

    image = place_image(np.random.default_rng(0), (60, 80))
    with pytest.raises(ConfigError, match="no vocabulary yet"):
        descriptors.get("densevlad").describe([image])
    words = np.random.default_rng(1).random((8, 128)).astype(np.float32)
    np.save(tmp_path / "words.npy", words)
    d = descriptors.get("densevlad", vocabulary_file=str(tmp_path / "words.npy"))
    assert d.describe([image]).shape == (1, 8 * 128) and d.config["n_words"] == 8
    np.save(tmp_path / "bad.npy", words[:, :64])
    with pytest.raises(ConfigError, match=r"bad\.npy has shape \(8, 64\); expected \(n_words, 128\)"):
        descriptors.get("densevlad", vocabulary_file=str(tmp_path / "bad.npy"))
