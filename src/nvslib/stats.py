"""Uncertainty over seeds: bootstrap confidence intervals, paired tests, verdicts.

Each seed draws new source images and viewpoints; the AUC change of one seed
against the (fixed) base case is one paired observation. Intervals are
percentile bootstraps of the mean over seeds (``scipy.stats.bootstrap``), tests
are Wilcoxon signed-rank tests of the changes against zero
(``scipy.stats.wilcoxon``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats as sps


def bootstrap_ci(values, confidence: float = 0.95, n_resamples: int = 9999, seed: int = 0) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean; ``(nan, nan)`` for fewer than 2 values."""
    values = np.asarray(values, dtype=float)
    if values.size < 2:
        return float("nan"), float("nan")
    if np.all(values == values[0]):
        return float(values[0]), float(values[0])
    res = sps.bootstrap((values,), np.mean, confidence_level=confidence, n_resamples=n_resamples,
                        method="percentile", random_state=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def signed_rank_p(values) -> float:
    """Two-sided Wilcoxon signed-rank p-value of ``values`` against 0 (nan below 3 non-zero values)."""
    values = np.asarray(values, dtype=float)
    values = values[values != 0]
    if values.size < 3:
        return float("nan")
    return float(sps.wilcoxon(values).pvalue)


def summarize(frame: pd.DataFrame, value: str, by: list[str], confidence: float = 0.95) -> pd.DataFrame:
    """Mean, bootstrap interval, Wilcoxon p and count of ``value`` per group of ``by``."""
    rows = []
    for key, part in frame.groupby(by, sort=False):
        key = key if isinstance(key, tuple) else (key,)
        low, high = bootstrap_ci(part[value].to_numpy(), confidence)
        rows.append({**dict(zip(by, key)), "mean": part[value].mean(), "ci_low": low, "ci_high": high,
                     "p": signed_rank_p(part[value].to_numpy()), "n": len(part)})
    return pd.DataFrame(rows, columns=[*by, "mean", "ci_low", "ci_high", "p", "n"])


def verdict(low: float, high: float, expected: str) -> str:
    """Whether an interval supports a claim about the sign of an effect.

    ``expected`` is ``"positive"``, ``"negative"`` or ``"zero"``; for ``zero``
    the claim is supported when the interval lies within +/-0.01 AUC (a small
    effect, the paper's reading), contradicted when it excludes zero and leaves
    that band.
    """
    if np.isnan(low) or np.isnan(high):
        return "not enough seeds"
    if expected == "positive":
        return "supported" if low > 0 else ("contradicted" if high < 0 else "not distinguishable from zero")
    if expected == "negative":
        return "supported" if high < 0 else ("contradicted" if low > 0 else "not distinguishable from zero")
    if -0.01 <= low and high <= 0.01:
        return "supported"
    if low > 0.01 or high < -0.01:
        return "contradicted"
    return "not distinguishable from zero" if low <= 0 <= high else "inconclusive"


CONCLUSIONS = ("1. small injections with small viewpoint change improve AUC", "2. viewpoint magnitude has little impact",
               "3. more injected views degrade AUC", "4. imagery matters more than injection share",
               "5. PatchNetVLAD is best in AUC and tolerance")


def paper_conclusions(grid: pd.DataFrame, query_counts: dict[str, int], ks, levels) -> pd.DataFrame:
    """The paper's five conclusions tested on a seeded injection grid (:func:`nvslib.experiment.run_grid`).

    Per dataset: (1) the change at the smallest k and the small level is positive; (2) the change at
    the largest k differs little (within +/-0.01) between the paper's Table IV pair of levels (medium,
    large); (3) the change at the largest k is below the change at the smallest k (largest level).
    Over datasets: (4) the change at the largest k does not follow the injected share (``|Spearman r|`` <
    0.5; needs three datasets); (5) Patch-NetVLAD has the highest base AUC and a drop no worse than
    the median descriptor's. ``query_counts`` gives each dataset's number of queries. One row per test
    with its mean, 95% bootstrap interval over seeds and :func:`verdict`.
    """
    from scipy.stats import spearmanr

    per_seed = grid.groupby(["dataset", "k", "level", "seed"])["delta_auc"].mean().reset_index()
    rows = []

    def row(claim, dataset, values, expected, what):
        low, high = bootstrap_ci(values)
        return {"conclusion": claim, "dataset": dataset, "tested as": what, "mean": np.mean(values) if len(values) else np.nan,
                "ci_low": low, "ci_high": high, "verdict": verdict(low, high, expected)}

    kmin, kmax = min(ks), max(ks)
    for ds in sorted(per_seed.dataset.unique()):
        p = per_seed[per_seed.dataset == ds].set_index(["k", "level", "seed"])["delta_auc"]
        lv_small = "small" if "small" in levels else levels[0]
        rows.append(row(CONCLUSIONS[0], ds, p.loc[(kmin, lv_small)].values, "positive", f"change at k={kmin}, {lv_small}"))
        if len(levels) > 1:
            a, b = ("medium", "large") if {"medium", "large"} <= set(levels) else (levels[0], levels[-1])  # Table IV's pair
            rows.append(row(CONCLUSIONS[1], ds, (p.loc[(kmax, b)] - p.loc[(kmax, a)]).values, "zero", f"{b} minus {a}, k={kmax}"))
        else:
            rows.append({"conclusion": CONCLUSIONS[1], "dataset": ds, "verdict": "needs two levels"})
        if kmax > kmin:
            diff = (p.loc[(kmax, levels[-1])] - p.loc[(kmin, levels[-1])]).values
            rows.append(row(CONCLUSIONS[2], ds, diff, "negative", f"k={kmax} minus k={kmin}, {levels[-1]}"))
    if len(query_counts) >= 3:
        at_max = per_seed[per_seed.k == kmax].groupby("dataset")["delta_auc"].mean()
        r = spearmanr([kmax / query_counts[d] for d in at_max.index], at_max.values).statistic
        rows.append({"conclusion": CONCLUSIONS[3], "dataset": "all", "tested as": f"Spearman r(share, change) = {r:.2f}",
                     "verdict": "supported" if abs(r) < 0.5 else ("contradicted" if r <= -0.8 else "inconclusive")})
    else:
        rows.append({"conclusion": CONCLUSIONS[3], "dataset": "all",
                     "verdict": f"needs at least three datasets ({len(query_counts)} present)"})
    descriptors = set(grid.descriptor)
    if "patchnetvlad" in descriptors and len(descriptors) > 1:
        base_auc = grid.groupby("descriptor")["base_auc"].mean()
        drop = grid[grid.k == kmax].groupby("descriptor")["delta_auc"].mean()
        best = base_auc.idxmax() == "patchnetvlad" and drop["patchnetvlad"] >= drop.median()
        rows.append({"conclusion": CONCLUSIONS[4], "dataset": "all", "tested as": "highest base AUC and a drop no worse than the median",
                     "verdict": "supported" if best else "contradicted"})
    else:
        rows.append({"conclusion": CONCLUSIONS[4], "dataset": "all", "verdict": "PatchNetVLAD not run (weights not present)"})
    return pd.DataFrame(rows, columns=["conclusion", "dataset", "tested as", "mean", "ci_low", "ci_high", "verdict"])


def conclusions_display(conclusions: pd.DataFrame) -> pd.DataFrame:
    """:func:`paper_conclusions` as the book shows it: the test in words, the change with its interval, the verdict."""
    return pd.DataFrame({
        "conclusion (tested as)": [c + (f" ({t})" if isinstance(t, str) else "") for c, t in zip(conclusions["conclusion"], conclusions["tested as"])],
        "dataset": conclusions["dataset"],
        "change [95% CI]": [f"{m:+.4f} [{lo:+.4f}, {hi:+.4f}]" if np.isfinite(m) else "" for m, lo, hi in
                            zip(conclusions["mean"].astype(float), conclusions["ci_low"].astype(float), conclusions["ci_high"].astype(float))],
        "verdict": conclusions["verdict"],
    })
