"""What a study will compute, stated before it runs: one small value type (:class:`Work`) and the registry of
studies that state it (:func:`study`).

Each study states its work beside the code that does it, from the same arguments (the injection grid in
:mod:`nvslib.grid_work`, the controls, sweeps and decomposition in :mod:`nvslib.studies`, the extra-views study in
:mod:`nvslib.augment.study`, the fidelity studies in :mod:`nvslib.fidelity`, the ground-to-air study in
:mod:`nvslib.aerial`), and each figure function counts its
own panels (:func:`draws_panels`). A chapter's entry in ``book/chapters.yml`` names its ``study`` and its
``figures``; the plan (:mod:`nvslib.plan`) asks them and turns their work into seconds with the calibration. A
researcher's own chapter is planned the same way, with no change to the library.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from .errors import ConfigError

KINDS = {
    "describe": "images described (hash, decode, describe, write the feature) and, in pairs, scored",
    "view": "views synthesised and written",
    "exact": "exact renders of the rendered street",
    "lookup": "view files looked up without making them",
    "read": "features read back from the cache",
    "row": "grid rows: their views' features read back (count) and their metrics (pairs: one per row)",
    "panel": "figure panels drawn and rendered",
    "measured": "a study timed as a whole (by: a function that returns its seconds, measured once and cached)",
}


@dataclass(frozen=True)
class Work:
    """One unit of a study's work, stated before it runs.

    Parameters
    ----------
    kind
        What is done, one of :data:`KINDS`: it picks the calibration that times a unit.
    dataset
        The dataset's name (``"-"`` for none), as the plan's table shows it.
    label
        The plan table's name for it: a descriptor's name, ``"(views: warp)"``, ``"(grid rows)"``...
    count
        Units: images described, views made, features read back, panels drawn.
    cached
        Of ``count``, what the cache already holds.
    pairs
        (image, query) pairs scored (``describe``) or metric rows (``row``).
    by
        What does it, for the calibration: a bound descriptor, a synthesizer, an exact render's use, a timing function.
    on
        The dataset it is done on (a synthesizer's calibration, a grid row's matrix size).
    shape
        The images' (H, W).
    sample
        Image files a descriptor is calibrated on (what it describes: a matcher's time depends on the pictures).
    queries
        The queries each image is scored against (``describe``'s pairs).
    image_work, pair_work
        ``(key, count)`` of what other chapters may compute too (a dataset's base, a draw's views or their
        features, a scored block): the plan counts each once (:func:`nvslib.scheduling.shared_once`).
    serial
        Done in the chapter's own process, not shared out over its worker processes.
    """

    kind: str
    dataset: str
    label: str
    count: int
    cached: int = 0
    pairs: int = 0
    by: Any = None
    on: Any = None
    shape: tuple = ()
    sample: Sequence = ()
    queries: int = 0
    image_work: tuple = ()
    pair_work: tuple = ()
    serial: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ConfigError(f"unknown kind of work {self.kind!r}; choose one of {', '.join(KINDS)}")


StudyWork = Callable[[dict, dict, dict], list[Work]]
STUDIES: dict[str, StudyWork] = {}
# the modules whose studies register themselves when imported (a plugin's register with study() when it loads)
STUDY_MODULES = ("nvslib.grid_work", "nvslib.studies", "nvslib.augment.study", "nvslib.fidelity", "nvslib.aerial")
PanelCount = Callable[[dict, int, int], int]
FIGURES: dict[str, PanelCount] = {}  # a figure function's name -> its panel count (draws_panels)
FIGURE_MODULES = ("nvslib.figures",)  # the modules whose figures register their panel counts when imported


def study(name: str) -> Callable[[StudyWork], StudyWork]:
    """Register ``function(parameters, datasets, descriptors) -> list[Work]`` as the work of study ``name``: what a
    chapter that names it in ``book/chapters.yml`` will compute, from the chapter's parameters (the book's one
    spelling of each), the datasets present (by name) and the descriptors usable (by name)."""
    def register(function: StudyWork) -> StudyWork:
        STUDIES[name] = function
        return function

    return register


def studies() -> dict[str, StudyWork]:
    """Every registered study by name (the library's study modules imported first)."""
    for module in STUDY_MODULES:
        importlib.import_module(module)
    return STUDIES


def work_of(names: str | Sequence[str] | None, parameters: dict, datasets: dict, descriptors: dict) -> list[Work]:
    """The work of the studies ``names`` (a chapter's ``study``: one name, a list, or none) with its parameters."""
    names = [names] if isinstance(names, str) else list(names or [])
    known = studies()
    for name in names:
        if name not in known:
            raise ConfigError(f"unknown study {name!r} in book/chapters.yml; choose one of {', '.join(sorted(known))}")
    return [w for name in names for w in known[name](parameters, datasets, descriptors)]


def draws_panels(count: Callable[..., int]) -> Callable:
    """Give a figure function its panel count: ``count(parameters, datasets, descriptors)`` (a chapter's parameters,
    the number of its datasets present and of its descriptors usable) is the panels it draws in a chapter, read by
    :func:`panel_work` when the chapter names the figure in ``book/chapters.yml``."""
    def attach(function):
        function.panels = count
        FIGURES[function.__name__] = count
        return function

    return attach


def panel_work(figure_names: Sequence[str], parameters: dict, datasets: int, descriptors: int) -> list[Work]:
    """The panels of a chapter's ``figures`` (names of :mod:`nvslib.figures` functions), one unit of work."""
    for module in FIGURE_MODULES:
        importlib.import_module(module)
    total = 0
    for name in figure_names or []:
        if name not in FIGURES:
            raise ConfigError(f"book/chapters.yml names figure {name!r}, which is no figure of nvslib.figures that "
                              "counts its panels (@draws_panels)")
        total += FIGURES[name](parameters, datasets, descriptors)
    return [Work("panel", "-", "(figures)", total)] if total else []


def chapter_inputs(parameters: dict, datasets: dict, descriptors: dict) -> tuple[list, list]:
    """The datasets present and the descriptors usable that a chapter's parameters name, in their order: ``datasets``
    (or the one case's ``dataset``) and ``descriptors_used`` (or the one case's ``descriptor``)."""
    names = parameters.get("datasets") or ([parameters["dataset"]] if "dataset" in parameters else [])
    used = parameters.get("descriptors_used") or ([parameters["descriptor"]] if "descriptor" in parameters else [])
    return [datasets[n] for n in names if n in datasets], [descriptors[n] for n in used if n in descriptors]


def chapter_synthesizer(parameters: dict):
    """The synthesizer a chapter's parameters name (``synthesizer_name``, ``synthesizer_options``), as
    :func:`nvslib.book.open_chapter` makes it."""
    from .synthesis import get

    return get(parameters["synthesizer_name"], **parameters.get("synthesizer_options", {}))
