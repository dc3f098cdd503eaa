"""The one cache of synthetic views: every view a runner makes (an injected view of the grid, an extra view of
a place, an exact render of the rendered street) is an image file here, keyed by what made it, the source
image's content, the pose and, for a stochastic maker, the view's seed. A view is made once; its features are
then cached by content like any image's."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from .cache import file_hash, stable_hash
from .paths import cache_dir
from .synthesis import CameraMove, Lift, Motion, Synthesizer, View, save_view


def view_path(maker: str, source: Path, pose: CameraMove, seed: int | None = None) -> Path:
    """Where the view of ``source`` from ``pose`` made by ``maker`` (a synthesizer's :func:`maker_key`) is cached:
    a PNG keyed by the source's content, the pose and ``seed`` (``None`` for a deterministic maker)."""
    kind = "motion" if isinstance(pose, Motion) else "lift" if isinstance(pose, Lift) else "viewpoint"
    fields = {"source": file_hash(source), kind: pose.as_dict()}
    if seed is not None:
        fields["seed"] = seed
    key = stable_hash(fields, length=24)
    return cache_dir() / "views" / maker / key[:2] / f"{key}.png"


def maker_key(synthesizer: Synthesizer, depth_label: str = "") -> str:
    """The cache folder of a synthesizer's views: its name and configuration (and the depth it was given, when
    not its own: the rendered street's true depth)."""
    return f"{synthesizer.name}-{synthesizer.config_hash}" + (f"-{depth_label}" if depth_label else "")


def cached_view(path: Path, make: Callable[[], np.ndarray | View]) -> Path:
    """``path``, made by ``make()`` (an image or a :class:`~nvslib.synthesis.View`) and written atomically on
    first use."""
    if not path.is_file():
        made = make()
        save_view(made if isinstance(made, View) else View(np.asarray(made), None, None, None), path)
    return path


def synthesize_cached(synthesizer: Synthesizer, source: Path, pose: CameraMove, seed: int | None = None,
                      depth: np.ndarray | None = None, depth_label: str = "") -> Path:
    """The cached view of ``source`` from ``pose`` by ``synthesizer`` (already bound to the source's dataset), made
    on first use; ``seed`` reaches a stochastic synthesizer (and its key) only."""
    from .images import load_image

    seed = seed if synthesizer.stochastic else None
    path = view_path(maker_key(synthesizer, depth_label), source, pose, seed)
    return cached_view(path, lambda: synthesizer.synthesize(load_image(source), pose, depth=depth, seed=seed))
