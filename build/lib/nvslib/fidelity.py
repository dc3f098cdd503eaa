"""How close is a synthetic view to the true view from the same pose?

Two scenes of :mod:`nvslib.scenes` have exact novel views. On the rendered
street canyon every pose has its true image (:func:`rendered_study`); on the
ground plane the true view of the ground is a homography of the source
(:func:`ground_study`). A synthesised view is scored against the truth by PSNR
and SSIM on the pixels the synthesizer carried over from the source (its mask),
and, on the canyon, by descriptor similarity synthetic-to-true against
source-to-true (does the synthetic view bring the source closer to what the
camera at the new pose sees?).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd
from skimage.metrics import peak_signal_noise_ratio, structural_similarity
from .progress import tqdm

from . import datasets, scenes
from .descriptors.base import Descriptor
from .synthesis import Synthesizer, Viewpoint, intrinsics, relative_pose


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


def rendered_study(synthesizers: dict[str, tuple[Synthesizer, bool]], viewpoints: Sequence[Viewpoint],
                   descriptors: Sequence[Descriptor], positions: Sequence[float] = (0.0, 4.0, 8.0),
                   shape: tuple[int, int] = (120, 160), progress: bool = True) -> pd.DataFrame:
    """Score every synthesizer at every viewpoint and camera position on the rendered canyon.

    ``synthesizers`` maps a label to ``(synthesizer, use_true_depth)``: with
    ``True`` the synthesizer gets the rendered depth map, otherwise it uses its
    own depth source. A view is scored against the true image from the pose it
    rendered: the orbit pivot is the mean of the depth the synthesizer used (its
    own prior's, when not given the true depth). One row per (label, position,
    viewpoint).
    """
    K = intrinsics(shape[1], shape[0])
    rows = []
    jobs = [(z, vp) for z in positions for vp in viewpoints]
    for z, vp in tqdm(jobs, desc="fidelity", disable=not progress):
        source_pose = scenes.traverse_pose(z)
        source, depth = scenes.render(source_pose, K, shape)
        truths: dict[float, np.ndarray] = {}
        for label, (synth, true_depth) in synthesizers.items():
            view = synth.synthesize(source, vp, depth=depth if true_depth else None)
            if not view.mask.any():
                continue
            pivot = float((view.depth if view.depth is not None else depth).mean())
            if pivot not in truths:
                truths[pivot] = scenes.render(relative_pose(vp, pivot) @ source_pose, K, shape)[0]
            truth = truths[pivot]
            psnr, ssim = masked_psnr_ssim(view.image, truth, view.mask)
            row = {"synthesizer": label, "position": z, "azimuth": vp.azimuth, "elevation": vp.elevation,
                   "radius": vp.radius, "valid": float(view.mask.mean()), "psnr": psnr, "ssim": ssim}
            for d in descriptors:
                row[f"sim_{d.name}"] = pair_similarity(d, view.image, truth)
                row[f"gain_{d.name}"] = row[f"sim_{d.name}"] - pair_similarity(d, source, truth)
            rows.append(row)
    return pd.DataFrame(rows)


def canyon_scene() -> datasets.Scene:
    """The rendered canyon's own geometry as a scene prior (what the registry states for it)."""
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
