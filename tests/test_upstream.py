"""nvslib's learned descriptors against the upstream code, end to end from uint8 images.

References, with the same self-made random weights as nvslib:

* preprocessing: torchvision's own transforms, composed as VPR_Tutorial's
  extractors compose them (``feature_extractor_holistic.py``,
  ``feature_extractor_cosplace.py``, ``feature_extractor_eigenplaces.py``,
  ``feature_extractor_patchnetvlad.py``);
* NetVLAD and Patch-NetVLAD: the official ``patchnetvlad`` package from PyPI
  (installed without its dependencies as a test-only reference: its
  ``models_generic.get_model``, ``get_pca_encoding``, ``PatchMatcher``,
  ``calc_keypoint_centers_from_patches``, ``normalise_func`` and its
  ``netvlad_extract.ini`` / ``speed.ini`` configs), driven exactly as
  VPR_Tutorial's ``PatchNetVLADFeatureExtractor`` drives it;
* AlexNet: torchvision's AlexNet and VPR_Tutorial's conv3 + projection steps;
* CosPlace and EigenPlaces: gmberton's ``GeoLocalizationNet`` (ResNet-50 children
  up to layer4, L2Norm, GeM, Flatten, Linear, L2Norm), transcribed below from
  ``cosplace_model/cosplace_network.py`` and ``layers.py`` (no package ships it);
* HDC: VPR_Tutorial's ``feature_aggregation/hdc.py``, transcribed below.

Tolerances (the issue's): features cosine >= 0.99999 and max |difference| <=
1e-4 on L2-normalised features; similarity matrices max |difference| <= 1e-4.
"""

from __future__ import annotations

import configparser
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from conftest import place_image

from nvslib import descriptors
from nvslib.descriptors import torch_base
from nvslib.descriptors.weights import WEIGHTS
from nvslib.errors import WeightsError

torch = pytest.importorskip("torch")
torchvision = pytest.importorskip("torchvision")
from nvslib.descriptors.nets.patchnetvlad import PatchNetVLADNet  # noqa: E402  (needs torch)

pytestmark = pytest.mark.torch

COS, ABS = 0.99999, 1e-4


@pytest.fixture(scope="module")
def uint8_images():
    """Five uint8 images: Corridor's first references (bundled with nvslib)."""
    from nvslib import datasets

    corridor = datasets.load("corridor", download=False)
    return [corridor.reference_image(i) for i in range(5)]


def assert_features_equal(ours: np.ndarray, upstream: np.ndarray):
    a = ours.reshape(len(ours), -1).astype(np.float64)
    b = upstream.reshape(len(upstream), -1).astype(np.float64)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    cos = (a * b).sum(axis=1)
    assert cos.min() >= COS, cos.min()
    assert np.abs(a - b).max() <= ABS, np.abs(a - b).max()


def upstream_transform(resize):
    """VPR_Tutorial's input_transform, as its extractors write it."""
    from torchvision import transforms

    return transforms.Compose([
        transforms.ToPILImage(),
        transforms.Resize(resize),
        transforms.ToTensor(),
        transforms.Normalize(mean=[0.485, 0.456, 0.406], std=[0.229, 0.224, 0.225]),
    ])


@pytest.fixture
def weights_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("NVSLIB_WEIGHTS", str(tmp_path))
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    return tmp_path


# ------------------------------------------------------------------ preprocessing


@pytest.mark.parametrize("resize", [[224, 224], 480, [480, 640]], ids=["alexnet", "cosplace", "patchnetvlad"])
def test_preprocessing_is_torchvision_bit_for_bit(resize, uint8_images):
    ours = torch_base.preprocess(uint8_images, resize)
    upstream = torch.stack([upstream_transform(resize)(img) for img in uint8_images])
    assert torch.equal(ours, upstream)


def test_short_side_resize_truncates_the_long_side_as_torchvision():
    image = place_image(np.random.default_rng(1), (333, 500))
    x = torch_base.preprocess([image], 480)
    assert tuple(x.shape) == (1, 3, 480, 720)  # int(480 * 500 / 333) = 720, not round() = 721
    assert torch.equal(x[0], upstream_transform(480)(image))


# ------------------------------------------------------------------ AlexNet, CosPlace, EigenPlaces


def test_alexnet_equals_vpr_tutorial(weights_dir, uint8_images):
    torch.manual_seed(0)
    net = torchvision.models.alexnet(weights=None)
    path = weights_dir / "alexnet-random.pth"
    torch.save(net.state_dict(), path)
    ours = descriptors.get("alexnet", weights_file=str(path)).describe(uint8_images)
    # VPR_Tutorial's AlexNetConv3Extractor.compute_features
    model = torchvision.models.alexnet(weights=None)
    model.load_state_dict(torch.load(path, weights_only=True))
    model = model.features[:7].eval()
    with torch.no_grad():
        output = model(torch.stack([upstream_transform([224, 224])(img) for img in uint8_images])).numpy()
    Ds = output.reshape([len(uint8_images), -1])
    rng = np.random.default_rng(seed=0)
    Proj = rng.standard_normal([Ds.shape[1], 4096], "float32")
    Proj = Proj / np.linalg.norm(Proj, axis=1, keepdims=True)
    assert_features_equal(ours, Ds @ Proj)


def geolocalization_net_upstream(fc_output_dim=2048):
    """gmberton's GeoLocalizationNet('ResNet50', fc_output_dim), transcribed from cosplace_network.py and layers.py."""
    from torch import nn
    from torch.nn import functional as F

    class GeM(nn.Module):
        def __init__(self, p=3, eps=1e-6):
            super().__init__()
            self.p = nn.Parameter(torch.ones(1) * p)
            self.eps = eps

        def forward(self, x):
            return F.avg_pool2d(x.clamp(min=self.eps).pow(self.p), (x.size(-2), x.size(-1))).pow(1.0 / self.p)

    class Flatten(nn.Module):
        def forward(self, x):
            assert x.shape[2] == x.shape[3] == 1
            return x[:, :, 0, 0]

    class L2Norm(nn.Module):
        def forward(self, x):
            return F.normalize(x, p=2.0, dim=1)

    class GeoLocalizationNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.backbone = nn.Sequential(*list(torchvision.models.resnet50(weights=None).children())[:-2])
            self.aggregation = nn.Sequential(L2Norm(), GeM(), Flatten(), nn.Linear(2048, fc_output_dim), L2Norm())

        def forward(self, x):
            return self.aggregation(self.backbone(x))

    return GeoLocalizationNet()


@pytest.mark.parametrize("name", ["cosplace", "eigenplaces"])
def test_cosplace_and_eigenplaces_equal_upstream(name, weights_dir, uint8_images):
    torch.manual_seed(1)
    upstream = geolocalization_net_upstream().eval()
    with torch.no_grad():
        upstream.aggregation[1].p.fill_(3.2)
    torch.save(upstream.state_dict(), weights_dir / WEIGHTS[name].filename)  # the release file's name and layout
    ours = descriptors.get(name).describe(uint8_images)
    # VPR_Tutorial's extractor: transforms.Resize(480), DataLoader batches of 4
    batch = torch.stack([upstream_transform(480)(img) for img in uint8_images])
    with torch.no_grad():
        reference = torch.cat([upstream(batch[i:i + 4]) for i in range(0, len(batch), 4)]).numpy()
    assert_features_equal(ours, reference)


# ------------------------------------------------------------------ NetVLAD and Patch-NetVLAD, with the official package


@pytest.fixture(scope="module")
def patchnetvlad():
    """The official package. Its model modules import faiss and scikit-learn at import time and use
    them only to initialise clusters for training, never in a forward pass; empty stand-ins
    satisfy the imports."""
    for name in ("faiss", "sklearn", "sklearn.neighbors"):
        if name not in sys.modules:
            module = types.ModuleType(name)
            module.NearestNeighbors = None
            sys.modules[name] = module
    pkg = pytest.importorskip("patchnetvlad")
    from patchnetvlad.models import local_matcher, models_generic
    from patchnetvlad.tools import patch_matcher

    return types.SimpleNamespace(root=Path(pkg.__file__).parent, models=models_generic, matcher=patch_matcher,
                                 local=local_matcher)


def upstream_config(pnv, name: str, num_clusters: int, num_pcs: int | None):
    config = configparser.ConfigParser()
    config.read(pnv.root / "configs" / name)
    config["global_params"]["num_clusters"] = str(num_clusters)  # as VPR_Tutorial sets it from the checkpoint
    config["global_params"]["num_pcs"] = str(num_pcs or 0)
    return config


def upstream_model(pnv, config, state):
    """VPR_Tutorial's PatchNetVLADFeatureExtractor.__init__, with the backbone built without downloading weights."""
    from torch import nn

    encoder = nn.Sequential(*list(torchvision.models.vgg16(weights=None).features.children())[:-2])  # get_backend()
    use_pca = config["global_params"]["num_pcs"] != "0"
    model = pnv.models.get_model(encoder, 512, config["global_params"], append_pca_layer=use_pca)
    model.load_state_dict(state)
    return model.eval()


def upstream_netvlad_features(pnv, model, config, images):
    """VPR_Tutorial's compute_features for pooling = netvlad."""
    with torch.no_grad():
        x = torch.stack([upstream_transform((480, 640))(img) for img in images])
        vlad_global = model.pool(model.encoder(x))
        if config["global_params"]["num_pcs"] == "0":
            return vlad_global.numpy()
        return pnv.models.get_pca_encoding(model, vlad_global).numpy()


def upstream_patch_features(pnv, model, pool_size, images):
    """VPR_Tutorial's compute_features for pooling = patchnetvlad: (N, pool_size, patches)."""
    with torch.no_grad():
        x = torch.stack([upstream_transform((480, 640))(img) for img in images])
        vlad_local, _ = model.pool(model.encoder(x))
        this_local = vlad_local[0]
        return pnv.models.get_pca_encoding(model, this_local.permute(2, 0, 1).reshape(-1, this_local.size(1))).reshape(
            this_local.size(2), this_local.size(0), pool_size).permute(1, 2, 0).numpy()


def upstream_spatial_similarity(pnv, config, q_patches, db_patches):
    """VPR_Tutorial's local_matcher_from_numpy_single_scale: S of shape (references, queries)."""
    fm = config["feature_match"]
    keypoints, indices = pnv.local.calc_keypoint_centers_from_patches(fm, 5, 5, 1, 1)
    matcher = pnv.matcher.PatchMatcher(fm["matcher"], [5], [1], [keypoints], [indices])
    raw = []
    for q in range(len(q_patches)):
        diffs = np.zeros((len(db_patches), 1))
        qfeat = [torch.transpose(torch.tensor(q_patches[q]), 0, 1)]
        for c in range(len(db_patches)):
            diffs[c, :], _, _ = matcher.match(qfeat, [torch.tensor(db_patches[c])])
        raw.append(pnv.local.normalise_func(diffs, 1, np.array([1.0])))
    return np.array(raw).T * -1


def random_pnv_state(num_clusters: int, num_pcs: int | None, seed: int = 0) -> dict:
    torch.manual_seed(seed)
    net = PatchNetVLADNet(num_pcs, num_clusters)
    with torch.no_grad():
        net.pool.centroids.copy_(torch.nn.functional.normalize(torch.randn(num_clusters, 512), dim=1) * 0.3)
        net.pool.conv.weight.mul_(20.0)  # a sharper soft assignment, as trained NetVLADs have
    return net.state_dict()


def save_checkpoint(state, path, numpy1=False, data_parallel=False):
    """A checkpoint in Patch-NetVLAD's training-script layout: state_dict plus numpy scalars (recalls).

    ``numpy1`` writes it as numpy < 2 would name its scalars (``numpy.core.multiarray.scalar``);
    ``data_parallel`` leaves ``module.`` in the keys as nn.DataParallel does (``encoder.module.0.weight``).
    """
    import io

    if data_parallel:
        state = {k.replace("encoder.", "encoder.module.", 1).replace("pool.", "pool.module.", 1): v for k, v in state.items()}
    checkpoint = {"epoch": 7, "state_dict": state, "recalls": {1: np.float64(0.81), 5: np.float64(0.92)},
                  "best_score": np.float64(0.92), "num_clusters": 16}
    buffer = io.BytesIO()
    torch.save(checkpoint, buffer, _use_new_zipfile_serialization=False)
    data = buffer.getvalue()
    if numpy1:
        assert b"numpy._core.multiarray\nscalar" in data
        data = data.replace(b"numpy._core.multiarray\nscalar", b"numpy.core.multiarray\nscalar")
    Path(path).write_bytes(data)
    return path


@pytest.mark.parametrize("num_clusters,num_pcs", [(16, 512), (64, 512), (16, None)], ids=["16-wpca", "64-wpca", "16-no-wpca"])
def test_netvlad_equals_the_official_package(patchnetvlad, tmp_path, uint8_images, num_clusters, num_pcs):
    state = random_pnv_state(num_clusters, num_pcs)
    path = save_checkpoint(state, tmp_path / "netvlad.pth.tar")
    config = upstream_config(patchnetvlad, "netvlad_extract.ini", num_clusters, num_pcs)
    model = upstream_model(patchnetvlad, config, torch.load(path, weights_only=False)["state_dict"])
    reference = upstream_netvlad_features(patchnetvlad, model, config, uint8_images[:3])
    ours = descriptors.get("netvlad", weights_file=str(path)).describe(uint8_images[:3])
    assert ours.shape == (3, num_pcs or num_clusters * 512)
    assert_features_equal(ours, reference)


@pytest.mark.filterwarnings("ignore:torch.meshgrid")  # raised inside the patchnetvlad package, not by nvslib
def test_patchnetvlad_features_and_similarity_equal_the_official_package(patchnetvlad, tmp_path, uint8_images):
    state = random_pnv_state(16, 512, seed=3)
    path = save_checkpoint(state, tmp_path / "pnv.pth.tar")
    config = upstream_config(patchnetvlad, "speed.ini", 16, 512)
    model = upstream_model(patchnetvlad, config, torch.load(path, weights_only=False)["state_dict"])
    refs, queries = uint8_images[:3], uint8_images[3:5]
    up_refs = upstream_patch_features(patchnetvlad, model, 512, refs)  # (N, D, P)
    up_queries = upstream_patch_features(patchnetvlad, model, 512, queries)
    pnv = descriptors.get("patchnetvlad", weights_file=str(path))
    ours_refs, ours_queries = pnv.describe(refs), pnv.describe(queries)  # (N, P, D)
    assert ours_refs.shape == (3, 26 * 36, 512)
    assert_features_equal(ours_refs.transpose(0, 2, 1), up_refs)
    S_up = upstream_spatial_similarity(patchnetvlad, config, up_queries, up_refs)
    S_ours = pnv.similarity(ours_refs, ours_queries)
    assert S_ours.shape == S_up.shape == (3, 2)
    assert np.abs(S_ours - S_up).max() <= ABS, np.abs(S_ours - S_up).max()


# ------------------------------------------------------------------ release-format checkpoints


@pytest.mark.parametrize("numpy1", [False, True], ids=["numpy2-pickle", "numpy1-pickle"])
@pytest.mark.parametrize("data_parallel", [False, True], ids=["plain-keys", "module-keys"])
def test_a_16_cluster_mapillary_release_checkpoint_loads_and_describes(weights_dir, uint8_images, numpy1, data_parallel):
    state = random_pnv_state(16, 512, seed=5)
    save_checkpoint(state, weights_dir / WEIGHTS["patchnetvlad-mapillary-512"].filename, numpy1, data_parallel)
    nv = descriptors.get("netvlad")  # the release path: NVSLIB_WEIGHTS/mapillary_WPCA512.pth.tar
    assert nv.weights_present()
    f = nv.describe(uint8_images[:2])
    assert f.shape == (2, 512) and np.allclose(np.linalg.norm(f, axis=1), 1, atol=1e-5)
    assert nv.model().pool.centroids.shape == (16, 512)


def test_release_checkpoint_of_the_wrong_pca_size_gets_the_clear_error(weights_dir, uint8_images):
    save_checkpoint(random_pnv_state(16, 256), weights_dir / WEIGHTS["patchnetvlad-mapillary-512"].filename)
    with pytest.raises(WeightsError, match=r"mapillary_WPCA512\.pth\.tar.*WPCA\.0\.bias expected \(512,\), found \(256,\)"):
        descriptors.get("netvlad").describe(uint8_images[:1])


def test_shape_mismatch_names_file_expected_and_found_shapes(weights_dir, uint8_images):
    state = geolocalization_net_upstream(1024).state_dict()  # a 1024-D CosPlace under the 2048-D file name
    torch.save(state, weights_dir / WEIGHTS["cosplace"].filename)
    with pytest.raises(WeightsError, match=r"ResNet50_2048_cosplace\.pth.*aggregation\.3\.weight: expected \(2048, 2048\), found \(1024, 2048\)"):
        descriptors.get("cosplace").describe(uint8_images[:1])


def test_anything_but_numpy_scalars_is_refused(weights_dir, uint8_images):
    import io
    import pickle

    state = random_pnv_state(16, 512)
    buffer = io.BytesIO()
    torch.save({"state_dict": state, "hook": pickle.loads}, buffer, _use_new_zipfile_serialization=False)
    (weights_dir / WEIGHTS["patchnetvlad-mapillary-512"].filename).write_bytes(buffer.getvalue())
    with pytest.raises(WeightsError, match="cannot read checkpoint .*mapillary_WPCA512"):
        descriptors.get("netvlad").describe(uint8_images[:1])


def test_data_parallel_prefix_is_removed_anywhere():
    from nvslib.descriptors.weights import strip_data_parallel

    assert strip_data_parallel("module.encoder.0.weight") == "encoder.0.weight"
    assert strip_data_parallel("encoder.module.0.weight") == "encoder.0.weight"
    assert strip_data_parallel("pool.module.centroids") == "pool.centroids"
    assert strip_data_parallel("WPCA.0.bias") == "WPCA.0.bias"
    assert strip_data_parallel("submodule.weight") == "submodule.weight"


# ------------------------------------------------------------------ HDC


def hdc_upstream(Ds, nDims=4096, nX=5, nY=7):
    """VPR_Tutorial's HDC(Ds).compute_holistic(), transcribed from feature_aggregation/hdc.py."""
    from scipy.linalg import orth

    indim = Ds[0]["descriptors"].shape[1]
    rng = np.random.default_rng(123)
    Proj = orth(rng.standard_normal((indim, nDims), "float32").transpose()).transpose()
    rng = np.random.default_rng(456)
    X = (1.0 - 2.0 * (rng.random((nX, nDims), "float32") > 0.5)).astype("float32")
    rng = np.random.default_rng(789)
    Yv = (1.0 - 2.0 * (rng.random((nY, nDims), "float32") > 0.5)).astype("float32")
    posX, posY = np.linspace(0.0, 1.0, nX), np.linspace(0.0, 1.0, nY)

    def split(p, pos):
        idx = np.argpartition(abs(pos - p), 2)[:2]
        idx.sort()
        d1, d2 = abs(pos[idx[0]] - p), abs(pos[idx[1]] - p)
        return idx[0], idx[1], round(d2 / (d1 + d2) * nDims)

    out = np.zeros((len(Ds), nDims), "float32")
    for i, D in enumerate(Ds):
        desc = D["descriptors"] @ Proj
        desc = (desc - desc.mean(0)) / desc.std(0)
        P, h, w = D["keypoints"], D["imheight"], D["imwidth"]
        PV = np.zeros((P.shape[0], nDims), "float32")
        for k, (xr, yr) in enumerate(zip(P[:, 1] / w, P[:, 0] / h)):
            a, b, s = split(xr, posX)
            c, d, t = split(yr, posY)
            PV[k] = np.concatenate((X[a, :s], X[b, s:])) * np.concatenate((Yv[c, :t], Yv[d, t:]))
        out[i] = np.sum(desc * PV, 0)
    return out


def test_hdc_aggregation_equals_vpr_tutorial_on_fixed_local_features():
    from nvslib.descriptors.hdc import LocalFeatures, hdc_aggregate

    rng = np.random.default_rng(7)
    images = []
    for _ in range(3):
        n = 200
        images.append({"descriptors": rng.standard_normal((n, 40)).astype("float32"),
                       "keypoints": np.column_stack([rng.uniform(0, 480, n), rng.uniform(0, 640, n)]),
                       "imheight": 480, "imwidth": 640})
    upstream = hdc_upstream([dict(d) for d in images])
    ours = np.stack([hdc_aggregate(LocalFeatures(d["descriptors"], d["keypoints"], d["imheight"], d["imwidth"])) for d in images])
    np.testing.assert_allclose(ours, upstream, rtol=1e-4, atol=1e-3)
    assert_features_equal(ours, upstream)


# ------------------------------------------------------------------ HDC-DELF through tensorflow_hub


def delf_upstream(folder, images):
    """VPR_Tutorial's ``DELF`` extractor (``feature_extractor_local.py``) then ``HDC``, with ``hub.load`` of a
    local folder in place of ``https://tfhub.dev/google/delf/1``."""
    import tensorflow as tf
    import tensorflow_hub as hub

    delf = hub.load(str(folder)).signatures["default"]
    Ds = []
    for img in images:
        out = delf(image=tf.image.convert_image_dtype(img, tf.float32), score_threshold=tf.constant(0.0),
                   image_scales=tf.constant([1.0]), max_feature_num=tf.constant(200))
        Ds.append({"descriptors": np.array(out["features"]), "keypoints": np.array(out["locations"]),
                   "imheight": np.array(img.shape[0]), "imwidth": np.array(img.shape[1])})
    return hdc_upstream(Ds)


def test_hdc_delf_equals_vpr_tutorial_on_a_self_made_delf_savedmodel(weights_dir, uint8_images):
    """End to end from uint8 Corridor images: nvslib's ``hdc-delf`` loads a SavedModel with DELF's signature
    through ``tensorflow_hub`` from its weights folder and equals VPR_Tutorial's DELF + HDC on the same model."""
    pytest.importorskip("tensorflow_hub", reason="the tf extra (make setup installs it)")
    from delf_standin import save_delf_standin

    folder = save_delf_standin(weights_dir / WEIGHTS["delf"].filename)
    d = descriptors.get("hdc-delf")
    assert d.weights_present()
    ours = d.describe(uint8_images)
    upstream = delf_upstream(folder, uint8_images)
    assert ours.shape == (5, 4096)
    assert_features_equal(ours, upstream)
    similarity = ours @ ours.T
    assert not np.allclose(similarity, 1.0)  # the features depend on the image
