"""Is the build plan's estimate right? A reduced build, planned and then run, on this machine.

Two chapters (Table I and the injection grid) on Corridor with the weight-free descriptors, in a
cold cache: the plan's estimate of descriptor and view time (``nvslib.plan``, from its per-descriptor
calibration of describing and matching, and each chapter's start) against the measured wall time of
the chapters run one at a time. The measured time also holds what the plan leaves out (statistics,
writing the notebook), so the ratio is the plan's whole error for a build of this shape; the
acceptance bound is 30%.

Run: .venv/bin/python benchmarks/plan.py
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import yaml

CHAPTERS = [
    {"name": "baseline", "part": "paper", "study": "base matrices", "notebook": "notebooks/01_baseline.ipynb",
     "parameters": {"datasets": ["corridor"], "descriptors_used": ["sad", "hog", "hdc-sift", "cohog"]}},
    {"name": "grid", "part": "paper", "study": "injection grid", "figures": ["delta_against_k"], "notebook": "notebooks/04_grid.ipynb",
     "parameters": {"datasets": ["corridor"], "descriptors_used": ["sad", "hog", "hdc-sift", "cohog"], "ks": [10, 50],
                    "levels": ["medium"], "seeds": [0], "synthesizer_name": "warp", "synthesizer_options": {}}},
]


def main():
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["NVSLIB_CACHE"] = str(Path(tmp) / "cache")
        os.environ.setdefault("NVSLIB_OFFLINE", "1")
        from nvslib import plan
        from nvslib.book import build

        chapters = [{**c, "output": str(Path(tmp) / "results" / Path(c["notebook"]).name)} for c in CHAPTERS]
        spec = Path(tmp) / "chapters.yml"
        spec.write_text(yaml.safe_dump({"chapters": chapters}))
        lines = build.plan_lines(build.chapters_of(spec))
        estimate = plan.total_seconds(lines)
        start = time.perf_counter()
        build.run_chapters(build.chapters_of(spec), jobs=1, force=True)
        measured = time.perf_counter() - start
    print(plan.format_plan(lines, 1))
    print(f"\nplan estimate {estimate:.0f} s, measured {measured:.0f} s: measured / estimate = {measured / estimate:.2f} "
          f"({'within' if abs(measured / estimate - 1) <= 0.3 else 'outside'} 30%)")


if __name__ == "__main__":
    main()
