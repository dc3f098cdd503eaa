"""How close is a synthetic view to the true view from the same pose?

On the rendered street canyon (:mod:`nvslib.scenes`) every pose has its true
image, so a synthesised view can be scored against it: PSNR and SSIM on the
pixels the synthesizer carried over from the source (its mask), and descriptor
similarity synthetic-to-true against source-to-true (does the synthetic view
bring the source closer to what the camera at the new pose sees?).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd
from skimage.metrics import peak_signal_noise_ratio, structural_similarity
from tqdm.auto import tqdm

from . import scenes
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
    own depth source. One row per (label, position, viewpoint).
    """
    K = intrinsics(shape[1], shape[0])
    rows = []
    jobs = [(z, vp) for z in positions for vp in viewpoints]
    for z, vp in tqdm(jobs, desc="fidelity", disable=not progress):
        source_pose = scenes.traverse_pose(z)
        source, depth = scenes.render(source_pose, K, shape)
        truth, _ = scenes.render(relative_pose(vp, float(depth.mean())) @ source_pose, K, shape)
        baseline = {d.name: pair_similarity(d, source, truth) for d in descriptors}
        for label, (synth, true_depth) in synthesizers.items():
            view = synth.synthesize(source, vp, depth=depth if true_depth else None)
            psnr, ssim = masked_psnr_ssim(view.image, truth, view.mask)
            row = {"synthesizer": label, "position": z, "azimuth": vp.azimuth, "elevation": vp.elevation,
                   "radius": vp.radius, "valid": float(view.mask.mean()), "psnr": psnr, "ssim": ssim}
            for d in descriptors:
                row[f"sim_{d.name}"] = pair_similarity(d, view.image, truth)
                row[f"gain_{d.name}"] = row[f"sim_{d.name}"] - baseline[d.name]
            rows.append(row)
    return pd.DataFrame(rows)
