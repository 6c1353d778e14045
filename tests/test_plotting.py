"""Tests for the paper figures, through their alias mfacjax.plotting (pure matplotlib, no JAX)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure

from mfacjax import plotting as mp

SCHEMES = ("cfdl", "pfdl", "ffdl")
L_OF = {"cfdl": 1, "pfdl": 3, "ffdl": 4}


def _benchmark_data(n: int, k: int = 80, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    kk = np.arange(k + 1)
    y_ref = 0.5 * np.sin(kk / 20)
    data: dict[str, np.ndarray] = {"y_ref": y_ref}
    for c in SCHEMES:
        data[f"{c}/y"] = y_ref[None] + 0.05 * rng.standard_normal((n, k + 1)) * np.exp(-kk / 30)
        data[f"{c}/u"] = rng.standard_normal((n, k))
        data[f"{c}/phi"] = 0.5 + 0.1 * rng.standard_normal((n, k, L_OF[c]))
    data["ffdl/pivot"] = np.array(1)
    return data


def _observer_data(n: int, j: int, k: int = 60, seed: int = 1):
    rng = np.random.default_rng(seed)
    kk = np.arange(k + 1)
    y_ref = 0.5 * np.sin(kk / 15)
    scen = ("repeatable", "random")
    schemes = ("mfac", "ieso")
    data: dict[str, np.ndarray] = {"y_ref": y_ref}
    for s in scen:
        d = 0.1 * np.sin(np.arange(k) / 7)[None] + 0.02 * rng.standard_normal((n, k))
        data[f"{s}/d"] = d
        for c in schemes:
            data[f"{s}/{c}/y"] = y_ref[None] + 0.03 * rng.standard_normal((n, k + 1))
            data[f"{s}/{c}/dhat"] = np.zeros((n, k)) if c == "mfac" else d + 0.01 * rng.standard_normal((n, k))
            if c != "mfac":
                data[f"{s}/{c}/resid"] = d + 0.02 * rng.standard_normal((n, k))
            data[f"{s}/{c}/metrics/rmse"] = np.exp(-np.arange(j))[None] * (1 + rng.random((n, j)))
    return data, scen, schemes


def _ax(fig, gid):
    found = [a for a in fig.axes if a.get_gid() == gid]
    assert len(found) == 1, f"axes {gid!r} not found once in {[a.get_gid() for a in fig.axes]}"
    return found[0]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _line(ax, gid):
    found = [ln for ln in ax.get_lines() if ln.get_gid() == gid]
    assert len(found) == 1, f"line {gid!r} not found once in {[ln.get_gid() for ln in ax.get_lines()]}"
    return found[0]


def _band(ax, gid):
    found = [c for c in ax.collections if c.get_gid() == gid]
    return found


def _band_bounds(coll) -> tuple[float, float]:
    verts = np.concatenate([p.vertices for p in coll.get_paths()])
    return float(verts[:, 1].min()), float(verts[:, 1].max())


def _check_png(path):
    assert path.exists()
    assert path.stat().st_size > 10_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------- helpers


def test_sliding_variance_matches_direct_numpy():
    rng = np.random.default_rng(3)
    e = rng.standard_normal((3, 40))
    w = 7
    got = mp.sliding_variance(e, w)
    want = np.array([[np.var(e[n, i : i + w]) for i in range(40 - w + 1)] for n in range(3)])
    assert got.shape == (3, 34)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_sliding_variance_clamps_window_and_accepts_1d():
    e = np.arange(5.0)
    np.testing.assert_allclose(mp.sliding_variance(e, 50), [[np.var(e)]])
    np.testing.assert_allclose(mp.sliding_variance(e, 0), np.zeros((1, 5)))


def test_seed_band():
    x = np.array([[1.0, 4.0], [3.0, 0.0], [2.0, 2.0]])
    mean, lo, hi, n = mp.seed_band(x)
    np.testing.assert_allclose(mean, [2.0, 2.0])
    np.testing.assert_allclose(lo, [1.1, 0.2])  # p05 of 3 values: s0 + 0.1 (s1 - s0)
    np.testing.assert_allclose(hi, [2.9, 3.8])
    np.testing.assert_array_equal(n, [3, 3])


def _p05_p95(x):
    x = np.asarray(x, float)
    return np.nanquantile(x, 0.05, axis=0), np.nanquantile(x, 0.95, axis=0)


def _masked(y, k_fail):
    y = np.array(y, float)
    for i, k in enumerate(k_fail):
        y[i, k:] = np.nan
    return y


def test_sliding_variance_matches_metrics_module():
    from mfacjax.metrics import sliding_variance as jax_sv

    e = np.random.default_rng(4).standard_normal((2, 30))
    np.testing.assert_allclose(mp.sliding_variance(e, 6, block=5), np.asarray(jax_sv(e, 6)), rtol=1e-10)


def test_data_model_residual_is_zero_on_an_exact_data_model():
    rng = np.random.default_rng(6)
    n, k, ly, lu = 2, 40, 2, 2
    u = rng.standard_normal((n, k))
    phi = 0.3 * rng.standard_normal((n, k, ly + lu))
    y = np.zeros((n, k + 1))
    dy_hist = np.zeros((n, ly))
    du = np.diff(u, axis=1, prepend=0.0)
    for t in range(k):
        dh = np.concatenate([dy_hist, np.stack([du[:, t - i] if t - i >= 0 else np.zeros(n) for i in range(lu)], 1)], 1)
        y[:, t + 1] = y[:, t] + np.sum(phi[:, t] * dh, axis=1) + 0.01 * t
        dy_hist = np.concatenate([(y[:, t + 1] - y[:, t])[:, None], dy_hist[:, :-1]], axis=1)
    r = mp.data_model_residual(y, u, phi, pivot=ly)
    np.testing.assert_allclose(r, np.broadcast_to(0.01 * np.arange(k), (n, k)), atol=1e-12)


# --------------------------------------------------------------- benchmark


def _fail(data, scheme, status, k_fail):
    data[f"{scheme}/status"] = np.asarray(status)
    data[f"{scheme}/k_fail"] = np.asarray(k_fail)


@pytest.mark.parametrize("n", [3, 1])
def test_plot_benchmark(tmp_path, n):
    data = _benchmark_data(n)
    window = 10
    fig = mp.plot_benchmark(data, SCHEMES, title="test", window=window)
    assert isinstance(fig, Figure)
    assert plt.fignum_exists(fig.number)  # pyplot-managed: rendered inline by Jupyter
    assert [a.get_gid() for a in fig.axes] == [
        "tracking",
        "zoom",
        "error",
        "input",
        "pg_cfdl",
        "pg_pfdl",
        "pg_ffdl",
        "variance",
    ]
    ax_t, ax_e, ax_u, ax_v = (_ax(fig, g) for g in ("tracking", "error", "input", "variance"))

    first = ax_t.get_lines()[0]
    assert first.get_gid() == "y_ref"
    np.testing.assert_array_equal(first.get_ydata(), data["y_ref"])
    styles = set()
    for c in SCHEMES:
        ln = _line(ax_t, f"y_{c}")
        np.testing.assert_allclose(ln.get_ydata(), data[f"{c}/y"].mean(axis=0))
        styles.add((ln.get_color(), ln.get_linestyle()))
        bands = _band(ax_t, f"y_{c}_band")
        if n == 1:
            assert bands == []
        else:
            assert len(bands) == 1 and isinstance(bands[0], PolyCollection)
            lo, hi = _band_bounds(bands[0])
            q05, q95 = _p05_p95(data[f"{c}/y"])
            assert lo == pytest.approx(q05.min())
            assert hi == pytest.approx(q95.max())
        # error panel: |y* - y| from k = 1, log axis
        le = _line(ax_e, f"absE_{c}")
        np.testing.assert_allclose(
            le.get_ydata(), np.abs(data["y_ref"][1:] - data[f"{c}/y"][:, 1:]).mean(axis=0), rtol=1e-9
        )
        np.testing.assert_array_equal(le.get_xdata(), np.arange(1, 81))
        lu = _line(ax_u, f"u_{c}")
        np.testing.assert_allclose(lu.get_ydata(), data[f"{c}/u"].mean(axis=0))
    assert len({s[0] for s in styles}) == 3 and len({s[1] for s in styles}) == 3  # colour and style differ
    assert ax_e.get_yscale() == "log"

    # PG panels: every component, labelled by its increment; pivot thickest
    for c in SCHEMES:
        ax_p = _ax(fig, f"pg_{c}")
        pivot = int(data.get(f"{c}/pivot", 0))
        lines = [_line(ax_p, f"phi_{c}_{i}") for i in range(L_OF[c])]
        for i, ln in enumerate(lines):
            np.testing.assert_allclose(ln.get_ydata(), data[f"{c}/phi"][:, :, i].mean(axis=0))
        assert int(np.argmax([ln.get_linewidth() for ln in lines])) == pivot
        texts = [t.get_text() for t in ax_p.get_legend().get_texts()]
        assert len(texts) == L_OF[c] and all(t.startswith(f"φ̂{i + 1} ·") for i, t in enumerate(texts))
        assert "pivot" in texts[pivot]
    assert "Δy(k)" in _ax(fig, "pg_ffdl").get_legend().get_texts()[0].get_text()

    # variance of e = y_ref - y, seed mean, at window end
    for c in SCHEMES:
        e = data["y_ref"][None] - data[f"{c}/y"]
        direct = np.array([[np.var(e[s, i : i + window]) for i in range(81 - window + 1)] for s in range(n)])
        ln = _line(ax_v, f"var_{c}")
        np.testing.assert_allclose(ln.get_ydata(), direct.mean(axis=0), rtol=1e-10)
        np.testing.assert_array_equal(ln.get_xdata(), np.arange(window - 1, 81))
        assert len(_band(ax_v, f"var_{c}_band")) == (1 if n > 1 else 0)
    assert ax_v.get_yscale() == "log"

    # legends outside the data: every legend's box lies right of or below its axes
    fig.canvas.draw()
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None:
            continue
        lb, ab = leg.get_window_extent(), ax.get_window_extent()
        assert lb.x0 >= ab.x1 - 1 or lb.y1 <= ab.y0 + 1, f"legend of {ax.get_gid()} overlaps its axes"
    if n > 1:
        assert "p05–p95 over the seeds still valid at each sample" in ax_t.get_title(loc="left")

    out = mp.save(fig, tmp_path / "sub" / "bench.png")
    _check_png(out)


def test_plot_benchmark_zoom_on_reference_switch():
    data = _benchmark_data(2, k=700)
    fig = mp.plot_benchmark(data, ("cfdl",))
    ax_z = _ax(fig, "zoom")
    assert ax_z.get_xlim() == (350, 430)
    ln = _line(ax_z, "y_cfdl")
    np.testing.assert_array_equal(ln.get_xdata(), np.arange(350, 431))
    np.testing.assert_allclose(ln.get_ydata(), data["cfdl/y"][:, 350:431].mean(axis=0))
    # a horizon that ends before the switch zooms on the start-up instead
    short = mp.plot_benchmark(_benchmark_data(2, k=100), ("cfdl",))
    assert _ax(short, "zoom").get_xlim() == (0, 80)


def test_plot_benchmark_uses_only_valid_seeds_and_marks_failures():
    data = _benchmark_data(5)
    imax = np.iinfo(np.int32).max
    _fail(data, "pfdl", [0, 2, 0, 1, 0], [imax, 30, imax, 55, imax])
    data["pfdl/y"][1, 30:] = data["pfdl/y"][1, 30]  # frozen after failure, as the simulator records
    data["pfdl/y"][3, 55:] = 1e3
    fig = mp.plot_benchmark(data, SCHEMES)
    ax_t = _ax(fig, "tracking")
    # a failed seed counts until its failure step, and nowhere after it
    want = _masked(data["pfdl/y"], [81, 30, 81, 55, 81])
    np.testing.assert_allclose(_line(ax_t, "y_pfdl").get_ydata(), np.nanmean(want, axis=0))
    lo, hi = _band_bounds(_band(ax_t, "y_pfdl_band")[0])
    assert hi == pytest.approx(np.nanmax(_p05_p95(want)[1]))
    assert ax_t.get_ylim()[1] < 10  # the 1e3 after the failure is masked, not drawn
    np.testing.assert_allclose(_line(ax_t, "y_cfdl").get_ydata(), data["cfdl/y"].mean(axis=0))
    ticks = _line(ax_t, "kfail_pfdl")
    np.testing.assert_array_equal(np.sort(ticks.get_xdata()), [30, 55])
    assert _line(_ax(fig, "error"), "kfail_pfdl") is not None
    legend = [t.get_text() for t in ax_t.get_legend().get_texts()]
    assert any("failed 2/5" in t for t in legend), legend
    assert "2 failed" in fig.get_suptitle()


def test_plot_benchmark_all_seeds_failed_draws_no_mean():
    data = _benchmark_data(3)
    _fail(data, "ffdl", [1, 1, 1], [5, 6, 7])
    fig = mp.plot_benchmark(data, SCHEMES)
    mean = _line(_ax(fig, "tracking"), "y_ffdl").get_ydata()
    np.testing.assert_allclose(mean[:5], data["ffdl/y"][:, :5].mean(axis=0))
    np.testing.assert_allclose(mean[6], data["ffdl/y"][2, 6])  # only the seed failing at 7 is valid
    assert np.isnan(mean[7:]).all()  # no seed is valid from step 7 on
    np.testing.assert_array_equal(_line(_ax(fig, "tracking"), "kfail_ffdl").get_xdata(), [5, 6, 7])
    # failed at an unknown step: valid nowhere, no mean drawn
    del data["ffdl/k_fail"]
    fig = mp.plot_benchmark(data, SCHEMES)
    assert not [ln for ln in _ax(fig, "tracking").get_lines() if ln.get_gid() == "y_ffdl"]


def test_plot_benchmark_nonfinite_seed_counts_as_failed():
    data = _benchmark_data(3)
    data["cfdl/y"][2, 40:] = np.nan
    fig = mp.plot_benchmark(data, SCHEMES)
    mean = _line(_ax(fig, "tracking"), "y_cfdl").get_ydata()
    np.testing.assert_allclose(mean[:40], data["cfdl/y"][:, :40].mean(axis=0))
    np.testing.assert_allclose(mean[40:], data["cfdl/y"][:2, 40:].mean(axis=0))
    assert "1 failed" in fig.get_suptitle()


def test_seed_subset_is_bounded():
    n = mp.MAX_PLOT_SEEDS * 3
    data = _benchmark_data(n, k=20)
    status = np.zeros(n, int)
    status[:5] = 1
    _fail(data, "cfdl", status, np.where(status, 3, np.iinfo(np.int32).max))
    sel = mp.select_seeds(data, "cfdl", n, check=("cfdl/y",))
    np.testing.assert_array_equal(sel.idx, np.arange(mp.MAX_PLOT_SEEDS))
    np.testing.assert_array_equal(sel.valid_to[:6], [3, 3, 3, 3, 3, np.iinfo(np.int32).max])
    assert sel.n_failed == 5 and sel.n_total == n
    fig = mp.plot_benchmark(data, ("cfdl",))
    ln = _line(_ax(fig, "tracking"), "y_cfdl")
    want = _masked(data["cfdl/y"][: mp.MAX_PLOT_SEEDS], [3] * 5 + [21] * (mp.MAX_PLOT_SEEDS - 5))
    np.testing.assert_allclose(ln.get_ydata(), np.nanmean(want, axis=0))
    assert any(
        f"first {mp.MAX_PLOT_SEEDS} of {n} drawn" in t.get_text() for t in _ax(fig, "tracking").get_legend().get_texts()
    )


def test_plot_benchmark_small_k_and_labels(tmp_path):
    data = _benchmark_data(2, k=4)
    fig = mp.plot_benchmark(data, ("cfdl", "ffdl"), window=50, labels={"ffdl": "FFDL(2,2)"})
    ax_t, ax_v = _ax(fig, "tracking"), _ax(fig, "variance")
    assert [t.get_text() for t in ax_t.get_legend().get_texts()] == ["y* (reference)", "CFDL", "FFDL(2,2)"]
    ln = _line(ax_v, "var_ffdl")
    e = data["y_ref"][None] - data["ffdl/y"]
    np.testing.assert_allclose(ln.get_ydata(), [np.var(e, axis=1).mean()])
    np.testing.assert_array_equal(ln.get_xdata(), [4])
    assert ln.get_marker() == "o"  # a single point must be visible
    _check_png(mp.save(fig, tmp_path / "small.png"))


def test_plot_benchmark_rejects_bad_shapes():
    data = _benchmark_data(2, k=10)
    data["pfdl/y"] = data["pfdl/y"][:, :-1]
    with pytest.raises(ValueError, match="pfdl/y"):
        mp.plot_benchmark(data)
    del data["cfdl/phi"]
    with pytest.raises(KeyError, match="cfdl/phi"):
        mp.plot_benchmark(data, ("cfdl",))


def test_plot_benchmark_linear_scale_when_variance_has_zeros():
    data = _benchmark_data(2, k=20)
    for c in SCHEMES:
        data[f"{c}/y"] = np.repeat(data["y_ref"][None], 2, axis=0)  # perfect tracking
    fig = mp.plot_benchmark(data, window=5)
    assert _ax(fig, "variance").get_yscale() == "linear"


def test_plot_benchmark_linear_scale_when_variance_spans_less_than_a_decade():
    data = _benchmark_data(2, k=30)
    rng = np.random.default_rng(5)
    for c in SCHEMES:
        data[f"{c}/y"] = data["y_ref"][None] + 0.1 * rng.standard_normal((2, 31))  # stationary error
    fig = mp.plot_benchmark(data, window=25)
    var = np.concatenate([ln.get_ydata() for ln in _ax(fig, "variance").get_lines()])
    assert var.max() / var.min() < 10
    assert _ax(fig, "variance").get_yscale() == "linear"


# ---------------------------------------------------------------- observer


def _titles(fig):
    return [t for ax in fig.axes for t in (ax.get_title(), ax.get_title(loc="left")) if t]


@pytest.mark.parametrize("n,j", [(3, 4), (1, 4), (3, 1)])
def test_plot_observer(tmp_path, n, j):
    data, scen, schemes = _observer_data(n, j)
    fig = mp.plot_observer(data, scen, schemes, title="observer", labels={"ieso": "IESO-FFDL"})
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 4 * len(scen)
    assert fig.get_suptitle().startswith("observer")
    for col, s in enumerate(scen):
        ax_e, ax_d, ax_h, ax_j = fig.axes[4 * col : 4 * col + 4]
        assert [a.get_gid() for a in (ax_e, ax_d, ax_h, ax_j)] == [
            f"error_{s}",
            f"dist_{s}",
            f"dhat_{s}",
            f"trials_{s}",
        ]
        assert ax_e.get_title() == s  # scenario heads its column

        for c in schemes:
            ln = _line(ax_e, f"absE_{s}_{c}")
            np.testing.assert_allclose(
                ln.get_ydata(), np.abs(data["y_ref"][1:] - data[f"{s}/{c}/y"][:, 1:]).mean(axis=0), rtol=1e-9
            )
            assert len(_band(ax_e, f"absE_{s}_{c}_band")) == (1 if n > 1 else 0)

        # the additive disturbance alone in its panel, black
        assert [ln.get_gid() for ln in ax_d.get_lines()] == [f"d_{s}"]
        truth = _line(ax_d, f"d_{s}")
        assert matplotlib.colors.to_hex(truth.get_color()) == "#000000"
        np.testing.assert_allclose(truth.get_ydata(), data[f"{s}/d"].mean(axis=0))

        # d̂ against the residual it estimates, only for the scheme with an observer
        assert [ln.get_gid() for ln in ax_h.get_lines()] == [f"resid_{s}_ieso", f"dhat_{s}_ieso"]
        np.testing.assert_allclose(_line(ax_h, f"resid_{s}_ieso").get_ydata(), data[f"{s}/ieso/resid"].mean(axis=0))
        np.testing.assert_allclose(_line(ax_h, f"dhat_{s}_ieso").get_ydata(), data[f"{s}/ieso/dhat"].mean(axis=0))
        assert "IESO-FFDL" in ax_h.get_title(loc="left") and "corr" in ax_h.get_title(loc="left")

        for c in schemes:
            ln = _line(ax_j, f"rmse_{s}_{c}")
            np.testing.assert_array_equal(ln.get_xdata(), np.arange(1, j + 1))
            np.testing.assert_allclose(ln.get_ydata(), data[f"{s}/{c}/metrics/rmse"].mean(axis=0))
            assert ln.get_marker() == "o"
            bands = _band(ax_j, f"rmse_{s}_{c}_band")
            if n == 1:
                assert bands == []
            else:
                assert len(bands) == 1
                assert isinstance(bands[0], LineCollection if j == 1 else PolyCollection)
        assert ax_j.get_yscale() == ("log" if j > 1 else "linear")
        assert ax_j.get_xlabel() == "trial j"
    labels = [t.get_text() for t in fig.axes[-1].get_legend().get_texts()]
    assert labels == ["MFAC", "IESO-FFDL"]

    # no two titles overlap (drawn extents), and none overlaps the suptitle
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    boxes = [t.get_window_extent(r) for ax in fig.axes for t in (ax.title, ax._left_title) if t.get_text()]
    boxes.append(fig._suptitle.get_window_extent(r))
    for a in range(len(boxes)):
        for b in range(a + 1, len(boxes)):
            assert not boxes[a].overlaps(boxes[b]), "titles collide"
    _check_png(mp.save(fig, tmp_path / "obs.png"))


def test_plot_observer_computes_residual_when_absent_and_masks_failures():
    data, scen, schemes = _observer_data(4, 3)
    for s in scen:
        del data[f"{s}/ieso/resid"]
    data["repeatable/ieso/phi"] = 0.2 * np.ones((4, 60, 2))
    data["repeatable/ieso/u"] = np.random.default_rng(0).standard_normal((4, 60))
    data["repeatable/ieso/pivot"] = np.array(1)
    data["repeatable/ieso/status"] = np.array([0, 4, 0, 0])
    data["repeatable/ieso/k_fail"] = np.array(
        [np.iinfo(np.int32).max, 17, np.iinfo(np.int32).max, np.iinfo(np.int32).max]
    )
    fig = mp.plot_observer(data, scen, schemes)
    ax_e, _, ax_h, ax_j = fig.axes[:4]
    ok = [0, 2, 3]
    want = mp.data_model_residual(_masked(data["repeatable/ieso/y"], [61, 17, 61, 61]),
                                  _masked(data["repeatable/ieso/u"], [60, 17, 60, 60]), data["repeatable/ieso/phi"], 1)
    np.testing.assert_allclose(_line(ax_h, "resid_repeatable_ieso").get_ydata(), np.nanmean(want, axis=0))
    np.testing.assert_allclose(
        _line(ax_j, "rmse_repeatable_ieso").get_ydata(), data["repeatable/ieso/metrics/rmse"][ok].mean(axis=0)
    )
    np.testing.assert_array_equal(_line(ax_e, "kfail_repeatable_ieso").get_xdata(), [17])
    assert "1/4 failed" in fig.get_suptitle()
    # without u/phi/resid the d̂ panel has no residual line (and says nothing false)
    assert [ln.get_gid() for ln in fig.axes[6].get_lines()] == ["dhat_random_ieso"]


def test_plot_observer_single_scenario_missing_key():
    data, scen, schemes = _observer_data(2, 3)
    fig = mp.plot_observer(data, scen[:1], schemes)
    assert len(fig.axes) == 4
    del data["random/d"]
    with pytest.raises(KeyError, match="random/d"):
        mp.plot_observer(data, scen, schemes)


def test_save_is_atomic_creates_parents_and_closes_pyplot_figure(tmp_path, monkeypatch):
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    num = fig.number
    out = mp.save(fig, tmp_path / "a" / "b" / "c.png")
    assert out.exists() and out.stat().st_size > 0
    assert not plt.fignum_exists(num)
    before = out.read_bytes()

    fig2, ax2 = plt.subplots()
    ax2.plot([0, 1], [1, 0])

    def boom(*args, **kwargs):
        raise KeyboardInterrupt("interrupted while writing")

    monkeypatch.setattr(fig2, "savefig", boom)
    with pytest.raises(KeyboardInterrupt):
        mp.save(fig2, out)
    assert out.read_bytes() == before  # the previous file is intact
    assert sorted(p.name for p in out.parent.iterdir()) == ["c.png"]  # no temp file left
