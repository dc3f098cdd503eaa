"""How close is a synthetic view to the true view from the same pose?

Three scenes have exact novel views. A real one: Middlebury's "motorcycle"
stereo pair with its true disparity, bundled by scikit-image
(:func:`motorcycle`, :func:`stereo_study`): the right image is a real view from
a camera 19 cm to the right. The ground plane is :mod:`nvslib.scenes`, the town :mod:`nvslib.street`. On the rendered
street every pose has its true image (:func:`rendered_study`); on the
ground plane the true view of the ground is a homography of the source
(:func:`ground_study`). A synthesised view is scored against the truth by PSNR
and SSIM on the pixels the synthesizer carried over from the source (its mask),
and, on the street, by descriptor similarity synthetic-to-true against
source-to-true (does the synthetic view bring the source closer to what the
camera at the new pose sees?).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pandas as pd
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from . import datasets, scenes, street, synthesis
from .descriptors.base import Descriptor
from .progress import tqdm
from .synthesis import Synthesizer, Viewpoint, intrinsics, relative_pose
from .synthesis.raster import RAMP
from .synthesis.warp import forward_warp, push_pull_fill
from .work import Work, study


def masked_psnr_ssim(image: np.ndarray, truth: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """PSNR (dB) and mean SSIM over ``mask`` (SSIM map from scikit-image, 7x7 windows)."""
    if not mask.any():
        return float("nan"), float("nan")
    psnr = peak_signal_noise_ratio(truth[mask], image[mask], data_range=255)
    _, ssim_map = structural_similarity(truth, image, channel_axis=2, data_range=255, full=True)
    return float(psnr), float(ssim_map.mean(axis=2)[mask].mean())


def pair_similarity(descriptor: Descriptor, a: np.ndarray, b: np.ndarray) -> float:
    """Descriptor similarity of two images (the S entry of one reference and one query)."""
    features = descriptor.describe([a, b])
    return float(descriptor.pairwise_similarity(features[:1], features[1:])[0, 0])


def configured(descriptors: Sequence[Descriptor], dataset: Callable[[], datasets.Dataset]) -> list[Descriptor]:
    """``descriptors`` configured for ``dataset()`` (DenseVLAD learns its vocabulary there); the dataset is
    made, or loaded, only when one of them learns from data."""
    if not any(d.learns_from_data for d in descriptors):
        return list(descriptors)
    chosen = dataset()
    return [d.bind(chosen) for d in descriptors]


def rendered_study(synthesizers: dict[str, tuple[Synthesizer, bool]], viewpoints: Sequence[Viewpoint],
                   descriptors: Sequence[Descriptor], positions: Sequence[float] = (0.0, 4.0, 8.0),
                   shape: tuple[int, int] = (120, 160), progress: bool = True) -> pd.DataFrame:
    """Score every synthesizer at every viewpoint and camera position on the rendered street.

    ``synthesizers`` maps a label to ``(synthesizer, use_true_depth)``: with
    ``True`` the synthesizer gets the rendered depth map, otherwise it uses its
    own depth source. A view is scored against the true image from the pose it
    rendered: the orbit pivot is the mean of the depth the synthesizer used (its
    own prior's, when not given the true depth). One row per (label, position,
    viewpoint).
    """
    K = intrinsics(shape[1], shape[0])
    descriptors = configured(descriptors, lambda: datasets.load("rendered"))  # the street's references
    rows = []
    jobs = [(z, vp) for z in positions for vp in viewpoints]
    sources = {}  # position -> (pose, image, depth): rendered once per position
    for z, vp in tqdm(jobs, desc="rendered study", disable=not progress):
        if z not in sources:
            pose = street.traverse_pose(street.along(0) + z)
            sources[z] = (pose, *street.render(pose, K, shape))
        source_pose, source, depth = sources[z]
        truths: dict[float, np.ndarray] = {}
        baseline: dict[tuple[float, str], float] = {}  # (pivot, descriptor) -> the source's similarity to that truth
        for label, (synth, true_depth) in synthesizers.items():
            view = synth.synthesize(source, vp, depth=depth if true_depth else None)
            if not view.mask.any():
                continue
            pivot = float((view.depth if view.depth is not None else depth).mean())
            if pivot not in truths:
                truths[pivot] = street.render(relative_pose(vp, pivot) @ source_pose, K, shape)[0]
            truth = truths[pivot]
            psnr, ssim = masked_psnr_ssim(view.image, truth, view.mask)
            row = {"synthesizer": label, "position": z, "azimuth": vp.azimuth, "elevation": vp.elevation,
                   "radius": vp.radius, "valid": float(view.mask.mean()), "psnr": psnr, "ssim": ssim}
            for d in descriptors:
                if (pivot, d.name) not in baseline:
                    baseline[pivot, d.name] = pair_similarity(d, source, truth)
                row[f"sim_{d.name}"] = pair_similarity(d, view.image, truth)
                row[f"gain_{d.name}"] = row[f"sim_{d.name}"] - baseline[pivot, d.name]
            rows.append(row)
    return pd.DataFrame(rows)


def ground_synthesizers() -> dict[str, tuple[Synthesizer, bool]]:
    """The synthesizers the ground-plane study compares (``label: (synthesizer, given the true depth)``): each
    renderer with the true depth, the ground prior (this scene's geometry) and Corridor's box prior (a wrong guess)."""
    corridor_box = datasets.spec("corridor").scene
    out = {}
    for renderer in ("splat", "mesh"):
        kw = {"renderer": renderer, "fovy_deg": 60.0, "inpaint": "none"}
        out[f"{renderer}, true depth"] = (synthesis.get("warp", **kw), True)
        out[f"{renderer}, ground prior"] = (synthesis.get("warp", depth="ground", **kw), False)
        out[f"{renderer}, corridor box prior"] = (synthesis.get("warp", depth="box", depth_options=corridor_box.depth_options, **kw), False)
    return out


def street_synthesizers(learned: Sequence[str] = ()) -> dict[str, tuple[Synthesizer, bool]]:
    """The synthesizers the rendered-street study compares: each renderer with the true depth, the street's box
    prior, the ground prior and a plane at 10 m; the mesh renderer with each learned depth source present; and the
    source itself (``identity``)."""

    street_box = street_scene()
    out = {}
    for renderer in ("splat", "mesh"):
        kw = {"renderer": renderer, "inpaint": "none"}
        out[f"{renderer}, true depth"] = (synthesis.get("warp", **kw), True)
        out[f"{renderer}, street box prior"] = (synthesis.get("warp", depth="box", depth_options=street_box.depth_options, **kw), False)
        out[f"{renderer}, ground prior"] = (synthesis.get("warp", depth="ground", **kw), False)
        out[f"{renderer}, plane 10 m"] = (synthesis.get("warp", depth="plane", depth_options={"distance": 10.0}, **kw), False)
    for name in learned:
        out[f"mesh, {name}"] = (synthesis.get("warp", depth=name, inpaint="none"), False)
    out["identity (the source)"] = (synthesis.get("identity"), False)
    return out


def study_captions(scores: pd.DataFrame, n_positions: int) -> list[tuple[str, str, str]]:
    """``(column, caption, format)`` for each table of :func:`rendered_study`: PSNR, SSIM, the warped share, and each
    descriptor's similarity gain (one decimal for SAD's large negative scores, two for a cosine's)."""
    captions = [("psnr", f"PSNR (dB), mean over {n_positions} camera positions", "{:.1f}"), ("ssim", "SSIM", "{:.3f}"),
                ("valid", "share of the view that was warped (not a hole)", "{:.0%}")]
    for name in [c.removeprefix("gain_") for c in scores.columns if c.startswith("gain_")]:
        digits = 1 if scores[f"gain_{name}"].abs().max() >= 1 else 2
        captions.append((f"gain_{name}", f"{name}: similarity gain, synthetic-to-true minus source-to-true", f"{{:+.{digits}f}}"))
    return captions


def street_scene() -> datasets.Scene:
    """The rendered street's own geometry as a scene prior (what the registry states for it)."""
    return datasets.DATASETS["rendered"].scene


def ground_study(synthesizers: dict[str, tuple[Synthesizer, bool]], viewpoints: Sequence[Viewpoint],
                 shape: tuple[int, int] = (240, 320), fovy_deg: float = 60.0, camera_height: float = 1.6,
                 far: float = 30.0) -> pd.DataFrame:
    """Score synthesizers on the ground plane (:func:`nvslib.scenes.ground_scene`), on the ground only.

    ``synthesizers`` maps a label to ``(synthesizer, use_true_depth)`` as in
    :func:`rendered_study`; each must render with ``fovy_deg``. One row per
    (label, viewpoint): PSNR and SSIM against the exact homography, over the
    ground pixels of the new view that the synthesizer covered (``valid``: their
    share of all ground pixels of the new view).
    """
    image, depth, ground = scenes.ground_scene(shape, fovy_deg, camera_height, far)
    K = intrinsics(shape[1], shape[0], fovy_deg)
    rows = []
    for vp in viewpoints:
        for label, (synth, true_depth) in synthesizers.items():
            view = synth.synthesize(image, vp, depth=depth if true_depth else None)
            pivot = float((view.depth if view.depth is not None else depth).mean())  # the pose it rendered
            truth, seen = scenes.ground_truth_view(image, ground, relative_pose(vp, pivot), K, camera_height)
            psnr, ssim = masked_psnr_ssim(view.image, truth, seen & view.mask)
            rows.append({"synthesizer": label, "azimuth": vp.azimuth, "elevation": vp.elevation, "radius": vp.radius,
                         "valid": float((seen & view.mask).sum() / max(seen.sum(), 1)), "psnr": psnr, "ssim": ssim})
    return pd.DataFrame(rows)


# ---------------------------------------------------------------------- a real stereo pair


@dataclass(frozen=True)
class StereoPair:
    """A rectified stereo pair with the true depth of its left image: a real novel-view benchmark.

    The right camera is the left one moved ``baseline`` metres to its right, its
    principal point ``principal_dx`` pixels further right (Middlebury's ``doffs``).
    ``depth`` is in metres, NaN where the pair's ground truth has no disparity.
    """

    name: str
    left: np.ndarray
    right: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    baseline: float
    principal_dx: float

    @property
    def known(self) -> np.ndarray:
        """Pixels of the left image with a true depth."""
        return np.isfinite(self.depth)

    def camera(self, fraction: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Pose (left-to-new camera) and intrinsics of a camera ``fraction`` of the way to the right one."""
        pose = np.eye(4)
        pose[0, 3] = -fraction * self.baseline
        K = self.K.copy()
        K[0, 2] += fraction * self.principal_dx
        return pose, K


@lru_cache(maxsize=1)
def motorcycle() -> StereoPair:
    """Middlebury 2014 "motorcycle" (Scharstein et al., GCPR 2014), as scikit-image bundles it (quarter size).

    Calibration from ``skimage.data.stereo_motorcycle``'s docstring: focal length
    994.978 px, principal point (311.193, 254.877), principal point dx 31.086 px,
    baseline 193.001 mm; depth = f * B / (disparity + dx).
    """
    import skimage.data

    left, right, disparity = skimage.data.stereo_motorcycle()
    f, baseline, dx = 994.978, 0.193001, 31.086
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = f * baseline / (disparity.astype(np.float64) + dx)
    depth[~(np.isfinite(depth) & (depth > 0))] = np.nan
    K = np.array([[f, 0.0, 311.193], [0.0, f, 254.877], [0.0, 0.0, 1.0]])
    return StereoPair("Middlebury 2014 motorcycle", left, right, depth, K, baseline, dx)


def stereo_view(pair: StereoPair, depth: np.ndarray, fraction: float = 1.0,
                fill: bool = False, ramp: int = RAMP) -> tuple[np.ndarray, np.ndarray]:
    """The view ``fraction`` of the baseline to the right, rendered from the left image with ``depth``
    (the mesh renderer; pixels without a finite depth are not drawn); holes pull-push filled when ``fill``.
    ``ramp``: the renderer's widest depth step (:func:`nvslib.synthesis.raster.depth_edges`)."""
    known = np.isfinite(depth)
    solid = np.where(known, depth, np.nanmedian(depth))
    pose, K_target = pair.camera(fraction)
    image, mask = forward_warp(pair.left, solid, pair.K, pose, known, K_target=K_target, ramp=ramp)
    return (push_pull_fill(image, mask) if fill else image), mask


EDGE_RULES = {"steps over 1 pixel (Warp v2)": 1, "steps over up to 2 pixels (Warp v3)": 2}


def edge_rule_study(pair: StereoPair, rules: dict[str, int] = EDGE_RULES) -> pd.DataFrame:
    """The right view from the true depth under each depth-edge rule (``ramp`` of
    :func:`nvslib.synthesis.raster.depth_edges`) against the real right image.

    ``drawn``: share of the image the mesh covers; ``psnr``/``ssim``: on the pixels
    every rule draws; ``only_this_rule``: share of the image drawn by this rule and
    not by the last one (for the old rule: its streaks across disocclusions), with
    ``error_there``, their mean absolute grey-level error; ``psnr_filled``/``ssim_filled``:
    holes filled, on the whole image.
    """
    views = {label: stereo_view(pair, pair.depth, ramp=ramp) for label, ramp in rules.items()}
    common = np.logical_and.reduce([mask for _, mask in views.values()])
    last_mask = list(views.values())[-1][1]
    rows = []
    for label, (image, mask) in views.items():
        psnr, ssim = masked_psnr_ssim(image, pair.right, common)
        only = mask & ~last_mask
        error = np.abs(image.astype(float) - pair.right).mean(axis=2)
        filled = push_pull_fill(image, mask)
        psnr_all, ssim_all = masked_psnr_ssim(filled, pair.right, np.ones(mask.shape, bool))
        rows.append({"rule": label, "ramp": rules[label], "drawn": float(mask.mean()), "psnr": psnr, "ssim": ssim,
                     "only_this_rule": float(only.mean()), "error_there": float(error[only].mean()) if only.any() else np.nan,
                     "psnr_filled": psnr_all, "ssim_filled": ssim_all})
    return pd.DataFrame(rows)


def stereo_depths(pair: StereoPair, sources: Sequence[str] = ("plane", "ground", "box"),
                  learned: Sequence[str] = ()) -> dict[str, np.ndarray]:
    """Depth maps of the left image: the true one, a plane at its median, each prior with its default
    options, and each learned source in ``learned`` (their weights must be present)."""
    from .synthesis import depth as depth_sources

    median = float(np.nanmedian(pair.depth))
    out = {"true depth": pair.depth}
    for source in sources:
        options = {"distance": median} if source == "plane" else {}
        label = f"plane at the median ({median:.2f} m)" if source == "plane" else f"{source} prior"
        out[label] = depth_sources.estimate(source, pair.left, pair.K, **options)
    for source in learned:
        out[source] = depth_sources.estimate(source, pair.left, pair.K)
    return out


def stereo_dataset(pair: StereoPair) -> datasets.Dataset:
    """The pair as a one-place dataset (left image the reference, right the query; PNG files in the cache),
    for the descriptors that configure themselves from a dataset (DenseVLAD learns its vocabulary)."""
    from PIL import Image

    from .cache import atomic_write
    from .paths import cache_dir

    folder = cache_dir() / "datasets" / f"stereo-{pair.name.split()[-1]}"
    paths = []
    for side, image in (("reference", pair.left), ("query", pair.right)):
        path = folder / side / "0000.png"
        if not path.is_file():
            atomic_write(path, lambda tmp, image=image: Image.fromarray(image).save(tmp, format="PNG"))
        paths.append(path)
    truth = np.ones((1, 1), bool)
    return datasets.Dataset(pair.name, [paths[0]], [paths[1]], truth, truth)


def stereo_study(pair: StereoPair, depths: dict[str, np.ndarray],
                 descriptors: Sequence[Descriptor] = ()) -> pd.DataFrame:
    """Score the right view synthesised with each depth map against the real right image.

    ``covisible`` is where the true depth's mesh covers the right view (the
    pixels both views see). ``psnr``/``ssim``: over the covisible pixels the
    synthesiser also covered (``covered``: their share); ``psnr_filled``/
    ``ssim_filled``: holes filled, over the whole image. Per descriptor,
    ``gain_<name>``: similarity of the synthetic view to the real right image
    minus that of the left image (positive: the synthetic view is closer). The
    first row is the left image itself, unsynthesised.
    """
    _, covisible = stereo_view(pair, pair.depth)
    everywhere = np.ones(covisible.shape, bool)
    descriptors = configured(descriptors, lambda: stereo_dataset(pair))
    views = {"left image (no synthesis)": (pair.left, covisible, pair.left)}
    for label, depth in depths.items():
        image, mask = stereo_view(pair, depth)
        views[label] = (image, mask & covisible, push_pull_fill(image, mask))
    rows = []
    for label, (image, mask, filled) in views.items():
        psnr, ssim = masked_psnr_ssim(image, pair.right, mask)
        psnr_all, ssim_all = masked_psnr_ssim(filled, pair.right, everywhere)
        row = {"depth": label, "covered": float(mask.sum() / covisible.sum()), "psnr": psnr, "ssim": ssim,
               "psnr_filled": psnr_all, "ssim_filled": ssim_all}
        for d in descriptors:
            row[f"gain_{d.name}"] = pair_similarity(d, filled, pair.right) - pair_similarity(d, pair.left, pair.right)
        rows.append(row)
    return pd.DataFrame(rows)


def label_sweeps(scores: pd.DataFrame) -> pd.DataFrame:
    """Name each row's sweep (``elevation`` when the azimuth is 0, else ``azimuth``) and its angle."""
    return scores.assign(sweep=np.where(scores.azimuth == 0, "elevation", "azimuth"),
                         angle=scores[["azimuth", "elevation"]].abs().max(axis=1))


def sweep_table(scores: pd.DataFrame, value: str) -> pd.DataFrame:
    """``value`` per synthesizer (rows) and (sweep, angle) (columns), averaged over camera positions."""
    return label_sweeps(scores).pivot_table(index="synthesizer", columns=["sweep", "angle"], values=value)


def offset_pair_gains(dataset: datasets.Dataset, other_side: Sequence, synthesizer: Synthesizer,
                      descriptors: Sequence[Descriptor], angles: Sequence[float], n_pairs: int = 20) -> pd.DataFrame:
    """Does orbiting image ``i`` of ``dataset``'s reference traverse towards a second, laterally offset
    traverse (``other_side[i]``: paths of the same places) bring it closer to that traverse's image?

    One row per (descriptor, signed azimuth, pair): ``gain`` = similarity of the
    synthetic view to the offset image minus that of the unaltered image.
    """
    rows = []
    n = min(len(other_side), dataset.n_reference)
    bound = synthesizer.bind(dataset)
    descriptors = configured(descriptors, lambda: dataset)
    for i in range(0, n, max(1, n // n_pairs)):
        image, other = dataset.reference_image(i), datasets.load_image(other_side[i])
        for d in descriptors:
            base = pair_similarity(d, image, other)
            for a in angles:
                for sign in (-1, 1):
                    view = bound.synthesize(image, Viewpoint(sign * a, 0, 0)).image
                    rows.append({"descriptor": d.name, "azimuth": sign * a, "pair": i,
                                 "gain": pair_similarity(d, view, other) - base})
    return pd.DataFrame(rows)


def second_traverse(dataset: datasets.Dataset) -> list:
    """The other side's traverse of a dataset that has one (GardensPoint: ``day_left`` beside the reference
    ``day_right``); an empty list otherwise."""
    spec = datasets.DATASETS.get(dataset.name)
    side = getattr(spec, "second_traverse", None) if spec else None
    if not side:
        return []
    folder = dataset.reference_paths[0].parent.parent / side
    return datasets.list_images(folder) if folder.is_dir() else []


def offset_traverse(dataset: datasets.Dataset) -> datasets.Dataset | None:
    """The dataset with its second traverse as the queries (GardensPoint: ``day_right`` references against
    ``day_left`` queries, the same walk on the other side of the path), or ``None`` when it has none."""
    other = second_traverse(dataset)
    if len(other) != dataset.n_query:
        return None
    return datasets.Dataset(dataset.name, dataset.reference_paths, other, dataset.gt_hard, dataset.gt_soft,
                            scene=dataset.scene)


# ---------------------------------------------------------------------- the work the chapter's studies will do


def orbit_viewpoints(angles: Sequence[float], radius: float = 0.1) -> list[Viewpoint]:
    """The fidelity sweeps' viewpoints: each angle in elevation (azimuth 0), then each in azimuth (elevation 0)."""
    return [Viewpoint(0, a, radius) for a in angles] + [Viewpoint(a, 0, radius) for a in angles]


RENDERED_PIVOTS = 4  # rendered_study's distinct true views per viewpoint: one per depth its synthesizers orbit about
RENDERED_SHAPE = (120, 160)  # rendered_study's image size


def rendered_study_work(synthesizers: dict, viewpoints: Sequence[Viewpoint], descriptors: Sequence[Descriptor],
                        positions: Sequence[float]) -> list[Work]:
    """What :func:`rendered_study` computes: a source render per position; per position and viewpoint each synthesizer's
    view and a true render per orbit pivot; each descriptor describes every (view, truth) and (source, truth) pair."""
    town, warp = datasets.load("rendered"), synthesis.get("warp")
    views = len(positions) * len(viewpoints) * len(synthesizers)
    truths = len(positions) * (1 + len(viewpoints) * RENDERED_PIVOTS)
    described = 2 * views + 2 * len(positions) * len(viewpoints) * RENDERED_PIVOTS
    return [Work("exact", "rendered street", "(views: exact)", truths, by="orbit"),
            Work("view", "rendered street", "(views: warp)", views, by=warp, on=town),
            *(Work("describe", "rendered street", d.name, described, by=d.bind(town), on=town, shape=RENDERED_SHAPE,
                   sample=town.reference_paths) for d in descriptors)]


def fixed_studies_seconds(descriptors: Sequence[Descriptor], angles: Sequence[float]) -> float:
    """Seconds of the ground study at the chapter's ``angles``, the stereo pair's study and its depth-edge rules (sized
    by ``angles`` and the descriptors alone), run once as the chapter runs them, cached (:mod:`nvslib.calibration`)."""
    from .calibration import calibrated

    def measure() -> float:
        start = time.perf_counter()
        ground_study(ground_synthesizers(), orbit_viewpoints(angles))
        pair = motorcycle()
        stereo_study(pair, stereo_depths(pair), descriptors)
        edge_rule_study(pair)
        return time.perf_counter() - start

    fields = {"descriptors": sorted(f"{d.name}-{d.config_hash}" for d in descriptors), "angles": list(angles)}
    return calibrated("fidelity-fixed", fields, "seconds", measure)


@study("view fidelity")
def _fidelity(parameters: dict, loaded: dict, descriptors: dict) -> list[Work]:
    """The street study at the chapter's ``positions`` and ``angles`` (learned depths whose weights are on disk), and
    its ground, stereo and edge studies, timed as a whole."""
    used = [descriptors[n] for n in parameters.get("descriptors_used", []) if n in descriptors]
    angles = parameters.get("angles", [])
    learned = [n for n in parameters.get("learned_depth", []) if synthesis.depth.weights_present(n)]
    return [*rendered_study_work(street_synthesizers(learned), orbit_viewpoints(angles), used, parameters.get("positions", [])),
            Work("measured", "motorcycle pair", "(ground, stereo, edge studies)", 1,
                 by=lambda: fixed_studies_seconds(used, angles))]
