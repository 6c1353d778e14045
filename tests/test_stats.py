"""Paired differences, the t-interval of their mean and the verdict rule (mfacjax.stats)."""

import math

import numpy as np
import pytest

from mfacjax import stats


def test_t_interval_matches_the_textbook_value():
    # x = 1..5: mean 3, s = sqrt(2.5), t_{0.975, 4} = 2.7764451 -> half-width 1.9632432
    m, lo, hi = stats.t_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    assert m == pytest.approx(3.0)
    assert lo == pytest.approx(3.0 - 1.9632432, abs=1e-6)
    assert hi == pytest.approx(3.0 + 1.9632432, abs=1e-6)
    # 90 %: t_{0.95, 4} = 2.1318468
    _, lo90, hi90 = stats.t_interval([1.0, 2.0, 3.0, 4.0, 5.0], level=0.90)
    assert hi90 - lo90 == pytest.approx(2 * 2.1318468 * math.sqrt(2.5) / math.sqrt(5), abs=1e-6)


def test_mean_interval_keeps_the_finite_valid_values_and_names_what_cannot_be_formed():
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, np.nan, 100.0])
    r = stats.mean_interval(x, [True] * 6 + [False])  # NaN dropped, 100 not valid
    m, lo, hi = stats.t_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    assert r == pytest.approx({"mean": m, "lo": lo, "hi": hi, "n": 5})
    assert stats.mean_interval([7.0]) == {"mean": 7.0, "lo": None, "hi": None, "n": 1}
    assert stats.mean_interval([np.nan]) == {"mean": None, "lo": None, "hi": None, "n": 0}


def test_paired_effect_is_the_interval_of_the_differences_on_keys_valid_in_both():
    a = np.array([2.0, 3.0, 4.0, 5.0, 6.0, np.nan, 100.0])
    b = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0])
    valid_b = np.array([True] * 6 + [False])  # key 5 non-finite in a, key 6 failed in b
    e = stats.paired_effect(a, b, None, valid_b)
    assert (e.n, e.dropped) == (5, 2)
    m, lo, hi = stats.t_interval([1.0, 2.0, 3.0, 4.0, 5.0])
    assert (e.effect, e.lo, e.hi) == pytest.approx((m, lo, hi))
    # pairing: a shared per-key offset does not widen the interval
    off = np.array([0.0, 50.0, -30.0, 10.0, 80.0])
    e2 = stats.paired_effect(a[:5] + off, b[:5] + off)
    assert (e2.lo, e2.hi) == pytest.approx((lo, hi))
    with pytest.raises(ValueError, match="same keys"):
        stats.paired_effect(a, b[:3])


@pytest.mark.parametrize("d, direction, expected", [
    ([-3.0, -2.0, -2.5, -3.5], "negative", "supported"),
    ([-3.0, -2.0, -2.5, -3.5], "positive", "contradicted"),
    ([3.0, 2.0, 2.5, 3.5], "positive", "supported"),
    ([3.0, 2.0, 2.5, 3.5], "negative", "contradicted"),
    ([-1.0, 1.0, -0.5, 0.5], "negative", "inconclusive"),
    ([-1.0, 1.0, -0.5, 0.5], "positive", "inconclusive"),
    ([-1.0], "negative", "inconclusive"),  # one pair: no interval
    ([], "negative", "inconclusive"),
])
def test_verdict_rule_on_constructed_samples(d, direction, expected):
    _, lo, hi = stats.t_interval(d)
    assert stats.verdict((lo, hi), direction) == expected


def test_verdict_at_the_boundary_and_invalid_arguments():
    assert stats.verdict((-1.0, 0.0), "negative") == "inconclusive"  # an interval touching 0 does not exclude it
    assert stats.verdict((0.0, 1.0), "positive") == "inconclusive"
    with pytest.raises(ValueError, match="direction"):
        stats.verdict((-1.0, -0.5), "less")
    with pytest.raises(ValueError, match="lo <= hi"):
        stats.verdict((1.0, -1.0), "negative")
    with pytest.raises(ValueError, match="level"):
        stats.t_interval([1.0, 2.0], level=1.5)
