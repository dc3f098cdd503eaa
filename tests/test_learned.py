"""Learned descriptors through the real loading path, with weights the tests make.

Each test builds the network, saves random weights in the published checkpoint's
key layout under the published file name, points NVSLIB_WEIGHTS at them and
goes through nvslib's loader (weights_only, strict keys).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from conftest import place_image

from nvslib import descriptors
from nvslib.descriptors import alexnet
from nvslib.descriptors.weights import WEIGHTS
from nvslib.errors import ConfigError, WeightsError

torch = pytest.importorskip("torch")
from nvslib.descriptors.nets.geolocalization import GeoLocalizationNet  # noqa: E402  (the networks need torch)
from nvslib.descriptors.nets.patchnetvlad import PatchNetVLADNet  # noqa: E402

pytestmark = pytest.mark.torch


def images(n, seed=0, size=(120, 160)):
    rng = np.random.default_rng(seed)
    return [place_image(rng, size) for _ in range(n)]


def save_random(net, folder, key, wrap=False, seed=0):
    torch.manual_seed(seed)
    for p in net.parameters():
        torch.nn.init.normal_(p, std=0.05)
    state = net.state_dict()
    path = folder / WEIGHTS[key].filename
    torch.save({"epoch": 3, "state_dict": state} if wrap else state, path)
    return state


@pytest.fixture
def weights_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("NVSLIB_WEIGHTS", str(tmp_path))
    return tmp_path


def check_holistic(d, dims):
    imgs = images(3)
    f = d.describe(imgs)
    assert f.shape == (3, dims) and f.dtype == np.float32
    np.testing.assert_array_equal(f, d.describe(imgs))  # deterministic
    apart = np.concatenate([d.describe([img]) for img in imgs])
    np.testing.assert_array_equal(f, apart)  # batch invariant, bit for bit on the CPU
    return f


def test_alexnet_conv3_projection(weights_dir):
    import torchvision

    state = save_random(torchvision.models.alexnet(weights=None), weights_dir, "alexnet")
    assert {"features.6.weight", "features.8.weight", "classifier.6.weight"} <= set(state)
    assert descriptors.get("alexnet").weights_present()
    # torchvision's file name carries the first digits of its SHA-256; random weights fail that check
    with pytest.raises(WeightsError, match="checksum prefix 7be5be79"):
        descriptors.get("alexnet").describe(images(1))
    d = descriptors.get("alexnet", batch_size=2, weights_file=str(weights_dir / WEIGHTS["alexnet"].filename))
    f = check_holistic(d, 4096)
    P = alexnet.gaussian_projection(384 * 13 * 13, 4096)
    np.testing.assert_allclose(np.linalg.norm(P, axis=1), 1.0, rtol=1e-5)  # unit-norm rows, as VPR_Tutorial
    assert np.abs(f).max() > 0


@pytest.mark.parametrize("name", ["cosplace", "eigenplaces"])
def test_cosplace_eigenplaces_resnet50_gem(weights_dir, name):
    state = save_random(GeoLocalizationNet(2048), weights_dir, name)
    # gmberton's GeoLocalizationNet names (cosplace_model/cosplace_network.py)
    assert {"backbone.0.weight", "backbone.7.2.conv3.weight", "aggregation.1.p", "aggregation.3.weight", "aggregation.3.bias"} <= set(state)
    state["aggregation.1.p"].fill_(3.0)
    torch.save(state, weights_dir / WEIGHTS[name].filename)
    f = check_holistic(descriptors.get(name, batch_size=2), 2048)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-5)


def test_netvlad_and_patchnetvlad(weights_dir):
    net = PatchNetVLADNet(512)
    state = save_random(net, weights_dir, "patchnetvlad-mapillary-512", wrap=True)
    # Patch-NetVLAD names (models_generic.get_model, models/netvlad.py)
    assert {"encoder.0.weight", "encoder.28.weight", "pool.conv.weight", "pool.centroids", "WPCA.0.weight", "WPCA.0.bias"} <= set(state)
    assert "encoder.30.weight" not in state and tuple(state["WPCA.0.weight"].shape) == (512, 32768, 1, 1)
    nv = descriptors.get("netvlad", batch_size=2)
    f = check_holistic(nv, 512)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-5)

    pnv = descriptors.get("patchnetvlad")
    imgs = images(3, seed=4)
    feats = pnv.describe(imgs)
    assert feats.shape == (3, 26 * 36, 512)  # 480x640 input -> 30x40 conv5 map -> 26x36 patches of 5x5
    np.testing.assert_allclose(np.linalg.norm(feats, axis=2), 1.0, rtol=1e-4)
    np.testing.assert_array_equal(feats[1:2], pnv.describe(imgs[1:2]))
    S = pnv.similarity(feats, feats)
    assert S.shape == (3, 3) and np.all(np.argmax(S, axis=0) == np.arange(3))


def test_checkpoint_with_wrong_keys_is_refused(weights_dir):
    state = GeoLocalizationNet(2048).state_dict()
    state["aggregation.4.weight"] = state.pop("aggregation.3.weight")
    torch.save(state, weights_dir / WEIGHTS["cosplace"].filename)
    with pytest.raises(WeightsError, match="missing keys.*aggregation.3.weight"):
        descriptors.get("cosplace").describe(images(1))


def test_missing_weights_offline_names_url_file_and_folder(weights_dir, monkeypatch):
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    d = descriptors.get("eigenplaces")
    assert not d.weights_present()
    with pytest.raises(WeightsError, match=r"ResNet50_2048_eigenplaces\.pth.*https://github.com/gmberton/EigenPlaces.*" + str(weights_dir)):
        d.describe(images(1))


def test_unknown_patchnetvlad_model():
    with pytest.raises(ConfigError, match="mapillary-512"):
        descriptors.get("netvlad", model="tokyo")


def test_hdc_delf_without_tensorflow_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "tensorflow", None)  # as if TensorFlow were not installed
    monkeypatch.setitem(sys.modules, "tensorflow_hub", None)
    with pytest.raises(ConfigError, match=r"pip install 'nvslib\[tf\]'"):
        descriptors.get("hdc-delf").describe(images(1))


def test_learned_descriptors_cache_like_the_others(weights_dir, fixture_root):
    """The cache key ignores device and batch size (they do not change results)."""
    from nvslib import datasets, experiment

    save_random(GeoLocalizationNet(2048), weights_dir, "cosplace")
    a, b = descriptors.get("cosplace", batch_size=1), descriptors.get("cosplace", batch_size=4, device="cpu")
    assert a.config_hash == b.config_hash
    ds = datasets.load("corridor", root=fixture_root).subset(reference=range(4), query=range(4))
    r = experiment.evaluate(ds, a, progress=False)
    assert 0 <= r["auc"] <= 1

def test_gpu_batches_fill_half_the_free_memory():
    from nvslib.descriptors.torch_base import batch_from_memory

    assert batch_from_memory(8 * 2**30, 300 * 2**20) == 13  # 4 GiB / 300 MiB
    assert batch_from_memory(2**20, 2**30) == 1 and batch_from_memory(2**40, 2**20) == 64
