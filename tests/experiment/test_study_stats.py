"""The claims' statistics and the study's per-run metrics."""

import math

import numpy as np
import pytest
from scipy import stats

from wm_bo.experiment.stats import holm, paired_lower, unpaired_lower
from wm_bo.experiment.study_report import area, evaluations_to


def test_holm_matches_the_step_down_definition():
    p = [0.01, 0.04, 0.03, 0.005]
    # sorted: 0.005*4, 0.01*3, 0.03*2, 0.04*1 -> 0.02, 0.03, 0.06, 0.06 (monotone)
    assert holm(p) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])
    assert holm([]) == []


def test_paired_test_finds_a_shift_in_its_direction_only():
    rng = np.random.default_rng(0)
    b = rng.normal(10, 1, 12)
    a = b - 1.0 + rng.normal(0, 0.1, 12)
    lower = paired_lower(a, b)
    assert lower.p_value < 0.001 and lower.rank_effect == -1.0
    assert lower.ci_low <= lower.effect <= lower.ci_high < 0
    assert lower.effect == pytest.approx(np.median(a - b))
    assert lower.p_value == pytest.approx(stats.wilcoxon(a - b, alternative="less").pvalue)
    assert paired_lower(b, a).p_value > 0.99


def test_paired_test_of_identical_runs_is_not_significant():
    a = np.array([5.0, 7.0, 9.0])
    r = paired_lower(a, a.copy())
    assert r.p_value == 1.0 and r.effect == 0.0 and r.rank_effect == 0.0


def test_unpaired_test():
    rng = np.random.default_rng(1)
    a, b = rng.normal(0, 1, 15), rng.normal(2, 1, 10)
    r = unpaired_lower(a, b)
    assert r.p_value < 0.01 and r.n == "15/10"
    assert r.rank_effect == pytest.approx(np.mean(a[:, None] < b[None, :]))
    assert r.ci_low <= r.effect <= r.ci_high < 0
    assert unpaired_lower(b, a).p_value > 0.99


def test_targets_and_area():
    curve = np.array([math.nan, 5.0, 2.0, 1.02, 1.0])
    values = np.array([math.nan, 5.0, 2.0, 1.02, 1.0])
    assert evaluations_to(curve, 1.0, 0.01) == 5.0  # 1.02 is not within 1 % of 1
    assert evaluations_to(curve, 1.0, 0.05) == 4.0
    assert math.isnan(evaluations_to(curve, 0.5, 0.01))
    # |f*| < 1: absolute targets; f* = -3: relative to 3.
    assert evaluations_to(np.array([0.02, 0.009]), 0.0, 0.01) == 2.0
    assert evaluations_to(np.array([-2.9, -2.98]), -3.0, 0.01) == 2.0
    # Before the first success the worst value (5) stands in; scale max(|1|, 1) = 1.
    assert area(curve, values, 1.0) == pytest.approx(np.mean([4.0, 4.0, 1.0, 0.02, 0.0]))
