"""Tables read the registries: labels, order, and which rows the paper comparisons use."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from nvslib import descriptors, tables


def test_pivot_shows_a_descriptor_registered_by_a_user(monkeypatch):
    class Mine(descriptors.Descriptor):
        name = "my-descriptor"
        label = "Mine"

        def describe(self, images):
            return np.stack([np.asarray(i, np.float32).ravel()[:8] for i in images])

    monkeypatch.setitem(descriptors.DESCRIPTORS.classes, "my-descriptor", Mine)
    results = pd.DataFrame([{"dataset": "corridor", "descriptor": "my-descriptor", "auc": 0.5},
                            {"dataset": "corridor", "descriptor": "sad", "auc": 0.29},
                            {"dataset": "corridor", "descriptor": "unregistered", "auc": 0.1}])
    table = tables.pivot(results)
    assert list(table.columns) == ["sad", "my-descriptor", "unregistered"]  # paper's first, then the registry, then the rest
    html = tables.style(table).to_html()
    assert "Mine" in html and "unregistered" in html


def test_rows_not_in_the_paper_stay_out_of_avg_and_the_paper_comparison():
    table = pd.DataFrame({"sad": [0.2, 0.4, 0.9]}, index=["corridor", "sfu", "rendered"])
    summary = tables.with_summary(table, base=table)
    assert summary.loc["Avg", "sad"] == pytest.approx(0.3) and summary.loc["Change", "sad"] == 0.0
    assert "Rendered town (not in the paper)" in tables.style(summary).to_html()
    joined = tables.side_by_side(table, tables.paper_table("I"))
    assert "Rendered town (not in the paper)" not in joined.index and "Corridor" in joined.index
    only_rendered = tables.with_summary(table.loc[["rendered"]])
    assert "Avg" not in only_rendered.index


def test_reproduction_check_states_its_result():
    ok = tables.reproduction_check(pd.DataFrame({"sad": [0.29246]}, index=["corridor"]))
    assert ok.ran and ok.passed and "0.2925" in ok.message and "reproduced" in ok.message
    off = tables.reproduction_check(pd.DataFrame({"sad": [0.31]}, index=["corridor"]))
    assert off.ran and not off.passed and "NOT reproduced" in off.message
    missing = tables.reproduction_check(pd.DataFrame())
    assert not missing.ran and "not run" in missing.message
    missing.raise_if_failed()
