"""MegaLoc, BoQ and SALAD: strict loading of checkpoints with the upstream key names, preprocessing
as each method's own evaluation code, shapes, norms, batch invariance, and the clear errors.

The key names asserted below were read from the upstream code (gmberton/MegaLoc megaloc_model.py;
amaralibey/Bag-of-Queries src/backbones.py, src/boq.py, hubconf.py; serizba/salad
models/backbones/dinov2.py, models/aggregators/salad.py, hubconf.py; facebookresearch/dinov2
vision_transformer.py). The test checkpoints are small (ViT width 128, 2 blocks) so that they can be
written here; the networks read their architecture from the checkpoint, and the full-size
architectures are checked against the release shapes separately.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import place_image

from nvslib import descriptors
from nvslib.descriptors.weights import WEIGHTS
from nvslib.errors import ConfigError, WeightsError

torch = pytest.importorskip("torch")
from dinov2_reference import DinoV2 as HubViT  # noqa: E402  (nvslib 0.3's own ViT: the checkpoints' layout)
from vpr_heads_reference import boq_head, megaloc_head, salad_head, sinkhorn, unit  # noqa: E402

from nvslib.descriptors.nets.boq import BagOfQueries  # noqa: E402  (the networks need torch)
from nvslib.descriptors.nets.dinov2 import DinoV2  # noqa: E402
from nvslib.descriptors.nets.geolocalization import GeoLocalizationNet  # noqa: E402
from nvslib.descriptors.nets.patchnetvlad import PatchNetVLADNet  # noqa: E402
from nvslib.descriptors.nets.sinkhorn import SinkhornAggregator  # noqa: E402

pytestmark = pytest.mark.torch

UPSTREAM_KEYS = {
    "megaloc": ["backbone.cls_token", "backbone.pos_embed", "backbone.patch_embed.proj.weight", "backbone.blocks.1.norm1.weight",
                "backbone.blocks.1.attn.qkv.weight", "backbone.blocks.1.attn.proj.bias", "backbone.blocks.1.ls1.gamma",
                "backbone.blocks.1.mlp.fc1.weight", "backbone.blocks.1.mlp.fc2.bias", "backbone.blocks.1.ls2.gamma",
                "backbone.norm.weight", "aggregator.agg.token_features.0.weight", "aggregator.agg.token_features.2.bias",
                "aggregator.agg.cluster_features.0.weight", "aggregator.agg.cluster_features.3.weight",
                "aggregator.agg.score.0.weight", "aggregator.agg.score.3.bias", "aggregator.agg.dust_bin",
                "aggregator.linear.weight", "aggregator.linear.bias"],
    "boq-dinov2": ["backbone.dino.cls_token", "backbone.dino.mask_token", "backbone.dino.pos_embed",
                   "backbone.dino.patch_embed.proj.weight", "backbone.dino.blocks.1.attn.qkv.weight", "backbone.dino.norm.bias",
                   "aggregator.proj_c.weight", "aggregator.norm_input.weight", "aggregator.boqs.0.encoder.self_attn.in_proj_weight",
                   "aggregator.boqs.0.encoder.self_attn.out_proj.weight", "aggregator.boqs.0.encoder.linear1.weight",
                   "aggregator.boqs.0.encoder.linear2.bias", "aggregator.boqs.0.encoder.norm1.weight", "aggregator.boqs.0.encoder.norm2.bias",
                   "aggregator.boqs.1.queries", "aggregator.boqs.1.self_attn.in_proj_bias", "aggregator.boqs.1.norm_q.weight",
                   "aggregator.boqs.1.cross_attn.in_proj_weight", "aggregator.boqs.1.cross_attn.out_proj.bias",
                   "aggregator.boqs.1.norm_out.weight", "aggregator.fc.weight", "aggregator.fc.bias"],
    "boq-resnet50": ["backbone.net.0.weight", "backbone.net.1.weight", "backbone.net.1.running_mean", "backbone.net.4.0.conv1.weight",
                     "backbone.net.5.3.bn3.running_var", "backbone.net.6.5.conv3.weight", "backbone.net.6.0.downsample.0.weight",
                     "aggregator.proj_c.weight", "aggregator.boqs.1.cross_attn.in_proj_weight", "aggregator.fc.weight"],
    "salad": ["backbone.model.cls_token", "backbone.model.mask_token", "backbone.model.pos_embed", "backbone.model.blocks.1.ls2.gamma",
              "backbone.model.norm.weight", "aggregator.token_features.0.weight", "aggregator.cluster_features.3.bias",
              "aggregator.score.0.weight", "aggregator.score.3.weight", "aggregator.dust_bin"],
}


def tiny_state(key: str, seed: int = 0) -> dict:
    """A small network of the checkpoint's layout, random weights (ViT width 128, 2 blocks, 4x4 position grid)."""
    torch.manual_seed(seed)
    vit = {"embed_dim": 128, "depth": 2, "num_patches": 16}
    if key == "megaloc":
        net = torch.nn.Module()
        net.backbone = HubViT(**vit, mask_token=False, explicit_attention=True)
        net.aggregator = torch.nn.Module()
        net.aggregator.agg = SinkhornAggregator(128, 8, 16, 16, 32)
        net.aggregator.linear = torch.nn.Linear(8 * 16 + 16, 24)
    elif key == "salad":
        net = torch.nn.Module()
        net.backbone = torch.nn.Module()
        net.backbone.model = HubViT(**vit)
        net.aggregator = SinkhornAggregator(128, 8, 16, 16, 32)
    elif key == "boq-dinov2":
        net = torch.nn.Module()
        net.backbone = torch.nn.Module()
        net.backbone.dino = HubViT(**vit)
        net.aggregator = BagOfQueries(128, 64, 4, 2, 4)
    else:
        import torchvision

        r = torchvision.models.resnet50(weights=None)
        net = torch.nn.Module()
        net.backbone = torch.nn.Module()
        net.backbone.net = torch.nn.Sequential(r.conv1, r.bn1, r.relu, r.maxpool, r.layer1, r.layer2, r.layer3)
        net.aggregator = BagOfQueries(1024, 64, 4, 2, 4)
    with torch.no_grad():
        for name, p in net.named_parameters():
            if name.endswith(("pos_embed", "cls_token", "mask_token", "queries")):
                p.normal_(std=0.5)
    return net.state_dict()


CASES = {"megaloc": ({}, 24), "salad": ({}, 8 * 16 + 16), "boq-dinov2": ({"backbone": "dinov2"}, 64 * 4),
         "boq-resnet50": ({"backbone": "resnet50"}, 64 * 4)}


def images(n=3, seed=0, size=(120, 160)):
    rng = np.random.default_rng(seed)
    return [place_image(rng, size) for _ in range(n)]


def descriptor_name(key: str) -> str:
    return key.split("-")[0]


def save_checkpoint(key: str, state: dict, folder):
    """``state`` written as the release writes it: MegaLoc a safetensors file, SALAD under ``state_dict``."""
    path = folder / WEIGHTS[key].filename
    if path.suffix == ".safetensors":
        from safetensors.torch import save_file

        save_file({k: v.contiguous() for k, v in state.items()}, str(path))
    else:
        torch.save({"state_dict": state} if key == "salad" else state, path)
    return path


@pytest.mark.parametrize("key", list(CASES))
def test_checkpoint_with_the_upstream_keys_loads_strictly_and_describes(key, tmp_path):
    state = tiny_state(key)
    assert set(UPSTREAM_KEYS[key]) <= set(state), set(UPSTREAM_KEYS[key]) - set(state)
    if key == "megaloc":
        assert not any("mask_token" in k for k in state)  # MegaLoc's own ViT has none; the hub DINOv2 has one
    if key == "boq-resnet50":
        assert not any(k.startswith("backbone.net.7") for k in state)  # crop_last_block: no layer4
    options, dims = CASES[key]
    d = descriptors.get(descriptor_name(key), weights_file=str(save_checkpoint(key, state, tmp_path)), **options)
    imgs = images(3)
    f = d.describe(imgs)
    assert f.shape == (3, dims) and f.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(f, d.describe(imgs))
    np.testing.assert_array_equal(f, np.concatenate([d.describe([img]) for img in imgs]))  # batch invariant
    assert np.abs(f[0] - f[1]).max() > 1e-4  # different images, different descriptors


@pytest.mark.parametrize("key,build", [
    ("megaloc", lambda: descriptors.get("megaloc").network),
    ("salad", lambda: descriptors.get("salad").network),
    ("boq-dinov2", lambda: descriptors.get("boq").network),
    ("boq-resnet50", lambda: descriptors.get("boq", backbone="resnet50").network),
])
def test_full_size_architectures_have_the_release_shapes(key, build):
    """The release files' shapes (in the weights table) are those of the published architectures."""
    full = {"megaloc": lambda: _megaloc_full(), "salad": lambda: _salad_full(), "boq-dinov2": lambda: _boq_full("dinov2"),
            "boq-resnet50": lambda: _boq_full("resnet50")}[key]()
    for name, shape in WEIGHTS[key].shapes.items():
        assert str(tuple(full[name].shape)) == shape, name
    del build


def _megaloc_full():
    net = torch.nn.Module()
    net.backbone = DinoV2(mask_token=False)
    net.aggregator = torch.nn.Module()
    net.aggregator.agg = SinkhornAggregator(768, 64, 256, 256, 512)
    net.aggregator.linear = torch.nn.Linear(64 * 256 + 256, 8448)
    return {k: v for k, v in net.state_dict().items() if k in WEIGHTS["megaloc"].shapes}


def _salad_full():
    return {"backbone.model.pos_embed": DinoV2().pos_embed,
            **{f"aggregator.{k}": v for k, v in SinkhornAggregator(768, 64, 128, 256, 512).state_dict().items()}}


def _boq_full(backbone):
    state = {f"aggregator.{k}": v for k, v in (BagOfQueries(768, 384, 64, 2, 32) if backbone == "dinov2"
                                               else BagOfQueries(1024, 512, 64, 2, 32)).state_dict().items()}
    if backbone == "dinov2":
        state["backbone.dino.pos_embed"] = DinoV2().pos_embed
    return state


def test_preprocessing_is_each_methods_own():
    from torchvision import transforms as T

    img = images(1, size=(333, 500))[0]
    mean, std = [0.485, 0.456, 0.406], [0.229, 0.224, 0.225]
    boq = T.Compose([T.ToTensor(), T.Resize((322, 322), interpolation=T.InterpolationMode.BICUBIC, antialias=True), T.Normalize(mean, std)])
    salad = T.Compose([T.ToPILImage(), T.Resize((322, 322), interpolation=T.InterpolationMode.BILINEAR), T.ToTensor(), T.Normalize(mean, std)])
    megaloc = T.Compose([T.ToTensor(), T.Normalize(mean, std)])
    assert torch.equal(descriptors.get("boq").pipeline()(img), boq(img))
    assert tuple(descriptors.get("boq", backbone="resnet50").pipeline()(img).shape) == (3, 384, 384)
    assert torch.equal(descriptors.get("salad").pipeline()(img), salad(img))
    assert torch.equal(descriptors.get("megaloc").pipeline()(img), megaloc(img))


@pytest.mark.parametrize("name,options,key", [("megaloc", {}, "megaloc"), ("boq", {}, "boq-dinov2"),
                                              ("boq", {"backbone": "resnet50"}, "boq-resnet50"), ("salad", {}, "salad")])
def test_offline_without_weights_names_url_file_and_folder(name, options, key, tmp_path, monkeypatch):
    monkeypatch.setenv("NVSLIB_WEIGHTS", str(tmp_path))
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    d = descriptors.get(name, **options)
    assert not d.weights_present()
    entry = WEIGHTS[key]
    with pytest.raises(WeightsError) as err:
        d.describe(images(1))
    message = str(err.value)
    assert entry.url in message and entry.filename in message and str(tmp_path) in message


def test_a_wrong_file_under_a_release_name_gets_the_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("NVSLIB_WEIGHTS", str(tmp_path))
    torch.save(tiny_state("boq-dinov2"), tmp_path / WEIGHTS["boq-dinov2"].filename)
    with pytest.raises(WeightsError, match=r"dinov2_12288\.pth is not the .* release: backbone\.dino\.pos_embed: "
                                           r"expected \(1, 1370, 768\), found \(1, 17, 128\)"):
        descriptors.get("boq").describe(images(1))
    torch.save(tiny_state("salad"), tmp_path / "not-salad.ckpt")
    with pytest.raises(WeightsError, match=r"not-salad\.ckpt does not fit boq: no aggregator\.proj_c\.weight"):
        descriptors.get("boq", weights_file=str(tmp_path / "not-salad.ckpt")).describe(images(1))


def test_unknown_boq_backbone():
    with pytest.raises(ConfigError, match="dinov2, resnet50"):
        descriptors.get("boq", backbone="vgg16")


def test_weights_table_sizes_are_the_architectures():
    """The table's sizes (MiB of float32 tensors) are computed from the networks, not typed in."""
    import torchvision


    def mib(module):
        return round(sum(t.numel() for t in module.state_dict().values() if t.dtype.is_floating_point) * 4 / 2**20)

    def boq(backbone):
        net = torch.nn.Module()
        if backbone == "dinov2":
            net.b, net.a = DinoV2(), BagOfQueries(768, 384, 64, 2, 32)
        else:
            r = torchvision.models.resnet50(weights=None)
            net.b = torch.nn.Sequential(r.conv1, r.bn1, r.relu, r.maxpool, r.layer1, r.layer2, r.layer3)
            net.a = BagOfQueries(1024, 512, 64, 2, 32)
        return net

    def salad():
        net = torch.nn.Module()
        net.b, net.a = DinoV2(), SinkhornAggregator(768, 64, 128, 256, 512)
        return net

    def megaloc():
        net = torch.nn.Module()
        net.b, net.a = DinoV2(mask_token=False), SinkhornAggregator(768, 64, 256, 256, 512)
        net.l = torch.nn.Linear(16640, 8448)
        return net

    built = {"alexnet": lambda: torchvision.models.alexnet(weights=None), "cosplace": lambda: GeoLocalizationNet(2048),
             "patchnetvlad-mapillary-512": lambda: PatchNetVLADNet(512, 16),  # 16 clusters, as the release is expected to have
             "patchnetvlad-mapillary-4096": lambda: PatchNetVLADNet(4096, 16),
             "patchnetvlad-pittsburgh-4096": lambda: PatchNetVLADNet(4096, 64), "megaloc": megaloc,
             "boq-dinov2": lambda: boq("dinov2"), "boq-resnet50": lambda: boq("resnet50"), "salad": salad}
    for key, build in built.items():
        assert mib(build()) == WEIGHTS[key].size_mib, key


def test_the_transformers_backbone_gives_the_hub_vits_tokens_on_the_same_weights():
    """nets.dinov2 (transformers' ``Dinov2Model``, the hub's key names mapped, the hub's resampling of the position
    embeddings) against nvslib 0.3's own ViT (tests/dinov2_reference.py): the same state dict under the same keys,
    loaded strictly, and the same tokens, before and after the final norm, on the checkpoint's
    position grid, on 322x322 (resampled, as BoQ and SALAD resize) and on a non-square input (MegaLoc), with
    scaled-dot-product and with written-out attention, with and without a mask token. Measured: equal bit for bit."""
    import pickle

    torch.manual_seed(0)
    for explicit in (False, True):
        for mask_token in (True, False):
            shape = dict(embed_dim=128, depth=2, num_patches=16 * 16, mask_token=mask_token, explicit_attention=explicit)
            reference = HubViT(**shape).eval()
            with torch.no_grad():
                reference.pos_embed.normal_(std=0.5)
                reference.cls_token.normal_(std=0.5)
                for block in reference.blocks:
                    block.ls1.gamma.uniform_(0.5, 1.5)
                    block.ls2.gamma.uniform_(0.5, 1.5)
            state = reference.state_dict()
            ours = DinoV2(**shape).eval()
            assert set(ours.state_dict()) == set(state)
            ours.load_state_dict(state, strict=True)
            assert all(torch.equal(ours.state_dict()[k], v) for k, v in state.items())  # and back
            ours = pickle.loads(pickle.dumps(ours))
            for size in ((224, 224), (322, 322), (280, 364)):
                x = torch.randn(2, 3, *size, generator=torch.Generator().manual_seed(1))
                with torch.no_grad():
                    theirs, mine = reference.tokens(x), ours.tokens(x)
                    assert torch.equal(theirs, mine), (explicit, mask_token, size, float((theirs - mine).abs().max()))
                    assert torch.equal(reference.norm(theirs), ours.norm(mine))


def test_transformers_own_resampling_is_not_the_hubs():
    """Why the position embeddings' resampling is nvslib's: transformers' own ``Dinov2Embeddings`` resamples with
    ``size=`` where the hub code uses ``scale_factor=(n + 0.1) / M``; at 322x322 the tokens differ."""
    from transformers.models.dinov2.modeling_dinov2 import Dinov2Embeddings

    torch.manual_seed(0)
    ours = DinoV2(embed_dim=128, depth=2, num_patches=16 * 16).eval()
    with torch.no_grad():
        ours.pos_embed.normal_(std=0.5)
    x = torch.randn(1, 3, 322, 322, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        hub = ours.tokens(x)
        ours.model.embeddings.__class__ = Dinov2Embeddings
        plain = ours.tokens(x)
    assert (hub - plain).abs().max() > 1e-2


def test_the_optimal_transport_assignment_is_the_probability_domain_sinkhorn():
    """nvslib's own log-domain solver equals the probability-domain reference to float64 precision, for 1-4
    iterations; three iterations (SALAD's and MegaLoc's) are used; after the column update each token's
    assignment sums to 1; and the reference with one iteration more or less is told apart."""
    from nvslib.descriptors.nets.sinkhorn import SINKHORN_ITERATIONS, optimal_transport_assignment

    assert SINKHORN_ITERATIONS == 3
    rng = np.random.default_rng(0)
    scores = rng.normal(0, 2, (2, 16, 70))
    for iterations in (1, 2, 3, 4):
        got = torch.exp(optimal_transport_assignment(torch.from_numpy(scores), torch.tensor(1.0, dtype=torch.float64),
                                                     iterations)).numpy()
        for b in range(2):
            np.testing.assert_allclose(got[b], sinkhorn(scores[b], 1.0, iterations), rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(got.sum(axis=1), 1.0, rtol=1e-12)
    three = sinkhorn(scores[0], 1.0, 3)
    assert np.abs(sinkhorn(scores[0], 1.0, 4) - three).max() > 1e-4
    assert np.abs(sinkhorn(scores[0], 1.0, 2) - three).max() > 1e-4


def test_the_sinkhorn_aggregator_is_its_method_on_its_own_layers():
    """SALAD's head (MegaLoc's too) on self-made weights: the assignment of the reference above (3 iterations, the
    dustbin row dropped), each cluster's weighted sum of the reduced features L2-normalised, beside the normalised
    global token, the whole L2-normalised; the layers' own outputs (1x1 convolutions, an MLP) are the inputs. A
    missing normalisation or another iteration count fails."""
    torch.manual_seed(0)
    head = SinkhornAggregator(num_channels=24, num_clusters=8, cluster_dim=6, token_dim=10, mlp_dim=32).double().eval()
    with torch.no_grad():
        head.dust_bin.fill_(0.7)
        head.score[3].weight.mul_(40)  # peaked scores, as a trained head's: the iterations still move the plan
        x, token = torch.randn(2, 24, 5, 7, dtype=torch.float64), torch.randn(2, 24, dtype=torch.float64)
        got = head((x, token)).numpy()
        state = {k: v.numpy() for k, v in head.state_dict().items()}
        features = head.cluster_features(x).flatten(2).numpy()  # (b, cluster_dim, n)
        scores = head.score(x).flatten(2).numpy()  # (b, clusters, n)
        tokens = head.token_features(token).numpy()

    for b in range(2):
        assignment = sinkhorn(scores[b], 0.7, 3)[:-1]  # (clusters, n), the dustbin dropped
        local = unit(features[b] @ assignment.T, axis=0)  # (cluster_dim, clusters), each cluster normalised
        expected = unit(np.concatenate([unit(tokens[b]), local.ravel()]))
        np.testing.assert_allclose(got[b], expected, rtol=1e-9, atol=1e-12)
        # the reference module's head, from the raw state dict, is the same (it is what the end-to-end test uses)
        np.testing.assert_allclose(got[b], salad_head(x[b].flatten(1).numpy(), token[b].numpy(), state, ""), rtol=1e-9, atol=1e-12)
        four_iterations = unit(features[b] @ sinkhorn(scores[b], 0.7, 4)[:-1].T, axis=0)
        clusters_unnormalised = features[b] @ assignment.T
        for wrong_local in (four_iterations, clusters_unnormalised):
            wrong = unit(np.concatenate([unit(tokens[b]), wrong_local.ravel()]))
            assert np.abs(got[b] - wrong).max() > 1e-4


def test_the_bag_of_queries_head_is_its_method_on_its_own_layers():
    """BoQ's head on self-made weights equals the numpy reference (``vpr_heads_reference.boq_head``: encoder layers,
    queries refined by self-attention, cross-attention, the rows' ``fc``, L2) to float64 precision; the reference
    without the queries' self-attention, without the final L2, or with ``fc``'s weight read transposed is told
    apart."""
    torch.manual_seed(0)
    head = BagOfQueries(in_channels=24, proj_channels=128, num_queries=4, num_layers=2, row_dim=3).double().eval()
    x = torch.randn(2, 24, 5, 7, dtype=torch.float64)
    with torch.no_grad():
        got = head(x).numpy()
    state = {k: v.numpy() for k, v in head.state_dict().items()}
    assert got.shape == (2, 128 * 3)
    for b in range(2):
        expected = boq_head(x[b].numpy(), state, "")
        np.testing.assert_allclose(got[b], expected, rtol=1e-9, atol=1e-12)
        transposed = dict(state)
        transposed["fc.weight"] = state["fc.weight"][:, ::-1]  # the stacked queries read in the other order
        for wrong in (boq_head(x[b].numpy(), state, "", query_self_attention=False),
                      boq_head(x[b].numpy(), state, "", normalise_output=False),
                      boq_head(x[b].numpy(), transposed, "")):
            assert np.abs(got[b] - wrong).max() > 1e-4


def reference_descriptor(key: str, state: dict, imgs: list, **wrong) -> np.ndarray:
    """The release pipeline of ``key`` from uint8 images, apart from the library: each method's evaluation transform
    (torchvision, as upstream), the test suite's reference DINOv2 (or torchvision's ResNet-50 trunk) in float64 on the
    checkpoint's weights, and the numpy head of ``vpr_heads_reference``."""
    import torchvision.transforms.functional as tfm
    from torchvision import transforms as T

    mean, std = [0.485, 0.456, 0.406], [0.229, 0.224, 0.225]
    prefix = {"megaloc": "backbone.", "salad": "backbone.model.", "boq-dinov2": "backbone.dino.",
              "boq-resnet50": "backbone.net."}[key]
    if key == "boq-resnet50":
        import torchvision

        r = torchvision.models.resnet50(weights=None)
        trunk = torch.nn.Sequential(r.conv1, r.bn1, r.relu, r.maxpool, r.layer1, r.layer2, r.layer3)
    else:
        trunk = HubViT(embed_dim=128, depth=2, num_patches=16, mask_token=key != "megaloc", explicit_attention=key == "megaloc")
    trunk.load_state_dict({k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)}, strict=True)
    trunk = trunk.double().eval()
    numpy_state = {k: v.double().numpy() for k, v in state.items() if k.startswith("aggregator.")}
    transform = {
        "megaloc": T.Compose([T.ToTensor(), T.Normalize(mean, std)]),
        "salad": T.Compose([T.ToPILImage(), T.Resize((322, 322), interpolation=T.InterpolationMode.BILINEAR), T.ToTensor(),
                            T.Normalize(mean, std)]),
        "boq-dinov2": T.Compose([T.ToTensor(), T.Resize((322, 322), interpolation=T.InterpolationMode.BICUBIC, antialias=True),
                                 T.Normalize(mean, std)]),
        "boq-resnet50": T.Compose([T.ToTensor(), T.Resize((384, 384), interpolation=T.InterpolationMode.BICUBIC, antialias=True),
                                   T.Normalize(mean, std)]),
    }[key]
    out = []
    for img in imgs:
        x = transform(img)[None]
        if key == "megaloc":  # MegaLoc's forward: the nearest multiples of 14, antialiased
            h, w = x.shape[-2:]
            x = tfm.resize(x, [round(h / 14) * 14, round(w / 14) * 14], antialias=True)
        with torch.no_grad():
            if key == "boq-resnet50":
                out.append(boq_head(trunk(x.double())[0].numpy(), numpy_state, **wrong))
                continue
            tokens = trunk.tokens(x.double())
            if key == "boq-dinov2":  # every block, no final norm, the patch tokens as a map
                patches = tokens[0, 1:].numpy().T
                out.append(boq_head(patches.reshape(-1, x.shape[-2] // 14, x.shape[-1] // 14), numpy_state, **wrong))
                continue
            tokens = trunk.norm(tokens)[0].numpy()
        head = megaloc_head if key == "megaloc" else lambda f, t, s, **o: salad_head(f, t, s, "aggregator.", **o)
        out.append(head(tokens[1:].T, tokens[0], numpy_state, **wrong))
    return np.stack(out)


WRONG_HEADS = {"megaloc": ({"iterations": 4}, {"normalise_clusters": False}, {"normalise_output": False}),
               "salad": ({"iterations": 2}, {"normalise_clusters": False}),
               "boq-dinov2": ({"query_self_attention": False}, {"normalise_output": False}),
               "boq-resnet50": ({"query_self_attention": False},)}


@pytest.mark.parametrize("key", list(CASES))
def test_the_descriptor_from_uint8_images_is_the_reference_pipeline(key, tmp_path):
    """End to end: ``describe`` of uint8 images with a self-made checkpoint in the release's format equals the
    reference pipeline (``reference_descriptor``) to float32 precision; the reference with a wrong Sinkhorn
    iteration count or a missing normalisation is told apart by more than ten times that tolerance."""
    state = tiny_state(key)
    if key in ("megaloc", "salad"):  # peaked scores, as a trained head's, so the Sinkhorn iterations matter
        prefix = "aggregator.agg." if key == "megaloc" else "aggregator."
        state[prefix + "score.3.weight"] = state[prefix + "score.3.weight"] * 40
    d = descriptors.get(descriptor_name(key), weights_file=str(save_checkpoint(key, state, tmp_path)), **CASES[key][0])
    imgs = images(2)
    got = d.describe(imgs)
    expected = reference_descriptor(key, state, imgs)
    tolerance = 2e-6  # measured: at most 3.1e-7 (float32 network against the float64 reference)
    np.testing.assert_allclose(got, expected, rtol=0, atol=tolerance)
    for wrong in WRONG_HEADS[key]:
        assert np.abs(got - reference_descriptor(key, state, imgs, **wrong)).max() > 10 * tolerance, wrong
