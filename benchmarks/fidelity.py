"""How close the geometric views are to the true views: the 0.1 splat renderer against the mesh
renderer, per depth source, on the two scenes with exact novel views (all numbers from this run).

* ground plane (320x240, 60 degrees, camera 1.6 m above the ground, backdrop at 30 m): PSNR and
  SSIM on the ground against the exact homography;
* rendered street canyon (160x120): PSNR and SSIM against the true image from the same pose,
  averaged over 3 camera positions. From 20 degrees of azimuth on, the orbit (pivot at the mean
  depth, about 15 m) takes the camera outside the canyon: the mesh renderer shows the back of the
  wall it passed as a hole (its colour is unknown), the splat renderer paints the front texture
  there, which this scene's two-sided texture happens to match; compare PSNR with ``valid``.

Run: .venv/bin/python benchmarks/fidelity.py
"""

from __future__ import annotations

import pandas as pd

from nvslib import fidelity, synthesis
from nvslib.synthesis import Viewpoint

ANGLES = (5, 10, 20, 30, 45)


def sweeps():
    return [Viewpoint(0, a, 0.1) for a in ANGLES] + [Viewpoint(a, 0, 0.1) for a in ANGLES]


def label(frame: pd.DataFrame) -> pd.DataFrame:
    frame = frame.assign(sweep=lambda f: ["elevation" if a == 0 else "azimuth" for a in f.azimuth],
                         angle=lambda f: f[["azimuth", "elevation"]].abs().max(axis=1))
    return frame.pivot_table(index=["synthesizer"], columns=["sweep", "angle"], values=["psnr", "ssim", "valid"])


def main():
    pd.set_option("display.width", 200, "display.max_columns", 40, "display.precision", 3)
    ground = {}
    for renderer in ("splat", "mesh"):
        kw = {"renderer": renderer, "fovy_deg": 60.0, "inpaint": "none"}
        ground[f"{renderer}, true depth"] = (synthesis.get("warp", **kw), True)
        ground[f"{renderer}, ground prior"] = (synthesis.get("warp", depth="ground", **kw), False)
        ground[f"{renderer}, box prior (corridor)"] = (synthesis.get("warp", depth="box", **kw), False)
    print("Ground plane, PSNR (dB) / SSIM on the ground:")
    print(label(fidelity.ground_study(ground, sweeps())).round(3).to_string())
    canyon = {}
    box = fidelity.canyon_scene()
    for renderer in ("splat", "mesh"):
        kw = {"renderer": renderer, "inpaint": "none"}
        canyon[f"{renderer}, true depth"] = (synthesis.get("warp", **kw), True)
        canyon[f"{renderer}, box prior (canyon)"] = (synthesis.get("warp", depth=box.depth, depth_options=box.depth_options, **kw), False)
        canyon[f"{renderer}, ground prior"] = (synthesis.get("warp", depth="ground", **kw), False)
        canyon[f"{renderer}, plane 10 m"] = (synthesis.get("warp", depth="plane", depth_options={"distance": 10.0}, **kw), False)
    canyon["identity (the source)"] = (synthesis.get("identity"), False)
    scores = fidelity.rendered_study(canyon, sweeps(), [], positions=(0.0, 6.0, 12.0), progress=False)
    print("\nRendered canyon, PSNR (dB) / SSIM over the pixels each synthesizer covered:")
    print(label(scores).round(3).to_string())


if __name__ == "__main__":
    main()
