"""The paper's tables: pivots, Avg and Change rows, its colour rule, and its own numbers.

Colour rule (the paper's, Section V), on values rounded to three decimals and
compared with the base case (Table I):

* green: increased by any margin, or decreased by at most 0.009;
* black: decreased by less than 0.09;
* red: decreased by 0.09 or more;
* bold black: unchanged at three decimals.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import pandas as pd

CSS = {
    "green": "color: #1a7f37",
    "black": "color: #000000",
    "red": "color: #cf222e",
    "unchanged": "color: #000000; font-weight: bold",
    "missing": "color: #8c959f; font-style: italic",
}


def change_class(value: float, base: float) -> str:
    """The paper's colour class of ``value`` against ``base``."""
    if pd.isna(value) or pd.isna(base):
        return "missing"
    delta = round(round(float(value), 3) - round(float(base), 3), 3)
    if delta == 0:
        return "unchanged"
    if delta > 0 or delta >= -0.009:
        return "green"
    if delta > -0.09:
        return "black"
    return "red"


def dataset_label(name: str) -> str:
    """A registered dataset's display label (its name otherwise, e.g. ``Avg``); a dataset that is not the paper's
    (a plugin's, a dataset folder of the build, :func:`nvslib.datasets.name_folder`) is marked "not in the paper"."""
    from .datasets import DATASETS, named_folders

    label = DATASETS[name].label if name in DATASETS else name
    theirs = name in named_folders() or (name in DATASETS and not DATASETS[name].in_paper)
    return f"{label} (not in the paper)" if theirs and "not in the paper" not in label else label


def descriptor_label(name: str) -> str:
    """A registered descriptor's display label (its name otherwise)."""
    from .descriptors import DESCRIPTORS

    return DESCRIPTORS.label(name)


def in_paper(dataset: str) -> bool:
    """True for the paper's five datasets; False for the others (the rendered street, a user's own)."""
    from .datasets import DATASETS

    return dataset in DATASETS and DATASETS[dataset].in_paper


def dataset_order(names) -> list[str]:
    """``names`` in registry order, unregistered ones after, in their own order."""
    from .datasets import DATASETS

    names = list(dict.fromkeys(names))
    return [d for d in DATASETS if d in names] + [d for d in names if d not in DATASETS]


def paper_columns() -> list[str]:
    """The descriptors of the paper's Table I in its column order, as its numbers are transcribed
    (``data/paper_auc.csv``)."""
    rows = paper_auc().query("table == 'I'")
    return list(dict.fromkeys(rows.descriptor))


def descriptor_order(names) -> list[str]:
    """``names`` in the paper's column order (its Table I), then the other registered ones in registry order, then
    the rest (a descriptor that is not registered) as given. Labels come from the registries."""
    from .descriptors import DESCRIPTORS

    names = list(dict.fromkeys(names))
    paper = paper_columns()
    known = [*paper, *(d for d in DESCRIPTORS.available() if d not in paper)]
    return [d for d in known if d in names] + [d for d in names if d not in known]


def pivot(results: pd.DataFrame, value: str = "auc", datasets=None, descriptors=None) -> pd.DataFrame:
    """Datasets x descriptors table of ``value``.

    Rows and columns are the given ``datasets`` and ``descriptors``; by default
    every dataset and descriptor in ``results`` (none is dropped), in the paper's order.
    """
    if results.empty:
        table = pd.DataFrame(dtype=float)
    else:
        table = results.pivot_table(index="dataset", columns="descriptor", values=value, aggfunc="mean")
    if datasets is not None:  # a chapter's own list: names, folders' paths or labels, as its results name them
        from .datasets import name_of

        datasets = [name_of(d) for d in datasets]
    rows = list(dict.fromkeys(datasets)) if datasets is not None else dataset_order(table.index)
    cols = list(descriptors) if descriptors is not None else descriptor_order(table.columns)
    return table.reindex(index=rows, columns=cols)


def with_summary(table: pd.DataFrame, base: pd.DataFrame | None = None) -> pd.DataFrame:
    """Append the paper's ``Avg`` row and, given the base table, ``Change``.

    ``Avg`` averages the paper's datasets that are present (a dataset that is not
    in the paper, such as the rendered street, keeps its row but stays out of
    the average, which compares with the paper's); no row when none is present.
    """
    out = table.copy()
    present = table.dropna(how="all")
    present = present[[in_paper(d) for d in present.index]]
    if present.empty:
        return out
    out.loc["Avg"] = present.mean(axis=0, skipna=False)
    if base is not None:
        base_avg = base.reindex(index=present.index, columns=table.columns).mean(axis=0, skipna=False)
        out.loc["Change"] = out.loc["Avg"] - base_avg
    return out


def _name(key) -> str:
    return " ".join(str(k) for k in key) if isinstance(key, tuple) else str(key)


def computed_part(table: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """``table`` without the rows and columns that hold no computed value, and one line naming what was dropped.

    A dataset that was not present, or a descriptor whose weights were not, would be a row or column of
    ``n/a`` cells; the line says what they are instead. A table with nothing computed is returned whole.
    """
    summary = [r for r in table.index if r in ("Avg", "Change")]
    rows = [r for r in table.index if r not in summary and table.loc[r].notna().any()]
    cols = [c for c in table.columns if table.loc[rows, c].notna().any()] if rows else []
    if not rows or not cols:
        return table, ""
    gone_rows = [dataset_label(r) if not isinstance(r, tuple) else _name(r) for r in table.index if r not in summary and r not in rows]
    gone_cols = [descriptor_label(c) if not isinstance(c, tuple) else _name(c) for c in table.columns if c not in cols]
    parts = ([f"datasets {', '.join(gone_rows)}"] if gone_rows else []) + ([f"descriptors {', '.join(gone_cols)}"] if gone_cols else [])
    note = f"Not computed in this build (see the box at the top): {'; '.join(parts)}." if parts else ""
    return table.loc[rows + summary, cols], note


def style(table: pd.DataFrame, base: pd.DataFrame | None = None, caption: str = "", compact: bool = True):
    """HTML Styler: three decimals, the paper's colours against ``base``, short labels.

    With ``compact`` (the default), rows and columns without any computed value (a dataset or a descriptor's
    weights not on this machine) are left out and named in one line under the caption; other missing
    cells are shown as a grey "n/a".
    """
    note = ""
    if compact:
        table, note = computed_part(table)
    caption = " ".join(part for part in (caption, note) if part)
    css = pd.DataFrame("", index=table.index, columns=table.columns)
    for r in table.index:
        for c in table.columns:
            if r == "Avg":
                css.loc[r, c] = "border-top: 1px solid #999"
            elif r == "Change":
                css.loc[r, c] = ""
            elif pd.isna(table.loc[r, c]):
                css.loc[r, c] = CSS["missing"]
            elif base is not None and r in base.index and c in base.columns:
                css.loc[r, c] = CSS[change_class(table.loc[r, c], base.loc[r, c])]
    rename = {"index": dataset_label, "columns": descriptor_label}
    shown, css = table.rename(**rename), css.rename(**rename)
    styler = (
        shown.style.format("{:.3f}", na_rep="n/a")
        .apply(lambda _: css, axis=None)
        .set_table_styles([{"selector": "th, td", "props": "text-align: center; padding: 2px 8px"}])
    )
    return styler.set_caption(caption) if caption else styler


def paper_auc() -> pd.DataFrame:
    """The paper's AUC values (Tables I, III, IV and the supplementary tables) as a tidy frame, with their source line."""
    return _paper_auc().copy()


@lru_cache(maxsize=1)
def _paper_auc() -> pd.DataFrame:
    with resources.files("nvslib").joinpath("data", "paper_auc.csv").open() as handle:
        return pd.read_csv(handle, comment="#")


def paper_table(table: str, target: str = "none", k: int = 0, level: str = "none", summary: bool = False) -> pd.DataFrame:
    """One of the paper's tables as datasets x descriptors (``summary`` keeps its Avg/Change rows)."""
    rows = paper_auc().query("table == @table and target == @target and k == @k and level == @level")
    out = rows.pivot_table(index="dataset", columns="descriptor", values="auc")
    order = dataset_order([d for d in out.index if d not in ("Avg", "Change")]) + [d for d in ("Avg", "Change") if summary and d in out.index]
    return out.reindex(index=order, columns=descriptor_order(out.columns))


def paper_reference_table(k: int, level: str) -> tuple[pd.DataFrame | None, str]:
    """The paper's table of ``k`` generated references at ``level`` and its name, or ``None`` and why not:
    the supplementary tables hold 50 and 100 views at every level, Table III 10 views at the small level."""
    if k in (50, 100):
        return paper_table("S", "reference", k, level), f"supplementary table, {k} views, {level}"
    if k == 10 and level == "small":
        return paper_table("III", "reference", 10, "small"), "Table III, reference injection"
    return None, "the paper has no reference injection of this size"


def paper_injection_table(target: str, k: int, level: str) -> tuple[pd.DataFrame | None, str]:
    """The paper's table of ``k`` injected views into ``target`` at ``level``, and its name, or ``None`` and why not:
    query injection is Table IV (and Table III for 10 views at the small level), reference injection the
    supplementary tables (:func:`paper_reference_table`)."""
    if target == "reference":
        return paper_reference_table(k, level)
    if k == 10 and level == "small":
        return paper_table("III", "query", 10, "small"), "Table III, query injection"
    table = paper_table("IV", "query", k, level)
    if table.empty:
        return None, f"the paper's Table IV has no column for {k} views at the {level} level"
    return table, f"Table IV, {k} views, {level}"


def paper_marks_agreement() -> tuple[pd.DataFrame, float, int]:
    """How far the colour marks of the paper's supplementary tables follow its stated rule (against Table I):
    the crosstab of mark against rule, the share of cells that agree, and the number of cells."""
    supp = paper_auc().query("table == 'S'").copy()
    base = paper_auc().query("table == 'I'").set_index(["dataset", "descriptor"]).auc
    supp["rule"] = [change_class(v, base.get((d, m))) for v, d, m in zip(supp.auc, supp.dataset, supp.descriptor)]
    supp["mark"] = supp["mark"].fillna("").replace("", "black")
    supp["rule"] = supp["rule"].replace("unchanged", "black")
    crosstab = pd.crosstab(supp["mark"], supp["rule"], rownames=["README mark"], colnames=["the paper's rule"])
    return crosstab, float((supp["mark"] == supp["rule"]).mean()), len(supp)


INTERVAL_FORMAT = {"mean": "{:+.4f}", "ci_low": "{:+.4f}", "ci_high": "{:+.4f}", "p": "{:.3f}"}


def interval_table(cells: pd.DataFrame, index: list[str], columns: str, order: dict[str, list] | None = None,
                   column_label=str) -> pd.DataFrame:
    """Cells of :func:`nvslib.stats.summarize` as a compact table: each cell its mean in bold over its 95% interval
    (HTML line break; show it through a Styler), ``index`` by ``columns``; ``order`` fixes the order of a level's
    values (e.g. ``{"level": levels}``)."""
    text = [f"<b>{m:+.3f}</b><br>[{lo:+.3f}, {hi:+.3f}]" for m, lo, hi in zip(cells["mean"], cells.ci_low, cells.ci_high)]
    shown = cells.assign(interval=text, **{k: pd.Categorical(cells[k], v, ordered=True) for k, v in (order or {}).items()})
    table = shown.pivot_table(index=index, columns=columns, values="interval", aggfunc="first", observed=True)
    return table.rename(columns=column_label)


def details(styler, summary: str):
    """A Styler as a collapsed HTML table under ``summary`` (``IPython.display.HTML``), byte-stable: its CSS id
    comes from the table's content, not pandas' random one."""
    from IPython.display import HTML

    from .cache import stable_hash

    uuid = "d" + stable_hash([summary, styler.data.to_json(orient="split", default_handler=str)], length=10)
    return HTML(f"<details><summary>{summary}</summary>{styler.set_uuid(uuid).to_html()}</details>")


def interval_details(cells: pd.DataFrame, summary: str):
    """Every cell of :func:`nvslib.stats.summarize` (mean, 95% interval, Wilcoxon p, count) as a collapsed HTML
    table under ``summary`` (``IPython.display.HTML``)."""
    return details(cells.style.format(INTERVAL_FORMAT, na_rep="n/a").hide(axis="index"), summary)


def metrics_table(results: pd.DataFrame, keys=None, rule: str = "paper"):
    """Every metric per (dataset, descriptor), three decimals, the caption naming the recall rule."""
    from .metrics import METRICS, recall_rule_text

    return (results.set_index(["dataset", "descriptor"])[list(keys or METRICS)].style.format("{:.3f}")
            .set_caption(f"AUC, recall@1/5/10 and R@100P ({recall_rule_text(rule)})"))


DECOMPOSITION_LABELS = {"auc_base": "AUC base", "auc_original": "AUC original", "auc_new": "AUC new", "auc_all": "AUC all",
                        "threshold_effect": "threshold effect", "new_pairs_effect": "new-pairs effect", "change": "change"}


def decomposition_format(columns) -> dict[str, str]:
    """Styler formats for the labelled columns of :func:`nvslib.diagnostics.decompose_auc` present in ``columns``:
    AUCs to four decimals, effects with their sign."""
    signed = ("threshold_effect", "new_pairs_effect", "change")
    return {DECOMPOSITION_LABELS[c]: "{:+.4f}" if c in signed else "{:.4f}" for c in DECOMPOSITION_LABELS if c in columns}


MATCH_CSS = {"true": "color: #1a7f37", "tolerated": "color: #9a6700", "false": "color: #cf222e"}


def view_report_style(report: pd.DataFrame):
    """:func:`nvslib.diagnostics.view_report` as a Styler: the best match coloured by its kind."""
    formats = {"best_score": "{:.3f}", "radius": "{:.2f}", "azimuth": "{:g}", "elevation": "{:g}"}
    return report.style.format(formats).map(lambda v: MATCH_CSS.get(v, ""), subset=["best_match"]).hide(axis="index")


def side_by_side(ours: pd.DataFrame, paper: pd.DataFrame) -> pd.DataFrame:
    """Columns ``(descriptor, 'this build' | 'paper')``, one group per descriptor the paper reports.

    A descriptor this build computed has both columns; one it did not (weights
    missing) has the paper's column alone, so the paper's numbers are always all
    there. Descriptors beyond the paper's seven are left out (nothing to compare
    against); a dataset that was not present keeps its row, ``NaN`` for this build.
    Rows of datasets that are not in the paper (the rendered street) are left out.
    """
    ours = ours[[in_paper(d) or d in ("Avg", "Change") for d in ours.index]]
    reported = [c for c in paper_columns() if c in paper.columns and paper[c].notna().any()]
    computed = {c for c in ours.columns if ours[c].notna().any()}
    paper = paper.reindex(index=ours.index)
    columns = {}
    for c in reported:
        if c in computed:
            columns[(c, "this build")] = ours[c]
        columns[(c, "paper")] = paper[c]
    joined = pd.DataFrame(columns, index=ours.index)
    joined.columns = pd.MultiIndex.from_tuples(list(columns), names=[None, None])  # empty when the paper has no such table
    return joined.rename(index=dataset_label, columns=descriptor_label, level=None)


@dataclass(frozen=True)
class ReproductionCheck:
    """Whether Corridor with SAD reproduced the paper's Table I value (the one number the paper's setup fixes exactly)."""

    ran: bool
    passed: bool
    message: str

    def raise_if_failed(self) -> None:
        """Raise ``AssertionError`` with the message when the check ran and failed."""
        if self.ran and not self.passed:
            raise AssertionError(self.message)


def reproduction_check(base: pd.DataFrame, dataset: str = "corridor", descriptor: str = "sad",
                       tolerance: float = 0.001) -> ReproductionCheck:
    """Compare this build's Table I cell with the paper's (``tolerance`` on the value rounded to three decimals)."""
    paper = paper_table("I")
    expected = float(paper.loc[dataset, descriptor])
    where = f"{dataset_label(dataset)} / {descriptor_label(descriptor)}"
    if dataset not in base.index or descriptor not in base.columns or pd.isna(base.loc[dataset, descriptor]):
        return ReproductionCheck(False, False, f"**Reproduction check not run**: {where} is not in this build "
                                              f"(the paper's AUC is {expected:.3f}).")
    value = float(base.loc[dataset, descriptor])
    passed = abs(round(value, 3) - expected) <= tolerance + 1e-12
    verdict = "**reproduced**" if passed else "**NOT reproduced**"
    return ReproductionCheck(True, passed, f"Reproduction check: {where} AUC = {value:.4f} in this build, "
                                           f"{expected:.3f} in the paper: {verdict} (tolerance {tolerance:.3f}, "
                                           "the paper's ground-truth rule).")


def inclusion_percentages(sizes: dict[str, int], ks=(10, 50, 100)) -> pd.DataFrame:
    """Table II: the share of a set that ``k`` injected views represent, in percent."""
    rows = {dataset_label(n): {"Q/R": f"{s}/{s}", **{f"+{k} (%)": round(100 * k / s, 2) for k in ks}} for n, s in sizes.items()}
    return pd.DataFrame.from_dict(rows, orient="index")


def count_colours(table: pd.DataFrame, base: pd.DataFrame) -> dict[str, int]:
    """How many cells of ``table`` fall in each colour class against ``base``."""
    counts = {k: 0 for k in ("green", "black", "red", "unchanged")}
    for r in table.index.intersection(base.index):
        for c in table.columns.intersection(base.columns):
            cls = change_class(table.loc[r, c], base.loc[r, c])
            if cls in counts:
                counts[cls] += 1
    return counts


__all__ = ["CSS", "INTERVAL_FORMAT", "ReproductionCheck", "change_class", "count_colours",
           "DECOMPOSITION_LABELS", "dataset_label", "dataset_order", "decomposition_format", "descriptor_label", "descriptor_order", "details", "in_paper", "inclusion_percentages",
           "interval_details", "interval_table", "metrics_table", "paper_auc", "paper_injection_table",
           "paper_columns", "paper_marks_agreement", "paper_reference_table", "paper_table", "pivot", "reproduction_check", "side_by_side",
           "style", "view_report_style", "with_summary"]
