"""The book's profiles: what each one runs (descriptor lists and sizes per chapter), and the chapter list they
apply to (``book/chapters.yml``)."""

from __future__ import annotations

from pathlib import Path

import yaml

from .. import descriptors as descriptors_module
from ..errors import NvslibError

PROFILE_ENV = "NVSLIB_PROFILE"

PROFILES = {
    "full": "every chapter with every registered descriptor whose weights are present",
    "paper": "the paper's tables and figures with the paper's descriptors and the weight-free ones; "
             "the beyond-the-paper chapters with the weight-free descriptors",
    "quick": "a first look: the fast weight-free descriptors (SAD, HOG, HDC-SIFT), two seeds, smaller sweeps",
}
PROFILE_ORDER = ("full", "paper", "quick")  # largest first: the default is the first whose estimate fits the budget
QUICK_DESCRIPTORS = ("sad", "hog", "hdc-sift")
QUICK_LIMITS = {"seeds": 2, "positions": 2, "query_offsets": 2}  # list parameters cut to their first values
QUICK_VALUES = {"places": 60, "per_place": 2}


def weight_free() -> list[str]:
    """The registered descriptors that need no downloaded weights."""
    return [n for n in descriptors_module.available() if not descriptors_module.get(n).weights]


def apply_profile(chapters: list[dict], profile: str) -> list[dict]:
    """The chapters with their descriptor lists (and, for ``quick``, sizes) set by ``profile``."""
    import copy

    from .tables import PAPER_DESCRIPTORS

    if profile not in PROFILES:
        raise NvslibError(f"unknown profile {profile!r}; choose one of {', '.join(PROFILES)}")
    out = copy.deepcopy(chapters)
    free = weight_free()
    for chapter in out:
        p = chapter.setdefault("parameters", {})
        if "descriptors_used" not in p:
            continue
        if profile == "full":
            p["descriptors_used"] = descriptors_module.available()
        elif profile == "paper":
            keep = set(free) | (set(PAPER_DESCRIPTORS) if chapter.get("part") == "paper" else set())
            p["descriptors_used"] = [n for n in p["descriptors_used"] if n in keep]
        else:
            p["descriptors_used"] = [n for n in p["descriptors_used"] if n in QUICK_DESCRIPTORS] or list(QUICK_DESCRIPTORS[:1])
    if profile == "quick":
        for chapter in out:
            p = chapter["parameters"]
            for key, n in QUICK_LIMITS.items():
                if isinstance(p.get(key), list):
                    p[key] = p[key][:n]
            p.update({k: v for k, v in QUICK_VALUES.items() if k in p})
    return out


def chapters_of(spec: Path, only: list[str] | None = None, profile: str | None = None) -> list[dict]:
    """The chapters of ``spec`` (all, or those named in ``only``) under ``profile`` (``None``: as written)."""
    chapters = yaml.safe_load(spec.read_text())["chapters"]
    if only:
        unknown = set(only) - {c["name"] for c in chapters}
        if unknown:
            raise NvslibError(f"no chapter named {', '.join(sorted(unknown))} in {spec}; chapters: {', '.join(c['name'] for c in chapters)}")
        chapters = [c for c in chapters if c["name"] in only]
    return chapters if profile is None else apply_profile(chapters, profile)


def inputs_of(chapters: list[dict]) -> tuple[list[str], list[str]]:
    """The datasets and descriptors the chapters ask for."""
    names = sorted({n for c in chapters for n in c.get("parameters", {}).get("datasets", [])} |
                   {c["parameters"]["dataset"] for c in chapters if "dataset" in c.get("parameters", {})})
    used = sorted({n for c in chapters for n in c.get("parameters", {}).get("descriptors_used", [])} |
                  {c["parameters"]["descriptor_name"] for c in chapters if "descriptor_name" in c.get("parameters", {})})
    return names, used
