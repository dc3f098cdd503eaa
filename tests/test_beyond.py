"""Statistics over seeds, controls, fixed-viewpoint sweeps, the rendered scene and fidelity scores."""

from __future__ import annotations

import numpy as np
import pytest

from nvslib import datasets, descriptors, experiment, fidelity, metrics, stats, street, synthesis
from nvslib.errors import ConfigError


def test_bootstrap_interval_covers_the_mean_and_shrinks_with_n():
    rng = np.random.default_rng(0)
    small, large = rng.normal(0.02, 0.01, 5), rng.normal(0.02, 0.01, 200)
    lo5, hi5 = stats.bootstrap_ci(small)
    lo200, hi200 = stats.bootstrap_ci(large)
    assert lo5 < small.mean() < hi5 and lo200 < large.mean() < hi200
    assert hi200 - lo200 < hi5 - lo5
    assert np.isnan(stats.bootstrap_ci([0.1])).all()  # one seed has no interval
    assert stats.bootstrap_ci([0.2, 0.2, 0.2]) == (0.2, 0.2)


def test_signed_rank_and_verdicts():
    assert stats.signed_rank_p([0.01, 0.02, 0.03, 0.015, 0.025, 0.02]) < 0.05
    assert np.isnan(stats.signed_rank_p([0.1, 0.2]))
    assert stats.verdict(0.001, 0.01, "positive") == "supported"
    assert stats.verdict(-0.02, -0.01, "positive") == "contradicted"
    assert stats.verdict(-0.01, 0.01, "positive") == "not distinguishable from zero"
    assert stats.verdict(-0.004, 0.006, "zero") == "supported"
    assert stats.verdict(-0.05, -0.02, "zero") == "contradicted"
    assert stats.verdict(float("nan"), float("nan"), "negative") == "not enough seeds"


def test_summarize_groups():
    import pandas as pd

    frame = pd.DataFrame({"g": ["a"] * 4 + ["b"] * 4, "v": [1, 2, 3, 4, -1, -2, -3, -4.0]})
    out = stats.summarize(frame, "v", ["g"]).set_index("g")
    assert out.loc["a", "mean"] == 2.5 and out.loc["b", "ci_high"] < 0 and out.loc["a", "n"] == 4


@pytest.fixture
def essex(fixture_root):
    return datasets.load("essex3in1", root=fixture_root)


def test_far_place_control_injects_other_real_images(essex):
    far = synthesis.get("far-place")
    inj = experiment.inject(essex, "query", 4, "medium", 0, far, progress=False)
    for path, src in zip(inj.query_paths[12:], inj.injected_sources):
        assert path == essex.query_paths[(src + 6) % 12]
    np.testing.assert_array_equal(inj.gt_hard[:, 12:], essex.gt_hard[:, list(inj.injected_sources)])
    with pytest.raises(ConfigError, match="inject"):
        far.synthesize(essex.query_image(0), synthesis.Viewpoint())


def test_duplicates_beat_other_places(essex):
    sad = descriptors.get("sad")
    dup = experiment.run_grid([essex], [sad], synthesis.get("identity"), ks=[6], levels=["small"], seeds=[0, 1], progress=False)
    far = experiment.run_grid([essex], [sad], synthesis.get("far-place"), ks=[6], levels=["small"], seeds=[0, 1], progress=False)
    assert (dup["auc"].to_numpy() > far["auc"].to_numpy()).all()


def test_fixed_viewpoint_sweep(essex):
    vps = [synthesis.Viewpoint(0, 0, 0), synthesis.Viewpoint(0, 30, 0)]
    grid = experiment.run_grid([essex], [descriptors.get("sad")], synthesis.get("warp", depth="plane"), ks=[4],
                               levels=vps, seeds=[0], progress=False)
    assert sorted(grid.level) == ["az0_el0_r0", "az0_el30_r0"]
    flat = grid.set_index("level")
    # the zero viewpoint injects exact copies (warp returns the source), so it scores like duplicates
    dup = experiment.run_grid([essex], [descriptors.get("sad")], synthesis.get("identity"), ks=[4], levels=["small"], seeds=[0], progress=False)
    assert flat.loc["az0_el0_r0", "auc"] == pytest.approx(dup.loc[0, "auc"])
    _, viewpoints = experiment.injection_plan(12, 3, vps[1], 0)
    assert viewpoints == [vps[1]] * 3


def test_rendered_scene_is_consistent_with_the_camera_model():
    """Warping the rendered source with its true depth reproduces the rendered target closely."""
    K = synthesis.intrinsics(160, 120)
    pose = street.place_pose(0)
    src, depth = street.render(pose, K, (120, 160))
    assert np.isfinite(depth).all() and depth.min() > 0
    vp = synthesis.Viewpoint(0, 5, 0.1)
    truth, _ = street.render(synthesis.relative_pose(vp, float(depth.mean())) @ pose, K, (120, 160))
    view = synthesis.get("warp", inpaint="none").synthesize(src, vp, depth=depth)
    psnr, ssim = fidelity.masked_psnr_ssim(view.image, truth, view.mask)
    assert psnr > 25 and ssim > 0.65  # photographic textures: resampling softens their finest detail (27.2 dB, 0.71)
    wrong = synthesis.get("warp", depth="plane", inpaint="none").synthesize(src, vp)
    assert fidelity.masked_psnr_ssim(wrong.image, truth, wrong.mask)[0] < psnr


def test_rendered_street_dataset(tmp_path):
    """Places 3 m apart, the query traverse a metre to the right towards dusk: by the paper's recall rule, SAD finds
    a short stretch's places well above chance (3 of 8 here, chance 1 in 8; the whole town's calibration is
    tests/test_street.py), and the held-out places beyond the traverses are other places."""
    ds = datasets.write_street_dataset(tmp_path, n=8, held_out=2)
    assert ds.n_reference == ds.n_query == 8 and len(ds.held_out_paths) == 2
    assert ds.gt_soft[:, 0].sum() == 1 + 7  # places within 24 m of place 0
    S = experiment.similarity_matrix(ds, descriptors.get("sad"), progress=False)
    assert metrics.summary(S, ds.gt_hard, ds.gt_soft)["recall@1"] >= 2 / ds.n_reference


def test_fidelity_study_rows():
    table = fidelity.rendered_study({"true": (synthesis.get("warp"), True), "id": (synthesis.get("identity"), False)},
                                    [synthesis.Viewpoint(0, 5, 0)], [descriptors.get("sad")], positions=(0.0,), progress=False)
    assert len(table) == 2 and set(table.columns) >= {"psnr", "ssim", "sim_sad", "gain_sad", "valid"}
    t = table.set_index("synthesizer")
    assert t.loc["id", "gain_sad"] == 0 and t.loc["true", "gain_sad"] > 0


def test_rendered_dataset_needs_no_download(tmp_path, monkeypatch):
    import dataclasses

    monkeypatch.setenv("NVSLIB_OFFLINE", "1")  # rendering is not a download
    spec = dataclasses.replace(datasets.DATASETS["rendered"], source=datasets.RenderedSource(n=5, held_out=2))
    monkeypatch.setitem(datasets.DATASETS, "rendered", spec)
    assert not datasets.present()["rendered"]
    ds = datasets.load("rendered")
    assert ds.n_query == 5 and len(ds.held_out_paths) == 2 and ds.reference_paths[0].suffix == ".png"
    assert str(ds.reference_paths[0]).startswith(str(tmp_path.parent))  # under the (test) cache, not the data root
    assert datasets.present()["rendered"]


def test_the_real_stereo_pair_right_view_from_its_true_depth():
    """Middlebury's motorcycle: the left image rendered with its true depth into the right camera matches the
    real right image (about 27 dB on the pixels both see); the left image itself, and a plane, do not."""
    pair = fidelity.motorcycle()
    assert pair.left.shape == pair.right.shape == (500, 741, 3) and 0.9 < pair.known.mean() < 0.95
    plane = np.full(pair.depth.shape, float(np.nanmedian(pair.depth)))
    table = fidelity.stereo_study(pair, {"true depth": pair.depth, "plane": plane},
                                  [descriptors.get("sad")]).set_index("depth")
    assert table.loc["true depth", "covered"] == 1.0 and table.loc["true depth", "psnr"] > 25.5
    assert table.loc["left image (no synthesis)", "psnr"] < 13.5 and table.loc["plane", "psnr"] < 15
    assert table.loc["true depth", "gain_sad"] > table.loc["plane", "gain_sad"] > 0
    # no move at all: the left image itself wherever the mesh is drawn
    view, mask = fidelity.stereo_view(pair, pair.depth, fraction=0.0)
    assert mask.mean() > 0.85 and np.abs(view[mask].astype(int) - pair.left[mask]).max() <= 1


def test_the_two_pixel_edge_rule_removes_the_stereo_pairs_streaks():
    """Middlebury's ground truth spreads object borders over two pixels: the one-pixel rule stretched the mesh
    across those disocclusions (streaks); the two-pixel rule draws a subset, and what it leaves out was wrong."""
    pair = fidelity.motorcycle()
    table = fidelity.edge_rule_study(pair).set_index("ramp")
    old, new = table.loc[1], table.loc[2]
    assert new.only_this_rule == 0 and 0.005 < old.only_this_rule < 0.03  # about 1% of the image was streaks
    typical = 255 / 10 ** (old.psnr / 20)  # RMS error on the pixels both rules draw
    assert old.error_there > 2 * typical, (old.error_there, typical)
    assert new.psnr >= old.psnr and new.ssim_filled >= old.ssim_filled


def test_the_fidelity_studies_configure_descriptors_that_learn_from_a_dataset(fixture_root):
    """DenseVLAD learns its vocabulary from a dataset's references: the stereo, street and offset-pair
    studies give it one (the full profile's fidelity chapter failed on it)."""
    densevlad = descriptors.get("densevlad", n_words=8, training_images=2)
    pair = fidelity.motorcycle()
    table = fidelity.stereo_study(pair, {"true depth": pair.depth}, [densevlad]).set_index("depth")
    assert table.loc["left image (no synthesis)", "gain_densevlad"] == 0.0
    assert np.isfinite(table.loc["true depth", "gain_densevlad"])
    street = fidelity.rendered_study({"identity": (synthesis.get("identity"), False)}, [synthesis.Viewpoint(5, 0, 0.1)],
                                     [densevlad], positions=[0.0], progress=False)
    assert street.gain_densevlad.notna().all()
    ds = datasets.load("gardenspoint", root=fixture_root)
    gains = fidelity.offset_pair_gains(ds, ds.query_paths, synthesis.get("warp"), [densevlad], [5], n_pairs=2)
    assert len(gains) == 2 * 2 and gains.gain.notna().all()
