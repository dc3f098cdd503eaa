"""Every number the paper and its code repository publish that nvslib can compute, with this build's value and a status.

The published numbers: every cell of the paper's Table I (AUC of the unaltered datasets), its injection tables
(III and IV) and the supplementary reference-injection tables of its repository, and the example run of the
repository's README (GardensPoint / NetVLAD: AUC, R@100P, recall@1/5/10). The status of each:

* ``reproduced``: this build's value is within one unit of the last digit the paper prints (0.001 for an AUC
  printed to three decimals: the tolerance of the book's reproduction check, :func:`nvslib.tables.reproduction_check`);
  the difference is shown beside it;
* ``differs``: computed, further from the paper's (with the known reason, where there is one);
* ``not computed here``: with what is missing (a dataset, a descriptor's weights, GenWarp and a GPU).
"""

from __future__ import annotations

from importlib import resources

import numpy as np
import pandas as pd

from .tables import paper_auc

STATUSES = ("reproduced", "differs", "not computed here")
INJECTION_TABLES = {"III": "Table III", "IV": "Table IV", "S": "supplementary table"}


def readme_example() -> pd.DataFrame:
    """The README's example run, one row per printed number (``dataset, descriptor, metric, value, decimals, source``)."""
    with resources.files("nvslib").joinpath("data", "paper_readme_example.csv").open() as handle:
        return pd.read_csv(handle, comment="#")


def published_numbers() -> pd.DataFrame:
    """One row per published number: ``source`` (where it is printed), ``table``, ``dataset``, ``descriptor``,
    ``target``, ``k``, ``level``, ``metric``, ``paper`` and ``decimals`` (its printed rounding)."""
    cells = paper_auc()
    cells = cells[~cells.dataset.isin(["Avg", "Change"])]
    names = {"I": "Table I"} | INJECTION_TABLES
    table = pd.DataFrame({"source": [names[t] for t in cells.table], "table": cells.table, "dataset": cells.dataset,
                          "descriptor": cells.descriptor, "target": cells.target, "k": cells.k, "level": cells.level,
                          "metric": "auc", "paper": cells.auc, "decimals": 3})
    example = readme_example()
    readme = pd.DataFrame({"source": "README example", "table": "README", "dataset": example.dataset,
                           "descriptor": example.descriptor, "target": "none", "k": 0, "level": "none",
                           "metric": example.metric, "paper": example.value, "decimals": example.decimals})
    return pd.concat([table, readme], ignore_index=True)


def status(published: pd.DataFrame, computed: pd.DataFrame, missing_datasets: dict[str, str],
           missing_descriptors: dict[str, str], notes: dict[str, str] | None = None,
           injection_reason: str = "") -> pd.DataFrame:
    """``published`` (:func:`published_numbers`) with this build's value, the difference and the status.

    ``computed``: the base-case metrics of this build, one row per (dataset, descriptor) with the metric columns
    (:func:`nvslib.experiment.evaluate`'s rows). ``missing_*``: what could not be had and why. ``notes``: per
    dataset, a known reason its numbers may differ (a ground truth that is not the paper's). ``injection_reason``:
    why the injection tables are not computed on this page.
    """
    notes = notes or {}
    values = computed.set_index(["dataset", "descriptor"]) if len(computed) else None
    rows = []
    for row in published.itertuples(index=False):
        value, state, why = np.nan, "not computed here", ""
        if row.table in INJECTION_TABLES:
            why = injection_reason
        elif row.dataset in missing_datasets:
            why = f"needs the dataset {row.dataset}"
        elif row.descriptor in missing_descriptors:
            why = f"needs the weights of {row.descriptor}"
        elif values is not None and (row.dataset, row.descriptor) in values.index:
            value = float(values.loc[(row.dataset, row.descriptor), row.metric])
            same = abs(value - row.paper) <= 10.0 ** -row.decimals + 1e-12
            state = "reproduced" if same else "differs"
            why = "" if same else notes.get(row.dataset, "no known reason")
        else:
            why = "not in this build's profile"
        rows.append({**row._asdict(), "this build": value, "difference": value - row.paper, "status": state, "why": why})
    return pd.DataFrame(rows)


def counts(frame: pd.DataFrame) -> dict[str, int]:
    """How many published numbers have each status."""
    return {s: int((frame.status == s).sum()) for s in STATUSES}


def summary_line(frame: pd.DataFrame) -> str:
    """The page's first line: the counts, and which numbers are reproduced."""
    c = counts(frame)
    done = frame[frame.status == "reproduced"]
    which = "; ".join(f"{r.source} {r.dataset} / {r.descriptor} {r.metric} {r.paper:g}" for r in done.itertuples())
    return (f"**{len(frame)} published numbers: {c['reproduced']} reproduced, {c['differs']} differ, "
            f"{c['not computed here']} not computed here.**" + (f" Reproduced: {which}." if which else ""))
