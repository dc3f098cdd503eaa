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
