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
    return Result(
        trajectory=None,
        final=None,
        metrics=metrics,
        status=status,
        k_fail=np.where(status == 0, NEVER, 10).astype(np.int32),
        statuses=statuses,
    )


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
    assert set(r.summary()["failures"]) == {
        STATUS for STATUS in ("nonfinite_input", "nonfinite_output", "bound_exceeded", "lost_tracking")
    }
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
    assert (
        jax.tree.leaves(r.statuses) == [int(Status.BOUND_EXCEEDED)] and len(jax.tree.leaves(r)) == 7
    )  # 5 metrics, status, k_fail


@pytest.fixture(scope="module")
def run():
    c = ffdl(1, 1)
    loop = siso(PaperBenchmark(), c, env=Environment("none", noise=True))
    p = loop.params(c.params(dtype=jnp.float32), env=loop.env.params(noise_std=1e-3, dtype=jnp.float32))
    y_ref = jnp.asarray(paper_reference(60), jnp.float32)
    r = simulate(
        loop,
        p,
        seed_keys(0, 6),
        loop.inputs(y_ref),
        save=SaveAt(fn=lambda o: {"y": o.y, "u": o.u, "pair": (o.e, o.du)}),
    )
    return r.for_loop(loop), y_ref


def test_repr_of_a_run_names_shape_fields_and_metrics(run):
    r, _ = run
    text = repr(r)
    assert text.startswith("Result: 6 seeds × 60 steps, float32; saved: y, u, pair") or text.startswith(
        "Result: 6 seeds × 60 steps, float32; saved: pair, u, y"
    )
    lines = text.splitlines()
    assert lines[2].startswith("PG: ")  # the drift line of a loop that streams pg_motion / pg_drift
    assert "rmse" in lines[4]  # the main metric first
    assert not any(line.startswith(("pg_motion", "pg_drift")) for line in lines)  # the line, not two rows


def test_save_load_keeps_field_names(run, tmp_path):
    r, _ = run
    path = r.save(tmp_path / "r.npz", note=np.arange(3))
    keys = set(np.load(path).keys())
    assert {
        "traj/y",
        "traj/u",
        "traj/pair/0",
        "traj/pair/1",
        "metrics/rmse",
        "status",
        "k_fail",
        "statuses",
        "note",
    } <= keys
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


# ------------------------------------------------------------------ issue 31: plot, compare, step metrics, exports
def _band_run(T: float = 0.5, n: int = 8, steps: int = 40, noise: float = 1e-2, lam: float = 1.0):
    c = ffdl(1, 1)
    loop = siso(PaperBenchmark(), c, env=Environment("none", noise=True), T=T)
    p = loop.params(c.params(lam=lam, dtype=jnp.float32), env=loop.env.params(noise_std=noise, dtype=jnp.float32))
    y_ref = jnp.asarray(paper_reference(steps), jnp.float32)
    r = simulate(loop, p, seed_keys(0, n), loop.inputs(y_ref), save=SaveAt(fn=lambda o: {"y": o.y, "u": o.u}))
    return r.for_loop(loop), y_ref


def test_for_loop_reads_the_sample_time_and_plot_puts_seconds_on_x():
    r, y_ref = _band_run(T=0.5)
    assert r.sample_time == 0.5
    fig = r.plot("y", reference=np.asarray(y_ref[:-1]))
    ax = fig.axes[0]
    assert ax.get_xlabel() == "time t [s]"
    ref = next(ln for ln in ax.get_lines() if ln.get_label() == "reference")
    np.testing.assert_allclose(ref.get_xdata(), 0.5 * np.arange(40))
    # a result that does not know its sample period counts samples
    bare = r._replace(sample_time=None)
    assert bare.plot("y").axes[0].get_xlabel() == "sample k"
    with pytest.raises(ValueError, match="sample_time T must be a finite number > 0"):
        r.with_sample_time(0.0)


def test_plot_band_overlays_results_in_their_own_colours_and_is_not_held_by_pyplot():
    import matplotlib.pyplot as plt

    from mfacjax.figures.common import seed_band

    a, y_ref = _band_run(lam=1.0)
    b, _ = _band_run(lam=5.0)
    before = plt.get_fignums()
    fig = a.plot("y", band=True, name="λ = 1", reference=np.asarray(y_ref[:-1]))
    b.plot("y", band=True, name="λ = 5", ax=fig.axes[0], reference=np.asarray(y_ref[:-1]))
    assert plt.get_fignums() == before  # not a pyplot figure: Jupyter shows it once, when displayed
    ax = fig.axes[0]
    means = {ln.get_gid(): ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("band:")}
    assert set(means) == {"band:λ = 1", "band:λ = 5"}
    assert means["band:λ = 1"].get_color() != means["band:λ = 5"].get_color()
    assert sum(1 for ln in ax.get_lines() if ln.get_label() == "reference") == 1  # drawn once
    band = seed_band(np.asarray(a.trajectory["y"]), np.where(np.asarray(a.status) == 0, NEVER, np.asarray(a.k_fail)))
    np.testing.assert_allclose(means["band:λ = 1"].get_ydata(), band.mean)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "λ = 1 (8 seeds, 0 failed)" in labels and "λ = 5 (8 seeds, 0 failed)" in labels
    with pytest.raises(ValueError, match="signal 'x' is not saved"):
        a.plot("x")


def test_compare_is_the_paired_t_interval_of_every_metric():
    from mfacjax.sim.result import compare
    from mfacjax.stats import paired_effect

    a, _ = _band_run(lam=1.0, n=16)
    b, _ = _band_run(lam=5.0, n=16)
    c = compare(a, b, names=("λ=1", "λ=5"))
    assert [r.metric for r in c.rows][:5] == ["rmse", "iae", "ise", "max_abs_e", "effort"]
    e = paired_effect(
        np.asarray(a.metrics["rmse"]), np.asarray(b.metrics["rmse"]), np.asarray(a.valid), np.asarray(b.valid)
    )
    row = c.row("rmse")
    assert (row.effect, row.lo, row.hi, row.n) == pytest.approx((e.effect, e.lo, e.hi, e.n))
    assert row.mean_a - row.mean_b == pytest.approx(row.effect, rel=1e-6)
    assert "<table>" in c._repr_html_() and "λ=1 − λ=5" in repr(c) and "| rmse |" in c.to_markdown()
    with pytest.raises(ValueError, match="same seeds"):
        compare(a, _band_run(n=4)[0])


def test_step_metrics_of_a_second_order_response():
    from mfacjax.metrics import step_response

    t = np.arange(400) * 0.05
    z, wn = 0.3, 1.0
    wd = wn * np.sqrt(1 - z * z)
    y = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    m = step_response(y[None], t, t0=0.0, y0=0.0, y1=1.0, band=0.02)
    assert m.overshoot[0] == pytest.approx(100 * np.exp(-z * np.pi / np.sqrt(1 - z * z)), rel=1e-3)  # 37.2 %
    assert abs(m.steady_state_error[0]) < 0.01
    # 10–90 % rise and 2 % settling time of this response, solved on a 1000 times finer grid:
    # the sampled metrics are within one sample period (0.05 s)
    tf = np.linspace(0, 20, 400001)
    yf = 1 - np.exp(-z * wn * tf) * (np.cos(wd * tf) + z / np.sqrt(1 - z * z) * np.sin(wd * tf))
    rise = tf[np.argmax(yf >= 0.9)] - tf[np.argmax(yf >= 0.1)]
    settle = tf[np.nonzero(np.abs(yf - 1) > 0.02)[0][-1]]
    assert m.rise_time[0] == pytest.approx(rise, abs=0.05 + 1e-9)
    assert m.settling_time[0] == pytest.approx(settle, abs=0.05 + 1e-9)
    never = step_response(np.zeros((1, 10)), np.arange(10.0), t0=0, y0=0, y1=1)
    assert np.isnan(never.rise_time[0]) and never.overshoot[0] == 0 and never.settling_time[0] == 10.0
    with pytest.raises(ValueError, match="band must be a fraction"):
        step_response(y, t, t0=0, y0=0, y1=1, band=2.0)
    with pytest.raises(ValueError, match="non-zero size"):
        step_response(y, t, t0=0, y0=1, y1=1)


def test_step_metrics_are_metrics_of_the_result():
    r, _ = _band_run(T=1.0, n=4, steps=60)
    s = r.step_metrics("y", t0=0.0, y0=0.0, y1=0.5, band=0.05)
    assert {"overshoot", "rise_time", "settling_time", "steady_state_error"} <= set(s.metrics)
    assert s.summary()["overshoot"]["n"] == 4
    with pytest.raises(ValueError, match="one value per run"):
        r.with_metrics(bad=np.zeros(3))


def test_csv_markdown_dataframe_of_the_summary(tmp_path):
    import csv

    r, _ = _band_run(n=8)
    text = r.to_csv(tmp_path / "s.csv")
    with open(tmp_path / "s.csv") as f:
        rows = list(csv.DictReader(f))
    assert text == (tmp_path / "s.csv").read_text()
    assert rows[0]["metric"] == "rmse" and float(rows[0]["mean"]) == pytest.approx(r.summary()["rmse"]["mean"])
    md = r.to_markdown()
    assert "| metric | n | mean |" in md and "| rmse | 8 |" in md and md.startswith("failed 0/8")
    try:
        import pandas as pd
    except ImportError:  # pandas is optional: the error says how to get it
        with pytest.raises(ImportError, match="needs pandas"):
            r.to_dataframe()
        return
    df = r.to_dataframe()
    assert isinstance(df, pd.DataFrame) and df.loc["ise", "n"] == 8


def test_xarray_export_and_netcdf_round_trip(tmp_path):
    r, _ = _band_run(T=0.5, n=5)
    try:
        import xarray  # noqa: F401
    except ImportError:  # the export extra is optional: the error names it
        with pytest.raises(ImportError, match=r"mfacjax\[export\]"):
            r.to_xarray()
        return
    ds = r.to_xarray(units={"y": "m", "u": "m3/s"}, config={"controller.lam": 1.0})
    assert ds["signals"].dims == ("seed", "time", "signal") and ds["signals"].shape == (5, 40, 2)
    assert ds["time"].attrs["units"] == "s" and float(ds["time"][1]) == 0.5
    np.testing.assert_allclose(ds["signals"].sel(signal="y").values, np.asarray(r.trajectory["y"]))
    q, attrs = Result.load_netcdf(r.save_netcdf(tmp_path / "r.nc", units={"y": "m"}, config={"lam": 1.0}))
    np.testing.assert_allclose(q.trajectory.y, np.asarray(r.trajectory["y"]))
    np.testing.assert_allclose(q.metrics["rmse"], np.asarray(r.metrics["rmse"]))
    assert q.sample_time == 0.5 and q.statuses == r.statuses and attrs == {"units": {"y": "m"}, "config": {"lam": 1.0}}
