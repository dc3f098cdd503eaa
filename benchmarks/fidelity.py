"""How close the geometric views are to the true views: the 0.1 splat renderer against the mesh
renderer, per depth source, on the three scenes with exact novel views (all numbers from this run).

* the Middlebury 2014 motorcycle stereo pair (741x500, bundled by scikit-image): the right view
  rendered from the left image with the true depth, each prior and the learned depth sources whose
  weights are present, against the real right image (PSNR/SSIM on the pixels both views see, and
  with holes filled on the whole image), and that view under the one-pixel and the two-pixel
  depth-edge rules (the renderer's streaks at the pair's two-pixel disparity ramps);
* ground plane (320x240, 60 degrees, camera 1.6 m above the ground, backdrop at 30 m): PSNR and
  SSIM on the ground against the exact homography;
* rendered street (160x120): PSNR and SSIM against the true image from the same pose,
  averaged over 3 camera positions. Up to 20 degrees the orbit (pivot at the mean depth, about
  14 m) keeps the camera in the street; at 30 and 45 degrees it passes through a façade, and the
  mesh renderer shows the back of that wall as a hole (its colour is unknown): compare PSNR with ``valid``.

Run: .venv/bin/python benchmarks/fidelity.py
"""

from __future__ import annotations

import pandas as pd

from nvslib import descriptors, fidelity, synthesis
from nvslib.synthesis import Viewpoint
from nvslib.synthesis import depth as depth_sources

ANGLES = (5, 10, 20, 30, 45)


def sweeps():
    return [Viewpoint(0, a, 0.1) for a in ANGLES] + [Viewpoint(a, 0, 0.1) for a in ANGLES]


def label(frame: pd.DataFrame) -> pd.DataFrame:
    frame = frame.assign(sweep=lambda f: ["elevation" if a == 0 else "azimuth" for a in f.azimuth],
                         angle=lambda f: f[["azimuth", "elevation"]].abs().max(axis=1))
    return frame.pivot_table(index=["synthesizer"], columns=["sweep", "angle"], values=["psnr", "ssim", "valid"])


def main():
    pd.set_option("display.width", 200, "display.max_columns", 40, "display.precision", 3)
    pair = fidelity.motorcycle()
    learned = [s for s in ("zoedepth", "depth-anything") if depth_sources.weights_present(s)]
    stereo = fidelity.stereo_study(pair, fidelity.stereo_depths(pair, learned=learned),
                                   [descriptors.get(n) for n in ("sad", "hog")])
    print(f"Middlebury motorcycle, right view from the left image ({', '.join(learned) or 'no learned depth: weights absent'}):")
    print(stereo.set_index("depth").round(3).to_string())
    print("\nThe same view from the true depth under the renderer's two depth-edge rules (streaks: only_this_rule):")
    print(fidelity.edge_rule_study(pair).set_index("rule").round(3).to_string())
    print()
    ground = {}
    for renderer in ("splat", "mesh"):
        kw = {"renderer": renderer, "fovy_deg": 60.0, "inpaint": "none"}
        ground[f"{renderer}, true depth"] = (synthesis.get("warp", **kw), True)
        ground[f"{renderer}, ground prior"] = (synthesis.get("warp", depth="ground", **kw), False)
        ground[f"{renderer}, box prior (corridor)"] = (synthesis.get("warp", depth="box", **kw), False)
    print("Ground plane, PSNR (dB) / SSIM on the ground:")
    print(label(fidelity.ground_study(ground, sweeps())).round(3).to_string())
    street = {}
    box = fidelity.street_scene()
    for renderer in ("splat", "mesh"):
        kw = {"renderer": renderer, "inpaint": "none"}
        street[f"{renderer}, true depth"] = (synthesis.get("warp", **kw), True)
        street[f"{renderer}, box prior (street)"] = (synthesis.get("warp", depth=box.depth, depth_options=box.depth_options, **kw), False)
        street[f"{renderer}, ground prior"] = (synthesis.get("warp", depth="ground", **kw), False)
        street[f"{renderer}, plane 10 m"] = (synthesis.get("warp", depth="plane", depth_options={"distance": 10.0}, **kw), False)
    street["identity (the source)"] = (synthesis.get("identity"), False)
    scores = fidelity.rendered_study(street, sweeps(), [], positions=(0.0, 6.0, 12.0), progress=False)
    print("\nRendered street, PSNR (dB) / SSIM over the pixels each synthesizer covered:")
    print(label(scores).round(3).to_string())


if __name__ == "__main__":
    main()
