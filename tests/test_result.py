"""Result: a short repr and an HTML table at any batch size, a summary with p99, Wilson interval,
declared statuses and NaN where undefined, save/load with field names, plot with a reference."""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import Environment, PaperBenchmark, Status, ffdl, paper_reference, siso
from mfacjax.base import GUARD_STATUSES, statuses_of
from mfacjax.sim import Result, SaveAt, seed_keys, simulate, wilson_interval
from mfacjax.sim.result import NEVER


def _synthetic(n: int, failed: dict[int, int] | None = None, statuses=None) -> Result:
    rng = np.random.default_rng(0)
    status = np.zeros(n, np.int32)
    i = 0
    for code, k in (failed or {}).items():
        status[i : i + k] = code
        i += k
    metrics = {m: rng.lognormal(size=n).astype(np.float32) for m in ("rmse", "iae", "ise", "max_abs_e", "effort")}
    return Result(trajectory=None, final=None, metrics=metrics, status=status,
                  k_fail=np.where(status == 0, NEVER, 10).astype(np.int32), statuses=statuses)


class _Declares:
    statuses = (Status.BOUND_EXCEEDED,)


def test_repr_is_short_for_a_million_seeds():
    r = _synthetic(10**6, {3: 250})
    t0 = time.perf_counter()
    text = repr(r)
    took = time.perf_counter() - t0
    assert len(text) <= 1500, len(text)
    assert "1000000 seeds" in text and "float32" in text and "metrics only" in text
    lo, hi = wilson_interval(250, 10**6)
    assert f"{100 * lo:.3g} %" in text and f"{100 * hi:.3g} %" in text  # the Wilson interval of 250/1e6
    assert "bound_exceeded 250" in text
    s = r.summary()
    m = s["rmse"]
    assert f"{m['mean']:.4g} ± {m['std']:.4g}" in text
    assert took < 5.0  # host statistics only (measured ~0.2 s)
    html = r._repr_html_()
    assert len(html) < 5000 and "<table>" in html and "rmse" in html and "p99" in html


def test_repr_lists_only_declared_statuses_and_any_code_that_occurred():
    r = _synthetic(100, {3: 2})
    assert "surfaced" not in repr(r) and "not_completed" not in repr(r)  # AUV codes: not this loop's
    assert set(r.summary()["failures"]) == {STATUS for STATUS in ("nonfinite_input", "nonfinite_output", "bound_exceeded", "lost_tracking")}
    d = r.for_loop(_Declares())
    assert d.statuses == (int(Status.BOUND_EXCEEDED),)
    assert d.summary()["failures"] == {"bound_exceeded": 2}
    odd = _synthetic(100, {int(Status.NOT_COMPLETED): 1}).for_loop(_Declares())
    assert odd.summary()["failures"] == {"bound_exceeded": 0, "not_completed": 1}  # a declaration never hides a failure


def test_statuses_of_reads_the_declaration_or_defaults():
    assert statuses_of(_Declares()) == (Status.BOUND_EXCEEDED,)
    assert statuses_of(object()) == GUARD_STATUSES

    class Bad:
        statuses = ("oops",)

    with pytest.raises(ValueError, match="Bad.statuses"):
        statuses_of(Bad())


def test_summary_has_p99_wilson_and_nan_never_none():
    r = _synthetic(200, {1: 200})  # every run failed: no valid seed
    s = r.summary()
    assert s["failed"] == 200
    for name in r.metrics:
        assert set(s[name]) >= {"mean", "std", "p05", "p50", "p95", "p99", "cvar95", "max"}
        assert all(isinstance(v, float) and math.isnan(v) for k, v in s[name].items() if k != "n")
    f = s["failure_probability"]["any"]
    assert (f["lo"], f["hi"]) == wilson_interval(200, 200) and f["p"] == 1.0
    assert f"{s['rmse']['mean']:.3f}" == "nan"  # formats in an f-string
    ok = _synthetic(400).summary()
    assert ok["rmse"]["p99"] == pytest.approx(np.quantile(_synthetic(400).metrics["rmse"].astype(float), 0.99))


def test_statuses_survive_jit_and_vmap_as_static_metadata():
    r = _synthetic(8).for_loop(_Declares())
    out = jax.jit(lambda x: x)(jax.tree.map(jnp.asarray, r))
    assert out.statuses == r.statuses
    assert jax.tree.leaves(r.statuses) == [int(Status.BOUND_EXCEEDED)] and len(jax.tree.leaves(r)) == 7  # 5 metrics, status, k_fail


@pytest.fixture(scope="module")
def run():
    c = ffdl(1, 1)
    loop = siso(PaperBenchmark(), c, env=Environment("none", noise=True))
    p = loop.params(c.params(dtype=jnp.float32), env=loop.env.params(noise_std=1e-3, dtype=jnp.float32))
    y_ref = jnp.asarray(paper_reference(60), jnp.float32)
    r = simulate(loop, p, seed_keys(0, 6), loop.inputs(y_ref), save=SaveAt(fn=lambda o: {"y": o.y, "u": o.u, "pair": (o.e, o.du)}))
    return r.for_loop(loop), y_ref


def test_repr_of_a_run_names_shape_fields_and_metrics(run):
    r, _ = run
    text = repr(r)
    assert text.startswith("Result: 6 seeds × 60 steps, float32; saved: y, u, pair") or text.startswith("Result: 6 seeds × 60 steps, float32; saved: pair, u, y")
    assert "rmse" in text.splitlines()[3]  # the main metric first


def test_save_load_keeps_field_names(run, tmp_path):
    r, _ = run
    path = r.save(tmp_path / "r.npz", note=np.arange(3))
    keys = set(np.load(path).keys())
    assert {"traj/y", "traj/u", "traj/pair/0", "traj/pair/1", "metrics/rmse", "status", "k_fail", "statuses", "note"} <= keys
    q = Result.load(path)
    np.testing.assert_array_equal(q.trajectory.y, np.asarray(r.trajectory["y"]))
    np.testing.assert_array_equal(q.trajectory["u"], np.asarray(r.trajectory["u"]))
    assert isinstance(q.trajectory.pair, tuple) and len(q.trajectory.pair) == 2
    np.testing.assert_array_equal(q.metrics["rmse"], np.asarray(r.metrics["rmse"]))
    assert q.statuses == r.statuses and q.summary()["failures"] == r.summary()["failures"]
    with pytest.raises(ValueError, match="taken"):
        r.save(tmp_path / "bad.npz", status=np.zeros(2))


def test_plot_draws_the_reference_dashed_and_labelled(run):
    import matplotlib

    matplotlib.use("Agg")
    # Result.plot imports the figures itself (the one declared upward import of the drivers)

    r, y_ref = run
    fig = r.plot("y", reference=np.asarray(y_ref[:-1]), window=(10, 40))
    ax = fig.axes[0]
    ref = [ln for ln in ax.get_lines() if ln.get_label() == "reference"]
    assert len(ref) == 1 and ref[0].get_linestyle() == "--"
    assert ax.get_xlim() == (10.0, 40.0)
    with pytest.raises(ValueError, match="metrics only"):
        _synthetic(4).plot()
