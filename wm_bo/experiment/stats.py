"""Tests of a study's claims: Wilcoxon signed-rank (paired), Mann-Whitney U, Holm, bootstrap CIs.

Every test here is one-sided, in the direction of its claim ("a is lower than b"), because a
claim names its direction before the data are seen. Effect sizes come with a percentile
bootstrap confidence interval (``scipy.stats.bootstrap``, 95 %, seeded): the median of the
paired differences a − b for a paired test, the difference of the medians for an unpaired
one. Both tests also give a rank effect: the matched-pairs rank-biserial correlation
(−1: every pair favours a) and the probability that a value of a is below one of b (ties
count half).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import stats

ALPHA = 0.05
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


@dataclass(frozen=True)
class Comparison:
    """One one-sided test of "a is lower than b".

    Attributes:
        test: ``"wilcoxon"`` or ``"mann-whitney"``.
        n: Pairs (paired) or ``(n_a, n_b)`` sizes written ``"na/nb"``.
        statistic: The test statistic (W+ of a − b, or U of a).
        p_value: One-sided p-value (1 when every paired difference is zero).
        effect: Median of a − b (paired) or median(a) − median(b) (unpaired).
        ci_low: Lower end of the 95 % bootstrap interval of ``effect`` (NaN if degenerate).
        ci_high: Upper end.
        rank_effect: Rank-biserial correlation (paired) or P(a < b) (unpaired).

    """

    test: str
    n: str
    statistic: float
    p_value: float
    effect: float
    ci_low: float
    ci_high: float
    rank_effect: float


def _bootstrap(
    data: tuple[np.ndarray, ...], statistic: Callable[..., float], paired: bool
) -> tuple[float, float]:
    """95 % percentile interval of a statistic; NaN where the resamples are degenerate."""
    if min(len(d) for d in data) < 2:
        return math.nan, math.nan
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = stats.bootstrap(
            data,
            statistic,
            paired=paired,
            vectorized=False,
            n_resamples=BOOTSTRAP_RESAMPLES,
            method="percentile",
            rng=np.random.default_rng(BOOTSTRAP_SEED),
        )
    low, high = res.confidence_interval
    return float(low), float(high)


def paired_lower(a: np.ndarray, b: np.ndarray) -> Comparison:
    """Wilcoxon signed-rank test that ``a`` is lower than ``b``, pair by pair.

    Args:
        a: ``n`` values (e.g. EI's, one per seed).
        b: ``n`` values of the same seeds.

    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    diff = a - b
    nonzero = diff[diff != 0]
    if len(nonzero) == 0:
        w, p = 0.0, 1.0
    else:
        res = stats.wilcoxon(nonzero, alternative="less")
        w, p = float(res.statistic), float(res.pvalue)
    ranks = stats.rankdata(np.abs(nonzero))
    total = ranks.sum()
    rank_biserial = (ranks[nonzero > 0].sum() - ranks[nonzero < 0].sum()) / total if total else 0.0
    low, high = _bootstrap((a, b), lambda x, y: np.median(x - y), paired=True)
    return Comparison(
        "wilcoxon", str(len(a)), w, p, float(np.median(diff)), low, high, float(rank_biserial)
    )


def unpaired_lower(a: np.ndarray, b: np.ndarray) -> Comparison:
    """Mann-Whitney U test that ``a`` is lower than ``b`` (independent samples)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    res = stats.mannwhitneyu(a, b, alternative="less")
    # U of a counts the pairs with a > b; P(a < b) is the share of pairs it does not count.
    p_lower = 1.0 - float(res.statistic) / (len(a) * len(b))
    low, high = _bootstrap((a, b), lambda x, y: np.median(x) - np.median(y), paired=False)
    return Comparison(
        "mann-whitney",
        f"{len(a)}/{len(b)}",
        float(res.statistic),
        float(res.pvalue),
        float(np.median(a) - np.median(b)),
        low,
        high,
        p_lower,
    )


def holm(p_values: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values (family-wise error), in the input order.

    scipy has Benjamini-Hochberg/Yekutieli (``false_discovery_control``), not Holm.
    """
    m = len(p_values)
    order = np.argsort(p_values, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p_values[i]))
        adjusted[i] = running
    return adjusted.tolist()
