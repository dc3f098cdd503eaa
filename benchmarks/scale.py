"""How time and memory grow with a dataset's size: ``nvslib.experiment.evaluate`` of VPR-methods-evaluation folders of
5k to 80k references (queries 10%), made of Corridor's images hard-linked under UTM names.

Each folder holds Corridor's 111 reference and 111 query images many times over, at places 5 m apart along a line
(reference ``i`` shows Corridor's reference ``i mod 111``; a query at place ``p`` shows Corridor's query ``p mod 111``),
so every query has positives within VPR-methods-evaluation's 25 m. Features are cached by content, so after the first
size only the protocol is measured: loading the folder (ground truth by radius neighbours), the matrix from the
cached features (streamed a block of references at a time above 4 M pairs, :mod:`nvslib.blocks`) and the metrics.
Each run is its own process; its peak RSS is that process's (``ru_maxrss``). Descriptors: HOG (35,721-D) and the
example plugin's gradient thumbnail at 32 x 16 (512-D, cosine).

Run: .venv/bin/python benchmarks/scale.py [--sizes 5000 10000 20000 40000 80000] [--src DIR] [--grid]
(``--src``: another checkout's ``src`` folder, to measure an older version on the same folders; ``--grid``: a grid
row, 10 warp views injected into the queries, and its base, by ``run_grid``, instead of ``evaluate``.)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SPACING_M = 5.0

CHILD = r"""
import json, resource, sys, time
sys.path.insert(0, sys.argv[3])
from nvslib import datasets, descriptors, experiment
start = time.perf_counter()
ds = datasets.load(sys.argv[1])
loaded = time.perf_counter() - start
if sys.argv[2] == "thumbnail-512":
    from nvslib_example_plugin import GradientThumbnail
    d = GradientThumbnail(width=32, height=16)
else:
    d = descriptors.get(sys.argv[2])
if sys.argv[4] == "grid":  # one grid row: 10 views injected into the queries, and the base
    from nvslib import synthesis
    result = experiment.run_grid([ds], [d], synthesis.get("warp"), targets=["query"], ks=[10], levels=["medium"],
                                 seeds=[0], progress=False).iloc[0]
else:
    result = experiment.evaluate(ds, d, progress=False)
print(json.dumps({"load_s": loaded, "wall_s": time.perf_counter() - start, "auc": float(result["auc"]),
                  "recall@1": float(result["recall@1"]), "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}))
"""


def make_folder(root: Path, n_reference: int) -> Path:
    """A VPR-methods-evaluation folder of ``n_reference`` references and ``n_reference // 10`` queries (hard links)."""
    from nvslib import datasets

    corridor = datasets.load("corridor")
    folder = root / f"corridor-x{n_reference}"
    for side in ("database", "queries"):
        (folder / side).mkdir(parents=True)
    for i in range(n_reference):
        os.link(corridor.reference_paths[i % corridor.n_reference], folder / "database" / f"@{i * SPACING_M:.2f}@0.00@{i:06d}@.jpg")
    for j in range(n_reference // 10):
        place = 10 * j
        os.link(corridor.query_paths[place % corridor.n_query], folder / "queries" / f"@{place * SPACING_M + 1:.2f}@0.00@{j:06d}@.jpg")
    return folder


def run(folder: Path, descriptor: str, src: Path, cache: Path, what: str = "evaluate") -> dict:
    env = {**os.environ, "NVSLIB_CACHE": str(cache), "NVSLIB_OFFLINE": "1", "PYTHONPATH": str(src)}
    plugin = REPO / "examples" / "nvslib-example-plugin" / "src"
    out = subprocess.run([sys.executable, "-c", CHILD, str(folder), descriptor, str(plugin), what], env=env, capture_output=True,
                         text=True)
    if out.returncode:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr.strip() else f"exit {out.returncode}"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[5000, 10000, 20000, 40000, 80000])
    parser.add_argument("--descriptors", nargs="+", default=["hog", "thumbnail-512"])
    parser.add_argument("--src", type=Path, default=REPO / "src")
    parser.add_argument("--grid", action="store_true", help="a grid row (10 views injected into the queries) and its base, "
                        "by run_grid, instead of evaluate")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "cache"
        warm = make_folder(Path(tmp), 1110)  # every Corridor image described once: the sizes measure the protocol
        for descriptor in args.descriptors:
            run(warm, descriptor, args.src, cache)
        rows = []
        for n in args.sizes:
            folder = make_folder(Path(tmp), n)
            for descriptor in args.descriptors:
                row = {"references": n, "queries": n // 10, "pairs (M)": n * (n // 10) / 1e6, "descriptor": descriptor,
                       **run(folder, descriptor, args.src, cache, "grid" if args.grid else "evaluate")}
                rows.append(row)
                print(json.dumps(row), flush=True)
    import pandas as pd

    table = pd.DataFrame(rows)
    if "wall_s" in table:
        first = table.groupby("descriptor")[["wall_s", "pairs (M)"]].transform("first")
        table["time / pairs, against the smallest"] = (table["wall_s"] / first["wall_s"]) / (table["pairs (M)"] / first["pairs (M)"])
    print(table.round(3).to_string(index=False))


if __name__ == "__main__":
    main()
