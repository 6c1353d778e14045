"""The AUV autopilot (docs/autopilot.md): the paper's comparison on the Lv.2 path, the heading
loop through ±π, learning over trials, gradients, and the ``mfacjax demo`` outputs."""

from __future__ import annotations

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.angles import wrap_pi
from mfacjax.base import Status
from mfacjax.guidance import waypoints
from mfacjax.loops.channel import ChannelInputs
from mfacjax.scenarios.lv2_controllers import autopilot as lv2_autopilot
from mfacjax.scenarios.lv2_controllers import build_autopilot as autopilot
from mfacjax.sim import METRICS_ONLY, rollout, run_trials, seed_keys, simulate

F32 = jnp.float32


@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
def test_ieso_ffdl_completes_the_path_and_beats_cfdl():
    """10 seeds (fixed keys), the full Lv.2 path (sharp polygon), the former settings (raw PG,
    shipped rate loops): IESO-FFDL-MFAC completes it with every flag clear on >= 90 % of the
    seeds, and its mean cross-track RMSE is lower than CFDL-MFAC's by >= 5 %. With the present
    defaults (scaled PG, rule rate loops) the order flips: measured 7.33 m (IESO-FFDL) against
    5.06 m (CFDL) on these keys — the paper's claim is a property of the former gains."""
    keys = seed_keys(0, 10)
    res = {}
    for name in ("ieso_ffdl", "cfdl"):
        loop = autopilot(name, pg="raw", rate_loops="shipped")
        p = loop.params(waypoints(), dtype=F32)
        r = simulate(loop, p, keys, loop.inputs(4200, dtype=F32), save=METRICS_ONLY)
        res[name] = r
    ok = np.asarray(res["ieso_ffdl"].status) == Status.OK
    assert ok.mean() >= 0.9, np.asarray(res["ieso_ffdl"].status)
    assert not np.any(np.asarray(res["ieso_ffdl"].status) == Status.SURFACED)  # the launch is not a failure
    assert np.all(np.isfinite(np.asarray(res["ieso_ffdl"].metrics["completion_time"])[ok]))
    x_ieso = float(res["ieso_ffdl"].valid_mean("cross_track_rmse"))
    x_cfdl = float(
        np.nanmean(np.asarray(res["cfdl"].metrics["cross_track_rmse"]))
    )  # all seeds: failures only help CFDL
    assert x_ieso < 0.95 * x_cfdl, (x_ieso, x_cfdl)


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_surfaced_means_back_at_the_surface_after_having_dived():
    """The launch at the surface, riding the waves before the vehicle has speed, is not a failure;
    rising above ``surface_depth`` once deeper than ``dive_depth`` is."""
    loop = autopilot("ieso_ffdl")
    p = loop.params(waypoints(), dtype=F32)
    keys, xs = seed_keys(0, 4), loop.inputs(400, dtype=F32)
    strict = dict(p, safety=p["safety"]._replace(surface_depth=jnp.asarray(3.0, F32)))  # "above 3 m" counts
    r = simulate(loop, strict, keys, xs, save=METRICS_ONLY)
    assert np.all(np.asarray(r.status) == Status.SURFACED), np.asarray(r.status)   # passes 1 m, then is above 3 m
    never = dict(strict, safety=strict["safety"]._replace(dive_depth=jnp.asarray(1e3, F32)))
    r = simulate(loop, never, keys, xs, save=METRICS_ONLY)
    assert not np.any(np.asarray(r.status) == Status.SURFACED), np.asarray(r.status)


def test_heading_channel_is_continuous_through_pi():
    """The same heading history fed wrapped to (−π, π] and unwrapped gives the same yaw-rate
    commands: the wrapped error and increments remove the 2π jump."""
    ap = lv2_autopilot("ieso_ffdl")
    ch = ap.heading
    p = ap.resolve(ap.params(waypoints()))["heading"]  # the channel as the step sees it (its T filled in)
    k = np.arange(300)
    y_unwrapped = math.pi - 0.2 + 0.002 * k + 0.01 * np.sin(k / 7.0)  # crosses +π at k ≈ 100
    ref = y_unwrapped + 0.05
    def run(y, r):
        def body(s, x):
            s, o = ch.step(p, s, ChannelInputs(x[0], x[1], jnp.zeros(())))
            return s, o.u
        return np.asarray(jax.lax.scan(body, ch.init(p, y[0]), jnp.stack([y, r], 1))[1])
    u_wrapped = run(wrap_pi(jnp.asarray(y_unwrapped)), wrap_pi(jnp.asarray(ref)))
    u_plain = run(jnp.asarray(y_unwrapped), jnp.asarray(ref))
    # no jump at the wrap: a 2π jump in the error would swing the command across its range
    # (2·r_lim = 0.07 rad/s); the gains' own steps stay below a third of it
    lim = float(p.controller.limits.u_max)
    assert np.max(np.abs(np.diff(u_wrapped))) < 0.3 * 2 * lim
    np.testing.assert_allclose(u_wrapped, u_plain, atol=1e-9)


@pytest.mark.slow  # 20 s: the gradient check of the AUV itself stays in the default run (test_auv.py)
def test_gradient_of_the_monte_carlo_cost_matches_central_differences():
    """jax.grad of the mean cross-track + heading + pitch cost w.r.t. the heading and pitch gains
    (λ) and each observer ω0, float64, 2 seeds, 40 steps. Forward mode (4 parameters; reverse mode
    through the vehicle's RK4 loops takes minutes to compile on 2 cores); one RK4 sub-step and 8
    wave components keep the program small — the loop step is the same code."""
    from mfacjax.ocean import Ocean
    from mfacjax.plants.auv import AUV

    loop = autopilot("ieso_ffdl", vehicle=AUV("tsea1", n_sub=1), ocean=Ocean(n_waves=8))
    p0 = loop.params(waypoints(), dtype=jnp.float64)
    xs = loop.inputs(40, dtype=jnp.float64)
    keys = seed_keys(3, 2)
    def cost(theta):
        p = dict(p0)
        h, q = p["heading"], p["pitch"]
        p["heading"] = h._replace(
            controller=h.controller._replace(lam=theta[0]), observer=h.observer._replace(omega0=theta[2])
        )
        p["pitch"] = q._replace(
            controller=q.controller._replace(lam=theta[1]), observer=q.observer._replace(omega0=theta[3])
        )
        m = simulate(loop, p, keys, xs, save=METRICS_ONLY).metrics
        return jnp.mean(m["cross_track_ise"] + 100.0 * m["heading_ise"] + 100.0 * m["pitch_ise"])
    theta = jnp.asarray([float(p0["heading"].controller.lam), float(p0["pitch"].controller.lam), 2.0, 2.0])
    g = np.asarray(jax.jit(jax.jacfwd(cost))(theta))
    assert np.all(np.isfinite(g)) and np.all(g != 0.0)
    f = jax.jit(cost)
    for i in range(4):
        # h = 1e-3 θ: the ω0 derivatives are ~1e-9 of a cost of ~12, so at h = 1e-5 θ the rounding
        # of the two costs (~cost·ε/h ≈ 6e-11) is a few % of them; the truncation error at 1e-3 θ
        # is below 1e-5 relative for all four (measured at h/θ = 1e-6 … 1e-3)
        h = 1e-3 * float(theta[i])
        e = jnp.zeros(4).at[i].set(h)
        fd = (float(f(theta + e)) - float(f(theta - e))) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-3, abs=1e-12), (i, g[i], fd)


@pytest.mark.slow  # ~10 s; run by make test-slow (the default run stays under 10 min)
def test_ieso_trial_learning_does_not_degrade_tracking():
    """Over 3 trials on the repeated path the IESO's per-trial cross-track RMSE stays within 2 % of
    trial 1 (docs/equations.md §4: with no learnable disturbance it must not grow). It does not
    *fall* here either — docs/autopilot.md §5 gives the measurements and the reason (the FFDL data
    model cancels slowly varying disturbances in its increments, so f̂ ≈ 0 and there is nothing to
    learn); the issue's "falls over the first trials" is not met on Lv.2."""
    loop = autopilot("ieso_ffdl")
    p = loop.params(waypoints(), dtype=F32)
    tr = run_trials(
        loop, p, seed_keys(0, 4), loop.inputs(4200, dtype=F32), 3, learner=loop.learner(), save=METRICS_ONLY
    )
    ok = np.all(np.asarray(tr.status) == Status.OK, axis=1)
    assert ok.sum() >= 3, np.asarray(tr.status)
    x = np.asarray(tr.metrics["cross_track_rmse"])[ok].mean(axis=0)
    assert np.all(np.abs(x / x[0] - 1.0) < 0.02), x


@pytest.mark.slow  # ~45 s (four controllers compiled); `make demo` runs the same command at full size
def test_demo_writes_json_npz_png(tmp_path):
    from mfacjax.cli import main

    argv = ["demo", "--seeds", "8", "--trials", "2", "--steps", "600", "--allow-short", "--out", str(tmp_path)]
    assert main(argv) == 0
    data = json.loads((tmp_path / "lv2.json").read_text())
    assert data["config"]["seeds"] == 8 and data["config"]["trials"] == 2
    from mfacjax.scenarios.lv2 import DEMO_CONTROLLERS

    assert set(data["controllers"]) == set(DEMO_CONTROLLERS)  # ieso_ffdl, cfdl, gao_eso_ffdl, pid
    for name in DEMO_CONTROLLERS:
        c = data["controllers"][name]
        for key in ("cross_track_rmse_m", "cross_track_max_m", "depth_rmse_m", "fin_activity_rad"):
            assert set(c["metrics"][key]) >= {"mean", "std", "p05", "p50", "p95"}
        assert isinstance(c["failures"], int) and "not_completed" in c["failures_by_status"]
        assert len(c["per_trial"]["cross_track_rmse_m"]) == 2
        assert "heading" in c["gains"]
    npz = np.load(tmp_path / "lv2.npz")
    assert npz["ieso_ffdl/north"].shape == (8, 600)
    for png in ("lv2_figure6.png", "lv2_topview_depth.png", "lv2_learning.png"):
        assert (tmp_path / png).stat().st_size > 10_000


# ----------------------------------------------------------------------------- composition
def _small(name="ieso_ffdl", **kw):
    """A small program (one RK4 sub-step, 8 wave components) of the same loop step: fast to compile."""
    from mfacjax.ocean import Ocean
    from mfacjax.plants.auv import AUV

    return autopilot(name, vehicle=AUV("tsea1", n_sub=1), ocean=Ocean(n_waves=8), **kw)


def test_one_sample_period_given_once_and_not_tunable():
    """The params tree holds the sample period once (``sample_time``, no declared range: tuning
    never lists it); every block receives that value inside the step; a part built with another
    period is refused by name, and an observer gain out of range for that period is refused."""
    from mfacjax import tuning
    from mfacjax.loops.autopilot import PERIOD_FIELDS
    from mfacjax.observers import ieso

    loop = autopilot("pid")
    p = loop.params(waypoints(), sample_time=0.2, dtype=F32)
    periods = [path for path, leaf in jax.tree_util.tree_leaves_with_path(p)
               if any(getattr(k, "name", getattr(k, "key", None)) in PERIOD_FIELDS + ("sample_time",) for k in path)]
    assert [jax.tree_util.keystr(q) for q in periods] == ["['sample_time']"]
    assert float(p["sample_time"]) == pytest.approx(0.2)
    assert not any(path[-1] in PERIOD_FIELDS for path in tuning.tunable_paths(p))
    with pytest.raises(ValueError, match="no declared range"):
        tuning.constraint(p, ("sample_time",))
    full = loop.resolve(p)
    assert (
        float(full["vehicle"].sample_time)
        == float(full["heading"].controller.T)
        == float(full["yaw_rate"].T)
        == pytest.approx(0.2)
    )
    assert (
        float(full["ocean"].waves.sample_time)
        == float(full["guidance"].T)
        == float(full["navigation"].T)
        == pytest.approx(0.2)
    )
    ap = lv2_autopilot("ieso_ffdl")
    with pytest.raises(ValueError, match=r"vehicle\.sample_time = 0\.05 differs from sample_time = 0\.1"):
        ap.params(waypoints(), vehicle=ap.vehicle.params(sample_time=0.05))
    bad = ieso().params(omega0=25.0, T=0.05)  # fine at T = 0.05 (ω0 < 2/T = 40), not at T = 0.1 (20)
    q = ap.params(waypoints())
    with pytest.raises(ValueError, match=r"pitch\.observer\.omega0 must lie in \(0, 20\)"):
        ap.check(dict(q, pitch=q["pitch"]._replace(observer=bad._replace(T=None))))


@pytest.mark.slow  # ~60 s idle, ~3 min on two loaded cores (three forward-mode programs of the AUV step)
def test_truncate_gradients_on_the_autopilot():
    """truncate_gradients on the Lv.2 autopilot (float64, 40 steps): the cost is unchanged; at
    every = 1 its derivative w.r.t. the heading and pitch λ equals the sum over steps of each
    step's cost derivative with that step's state held fixed (the inner loop's own steps, as on
    the benchmark), and differs from the full derivative."""
    from mfacjax.loops import TruncateGradient, truncate_gradients
    from mfacjax.loops.wrappers import Guard, Metrics

    loop = _small()
    p0 = loop.params(waypoints(), dtype=jnp.float64)
    K = 40
    xs = loop.inputs(K, dtype=jnp.float64)
    key = seed_keys(5, 1)

    def with_lam(th):
        p = dict(p0)
        p["heading"] = p0["heading"]._replace(controller=p0["heading"].controller._replace(lam=th[0]))
        p["pitch"] = p0["pitch"]._replace(controller=p0["pitch"].controller._replace(lam=th[1]))
        return p

    def J(lp, th):
        m = simulate(lp, with_lam(th), key, xs, save=METRICS_ONLY).metrics
        return m["heading_ise"][0] + m["pitch_ise"][0] + 1e-3 * m["cross_track_ise"][0]

    th = jnp.asarray([float(p0["heading"].controller.lam), float(p0["pitch"].controller.lam)])
    cut1 = truncate_gradients(loop, 1)
    assert isinstance(cut1, Guard) and isinstance(cut1.loop, Metrics) and isinstance(cut1.loop.loop, TruncateGradient)
    r = simulate(loop, with_lam(th), key, xs, save=METRICS_ONLY)
    assert int(r.status[0]) == Status.NOT_COMPLETED and int(r.k_fail[0]) == K  # valid on every step
    assert float(J(cut1, th)) == float(J(loop, th))
    g1 = np.asarray(jax.jit(jax.jacfwd(lambda t: J(cut1, t)))(th))
    full = np.asarray(jax.jit(jax.jacfwd(lambda t: J(loop, t)))(th))
    inner = loop.loop.loop  # the Autopilot
    x0 = inner.init(with_lam(th), key[0])
    _, states = jax.lax.scan(lambda x, inp: (inner.step(with_lam(th), x, inp)[0], x), x0, xs)
    T = float(p0["sample_time"])

    def c(t, x, inp):
        o = inner.step(with_lam(t), x, inp)[1]
        return T * jnp.where(o.active, o.heading_error**2 + o.pitch_error**2 + 1e-3 * o.cross_track**2, 0.0)

    ref = np.asarray(jnp.sum(jax.jit(jax.vmap(jax.jacfwd(c), in_axes=(None, 0, 0)))(th, states, xs), axis=0))
    assert np.all(ref != 0.0)
    np.testing.assert_allclose(g1, ref, rtol=1e-9)
    assert not np.allclose(g1, full, rtol=1e-3)


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_guarded_autopilot_uses_the_generic_wrappers():
    """The guarded autopilot is Guard(Metrics(Autopilot)) with the monitor and completion on the
    guard and the extra accumulators on Metrics, and takes per-seed perturbed parameters;
    NOT_COMPLETED on a horizon too short for the path."""
    from mfacjax.loops.autopilot import Autopilot
    from mfacjax.loops.wrappers import Guard, Metrics

    from mfacjax.tuning.objectives import Perturbation

    loop = _small("cfdl")
    assert isinstance(loop, Guard) and isinstance(loop.loop, Metrics) and isinstance(loop.loop.loop, Autopilot)
    keys = seed_keys(0, 2)
    # per-seed perturbed parameters (the tuner's robust training) reach the autopilot's tree by path
    p, axis = Perturbation((("ocean.current.speed", 0.5), ("yaw_rate.kp", 0.2))).apply(
        loop.params(waypoints(), dtype=F32), keys
    )
    assert p["ocean"].current.speed.shape == (2,) and p["yaw_rate"].kp.shape == (2,)
    xs = loop.inputs(30, dtype=F32)
    # (vmap over the seeds: simulate takes params_axis as a static, hashable argument, which a
    # dict-shaped axis tree is not)
    r = jax.jit(jax.vmap(lambda q, k: rollout(loop, q, k, xs, save=METRICS_ONLY), in_axes=(axis, 0)))(p, keys)
    assert np.all(np.asarray(r.status) == Status.NOT_COMPLETED) and np.all(np.asarray(r.k_fail) == 30)
    m = r.metrics
    assert np.all(np.isnan(np.asarray(m["completion_time"])))
    assert np.all(np.asarray(m["energy"]) > 0) and np.all(np.asarray(m["fin_activity"]) > 0)
    assert {"cross_track_rmse", "depth_ise", "heading_effort", "pitch_max_abs_e", "corner_deviation"} <= set(m)


# -------------------------------------------------------------------- data-model outputs (docs/equations.md §2.1, §4.1)
@pytest.fixture(scope="module")
def pg_runs():
    """IESO-FFDL on Lv.2, 2 seeds, the first 150 s (small program, same loop step), one compiled
    program: the nominal scales (``pg="scaled"``) and, through scales of one (bit-identical to the raw
    estimator, tests/test_estimator.py) and the raw η, today's estimator with μ = 1."""
    from mfacjax import tuning

    keys, K = seed_keys(0, 2), 1500
    loop = _small("ieso_ffdl", pg="scaled")
    scaled = loop.params(waypoints(), dtype=F32)
    raw = loop.params(
        waypoints(),
        dtype=F32,
        **{
            part: lv2_autopilot("ieso_ffdl", pg="raw").params(waypoints(), dtype=F32)[part]
            for part in ("heading", "pitch")
        },
    )
    one = jnp.ones((), F32)
    for part in ("heading", "pitch"):
        c = raw[part].controller
        raw[part] = raw[part]._replace(controller=c._replace(pg=c.pg._replace(scale=(one, one))))
    assert float(tuning.get(raw, "heading.controller.pg.mu")) == 1.0
    return {name: simulate(loop, p, keys, loop.inputs(K, dtype=F32)) for name, p in (("raw", raw), ("scaled", scaled))}


def test_pg_adapts_with_the_scales_and_is_labelled_fixed_gain_at_mu_one(pg_runs):
    """With μ = 1 on raw increments the PG moves < 2 % (fixed-gain, labelled so); with the nominal
    scales it moves by more than 2 %. The outputs carry φ̂(k) of both loops and the metric
    ``pg_motion`` is the running maximum of ``pg_deviation`` over the active samples.
    Measured (full mission, 8 seeds, shipped rate loops): raw 0.0186–0.0203, scaled 1.90–2.08."""
    from mfacjax.metrics import FIXED_GAIN_LABEL, gain_label

    motion = {}
    for name, r in pg_runs.items():
        tr = r.trajectory
        assert tr.phi_heading.shape == (2, 1500, 2) and tr.phi_pitch.shape == (2, 1500, 2)
        dev = np.where(np.asarray(tr.active), np.asarray(tr.pg_deviation), 0.0).max(axis=1)
        np.testing.assert_allclose(np.asarray(r.metrics["pg_motion"]), dev, rtol=1e-6)
        motion[name] = np.asarray(r.metrics["pg_motion"])
    assert np.all(motion["raw"] < 0.02) and all(gain_label(m) == FIXED_GAIN_LABEL for m in motion["raw"]), motion
    assert np.all(motion["scaled"] > 0.02) and all(gain_label(m) == "" for m in motion["scaled"]), motion


def test_residual_heading_is_the_data_model_residual_on_the_true_heading(pg_runs):
    """``residual_heading(k) = ψ(k+1) − ψ(k) − φ̂(k)ᵀΔH_true(k)`` with ΔH_true = (Δψ_true(k), Δr_c(k))
    for FFDL(1, 1) (the measured Δψ replaced by the true one), from the recorded trajectory."""
    tr = pg_runs["scaled"].trajectory
    for b in range(2):
        psi = np.concatenate([[0.0], np.asarray(tr.yaw[b], float)])  # ψ(0) = 0 at launch, then ψ(1…K)
        dpsi_next = np.asarray(wrap_pi(jnp.asarray(np.diff(psi))))  # ψ(k+1) − ψ(k)
        dpsi = np.concatenate([[psi[0]], dpsi_next[:-1]])  # Δψ(k) = ψ(k) − ψ(k−1), ψ(−1) = 0
        phi = np.asarray(tr.phi_heading[b], float)
        pred = phi[:, 0] * dpsi + phi[:, 1] * np.asarray(tr.heading_du[b], float)
        res = np.asarray(tr.residual_heading[b], float)
        np.testing.assert_allclose(res, dpsi_next - pred, atol=2e-6)
        assert np.std(res) > 1e-5  # not trivially zero


def test_a_given_part_with_the_same_period_is_accepted_in_float32_and_another_period_refused():
    """``params(ocean=…)``: a float32 part holds 0.1 s as 0.100000001 and is the same period; a
    part made for 0.2 s is refused by name (the autopilot has one sample period)."""
    import jax.numpy as jnp

    from mfacjax.guidance import LV2_WAYPOINTS, waypoints
    from mfacjax.ocean import Ocean
    from mfacjax.scenarios.lv2_controllers import build_autopilot

    loop = build_autopilot("ieso_ffdl")
    for dt in (jnp.float32, jnp.float64):
        loop.params(
            waypoints(LV2_WAYPOINTS), sample_time=0.1, dtype=dt, ocean=Ocean().params(sample_time=0.1, dtype=dt)
        )
        with pytest.raises(ValueError, match=r"ocean\.current\.sample_time = 0\.2 differs from sample_time = 0\.1"):
            loop.params(
                waypoints(LV2_WAYPOINTS), sample_time=0.1, dtype=dt, ocean=Ocean().params(sample_time=0.2, dtype=dt)
            )
