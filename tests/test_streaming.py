"""Streaming Monte Carlo (mfacjax.sim.streaming) and the large-batch summary (mfacjax.sim.summary).

Per-seed results of the chunked host loop equal one in-memory ``simulate`` batch with the same
keys, whatever the chunk; a sweep point equals the same configuration run alone; an interrupted
run resumes to the same arrays; the summary's quantiles / CVaR equal NumPy's; the Wilson
interval covers a known Bernoulli probability at its stated rate.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import Environment, PaperBenchmark, ffdl, paper_reference, seed_keys, simulate, siso
from mfacjax.sim import METRICS_ONLY
from mfacjax.sim.streaming import stream
from mfacjax.sim.summary import (
    TAIL_QUANTILES,
    cvar,
    failure_probability,
    summarize_metrics,
    summarize_seeds,
    wilson_interval,
)
from mfacjax.tuning import paths

K = 60


def _setup(noise_std: float = 0.05):
    c = ffdl(3, 3)
    env = Environment("none", noise=True)
    loop = siso(PaperBenchmark(), c, env=env, y_bound=1e3)
    p = loop.params(c.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0), env=env.params(noise_std=noise_std))
    return loop, p, loop.inputs(jnp.asarray(paper_reference(K)))


def _same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for k in a:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)


def test_stream_equals_one_in_memory_batch_for_every_chunk():
    loop, p, xs = _setup()
    N = 37
    ref = jax.device_get(simulate(loop, p, seed_keys(5, N), xs, save=METRICS_ONLY))
    for chunk in (8, 37, 64):
        s = stream(loop, p, xs, N, seed=5, chunk=chunk, progress=False)
        assert s.status.shape == (1, N)
        _same({k: v[0] for k, v in s.metrics.items()}, ref.metrics)
        np.testing.assert_array_equal(s.status[0], ref.status)
        np.testing.assert_array_equal(s.k_fail[0], ref.k_fail)
    assert np.ptp(ref.metrics["rmse"]) > 0  # the seeds really differ (noise), so keys matter


def _sweep(p, values):
    """``plant.a_bias`` swept over ``values`` (one point each), everything else shared."""
    P = len(values)
    swept = paths.set(p, ("plant", "a_bias"), jnp.asarray(values, jnp.float64))
    axis = paths.set(jax.tree.map(lambda _: None, p), ("plant", "a_bias"), 0)
    return swept, axis, P


def test_sweep_point_equals_the_same_configuration_run_alone():
    loop, p, xs = _setup(noise_std=0.2)
    values = [-0.5, 0.6, 1.0]  # -0.5: the seeds fail (a wrong-signed input gain), so status is compared too
    swept, axis, P = _sweep(p, values)
    N = 24
    s = stream(loop, swept, xs, N, seed=1, chunk=20, params_axis=axis, progress=False)  # chunks straddle points
    assert s.status.shape == (P, N)
    for i, a in enumerate(values):
        alone = jax.device_get(
            simulate(
                loop,
                paths.set(p, ("plant", "a_bias"), jnp.asarray(a, jnp.float64)),
                seed_keys(1, N),
                xs,
                save=METRICS_ONLY,
            )
        )
        _same({k: v[i] for k, v in s.metrics.items()}, alone.metrics)
        np.testing.assert_array_equal(s.status[i], alone.status)
    assert (s.status[0] != 0).any() and (s.status[2] == 0).all()


class _Interrupt(Exception):
    pass


def test_resume_after_an_interruption_gives_the_same_arrays(tmp_path):
    loop, p, xs = _setup()
    swept, axis, P = _sweep(p, [0.8, 1.2])
    N, chunk = 30, 16  # 60 runs: 4 chunks
    full = stream(loop, swept, xs, N, chunk=chunk, params_axis=axis, progress=False)
    seen = []

    def stop_after_two(done, total, dt):
        seen.append(done)
        if len(seen) == 2:
            raise _Interrupt

    store = tmp_path / "store"
    with pytest.raises(_Interrupt):
        stream(loop, swept, xs, N, chunk=chunk, params_axis=axis, store=store, config={"t": 1}, progress=stop_after_two)
    assert sorted(f.name for f in store.glob("chunk_*.npz")) == ["chunk_000000.npz", "chunk_000001.npz"]
    assert not list(store.glob(".*tmp"))  # atomic writes leave no temporary file
    again = stream(
        loop, swept, xs, N, chunk=chunk, params_axis=axis, store=store, resume=True, config={"t": 1}, progress=False
    )
    assert (again.chunks_resumed, again.chunks_run) == (2, 2)
    _same(again.metrics, full.metrics)
    np.testing.assert_array_equal(again.status, full.status)
    np.testing.assert_array_equal(again.k_fail, full.k_fail)
    # another configuration must not pick these chunks up
    with pytest.raises(ValueError, match="different configuration"):
        stream(loop, swept, xs, N, chunk=8, params_axis=axis, store=store, resume=True, config={"t": 1}, progress=False)
    with pytest.raises(ValueError, match="different configuration"):
        stream(
            loop, swept, xs, N, chunk=chunk, params_axis=axis, store=store, resume=True, config={"t": 2}, progress=False
        )


def test_stream_refuses_bad_input(tmp_path):
    loop, p, xs = _setup()
    with pytest.raises(ValueError, match="seeds"):
        stream(loop, p, xs, 0, progress=False)
    with pytest.raises(ValueError, match="chunk"):
        stream(loop, p, xs, 4, chunk=0, progress=False)
    f = tmp_path / "file"
    f.write_text("keep me")
    with pytest.raises(ValueError, match="store must be a directory"):
        stream(loop, p, xs, 4, store=f, progress=False)
    assert f.read_text() == "keep me"


# ------------------------------------------------------------------ summary


def test_summary_quantiles_and_cvar_equal_numpy():
    rng = np.random.default_rng(0)
    v = rng.lognormal(size=1001)
    status = np.zeros(v.size, np.int32)
    status[::97] = 3  # failed seeds are left out of every statistic
    ok = v[status == 0]
    s = summarize_seeds(v, status == 0, quantiles=TAIL_QUANTILES)
    for q in TAIL_QUANTILES:
        assert s[f"p{round(q * 100):02d}"] == pytest.approx(np.quantile(ok, q), rel=1e-15)
    m = math.ceil(0.05 * ok.size)
    assert s["cvar95"] == pytest.approx(np.partition(ok, ok.size - m)[ok.size - m:].mean(), rel=1e-14)
    assert s["cvar95"] == cvar(ok)
    assert (s["mean"], s["std"], s["max"], s["n"]) == (
        pytest.approx(ok.mean()),
        pytest.approx(ok.std()),
        ok.max(),
        ok.size,
    )
    # the default key set of the other studies is unchanged
    assert set(summarize_seeds(v)) == {"n", "mean", "std", "p05", "p50", "p95", "cvar95", "max"}
    assert "p99" in summarize_metrics({"x": v}, status, quantiles=TAIL_QUANTILES)["x"]


def test_wilson_interval_formula_and_edges():
    z = 1.959963984540054
    assert wilson_interval(0, 10) == (0.0, pytest.approx(z * z / (10 + z * z)))
    lo, hi = wilson_interval(10, 10)
    assert hi == 1.0 and lo == pytest.approx(10 / (10 + z * z))
    lo, hi = wilson_interval(5, 20)
    p, n = 0.25, 20
    mid = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert (lo, hi) == (pytest.approx(mid - half), pytest.approx(mid + half))
    for bad, match in (((1, 0), "n"), ((5, 4), "k"), ((-1, 4), "k")):
        with pytest.raises(ValueError, match=match):
            wilson_interval(*bad)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 4, confidence=1.0)


@pytest.mark.parametrize("p_true,n", [(0.02, 400), (0.1, 100), (0.5, 50)])
def test_wilson_interval_covers_the_true_probability_at_the_stated_rate(p_true, n):
    rng = np.random.default_rng(1)
    trials = 4000
    ks = rng.binomial(n, p_true, size=trials)
    cover = np.mean([lo <= p_true <= hi for lo, hi in (wilson_interval(int(k), n) for k in ks)])
    # stated 95 %; Monte Carlo error of the coverage over 4000 trials is ~0.35 %
    assert 0.93 <= cover <= 0.975, cover


def test_failure_probability_by_status():
    st = np.asarray([0, 0, 3, 4, 3, 0, 0, 0], np.int32)
    f = failure_probability(st)
    assert f["any"]["k"] == 3 and f["any"]["n"] == 8 and f["any"]["p"] == 3 / 8
    assert f["bound_exceeded"]["k"] == 2 and f["lost_tracking"]["k"] == 1
    assert (f["any"]["lo"], f["any"]["hi"]) == wilson_interval(3, 8)


def test_balanced_chunk_keeps_the_padding_small():
    from mfacjax.sim.streaming import balanced_chunk

    assert balanced_chunk(1_000_000) == 62_592  # 16 chunks, 1472 padded runs (0.15 %) instead of 48 576
    for total in (1, 127, 128, 1000, 65_536, 65_537, 10**6, 3 * 10**6 + 7):
        c = balanced_chunk(total)
        n = -(-total // c)
        assert c % 128 == 0 and c <= 65_536 + 127 and n * c - total < n * 128, (total, c)
    with pytest.raises(ValueError, match="total"):
        balanced_chunk(0)
