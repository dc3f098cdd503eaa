"""Which views a place gets (:class:`MotionSpec`, :func:`draw_motions`) and where they come from: the arms of the
extra-views study (:class:`Synthesized`, :class:`Exact`, the controls)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol

import numpy as np

from ..cache import stable_hash
from ..datasets import Dataset
from ..errors import ConfigError
from ..synthesis import Motion, Synthesizer
from ..views import cached_view, maker_key, synthesize_cached, view_path

# ---------------------------------------------------------------------- which views


@dataclass(frozen=True)
class MotionSpec:
    """How the views of one place are drawn: ``per_place`` moves, each ``lateral`` metres (a magnitude
    drawn uniformly from the range, to the left or right at random), ``forward`` metres (uniform in
    ``[-forward, forward]``) and a turn of up to ``yaw`` degrees either way."""

    per_place: int = 4
    lateral: tuple[float, float] = (0.25, 2.0)
    forward: float = 0.5
    yaw: float = 5.0

    def __post_init__(self) -> None:
        if self.per_place < 1:
            raise ConfigError(f"per_place must be at least 1, got {self.per_place}")
        low, high = self.lateral
        if not 0 <= low <= high:
            raise ConfigError(f"lateral must be a range 0 <= low <= high in metres, got {self.lateral}")
        if self.forward < 0 or not 0 <= self.yaw <= 180:
            raise ConfigError(f"forward must be >= 0 m and yaw in [0, 180] deg, got {self.forward}, {self.yaw}")


def draw_motions(n_places: int, spec: MotionSpec, seed: int) -> list[list[Motion]]:
    """The motions of every place's views, drawn from ``(seed, place)`` alone (a subset of places gets the
    same views as in the full set)."""
    out = []
    for place in range(n_places):
        rng = np.random.default_rng([seed, place])
        side = rng.choice([-1.0, 1.0], spec.per_place)
        lateral = rng.uniform(*spec.lateral, spec.per_place) * side
        forward = rng.uniform(-spec.forward, spec.forward, spec.per_place)
        yaw = rng.uniform(-spec.yaw, spec.yaw, spec.per_place)
        out.append([Motion(round(float(r), 3), round(float(f), 3), round(float(y), 2))
                    for r, f, y in zip(lateral, forward, yaw)])
    return out


# ---------------------------------------------------------------------- where views come from


ARM_ROLES = ("base", "synthetic", "oracle", "control")  # what an arm is, for verdicts and colours ("base": no views)


class ViewSource(Protocol):
    """Makes (and caches, :mod:`nvslib.views`) the view of reference place ``index`` of ``dataset`` moved by ``motion``.
    ``label`` names it in tables; ``role`` (one of :data:`ARM_ROLES`) says what it is, which verdicts and figures read."""

    label: str
    role: str

    def bind(self, dataset: Dataset) -> ViewSource:
        """This source configured for ``dataset`` (its synthesizer bound to it)."""

    def view_file(self, dataset: Dataset, index: int, motion: Motion, seed: int, make: bool = True) -> Path:
        """The view's image file, made on first use unless ``make`` is False."""


def check_role(role: str) -> str:
    """``role`` when it is one of :data:`ARM_ROLES`, else one clear error."""
    if role not in ARM_ROLES:
        raise ConfigError(f"an arm's role must be one of {', '.join(ARM_ROLES)}, got {role!r}")
    return role


def view_slot(motion: Motion, n_places: int) -> int:
    """A view's slot among a place's views, from its camera move alone (the far-place control spreads a place's
    views over different far places by it; the injection grid's slot is the view's place in its draw)."""
    return int(stable_hash(motion.as_dict(), length=8), 16) % max(n_places // 4, 1)


@dataclass
class Synthesized:
    """Views from a registered synthesizer, bound to the dataset (its prior and frame): a novel view synthesizer,
    or one of the controls, ``identity`` (the reference image itself: duplicates) and ``far-place`` (a real image
    of another place: distractors). ``depth`` gives the source image's depth from its path (the rendered street's
    true depth, :func:`nvslib.street.true_depth`); ``None``: the synthesizer's own depth source."""

    synthesizer: Synthesizer
    label: str = ""
    depth: Callable[[Path], np.ndarray] | None = None
    depth_label: str = ""
    role: str = "synthetic"

    def __post_init__(self) -> None:
        check_role(self.role)

    def bind(self, dataset: Dataset) -> Synthesized:
        """This arm with its synthesizer bound to ``dataset``."""
        return replace(self, synthesizer=self.synthesizer.bind(dataset))

    def view_file(self, dataset, index, motion, seed, make=True):
        """The synthetic view's image file (a control's real image where it uses one), made on first use unless ``make`` is False."""
        paths = dataset.reference_paths
        real = self.synthesizer.real_view(paths, index, view_slot(motion, len(paths)))
        if real is not None:  # a control that uses a real image of the dataset
            return Path(real)
        self.synthesizer.check_bound(dataset, "nvslib.augment")
        source = paths[index]
        if not make:
            return view_path(maker_key(self.synthesizer, self.depth_label), source, motion,
                             seed if self.synthesizer.stochastic else None)
        depth = self.depth(source) if self.depth is not None else None
        return synthesize_cached(self.synthesizer, source, motion, seed, depth=depth, depth_label=self.depth_label)


@dataclass
class Exact:
    """The exact image from the moved camera (the rendered street's oracle): ``render(index, motion)``."""

    render: Callable[[int, Motion], np.ndarray]
    label: str = "oracle"
    role: str = "oracle"

    def bind(self, dataset: Dataset) -> Exact:
        """This arm, unchanged: the exact renderer needs no binding."""
        return self

    def view_file(self, dataset, index, motion, seed, make=True):
        """The exact view's image file, rendered on first use unless ``make`` is False."""
        path = view_path("exact", dataset.reference_paths[index], motion)
        return cached_view(path, lambda: self.render(index, motion)) if make else path




def street_sources(learned_depth: Sequence[str] = (), genwarp: bool = False) -> list[ViewSource]:
    """The arms on the rendered town: synthetic views with the street's prior and with its true depth
    (and each learned depth source, GenWarp), the oracle, duplicates and far places (the town's held-out places)."""
    from .. import street, synthesis

    sources: list[ViewSource] = [Synthesized(synthesis.get("warp"), "synthetic, prior depth"),
                                 Synthesized(synthesis.get("warp"), "synthetic, true depth", depth=street.true_depth,
                                             depth_label="true")]
    sources += [Synthesized(synthesis.get("warp", depth=name), f"synthetic, {name}") for name in learned_depth]
    if genwarp:
        sources.append(Synthesized(synthesis.get("genwarp"), "synthetic, GenWarp"))
    return [*sources, Exact(street.exact_view), *controls()]


def controls(pool: str = "held-out") -> list[ViewSource]:
    """The two controls, as registered synthesizers: ``identity`` (duplicates: the reference image itself, what
    pooling alone does) and ``far-place`` (distractors: real images of places in no database, ``pool="held-out"``;
    ``"dataset"``: other references of the same database, which puts every query's own true image under a wrong
    place as well: a trap, kept only to show it)."""
    from .. import synthesis

    return [Synthesized(synthesis.get("identity"), "duplicates", role="control"),
            Synthesized(synthesis.get("far-place", pool=pool), "far places", role="control")]
