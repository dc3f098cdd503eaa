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
QUICK_TAG = "quick"  # the descriptors of the quick profile carry this tag in their registry entry
QUICK_LIMITS = {"seeds": 2, "positions": 2, "query_offsets": 2}  # list parameters cut to their first values
QUICK_VALUES = {"places": 60, "per_place": 2}  # sizes cut to at most these
DESCRIPTOR_LISTS = ("descriptors_used",)  # chapter parameters that hold a descriptor selection
DATASET_LISTS = ("datasets",)  # chapter parameters that hold a list of datasets (names or folders)


def weight_free() -> list[str]:
    """The registered descriptors that need no downloaded weights."""
    return descriptors_module.with_tags("weight-free")


def resolve(selection) -> list[str]:
    """A chapter's descriptor selection (a list of names, ``{"tags": [...], "names": [...]}`` or ``"all"``) as
    registered names, in the tables' order (the paper's columns first, then the registry's)."""
    from ..tables import descriptor_order

    return descriptor_order(descriptors_module.select(selection))


def apply_profile(chapters: list[dict], profile: str, descriptors: list[str] = (), datasets: list[str] = ()) -> list[dict]:
    """The chapters with their descriptor selections resolved and cut by ``profile`` (and, for ``quick``, their
    sizes cut), then ``descriptors`` added to every chapter that compares descriptors and ``datasets`` to every
    chapter that runs a list of datasets (``python -m nvslib.book --descriptor ... --dataset ...``).

    * ``full``: every registered descriptor (plugins included);
    * ``paper``: the chapter's own selection, cut to the weight-free descriptors and, in the paper's chapters
      (``part: paper``), those tagged ``paper``;
    * ``quick``: the chapter's selection cut to those tagged ``quick`` (at least one of them).
    """
    import copy

    if profile not in PROFILES:
        raise NvslibError(f"unknown profile {profile!r}; choose one of {', '.join(PROFILES)}")
    extra = [descriptors_module.DESCRIPTORS.key(n) for n in descriptors]
    out = copy.deepcopy(chapters)
    free = set(weight_free())
    paper, quick = set(descriptors_module.with_tags("paper")), descriptors_module.with_tags(QUICK_TAG)
    for chapter in out:
        p = chapter.setdefault("parameters", {})
        for key in (k for k in DESCRIPTOR_LISTS if k in p):
            chosen = resolve(p[key])
            if profile == "full":
                chosen = resolve("all")
            elif profile == "paper":
                keep = free | (paper if chapter.get("part") == "paper" else set())
                chosen = [n for n in chosen if n in keep]
            else:
                chosen = [n for n in chosen if n in quick] or quick[:1]
            p[key] = chosen + [n for n in extra if n not in chosen]
        for key in (k for k in DATASET_LISTS if k in p):
            p[key] = list(p[key]) + [d for d in datasets if d not in p[key]]
    if profile == "quick":
        for chapter in out:
            p = chapter["parameters"]
            for key, n in QUICK_LIMITS.items():
                if isinstance(p.get(key), list):
                    p[key] = p[key][:n]
            p.update({k: min(p[k], v) for k, v in QUICK_VALUES.items() if k in p})  # at most these sizes
    return out


def chapters_of(spec: Path, only: list[str] | None = None, profile: str | None = None, descriptors: list[str] = (),
                datasets: list[str] = ()) -> list[dict]:
    """The chapters of ``spec`` (all, or those named in ``only``) under ``profile`` (``None``: the selections
    resolved, as written), with ``descriptors`` and ``datasets`` added (:func:`apply_profile`)."""
    chapters = yaml.safe_load(spec.read_text())["chapters"]
    if only:
        unknown = set(only) - {c["name"] for c in chapters}
        if unknown:
            raise NvslibError(f"no chapter named {', '.join(sorted(unknown))} in {spec}; chapters: {', '.join(c['name'] for c in chapters)}")
        chapters = [c for c in chapters if c["name"] in only]
    if profile is None:
        import copy

        chapters = copy.deepcopy(chapters)
        for chapter in chapters:
            p = chapter.get("parameters", {})
            p.update({k: resolve(p[k]) for k in DESCRIPTOR_LISTS if k in p})
        return chapters
    return apply_profile(chapters, profile, descriptors, datasets)


def inputs_of(chapters: list[dict]) -> tuple[list[str], list[str]]:
    """The datasets and descriptors the chapters ask for."""
    names = sorted({n for c in chapters for n in c.get("parameters", {}).get("datasets", [])} |
                   {c["parameters"]["dataset"] for c in chapters if "dataset" in c.get("parameters", {})})
    used = sorted({n for c in chapters for n in c.get("parameters", {}).get("descriptors_used", [])} |
                  {c["parameters"]["descriptor"] for c in chapters if "descriptor" in c.get("parameters", {})})
    return names, used
