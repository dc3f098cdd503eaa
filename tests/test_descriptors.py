"""Weight-free descriptors: registry, SAD against the upstream algorithm, invariants."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import place_image

from nvslib import descriptors
from nvslib.descriptors import sad as sad_module
from nvslib.errors import ConfigError

WEIGHT_FREE = ["sad", "hog", "hdc-sift"]


def images(n, seed=0, size=(120, 160)):
    rng = np.random.default_rng(seed)
    return [place_image(rng, size) for _ in range(n)]


def test_registry_lists_weight_free_descriptors():
    assert set(WEIGHT_FREE) <= set(descriptors.available())
    assert descriptors.get("SAD").name == "sad"
    assert descriptors.get("hdc_sift").name == "hdc-sift"


def test_unknown_descriptor_and_option():
    with pytest.raises(ConfigError, match="unknown descriptor 'vlad'.*sad"):
        descriptors.get("vlad")
    with pytest.raises(ConfigError, match="no option n_pixel; allowed: .*n_pixels"):
        descriptors.get("sad", n_pixel=10)


def test_config_hash_is_stable_and_option_sensitive():
    a, b = descriptors.get("sad"), descriptors.get("sad")
    assert a.config_hash == b.config_hash
    assert descriptors.get("sad", n_pixels=1024).config_hash != a.config_hash
    assert descriptors.get("sad", chunk_elements=10).config_hash == a.config_hash  # memory knob only


@pytest.mark.parametrize("size,expected", [((120, 160), (40, 48)), ((540, 960), (32, 56)), ((480, 640), (40, 48))])
def test_sad_thumbnail_shape(size, expected):
    assert sad_module.thumbnail_shape(*size) == expected


def _sad_upstream(imgs_db, imgs_q):
    """VPR_Tutorial's SAD extractor and its double loop, written as upstream does it."""
    torchvision = pytest.importorskip("torchvision")
    transforms = torchvision.transforms
    h, w = sad_module.thumbnail_shape(*imgs_db[0].shape[:2])
    pre = transforms.Compose([transforms.ToPILImage(), transforms.Grayscale(), transforms.Resize([h, w])])

    def feats(imgs):
        out = []
        for img in imgs:
            img = np.array(pre(img)).astype("float32")
            for i in range(h // 8):
                for j in range(w // 8):
                    p = img[i * 8 : (i + 1) * 8, j * 8 : (j + 1) * 8]
                    with np.errstate(divide="ignore", invalid="ignore"):
                        img[i * 8 : (i + 1) * 8, j * 8 : (j + 1) * 8] = (255 * ((p - p.min()) / (p.max() - p.min()))).round()
            out.append(img.flatten())
        return np.array(out).astype("float32")

    db, q = feats(imgs_db), feats(imgs_q)
    S = np.empty([len(db), len(q)], "float32")
    for i in range(len(db)):
        for j in range(len(q)):
            diff = db[i] - q[j]
            dim = len(db[0]) - np.sum(np.isnan(diff))
            diff[np.isnan(diff)] = 0
            S[i, j] = -np.sum(np.abs(diff)) / dim
    return db, q, S


def test_sad_matches_upstream_including_flat_patches():
    imgs = images(6, seed=3)
    imgs[2][:48, :80] = 128  # flat region -> NaN patches in the thumbnail
    sad = descriptors.get("sad", chunk_elements=5000)  # force several chunks
    db, q = sad.describe(imgs[:4]), sad.describe(imgs[2:])
    db0, q0, S0 = _sad_upstream(imgs[:4], imgs[2:])
    np.testing.assert_array_equal(np.isnan(db), np.isnan(db0))
    np.testing.assert_array_equal(np.nan_to_num(db), np.nan_to_num(db0))
    assert np.isnan(db[2]).any()
    np.testing.assert_allclose(sad.similarity(db, q), S0, rtol=1e-5)


@pytest.mark.parametrize("name", WEIGHT_FREE)
def test_shape_determinism_and_batch_invariance(name):
    d = descriptors.get(name)
    imgs = images(3, seed=1)
    together = d.describe(imgs)
    apart = np.concatenate([d.describe([img]) for img in imgs])
    assert together.shape[0] == 3 and together.ndim == 2
    np.testing.assert_array_equal(together, apart)
    np.testing.assert_array_equal(together, d.describe(imgs))


@pytest.mark.parametrize("name", [*WEIGHT_FREE, "cohog"])
def test_a_query_scorer_gives_pairwise_similaritys_bits_row_by_row(name):
    """What the extra-views study scores one image at a time: the queries' part made once, the same bits."""
    d = descriptors.get(name)
    features = d.describe(images(5, seed=3))
    if name == "sad":
        features[1, :7] = np.nan  # SAD's NaN masks (flat patches)
    reference, query = features[:2], features[2:]
    score = d.query_scorer(query)
    rows = [d.pairwise_similarity(f[None], query) for f in reference]
    np.testing.assert_array_equal(np.concatenate([score(f[None]) for f in reference]), np.concatenate(rows))
    np.testing.assert_array_equal(score(reference), d.pairwise_similarity(reference, query))
    if name == "sad":  # and SAD's own formula, pair by pair: -mean |a - b| where neither is NaN
        for r in reference:
            for j, q in enumerate(query):
                both = ~np.isnan(r) & ~np.isnan(q)
                assert score(r[None])[0, j] == -(np.abs(r[both] - q[both])).sum(dtype=np.float64) / both.sum()


@pytest.mark.parametrize("name", WEIGHT_FREE)
def test_self_similarity_is_highest(name):
    d = descriptors.get(name)
    imgs = images(4, seed=5)
    f = d.describe(imgs)
    S = d.similarity(f, f)
    assert S.shape == (4, 4)
    assert np.all(np.argmax(S, axis=0) == np.arange(4))


@pytest.mark.parametrize("name", ["hog", "hdc-sift"])
def test_holistic_vectors_are_unit_length(name):
    f = descriptors.get(name).describe(images(2, seed=7))
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-5)


def test_hdc_of_a_featureless_image_is_zero():
    flat = np.full((120, 160, 3), 90, np.uint8)
    f = descriptors.get("hdc-sift").describe([flat])
    assert not f.any()


def test_hdc_pose_encoding_matches_upstream_loop():
    from nvslib.descriptors import hdc

    X, _ = hdc._pose_vectors(5, 7, 64)
    p = np.array([0.0, 0.1, 0.37, 0.5, 0.99, 1.0])
    ours = hdc._attractor_code(p, X, 64)
    pos = np.linspace(0, 1, 5)
    for row, value in zip(ours, p):
        idx = np.argpartition(abs(pos - value), 2)[:2]
        idx.sort()
        d1, d2 = abs(pos[idx[0]] - value), abs(pos[idx[1]] - value)
        split = round(d2 / (d1 + d2) * 64)
        expected = np.concatenate((X[idx[0], :split], X[idx[1], split:]))
        np.testing.assert_array_equal(row, expected)


def test_densevlads_compiled_dense_sift_gives_opencvs_sift_compute(corridor):
    """DenseVLAD's dense SIFT against OpenCV's ``SIFT.compute`` on the same upright keypoints (the upstream code
    itself), from uint8 images: Corridor's, noise, a flat image and one too small for the largest windows. OpenCV's
    magnitude of a keypoint's last few samples depends on how many samples the keypoint has (its vector code's
    tail), so a value may differ by one of 255 where a sum lands on a rounding edge: a few in ten million."""
    import cv2

    from nvslib.descriptors.densevlad import dense_sift, opencv_dense_sift

    rng = np.random.default_rng(0)
    images = [cv2.cvtColor(corridor.reference_image(i), cv2.COLOR_RGB2GRAY) for i in range(0, corridor.n_reference, 10)]
    images += [rng.integers(0, 256, (120, 160), dtype=np.uint8), np.full((60, 80), 7, np.uint8),
               rng.integers(0, 256, (37, 53), dtype=np.uint8)]
    differ = values = 0
    for grey in images:
        ours, theirs = dense_sift(grey), opencv_dense_sift(grey)
        assert ours.shape == theirs.shape and ours.dtype == theirs.dtype
        assert np.abs(ours - theirs).max(initial=0) <= 1
        differ, values = differ + int((ours != theirs).sum()), values + ours.size
    assert differ <= values * 1e-6, (differ, values)  # 88 of 345 million on all 222 Corridor images


def test_densevlads_keypoint_lanes_give_the_one_keypoint_at_a_time_kernels_bits(corridor):
    """The dense SIFT describes a grid row's keypoints side by side as SIMD lanes, adding +0 where a lane's sample
    does not reach a bin and reading +0 magnitude where OpenCV skips a sample: every value equals the scalar
    kernel's that scatters each keypoint's samples on its own (``tests/densevlad_reference.py``), bit for bit, on
    Corridor's images, noise of odd sizes (a last group of lanes part full, odd columns), a flat image and one
    too small for the largest windows."""
    import cv2
    from densevlad_reference import dense_sift_one_keypoint_at_a_time

    from nvslib.descriptors.densevlad import dense_sift

    rng = np.random.default_rng(1)
    images = [cv2.cvtColor(corridor.query_image(i), cv2.COLOR_RGB2GRAY) for i in range(0, corridor.n_query, 10)]
    images += [rng.integers(0, 256, shape, dtype=np.uint8) for shape in ((120, 160), (97, 211), (37, 53), (44, 45))]
    images += [np.full((60, 80), 7, np.uint8)]
    for grey in images:
        ours, scalar = dense_sift(grey), dense_sift_one_keypoint_at_a_time(grey)
        assert ours.shape == scalar.shape and ours.dtype == scalar.dtype
        np.testing.assert_array_equal(ours, scalar, err_msg=f"image {grey.shape}")


def test_cohog_in_region_blocks_gives_the_whole_products_bits(corridor):
    """CoHOG matches a query's good regions REGION_BLOCK at a time (its output stays in the CPU's cache): each
    score is the one the whole product of all its good regions gives, bit for bit, also where the last block would
    be one row (merged: a single row's product sums in another order) and where a query has no good region."""
    from nvslib.descriptors.cohog import REGION_BLOCK, region_blocks
    from nvslib.determinism import fixed_threads

    assert region_blocks(2 * REGION_BLOCK + 1) == [(0, REGION_BLOCK), (REGION_BLOCK, 2 * REGION_BLOCK + 1)]
    assert region_blocks(1) == [(0, 1)] and region_blocks(REGION_BLOCK) == [(0, REGION_BLOCK)]
    d = descriptors.get("cohog").bind(corridor)
    features = d.describe([corridor.reference_image(i) for i in range(5)] + [corridor.query_image(i) for i in range(4)])
    reference, query = features[:5], features[5:].copy()
    goodness = query[:, -d.n_regions:]
    goodness[1, 2 * REGION_BLOCK + 1:] = 0  # two blocks and one row
    goodness[2] = 0  # no good region: every region counts
    ref, _ = d._split(reference)
    qry, weights = d._split(query)
    whole = np.empty((5, 4))
    with fixed_threads():
        for j in range(4):
            w = weights[j] if weights[j].any() else np.ones_like(weights[j])
            best = np.zeros((len(w), 5), np.float32)
            best[w > 0] = (qry[j][w > 0] @ ref.reshape(-1, ref.shape[-1]).T).reshape(-1, 5, d.n_regions).max(axis=2)
            whole[:, j] = (w @ best) / w.sum()
    np.testing.assert_array_equal(d.pairwise_similarity(reference, query), whole.astype(np.float32).astype(np.float64))
