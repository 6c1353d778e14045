"""Tests for mfacjax.plotting (pure matplotlib, no JAX)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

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
        data[f"y_{c}"] = y_ref[None] + 0.05 * rng.standard_normal((n, k + 1)) * np.exp(-kk / 30)
        data[f"u_{c}"] = rng.standard_normal((n, k))
        data[f"phi_{c}"] = 0.5 + 0.1 * rng.standard_normal((n, k, L_OF[c]))
    data["pivot_ffdl"] = np.array(1)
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
        data[f"d_{s}"] = d
        for c in schemes:
            data[f"y_{s}_{c}"] = y_ref[None] + 0.03 * rng.standard_normal((n, k + 1))
            data[f"dhat_{s}_{c}"] = np.zeros((n, k)) if c == "mfac" else d + 0.01 * rng.standard_normal((n, k))
            data[f"rmse_trials_{s}_{c}"] = np.exp(-np.arange(j))[None] * (1 + rng.random((n, j)))
    return data, scen, schemes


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
    mean, lo, hi = mp.seed_band(x)
    np.testing.assert_allclose(mean, [2.0, 2.0])
    np.testing.assert_allclose(lo, [1.0, 0.0])
    np.testing.assert_allclose(hi, [3.0, 4.0])


# --------------------------------------------------------------- benchmark


@pytest.mark.parametrize("n", [3, 1])
def test_plot_benchmark(tmp_path, n):
    data = _benchmark_data(n)
    window = 10
    fig = mp.plot_benchmark(data, SCHEMES, title="test", window=window)
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 3
    ax_a, ax_b, ax_c = fig.axes

    # (a): first line is y_ref, then one mean line per scheme
    first = ax_a.get_lines()[0]
    assert first.get_gid() == "y_ref"
    np.testing.assert_array_equal(first.get_ydata(), data["y_ref"])
    np.testing.assert_array_equal(first.get_xdata(), np.arange(81))
    assert len(ax_a.get_lines()) == 1 + len(SCHEMES)
    for c in SCHEMES:
        ln = _line(ax_a, f"y_{c}")
        np.testing.assert_allclose(ln.get_ydata(), data[f"y_{c}"].mean(axis=0))
        bands = _band(ax_a, f"y_{c}_band")
        if n == 1:
            assert bands == []
        else:
            assert len(bands) == 1 and isinstance(bands[0], PolyCollection)
            lo, hi = _band_bounds(bands[0])
            assert lo == pytest.approx(data[f"y_{c}"].min())
            assert hi == pytest.approx(data[f"y_{c}"].max())

    # (b): one line per PG component, the pivot thickest
    assert len(ax_b.get_lines()) == sum(L_OF.values())
    for c in SCHEMES:
        pivot = int(data.get(f"pivot_{c}", 0))
        for i in range(L_OF[c]):
            ln = _line(ax_b, f"phi_{c}_{i}")
            np.testing.assert_allclose(ln.get_ydata(), data[f"phi_{c}"][:, :, i].mean(axis=0))
            np.testing.assert_array_equal(ln.get_xdata(), np.arange(80))
        widths = [_line(ax_b, f"phi_{c}_{i}").get_linewidth() for i in range(L_OF[c])]
        assert int(np.argmax(widths)) == pivot
    legend_texts = [t.get_text() for t in ax_b.get_legend().get_texts()]
    assert len(legend_texts) == len(SCHEMES)  # only the pivots are in the legend

    # (c): sliding variance of e = y_ref - y, seed mean, plotted at window end
    for c in SCHEMES:
        e = data["y_ref"][None] - data[f"y_{c}"]
        direct = np.array(
            [[np.var(e[s, i : i + window]) for i in range(81 - window + 1)] for s in range(n)]
        )
        ln = _line(ax_c, f"var_{c}")
        np.testing.assert_allclose(ln.get_ydata(), direct.mean(axis=0), rtol=1e-10)
        np.testing.assert_array_equal(ln.get_xdata(), np.arange(window - 1, 81))
        assert len(_band(ax_c, f"var_{c}_band")) == (1 if n > 1 else 0)
    assert ax_c.get_yscale() == "log"
    assert ax_c.get_ylabel() == "var(e)"
    assert ax_c.get_xlabel() == "k"
    assert ax_a.get_ylabel() == "y" and ax_b.get_ylabel() == "φ̂"
    if n > 1:
        assert "min–max" in ax_a.get_title(loc="left")

    out = mp.save(fig, tmp_path / "sub" / "bench.png")
    _check_png(out)


def test_plot_benchmark_small_k_and_labels(tmp_path):
    data = _benchmark_data(2, k=4)
    fig = mp.plot_benchmark(data, ("cfdl", "ffdl"), window=50, labels={"ffdl": "FFDL(2,2)"})
    ax_a, _, ax_c = fig.axes
    assert [t.get_text() for t in ax_a.get_legend().get_texts()] == ["y*", "CFDL", "FFDL(2,2)"]
    # window clamped to K+1 = 5 -> a single point per scheme
    ln = _line(ax_c, "var_ffdl")
    e = data["y_ref"][None] - data["y_ffdl"]
    np.testing.assert_allclose(ln.get_ydata(), [np.var(e, axis=1).mean()])
    np.testing.assert_array_equal(ln.get_xdata(), [4])
    assert ln.get_marker() == "o"  # a single point must be visible
    _check_png(mp.save(fig, tmp_path / "small.png"))


def test_plot_benchmark_rejects_bad_shapes():
    data = _benchmark_data(2, k=10)
    data["y_pfdl"] = data["y_pfdl"][:, :-1]
    with pytest.raises(ValueError, match="y_pfdl"):
        mp.plot_benchmark(data)
    del data["phi_cfdl"]
    with pytest.raises(KeyError, match="phi_cfdl"):
        mp.plot_benchmark(data, ("cfdl",))


def test_plot_benchmark_linear_scale_when_variance_has_zeros():
    data = _benchmark_data(2, k=20)
    for c in SCHEMES:
        data[f"y_{c}"] = np.repeat(data["y_ref"][None], 2, axis=0)  # perfect tracking
    fig = mp.plot_benchmark(data, window=5)
    assert fig.axes[2].get_yscale() == "linear"


def test_plot_benchmark_linear_scale_when_variance_spans_less_than_a_decade():
    data = _benchmark_data(2, k=30)
    rng = np.random.default_rng(5)
    for c in SCHEMES:
        data[f"y_{c}"] = data["y_ref"][None] + 0.1 * rng.standard_normal((2, 31))  # stationary error
    fig = mp.plot_benchmark(data, window=25)
    var = np.concatenate([ln.get_ydata() for ln in fig.axes[2].get_lines()])
    assert var.max() / var.min() < 10
    assert fig.axes[2].get_yscale() == "linear"


# ---------------------------------------------------------------- observer


@pytest.mark.parametrize("n,j", [(3, 4), (1, 4), (3, 1)])
def test_plot_observer(tmp_path, n, j):
    data, scen, schemes = _observer_data(n, j)
    fig = mp.plot_observer(data, scen, schemes, title="observer", labels={"ieso": "IESO-FFDL"})
    assert isinstance(fig, Figure)
    assert len(fig.axes) == 3 * len(scen)
    for r, s in enumerate(scen):
        ax_y, ax_d, ax_j = fig.axes[3 * r : 3 * r + 3]

        first = ax_y.get_lines()[0]
        assert first.get_gid() == "y_ref"
        np.testing.assert_array_equal(first.get_ydata(), data["y_ref"])
        for c in schemes:
            ln = _line(ax_y, f"y_{s}_{c}")
            np.testing.assert_allclose(ln.get_ydata(), data[f"y_{s}_{c}"].mean(axis=0))
            assert len(_band(ax_y, f"y_{s}_{c}_band")) == (1 if n > 1 else 0)

        # disturbance column: truth (black) + only the scheme with an observer
        gids = [ln.get_gid() for ln in ax_d.get_lines()]
        assert gids == [f"d_{s}", f"dhat_{s}_ieso"]
        truth = _line(ax_d, f"d_{s}")
        assert matplotlib.colors.to_hex(truth.get_color()) == "#000000"
        np.testing.assert_allclose(truth.get_ydata(), data[f"d_{s}"].mean(axis=0))
        np.testing.assert_allclose(
            _line(ax_d, f"dhat_{s}_ieso").get_ydata(), data[f"dhat_{s}_ieso"].mean(axis=0)
        )

        # RMSE column: x = 1..J with markers
        for c in schemes:
            ln = _line(ax_j, f"rmse_{s}_{c}")
            np.testing.assert_array_equal(ln.get_xdata(), np.arange(1, j + 1))
            np.testing.assert_allclose(ln.get_ydata(), data[f"rmse_trials_{s}_{c}"].mean(axis=0))
            assert ln.get_marker() == "o"
            bands = _band(ax_j, f"rmse_{s}_{c}_band")
            if n == 1:
                assert bands == []
            else:
                assert len(bands) == 1
                want = LineCollection if j == 1 else PolyCollection
                assert isinstance(bands[0], want)
        # J = 1: the values span less than a decade -> linear axis
        assert ax_j.get_yscale() == ("log" if j > 1 else "linear")
        labels = [t.get_text() for t in ax_j.get_legend().get_texts()]
        assert labels == ["MFAC", "IESO-FFDL"]
    assert fig.axes[-1].get_xlabel() == "trial j"

    _check_png(mp.save(fig, tmp_path / "obs.png"))


def test_plot_observer_single_scenario_missing_key():
    data, scen, schemes = _observer_data(2, 3)
    fig = mp.plot_observer(data, scen[:1], schemes)
    assert len(fig.axes) == 3
    del data["d_random"]
    with pytest.raises(KeyError, match="d_random"):
        mp.plot_observer(data, scen, schemes)


def test_save_creates_parents_and_closes_pyplot_figure(tmp_path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    num = fig.number
    out = mp.save(fig, tmp_path / "a" / "b" / "c.png")
    assert out.exists() and out.stat().st_size > 0
    assert not plt.fignum_exists(num)
