"""mfacjax.figures: the band rule (equal to np.nanquantile), masking after k_fail, and every
figure function on small synthetic data (pure numpy/matplotlib, no simulation)."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgb

from mfacjax import figures
from mfacjax.figures import common, lv2, maneuvers, montecarlo, paper, tuning, worst_case

IMAX = np.iinfo(np.int32).max
STYLES = {
    "a": {"label": "Ctrl A", "color": "#d62728", "ls": "-"},
    "b": {"label": "Ctrl B", "color": "#1f77b4", "ls": "--"},
}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _save(fig, path):
    return figures.save(fig, path, dpi=40)  # small renders keep the test fast


def _png(path):
    assert path.exists() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not [p for p in path.parent.iterdir() if p.name.endswith(".tmp")]  # atomic: no temp file left


# ----------------------------------------------------------------------------- numbers
def _np_nanquantile(x, q, axis=0):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices
        return np.nanquantile(x, q, axis=axis)


@pytest.mark.parametrize("shape,axis", [((32, 600), 0), ((8, 420), 0), ((1, 50), 0), ((5, 7, 3), 0), ((6, 9), 1)])
def test_nanquantile_equals_numpy_bit_for_bit(shape, axis):
    rng = np.random.default_rng(sum(shape))
    x = rng.standard_normal(shape) * 10 ** rng.uniform(-3, 3, shape)
    x[rng.random(shape) < 0.3] = np.nan
    sl = [slice(None)] * len(shape)
    sl[1 - axis] = 0
    x[tuple(sl)] = np.nan  # an all-NaN slice
    if shape[axis] > 1:
        sl[1 - axis] = 1
        view = x[tuple(sl)]  # the reduced axis first
        view[...] = np.nan
        view[shape[axis] // 2] = 3.25  # exactly one valid seed
    q = (0.05, 0.95, 0.0, 1.0, 0.5, 0.37)
    want = _np_nanquantile(x, q, axis)
    got = common.nanquantile(x, q, axis=axis)
    assert got.shape == want.shape
    np.testing.assert_array_equal(got, want)  # equal, NaN where NumPy gives NaN
    np.testing.assert_array_equal(common.nanquantile(x, 0.05, axis=axis), _np_nanquantile(x, 0.05, axis))


def test_nanquantile_rejects_a_quantile_outside_0_1():
    with pytest.raises(ValueError, match=r"q must lie in \[0, 1\]"):
        common.nanquantile(np.zeros((3, 2)), 1.5)


def test_seed_band_masks_samples_from_k_fail_on():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((5, 40))
    x[0, 10] = np.inf  # a non-finite sample counts as invalid too
    k_fail = np.array([IMAX, 12, 0, 30, IMAX])
    b = common.seed_band(x, k_fail)
    want = x.copy()
    for i, k in enumerate(k_fail):
        want[i, min(k, 40):] = np.nan
    want[0, 10] = np.nan
    np.testing.assert_array_equal(b.n, np.sum(np.isfinite(want), axis=0))
    np.testing.assert_allclose(b.mean, np.nanmean(want, axis=0), rtol=1e-14)
    np.testing.assert_array_equal(b.lo, _np_nanquantile(want, 0.05))
    np.testing.assert_array_equal(b.hi, _np_nanquantile(want, 0.95))
    assert (b.n[10], b.n[11], b.n[12], b.n[35]) == (3, 4, 3, 2)
    # nobody valid: NaN, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        empty = common.seed_band(x[:1], [0])
    assert np.isnan(empty.mean).all() and (empty.n == 0).all()


def test_mask_after_trailing_axes_and_wrong_seed_count():
    x = np.ones((2, 6, 3))
    m = common.mask_after(x, np.array([2, IMAX]))
    assert np.isnan(m[0, 2:]).all() and np.isfinite(m[0, :2]).all() and np.isfinite(m[1]).all()
    assert np.isfinite(x).all()  # a copy
    with pytest.raises(ValueError, match="k_fail has 3 seeds"):
        common.mask_after(x, [1, 2, 3])


# ----------------------------------------------------------------------------- Lv.2
def _lv2_runs(B=3, K=300, J=2, seed=0):
    """Typed runs (:class:`mfacjax.studies.lv2.Lv2Run`) of two made-up controllers; seed 1 of ``b``
    fails at k = 120 in the last trial."""
    from mfacjax.studies.lv2 import Lv2Run, Trajectory

    rng = np.random.default_rng(seed)
    t = np.tile(np.arange(K) * 0.1, (B, 1))
    runs = {}
    for c, name in enumerate(STYLES):
        walk = lambda s: np.cumsum(s * rng.standard_normal((B, K)), axis=1)  # noqa: E731
        tr = {k: walk(0.01) for k in ("roll", "pitch", "p", "q", "r", "v", "w", "theta_ref", "depth_error")}
        tr.update(t=t, north=np.linspace(0, 100, K) + walk(0.1), east=walk(0.3), down=np.linspace(0, 8, K) + walk(0.02),
                  yaw=np.linspace(0, 7, K) + walk(0.01), psi_ref=np.linspace(0, 7, K) + 0 * t, u=1.3 + walk(0.001),
                  rudder=np.zeros((B, K)), stern=np.zeros((B, K)), cross_track=walk(0.1))
        runs[name] = Lv2Run(
            {"cross_track_rmse": 5 + c + rng.random((B, J))},
            np.zeros((B, J), int),
            np.full((B, J), IMAX),
            Trajectory(**tr),
        )
    runs["b"].status[1, -1] = 4
    runs["b"].k_fail[1, -1] = 120
    return runs


WAYPOINTS = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 4.0], [100.0, 50.0, 8.0]])


def test_lv2_write_calls_progress_and_writes_every_png(tmp_path):
    seen = []
    paths = lv2.write(
        _lv2_runs(K=120), tmp_path, waypoints=WAYPOINTS, seeds=3, trials=2, styles=STYLES, progress=seen.append, dpi=40
    )
    assert seen == ["figure6", "topview", "learning"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(lv2.FILES.values())
    for p in paths.values():
        _png(p)


def test_figure6_masks_failed_seeds_and_its_legend_covers_no_data():
    runs = _lv2_runs()
    fig = lv2.figure6(runs, waypoints=WAYPOINTS, styles=STYLES)
    ax3 = fig.axes[0]
    tracks_b = [ln for ln in ax3.get_lines() if ln.get_color() == STYLES["b"]["color"]]
    z = np.asarray(tracks_b[1].get_data_3d()[2])  # seed 1 of B failed at k = 120: masked from there
    assert np.isnan(z[120:]).all() and np.isfinite(z[:120]).all()
    ax_q = fig.axes[5]  # column (c), row 1: pitch rate q [deg/s]
    assert ax_q.get_ylabel() == "q [deg/s]"
    means = [ln for ln in ax_q.get_lines() if ln.get_color() == STYLES["b"]["color"]]
    want = common.seed_band(np.degrees(runs["b"].trajectory.q), runs["b"].k_fail[:, -1])
    np.testing.assert_allclose(means[0].get_ydata(), want.mean)
    assert "p05–p95 over the seeds still valid at each sample" in lv2.title_note(3, 2)

    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    legends = fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == 1
    box = legends[0].get_window_extent(r)
    for ax in fig.axes:
        assert not box.overlaps(ax.get_window_extent(r)), f"legend overlaps axes {ax.get_ylabel()!r}"
        if ax.name != "3d":
            assert not _overlaps_data(box, ax)
    # overlapping bands stay identifiable: a faint fill with an outline in the controller's colour
    ax_r = fig.axes[6]
    for band in ax_r.collections:
        face, edge = band.get_facecolor()[0], band.get_edgecolor()[0]
        assert face[3] <= 0.12 and edge[3] >= 0.4
        assert tuple(edge[:3]) == pytest.approx(tuple(face[:3]))
    assert {tuple(np.round(b.get_edgecolor()[0][:3], 3)) for b in ax_r.collections} == {
        tuple(np.round(to_rgb(s["color"]), 3)) for s in STYLES.values()}


def test_lv2_learning_curve_uses_seeds_valid_in_every_trial():
    runs = _lv2_runs()
    fig = lv2.learning(runs, styles=STYLES)
    ax = fig.axes[0]
    line = [ln for ln in ax.get_lines() if ln.get_color() == STYLES["b"]["color"]][0]
    np.testing.assert_allclose(line.get_ydata(), runs["b"].metrics["cross_track_rmse"][[0, 2]].mean(axis=0))
    assert "(2 seeds)" in line.get_label()


def test_lv2_arrays_round_trip_by_tree_path():
    """lv2.npz's keys are tree paths (``<controller>/<signal>``, ``<controller>/metrics/<name>``,
    ``<controller>/status``, ``waypoints``) and :meth:`Lv2Arrays.from_arrays` rebuilds the typed runs."""
    from mfacjax.studies.lv2 import Lv2Arrays
    from mfacjax.studies.result import flatten

    runs = _lv2_runs()
    flat = flatten(Lv2Arrays(runs, WAYPOINTS))
    assert {"a/north", "b/metrics/cross_track_rmse", "b/status", "b/k_fail", "waypoints"} <= set(flat)
    assert "b/trajectory/north" not in flat and "b/metric_cross_track_rmse" not in flat
    back = Lv2Arrays.from_arrays(flat)
    assert list(back.runs) == list(runs)
    np.testing.assert_array_equal(back.runs["b"].k_fail, runs["b"].k_fail)
    np.testing.assert_array_equal(back.runs["a"].trajectory.north, runs["a"].trajectory.north)
    np.testing.assert_array_equal(back.runs["b"].metrics["cross_track_rmse"], runs["b"].metrics["cross_track_rmse"])
    np.testing.assert_array_equal(back.waypoints, WAYPOINTS)


def _inside(pts, box, tol=0.0):
    return ((pts[:, 0] > box.x0 - tol) & (pts[:, 0] < box.x1 + tol) & (pts[:, 1] > box.y0 - tol)
            & (pts[:, 1] < box.y1 + tol))


def _overlaps_data(bbox, ax) -> bool:
    """Whether a display-space box covers a drawn data point of ``ax`` (lines, bands, bars;
    points outside the axes are clipped, not drawn)."""
    pts = [ln.get_transform().transform(np.column_stack(ln.get_data()).astype(float)) for ln in ax.get_lines()]
    pts += [c.get_transform().transform(p.vertices) for c in ax.collections for p in c.get_paths()]
    pts += [p.get_transform().transform(p.get_path().vertices) for p in ax.patches]
    pts = np.concatenate([p[np.isfinite(p).all(axis=1)] for p in pts])
    pts = pts[_inside(pts, ax.get_window_extent(), tol=1.0)]
    assert pts.size, "no drawn data to check against"
    return bool(_inside(pts, bbox).any())


def test_a_save_interrupted_leaves_the_previous_figure(tmp_path, monkeypatch):
    K = 40
    siso = {k: [np.zeros(K), np.zeros(K)] for k in ("initial", "tuned")}

    def write():
        tuning.write(_tune_summary(), np.ones(5), siso, tmp_path, reference=np.zeros(K), dpi=40)

    write()
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    from matplotlib.figure import Figure

    def boom(self, *a, **k):
        raise KeyboardInterrupt("interrupted while writing")

    monkeypatch.setattr(Figure, "savefig", boom)
    with pytest.raises(KeyboardInterrupt):
        write()
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


# ----------------------------------------------------------------------------- paper
def _bench(n=3, k=500):
    rng = np.random.default_rng(1)
    kk = np.arange(k + 1)
    y_ref = 0.5 * np.sin(kk / 30)
    d = {"y_ref": y_ref}
    for c in ("a", "b"):
        d[f"{c}/y"] = y_ref + 0.05 * rng.standard_normal((n, k + 1))
        d[f"{c}/u"] = rng.standard_normal((n, k))
        d[f"{c}/phi"] = 0.5 + 0.1 * rng.standard_normal((n, k, 2))
    return d


def test_plot_benchmark_zoom_window_and_switch_are_arguments(tmp_path):
    d = _bench()
    fig = figures.plot_benchmark(d, ("a", "b"), zoom=(100, 150), switch=120, styles=STYLES)
    ax_z = [a for a in fig.axes if a.get_gid() == "zoom"][0]
    assert ax_z.get_xlim() == (100, 150)
    assert [ln.get_xdata()[0] for ln in ax_z.get_lines() if ln.get_linestyle() == ":"] == [120]
    names = [t.get_text() for t in [a for a in fig.axes if a.get_gid() == "tracking"][0].get_legend().get_texts()]
    assert names == ["y* (reference)", "Ctrl A", "Ctrl B"]
    _png(_save(fig, tmp_path / "bench.png"))
    nozoom = figures.plot_benchmark(d, ("a",), zoom=None)
    assert not [a for a in nozoom.axes if a.get_gid() == "zoom"][0].get_visible()
    assert [a for a in nozoom.axes if a.get_gid() == "error"][0].get_title(loc="left").startswith("(b) tracking error")
    plain = figures.plot_benchmark(d, ("a",), zoom=(100, 150), switch=None)
    assert not [
        ln for ln in [a for a in plain.axes if a.get_gid() == "zoom"][0].get_lines() if ln.get_linestyle() == ":"
    ]
    with pytest.raises(ValueError, match="zoom"):
        figures.plot_benchmark(d, ("a",), zoom=(150, 100))


def test_plot_runs_reference_and_window(tmp_path):
    sig = np.cumsum(np.random.default_rng(2).standard_normal((4, 200)), axis=1)
    ref = np.linspace(0, 5, 200)
    fig = figures.plot_runs(
        sig, np.array([0, 0, 3, 0]), np.array([IMAX, IMAX, 50, IMAX]), reference=ref, window=(20, 80)
    )
    ax = fig.axes[0]
    np.testing.assert_array_equal(ax.get_lines()[0].get_ydata(), ref)
    assert ax.get_xlim() == (20, 80)
    assert np.isnan(ax.get_lines()[3].get_ydata()[50:]).all()  # the failed run, masked after k_fail
    _png(_save(fig, tmp_path / "runs.png"))
    with pytest.raises(ValueError, match="reference has 10 samples"):
        figures.plot_runs(sig, np.zeros(4), np.full(4, IMAX), reference=np.zeros(10))


def test_plot_mimo_and_observer_run_with_styles(tmp_path):
    rng = np.random.default_rng(3)
    k, m = 60, 2
    from mfacjax.studies.mimo import MimoArrays, SchemeArrays

    arm = SchemeArrays(np.zeros(3, int), np.full(3, IMAX), np.array(0), np.array(0.1), np.array(0.5), np.array(2.0), {},
                       y=0.1 * rng.standard_normal((3, k + 1, m)), u=rng.standard_normal((3, k, m)),
                       phi=rng.standard_normal((3, k, m, 2 * m)))
    d = MimoArrays(np.zeros((k + 1, m)), {"b": arm}, {})
    fig = figures.plot_mimo(d, styles=STYLES)
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for ax in fig.axes:
        if ax.get_legend() is not None:
            box = ax.get_legend().get_window_extent(r)
            assert not any(box.overlaps(a.get_window_extent(r)) for a in fig.axes), ax.get_gid()
    _png(_save(fig, tmp_path / "mimo.png"))
    obs = {"y_ref": np.zeros(k + 1), "s/d": rng.standard_normal((3, k))}
    for c in ("a", "b"):
        obs[f"s/{c}/y"] = 0.1 * rng.standard_normal((3, k + 1))
        obs[f"s/{c}/dhat"] = rng.standard_normal((3, k))
        obs[f"s/{c}/metrics/rmse"] = rng.random((3, 4))
    _png(_save(figures.plot_observer(obs, ("s",), ("a", "b"), styles=STYLES), tmp_path / "obs.png"))


# ----------------------------------------------------------------------------- Monte Carlo
def _mc(points, seeds=200):
    """``(runs, sweep)`` of a made-up Monte Carlo run (the typed arrays the figures take)."""
    from mfacjax.studies.montecarlo import Batch, SweepArrays

    rng = np.random.default_rng(4)
    P = points.shape[0]
    sweep = SweepArrays(points, np.asarray([f"x{i}" for i in range(points.shape[1])]), points.mean(axis=0))
    runs = {}
    for c in ("a", "b"):
        st = np.zeros((P, seeds), int)
        st[0, :7] = 2
        runs[c] = Batch({"rmse": rng.lognormal(-3, 0.3, (P, seeds))}, st, np.full((P, seeds), 10**6))
    return runs, sweep


def test_montecarlo_figures(tmp_path):
    grid = [np.array([0.5, 1.0, 1.5]), np.array([1.0, 2.0])]
    pts = np.array([[x, y] for x in grid[0] for y in grid[1]])
    arrays = _mc(pts)
    h = montecarlo.histogram(
        *arrays, controllers=("a", "b"), metric="rmse", metric_label="RMSE [m]", styles=STYLES, name="demo"
    )
    assert h.axes[0].get_title().startswith("Ctrl A: 200 seeds")
    assert h.axes[0].get_xlabel() == "RMSE [m]"
    h.canvas.draw()
    for ax in h.axes:
        if ax.get_legend() is not None:
            assert not _overlaps_data(ax.get_legend().get_window_extent(), ax)
    _png(_save(h, tmp_path / "hist.png"))
    for g, p in ((grid, pts), (None, pts), (None, pts[:, :1])):
        f = montecarlo.robustness_map(
            *_mc(p), controllers=("a",), metric="rmse", grid=g, axis_labels=["x [m]", "y [s]"][: p.shape[1]]
        )
        _png(_save(f, tmp_path / f"map{p.shape[1]}{g is None}.png"))
    assert montecarlo.nominal_point(arrays[1]) in (2, 3)
    with pytest.raises(ValueError, match="stat"):
        montecarlo.robustness_map(*arrays, controllers=("a",), metric="rmse", stat="p50")


def test_montecarlo_replay_siso_and_path(tmp_path):
    K = 50
    siso = SimpleNamespace(
        status=np.array([0]), trajectory=SimpleNamespace(y_next=np.sin(np.arange(K))[None], u=np.ones((1, K)))
    )
    f = montecarlo.replay(siso, title="replay: a", reference=np.sin(np.arange(K + 1)))
    assert "status ok" in f.get_suptitle()
    _png(_save(f, tmp_path / "r1.png"))
    t = np.arange(K)[None] * 0.1
    path = SimpleNamespace(status=np.array([4]), trajectory=SimpleNamespace(north=t, east=t, down=t, t=t))
    _png(_save(montecarlo.replay(path, title="replay: b", waypoints=WAYPOINTS), tmp_path / "r2.png"))


# ----------------------------------------------------------------------------- tuning
def _tune_summary(steps=5):
    return {"history": {"loss": list(np.linspace(1, 0.5, steps + 1)),
                        "gains": {"controller.lam": list(np.linspace(1, 0.7, steps + 1)),
                                  "heading.omega0": [[1.0, 2.0]] * (steps + 1)}},
            "config": {"train": {"fresh_seeds": True}, "objective": {"risk": "mean"}},
            "initial": {"heldout_cost": 1.0}, "tuned": {"heldout_cost": 0.5}, "random_search": {"heldout_cost": 0.7},
            "budget": {"update_over_forward": 4.0}}


def test_tuning_figures(tmp_path):
    K = 40
    siso = {k: [np.sin(np.arange(1, K + 1) / 5), np.zeros(K)] for k in ("initial", "tuned")}
    seen = []
    paths = tuning.write(_tune_summary(), np.linspace(1, 0.6, 20), siso, tmp_path, name="bench",
                         reference=np.sin(np.arange(1, K + 1) / 5), progress=seen.append, dpi=40)
    assert seen == ["loss", "gains", "closed_loop"] and [p.name for p in paths] == list(tuning.FILES.values())
    for p in paths:
        _png(p)
    g = tuning.gains(_tune_summary()["history"]["gains"], units={"controller.lam": "λ [-]"})
    assert [a.get_ylabel() for a in g.axes] == ["λ [-]", "ω0 [rad/s]"]
    path = {k: [np.arange(K), np.arange(K), np.zeros(K), np.ones(K)] for k in ("initial", "tuned")}
    _png(_save(tuning.closed_loop(path, waypoints=WAYPOINTS, sample_time=0.1), tmp_path / "cl.png"))
    # with the mission's `active` flag the traces end where the mission ends
    done = {k: [*v, np.arange(K) < 25] for k, v in path.items()}
    fig = tuning.closed_loop(done, waypoints=WAYPOINTS, sample_time=0.1)
    xt = [ln for ln in fig.axes[1].get_lines() if ln.get_label().startswith("cross-track")]
    assert [ln.get_xdata().size for ln in xt] == [25, 25]
    top = [ln for ln in fig.axes[0].get_lines() if ln.get_label() in ("initial", "tuned")]
    assert all(np.isnan(ln.get_ydata()[25:]).all() and np.isfinite(ln.get_ydata()[:25]).all() for ln in top)
    with pytest.raises(ValueError, match="reference"):
        tuning.closed_loop(siso)


# ----------------------------------------------------------------------------- manoeuvres
def _trial(kind):
    K = 400
    t = np.arange(K) * 0.1
    ramp = np.minimum(t / 5, 1.0)
    tr = {"t": t, "speed_through_water": 2.0 * ramp, "rpm": 1500 * ramp, "north": np.cumsum(np.cos(t / 8)) * 0.2,
          "east": np.cumsum(np.sin(t / 8)) * 0.2, "down": 0.05 * t, "pitch": -0.3 * ramp, "stern": 0.09 * ramp,
          "r": 0.1 * ramp, "rudder": 0.2 * np.sign(np.sin(t)), "ur": 2 * ramp + 0.1, "vr": 0.1 * ramp, "k_execute": 100}
    res = {
        "steady_speed_mps": 2.0,
        "time_to_90pct_s": 4.5,
        "tactical_diameter_m": 30.0,
        "advance_m": 18.0,
        "transfer_m": 14.0,
        "steady_yaw_rate_degps": 5.0,
        "turning_diameter_m": 31.0,
        "steady_pitch_deg": -17.0,
        "steady_depth_rate_mps": 0.8,
        "rudder_deg": 10.0,
        "reversal_times_s": [11.0, 14.0, 17.0, 20.0],
        "first_overshoot_deg": 3.0,
        "second_overshoot_deg": 2.5,
    }
    tr["dpsi_deg"] = 14 * np.sin((t[100:] - t[100]) * 2 * np.pi / 6)
    tr["check_deg"] = 10.0
    return res, tr


@pytest.mark.parametrize("kind", maneuvers.KINDS)
def test_maneuver_figures(tmp_path, kind):
    res, tr = _trial(kind)
    _png(maneuvers.write(kind, res, tr, tmp_path / f"{kind}.png", title=f"test: {kind}", dpi=40))
    with pytest.raises(ValueError, match="kind must be one of"):
        maneuvers.maneuver("spin", res, tr)


# ----------------------------------------------------------------------------- worst case
def test_worst_case_figures(tmp_path):
    rng = np.random.default_rng(5)
    base = dict(random_costs=np.append(rng.random(30), np.inf), history=np.linspace(0.5, 1.2, 10), cost=1.2, status=0,
                energy=0.5, nominal_cost=0.1, budget={"grad_over_forward": 3.0, "starts": 2})
    d = SimpleNamespace(**base, disturbance=rng.standard_normal(200), random_worst_disturbance=rng.standard_normal(200),
                        config={"metric": "rmse"})
    f = worst_case.disturbance(d, path=tmp_path / "wc.png", dpi=40)
    _png(tmp_path / "wc.png")
    assert plt.fignum_exists(f.number)  # returned open, for a notebook
    p = SimpleNamespace(
        **base,
        disturbance=np.array([0.1, 120.0]),
        random_draws=rng.random((31, 2)) * [0.1, 100] + [0, 50],
        iterates=rng.random((10, 2)),
        config={"metric": "rmse", "parameters": {"A": (0.0, 0.1), "P": (50.0, 150.0)}},
    )
    worst_case.parameters(p, labels={"A": "A [-]"}, path=tmp_path / "wcp.png", dpi=40)
    _png(tmp_path / "wcp.png")


def test_plotting_is_an_alias_of_the_paper_figures():
    from mfacjax import plotting

    assert plotting.plot_benchmark is paper.plot_benchmark is figures.plot_benchmark
    assert plotting.save is common.save and plotting.seed_band is common.seed_band
