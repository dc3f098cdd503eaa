"""Learned depth (ZoeDepth, Depth Anything) and the GenWarp adapter, run for real on tiny models.

The depth tests build a randomly initialised model of each class from a small
config, ``save_pretrained`` it (with its image processor) into a temporary
folder and synthesise a view through ``depth_options={"model": folder}`` with
``NVSLIB_OFFLINE=1``: the whole path (processor, forward pass, flip
augmentation, post-processing to the source size, metric output) runs.

GenWarp itself (Stable Diffusion weights, CUDA) cannot run here. A stand-in
``genwarp`` package with GenWarp's call signature, which draws its noise with
``torch.randn`` and no generator as GenWarp does, checks what nvslib's
adapter controls: the inputs it builds, the seed it sets before the call, and
its ZoeDepth fallback. It says nothing about GenWarp's images.
"""

from __future__ import annotations

import builtins
import textwrap
from pathlib import Path

import numpy as np
import pytest

from nvslib import experiment, synthesis
from nvslib.errors import ConfigError, WeightsError
from nvslib.synthesis import Viewpoint
from nvslib.synthesis import depth as depth_sources

torch = pytest.importorskip("torch")
transformers = pytest.importorskip("transformers")
pytestmark = pytest.mark.torch


def tiny_zoedepth(folder):
    from transformers import BeitConfig, ZoeDepthConfig, ZoeDepthForDepthEstimation, ZoeDepthImageProcessor

    torch.manual_seed(0)
    backbone = BeitConfig(image_size=64, patch_size=16, hidden_size=32, num_hidden_layers=4, num_attention_heads=2,
                          intermediate_size=37, out_features=["stage1", "stage2", "stage3", "stage4"],
                          reshape_hidden_states=False, use_relative_position_bias=True, use_mask_token=False)
    config = ZoeDepthConfig(backbone_config=backbone, backbone_hidden_size=32, neck_hidden_sizes=[16, 16, 32, 32],
                            fusion_hidden_size=16, bottleneck_features=16, num_relative_features=8,
                            bin_configurations=[{"n_bins": 8, "min_depth": 0.001, "max_depth": 10.0}],
                            num_attractors=[4, 4, 2, 2], bin_embedding_dim=8, patch_size=[16, 16])
    ZoeDepthForDepthEstimation(config).save_pretrained(folder)
    ZoeDepthImageProcessor(size={"height": 64, "width": 64}, keep_aspect_ratio=True, ensure_multiple_of=16).save_pretrained(folder)
    return str(folder)


def tiny_depth_anything(folder):
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config, DPTImageProcessor

    torch.manual_seed(0)
    backbone = Dinov2Config(image_size=64, patch_size=14, hidden_size=32, num_hidden_layers=4, num_attention_heads=2,
                            intermediate_size=37, out_features=["stage1", "stage2", "stage3", "stage4"],
                            reshape_hidden_states=False)
    config = DepthAnythingConfig(backbone_config=backbone, neck_hidden_sizes=[16, 16, 32, 32], fusion_hidden_size=16,
                                 reassemble_hidden_size=32, patch_size=14, head_hidden_size=8,
                                 depth_estimation_type="metric", max_depth=20)
    DepthAnythingForDepthEstimation(config).save_pretrained(folder)
    DPTImageProcessor(size={"height": 70, "width": 70}, keep_aspect_ratio=True, ensure_multiple_of=14).save_pretrained(folder)
    return str(folder)


TINY = {"zoedepth": tiny_zoedepth, "depth-anything": tiny_depth_anything}


@pytest.fixture
def offline(monkeypatch):
    monkeypatch.setenv("NVSLIB_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    depth_sources._load_transformers_model.cache_clear()
    yield
    depth_sources._load_transformers_model.cache_clear()


def scene_image(shape=(90, 120), seed=3):
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (shape[0] // 10, shape[1] // 10, 3)).astype(np.uint8)
    return small.repeat(10, 0).repeat(10, 1)


@pytest.mark.parametrize("source", sorted(TINY))
def test_learned_depth_runs_end_to_end_on_a_tiny_model(source, tmp_path, offline):
    folder = TINY[source](tmp_path / source)
    image = scene_image()
    warp = synthesis.get("warp", depth=source, depth_options={"model": folder}, inpaint="none")
    depth = warp.depth_of(image)
    assert depth.shape == image.shape[:2] and depth.dtype == np.float64  # resized back to the source size
    assert np.isfinite(depth).all() and depth.min() > 0
    np.testing.assert_array_equal(depth, warp.depth_of(image))  # the loaded model is reused, deterministic
    view = warp.synthesize(image, Viewpoint(3, 3, 0.05))
    assert view.image.shape == image.shape and view.mask.mean() > 0.3
    np.testing.assert_array_equal(view.depth, depth)


def test_zoedepth_flip_augmentation_is_the_average_of_both_passes(tmp_path, offline):
    folder = tiny_zoedepth(tmp_path / "zoe")
    image = scene_image()
    with_flip = depth_sources.zoedepth_depth(image, None, model=folder, flip=True)
    plain = depth_sources.zoedepth_depth(image, None, model=folder, flip=False)
    flipped = depth_sources.zoedepth_depth(image[:, ::-1].copy(), None, model=folder, flip=False)[:, ::-1]
    np.testing.assert_allclose(with_flip, (plain + flipped) / 2, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("source,model", [("zoedepth", "Intel/zoedepth-nyu"),
                                          ("depth-anything", depth_sources.DEPTH_ANYTHING_DEFAULT)])
def test_learned_depth_offline_without_weights_names_model_and_folder(source, model, offline, tmp_path, monkeypatch):
    monkeypatch.setenv("HF_HOME", str(tmp_path / "hf"))
    with pytest.raises(WeightsError, match=rf"{model}.*{tmp_path / 'hf'}.*depth_options=\{{'model'"):
        synthesis.get("warp", depth=source).depth_of(scene_image())


def test_learned_depth_without_transformers_says_what_to_install(monkeypatch, offline):
    real_import = builtins.__import__

    def no_transformers(name, *args, **kwargs):
        if name == "transformers" or name.startswith("transformers."):
            raise ImportError("No module named 'transformers'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_transformers)
    with pytest.raises(ConfigError, match=r"pip install 'nvslib\[torch,depth\]'"):
        synthesis.get("warp", depth="zoedepth").depth_of(scene_image())


# ------------------------------------------------------------------ GenWarp


STAND_IN = '''
import torch

class GenWarp:
    """Stand-in with GenWarp's call signature; draws noise as GenWarp does (torch.randn, no generator)."""

    calls = []

    def __init__(self, cfg=None, device="cuda:0"):
        self.cfg = cfg

    def __call__(self, src_image, src_depth, rel_view_mtx, src_proj_mtx, tar_proj_mtx):
        noise = torch.randn(1, 4, 8, 8)
        GenWarp.calls.append({"seed": torch.initial_seed(), "src_image": src_image.clone(), "src_depth": src_depth.clone(),
                              "rel_view_mtx": rel_view_mtx.clone(), "noise": noise.clone()})
        out = (src_image + 0.1 * torch.nn.functional.interpolate(noise[:, :3], src_image.shape[-2:])).clamp(0, 1)
        return {"synthesized": out, "warped": src_image, "mask": torch.ones_like(src_image[:, :1])}
'''


@pytest.fixture
def genwarp_checkout(tmp_path, monkeypatch, offline):
    root = tmp_path / "genwarp-checkout"
    (root / "genwarp").mkdir(parents=True)
    (root / "genwarp" / "__init__.py").write_text(textwrap.dedent(STAND_IN))
    monkeypatch.setenv("NVSLIB_GENWARP", str(root))
    monkeypatch.syspath_prepend(str(root))
    import importlib
    import sys

    sys.modules.pop("genwarp", None)
    module = importlib.import_module("genwarp")
    module.GenWarp.calls.clear()
    yield module.GenWarp
    sys.modules.pop("genwarp", None)


def test_genwarp_inputs_are_identical_for_the_same_seed_and_the_seed_reaches_the_call(genwarp_checkout, tmp_path):
    zoe = tiny_zoedepth(tmp_path / "zoe")  # no extern/ZoeDepth in the checkout: the transformers ZoeDepth is used
    synth = synthesis.get("genwarp", device="cpu", half_precision=False, resolution=64, depth_model=zoe)
    image = scene_image((60, 80))
    vp = Viewpoint(5, 8, 0.15)
    first = synth.synthesize(image, vp, seed=1234)
    again = synthesis.get("genwarp", device="cpu", half_precision=False, resolution=64, depth_model=zoe).synthesize(image, vp, seed=1234)
    other = synth.synthesize(image, vp, seed=99)
    a, b, c = genwarp_checkout.calls
    assert a["seed"] == b["seed"] == 1234 and c["seed"] == 99
    for key in ("src_image", "src_depth", "rel_view_mtx", "noise"):
        assert torch.equal(a[key], b[key]), key
    assert not torch.equal(a["noise"], c["noise"])
    np.testing.assert_array_equal(first.image, again.image)
    assert not np.array_equal(first.image, other.image)
    assert first.depth.shape == image.shape[:2] and first.depth.min() > 0  # the transformers ZoeDepth ran


def test_injection_gives_every_genwarp_view_its_slot_seed(genwarp_checkout, tmp_path, fixture_root):
    from nvslib import datasets

    zoe = tiny_zoedepth(tmp_path / "zoe")
    ds = datasets.load("gardenspoint", root=fixture_root)
    synth = synthesis.get("genwarp", device="cpu", half_precision=False, resolution=64, depth_model=zoe)
    experiment.inject(ds, "query", 3, "small", seed=7, synthesizer=synth, progress=False)
    assert [c["seed"] for c in genwarp_checkout.calls] == [experiment.view_seed(7, slot) for slot in range(3)]
    genwarp_checkout.calls.clear()
    experiment.inject(ds, "query", 3, "small", seed=7, synthesizer=synth, progress=False)
    assert genwarp_checkout.calls == []  # cached by (source, viewpoint, seed): the second run renders nothing
    experiment.inject(ds, "query", 3, "small", seed=8, synthesizer=synth, progress=False)
    assert [c["seed"] for c in genwarp_checkout.calls] == [experiment.view_seed(8, slot) for slot in range(3)]


def test_genwarp_falls_back_to_transformers_zoedepth_when_the_checkouts_does_not_load(genwarp_checkout, tmp_path):
    """A checkout whose extern/ZoeDepth fails as it does under a timm other than 0.6.7: one warning, then the
    transformers ZoeDepth (the adapter's import and model-loading path on a stand-in checkout tree)."""
    import os
    import warnings

    zoe_dir = Path(os.environ["NVSLIB_GENWARP"]) / "extern" / "ZoeDepth"
    zoe_dir.mkdir(parents=True)
    (zoe_dir / "hubconf.py").write_text(
        "def ZoeD_N(pretrained=False, **kwargs):\n"
        "    raise RuntimeError('Error(s) in loading state_dict for ZoeDepth: Unexpected key(s) in state_dict: '\n"
        "                       '\"core.core.pretrained.model.blocks.0.attn.relative_position_index\"')\n")
    zoe = tiny_zoedepth(tmp_path / "zoe")
    synth = synthesis.get("genwarp", device="cpu", half_precision=False, resolution=64, depth_model=zoe)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        view = synth.synthesize(scene_image((60, 80)), Viewpoint(5, 8, 0.15), seed=1)
        synth.synthesize(scene_image((60, 80)), Viewpoint(5, 8, 0.15), seed=2)
    said = [str(w.message) for w in caught if "ZoeDepth" in str(w.message)]
    assert len(said) == 1 and "relative_position_index" in said[0] and "timm==0.6.7" in said[0]
    assert view.depth.min() > 0 and len(genwarp_checkout.calls) == 2


def test_genwarp_set_up_follows_genwarps_readme_and_keeps_nvslibs_torch():
    """The set-up steps clone ZoeDepth into extern/ZoeDepth and add requirements_dev.txt's timm 0.6.7 (GenWarp's
    README), never install GenWarp's requirements.txt (torch 2.0.1, opencv-python) or matplotlib 3.6.2, and the
    guide's synthesizers page gives the same steps."""
    from nvslib.synthesis import genwarp

    packages = [*genwarp.GENWARP_REQUIREMENTS, *genwarp.ZOEDEPTH_REQUIREMENTS]
    assert not any(r.startswith(("torch", "opencv-python", "matplotlib")) for r in packages)
    assert "timm==0.6.7" in genwarp.ZOEDEPTH_REQUIREMENTS and "do not run `pip install -r requirements.txt`" in genwarp.SETUP_STEPS
    clone = "git clone https://github.com/isl-org/ZoeDepth.git extern/ZoeDepth"
    assert clone in genwarp.SETUP_STEPS
    guide = (Path(__file__).resolve().parents[1] / "book" / "guide" / "synthesizers.md").read_text()
    assert clone in guide and "timm==0.6.7" in guide


def test_genwarp_says_which_depth_model_it_uses_when_the_checkout_has_no_zoedepth(genwarp_checkout, tmp_path):
    """No extern/ZoeDepth in the checkout (GenWarp's README clones it there): one warning line names the
    transformers model used instead and the command that adds the checkout's own."""
    import warnings

    zoe = tiny_zoedepth(tmp_path / "zoe")
    synth = synthesis.get("genwarp", device="cpu", half_precision=False, resolution=64, depth_model=zoe)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        synth.synthesize(scene_image((60, 80)), Viewpoint(5, 8, 0.15), seed=1)
        synth.synthesize(scene_image((60, 80)), Viewpoint(5, 8, 0.15), seed=2)
    said = [str(w.message) for w in caught if "ZoeDepth" in str(w.message)]
    assert len(said) == 1 and "Intel/zoedepth-nyu" in said[0] and "git clone https://github.com/isl-org/ZoeDepth.git" in said[0]
