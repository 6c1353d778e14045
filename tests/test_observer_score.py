"""The observer score (docs/equations.md §4.1): an estimate d̂ against the true data-model
residual r — ``corr(d̂, r)`` and ``‖d̂ − r‖/‖r‖`` — and the fixed-gain label of the PG motion."""

from __future__ import annotations

import numpy as np
import pytest

from mfacjax.metrics import FIXED_GAIN_LABEL, fixed_gain, gain_label, observer_score, pg_deviation


def _residual(K: int = 2000, seed: int = 0) -> np.ndarray:
    k = np.arange(K)
    return 1e-3 * np.sin(k / 40.0) + 4e-4 * np.sign(np.sin(k / 333.0))


def test_perfect_estimate_scores_one_and_zero():
    r = _residual()
    s = observer_score(r, r)
    assert float(s["corr"]) == pytest.approx(1.0, abs=1e-12) and float(s["rel_error"]) == pytest.approx(0.0, abs=1e-12)
    # a zero estimate: no correlation defined (NaN), relative error exactly 1
    z = observer_score(np.zeros_like(r), r)
    assert np.isnan(float(z["corr"])) and float(z["rel_error"]) == pytest.approx(1.0)


def test_noise_scores_no_correlation():
    """An estimate that is only white noise (of the residual's size): |corr| within 3/√K of 0,
    relative error ≥ 1; a scaled, noisy estimate keeps a high correlation."""
    r = _residual()
    rng = np.random.default_rng(1)
    noise = rng.normal(scale=np.std(r), size=(16, r.size))
    s = observer_score(noise, np.broadcast_to(r, noise.shape))
    assert np.all(np.abs(np.asarray(s["corr"])) < 3.0 / np.sqrt(r.size)), np.asarray(s["corr"])
    assert np.all(np.asarray(s["rel_error"]) > 1.0)
    good = observer_score(0.8 * r + 0.1 * noise[0], r)
    assert float(good["corr"]) > 0.98 and 0.1 < float(good["rel_error"]) < 0.3


def test_valid_mask_leaves_samples_out():
    r = _residual(400)
    d = r.copy()
    d[300:] = 1.0  # garbage after the valid part
    valid = np.arange(400) < 300
    s = observer_score(d, r, valid)
    assert float(s["corr"]) == pytest.approx(1.0, abs=1e-12) and float(s["rel_error"]) == pytest.approx(0.0, abs=1e-12)


def test_pg_deviation_and_fixed_gain_label():
    phi1 = np.array([1.0, 0.1, 0.0])
    phi = np.array([[1.0, 0.1, 0.3], [0.99, 0.103, 5.0]])  # the zero element of φ̂(1) is left out
    np.testing.assert_allclose(np.asarray(pg_deviation(phi, phi1)), [0.0, 0.03], rtol=1e-9)
    assert float(pg_deviation(np.zeros((0,)), np.zeros((0,)))) == 0.0  # no data model
    assert fixed_gain(0.019) and not fixed_gain(0.021) and not fixed_gain(float("nan"))
    assert gain_label(0.0) == FIXED_GAIN_LABEL == "fixed-gain" and gain_label(0.5) == ""
