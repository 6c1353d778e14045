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


# --------------------------------------------------------------------------- the refereed rule (R14, R15)


def _sample(mean: float, sd: float, n: int, seed: int = 0) -> np.ndarray:
    """n paired differences with exactly the given sample mean and sample sd (no sampling luck)."""
    z = np.random.default_rng(seed).standard_normal(n)
    z = (z - z.mean()) / z.std(ddof=1)
    return mean + sd * z


@pytest.mark.parametrize("mean, sd, n, direction, expected", [
    (-0.30, 0.2, 64, "negative", "supported"),      # well beyond -δ on the claimed side
    (+0.30, 0.2, 64, "negative", "contradicted"),   # beyond +δ on the other side
    (+0.30, 0.2, 64, "positive", "supported"),
    (0.00, 0.2, 64, "negative", "equivalent"),      # inside (-δ, δ) by both one-sided tests
    (-0.10, 0.2, 64, "negative", "inconclusive"),   # the interval crosses -δ: neither beyond nor inside
    (0.00, 2.0, 64, "negative", "inconclusive"),    # a true null, but too noisy to call it equivalent
    (-0.30, 0.2, 1, "negative", "inconclusive"),    # fewer than 2 pairs
])
def test_refereed_rule_on_constructed_samples(mean, sd, n, direction, expected):
    r = stats.refereed(_sample(mean, sd, n), 0.1, direction)
    assert r.verdict == expected, r
    if n >= 2:
        assert r.lo <= r.effect <= r.hi and r.effect == pytest.approx(mean)


def test_refereed_p_values_are_the_textbook_one_sided_t_tests():
    from scipy.stats import t

    d = _sample(-0.15, 0.4, 30)
    r = stats.refereed(d, 0.1, "negative")
    se = 0.4 / math.sqrt(30)
    assert r.p_claimed == pytest.approx(t.sf((0.15 - 0.1) / se, 29))          # H0: mu >= -delta
    assert r.p_opposite == pytest.approx(t.cdf((0.15 + 0.1) / se, 29))        # H0: mu <= +delta
    assert r.p_equivalent == pytest.approx(max(t.sf((0.15 + 0.1) / se, 29), t.cdf((0.15 - 0.1) / se, 29)))


def test_holm_matches_the_step_down_definition_and_changes_a_verdict():
    p = np.array([0.01, 0.04, 0.03, 0.005])
    # sorted 0.005, 0.01, 0.03, 0.04 -> 4*0.005, 3*0.01, 2*0.03, 1*0.04 with the running max
    np.testing.assert_allclose(stats.holm(p), [0.03, 0.06, 0.06, 0.02])
    with pytest.raises(ValueError, match="p-values"):
        stats.holm([0.5, 1.5])
    # a row supported alone (p ~ 0.03) is inconclusive among four rows of the same strength
    d = _sample(-0.1 - 1.96 * 0.2 / 8 * 1.1, 0.2, 64)
    alone = stats.refereed(d, 0.1, "negative")
    assert alone.verdict == "supported" and 0.01 < alone.p_claimed < 0.05
    four = stats.referee_rows([alone] * 4)
    assert {r.verdict for r in four} == {"inconclusive"}


def test_over_draws_pools_the_draw_means_and_flags_draw_dependence():
    steady = [_sample(-0.3, 0.2, 64, seed=j) + 0.01 * j for j in range(5)]
    o = stats.over_draws(steady, 0.1, "negative")
    assert o.verdict == "supported" and o.agreement == 1.0 and o.pooled.n == 5 and len(o.within_se) == 5
    assert o.pooled.effect == pytest.approx(np.mean([d.mean() for d in steady]))
    # the effect's sign depends on the tuning draw: 3 of 5 draws supported, 2 contradicted
    mixed = [_sample(m, 0.2, 64, seed=j) for j, m in enumerate((-0.4, -0.35, -0.45, 0.3, 0.35))]
    o = stats.over_draws(mixed, 0.1, "negative")
    assert o.agreement < 0.8 and o.verdict == "draw-dependent"
    assert sorted(r.verdict for r in o.per_draw) == [
        "contradicted",
        "contradicted",
        "supported",
        "supported",
        "supported",
    ]
    with pytest.raises(ValueError, match="at least 2"):
        stats.over_draws(steady[:1], 0.1, "negative")


def test_refereed_rule_refuses_a_missing_margin_or_sign():
    for delta in (0.0, -1.0, math.nan, None):
        with pytest.raises(ValueError, match="delta"):
            stats.refereed([0.1, 0.2], delta, "negative")
    with pytest.raises(ValueError, match="direction"):
        stats.refereed([0.1, 0.2], 0.1, "down")


def test_over_verdict_claims_only_what_the_units_agree_on():
    ov = stats.over_verdict
    assert ov(["supported"] * 5, "supported", "draw-dependent") == "supported"
    assert ov(["supported"] * 4 + ["inconclusive"], "supported", "draw-dependent") == "supported"  # 80 %
    assert ov(["supported"] * 3 + ["inconclusive"] * 2, "supported", "draw-dependent") == "draw-dependent"
    # every unit says the same but the interval over the few unit means reaches inside delta: no claim, no split
    assert ov(["supported"] * 3, "inconclusive", "path-dependent") == "inconclusive"
    assert ov(["inconclusive"] * 5, "inconclusive", "draw-dependent") == "inconclusive"
    assert ov(["supported", "contradicted", "supported"], "inconclusive", "path-dependent") == "path-dependent"
    assert ov(["equivalent"] * 5, "equivalent", "draw-dependent") == "equivalent"
    with pytest.raises(ValueError, match="at least one unit"):
        ov([], "supported", "draw-dependent")


def test_over_draws_unanimous_draws_with_a_wide_pooled_interval_read_inconclusive():
    """Three draws, each clearly beyond delta, whose means spread so much that the t-interval over
    three means reaches inside delta: inconclusive (the draws agree; the pooled test is not met)."""
    rng = np.random.default_rng(0)
    diffs = [m + 0.01 * rng.standard_normal(64) for m in (-0.3, -0.5, -2.0)]
    od = stats.over_draws(diffs, 0.1, "negative")
    assert [r.verdict for r in od.per_draw] == ["supported"] * 3
    assert od.pooled.verdict == "inconclusive" and od.agreement == 0.0 and od.verdict == "inconclusive"
