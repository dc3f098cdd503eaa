"""The descriptors as the book lists them: group (from the registry's tags), weights files and whether this
machine has them, source and licence."""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from .base import GROUPS, get
from .weights import WEIGHTS


def group_of(name: str) -> str:
    """The title of the first group tag a registered descriptor carries (:data:`~nvslib.descriptors.base.GROUPS`)."""
    tags = type(get(name)).all_tags()
    return next((title for tag, title in GROUPS.items() if tag in tags), "")


def catalog(names: Sequence[str]) -> pd.DataFrame:
    """One row per descriptor: its group, its weights files (with size) and whether this build has them."""
    rows = []
    for name in names:
        d = get(name)
        keys = list(d.weights)
        rows.append({
            "descriptor": name,
            "group": group_of(name),
            "weights": ", ".join(f"{WEIGHTS[k].filename} ({WEIGHTS[k].size_mib} MiB)" if WEIGHTS[k].size_mib else WEIGHTS[k].filename
                                 for k in keys) or "none needed",
            "in this build": ("yes" if d.weights_present() else "no") if keys else "-",
        })
    return pd.DataFrame(rows).set_index("descriptor")


def notes(names: Sequence[str]) -> str:
    """A Markdown list: each descriptor's summary, source and (for learned ones) weights with their licence."""
    lines = []
    for name in names:
        d = get(name)
        where = "; ".join(f"[{WEIGHTS[k].filename}]({WEIGHTS[k].url}), licence {WEIGHTS[k].licence}" for k in d.weights)
        lines.append(f"* **{name}**: {d.summary}. *Source:* {d.reference}." + (f" *Weights:* {where}." if where else ""))
    return "\n".join(lines)
