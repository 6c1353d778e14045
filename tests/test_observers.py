"""Extended state observers (ESO / IESO, docs/equations.md §4): error dynamics, disturbance estimation, limiter,
trial-to-trial learning, the observer study (:func:`mfacjax.studies.paper.run_observer`), gradients, validation,
``learn_feedforward`` and the causal order inside :meth:`SISOLoop.step`.

float64 throughout (``tests/conftest.py``). Numbers quoted in docstrings were measured with this
code on the configuration of scenario ``observer`` (FFDL(3,3), λ=1, ρ=0.6, μ=1, η=1, ω0=0.5, γ=0.5,
lead=3, q_window=5, 700 steps, 90 dB noise relative to mean(y*²), ``seed_keys(0, 16)``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax.controllers import ffdl
from mfacjax.environment import Environment, noise_std_from_snr
from mfacjax.observers import (
    ESO,
    ObserverInputs,
    ObserverState,
    ieso,
    ilc_lead,
    learn_feedforward,
    observer_poles,
)
from mfacjax.loops import SISOInputs, SISOLoop, SISOOutputs, siso
from mfacjax.plants import PaperBenchmark, PlantInputs
from mfacjax.references import paper_reference
from mfacjax.sim import METRICS_ONLY, run_trials, seed_keys, simulate
from types import SimpleNamespace

from mfacjax import scenarios
from mfacjax.scenarios.paper import OBSERVER_DISTURBANCES
from mfacjax.studies.paper import run_observer

#: the observer scenario's options (snr_db, gains, omega0, gamma, lead, q_window, trials, …) and horizon
STUDY = SimpleNamespace(**vars(scenarios.get("observer").options), steps=scenarios.get("observer").steps)
DIST = OBSERVER_DISTURBANCES


def _study_env(kind: str, y_ref: np.ndarray, noise: bool = True):
    """Environment and params of the observer study for disturbance ``kind`` (90 dB noise)."""
    env = Environment(kind, noise=noise)
    std = noise_std_from_snr(STUDY.snr_db, float(np.mean(np.asarray(y_ref) ** 2))) if noise else 0.0
    return env, env.params(noise_std=std, **DIST[kind])


def _study_loop(kind: str, observer: ESO | None, K: int, noise: bool = True):
    """(loop, controller params, env params, xs) of the study for ``kind`` over ``K`` steps."""
    y_ref = paper_reference(K)
    env, ep = _study_env(kind, y_ref, noise)
    ctrl = ffdl(3, 3)
    loop = siso(PaperBenchmark(), ctrl, observer, env)
    return loop, STUDY.gains.params(ctrl), ep, loop.inputs(jnp.asarray(y_ref))


# =============================================================================== 1. error dynamics
def _error_map(eso: ESO, p, phi, dH, y, f):
    """``e = (e_y, e_f) -> e(k+1)`` on the true data model ``y(k+1) = y + φᵀΔH + T f``.

    The observer state is ``z = (y − e_y, f − e_f)``; the true plant uses the observer's model
    (``φ`` for ``model="pg"``, ``b0 Δu`` for ``model="nominal"``) and a constant rate ``f``.
    """
    m = jnp.sum(phi * dH) if eso.model == "pg" else p.b0 * dH[-1]

    def next_errors(e):
        new, _ = eso.step(
            p,
            ObserverState(y_hat=y - e[0], f_hat=f - e[1]),
            ObserverInputs(y=y, pg_increment=jnp.sum(phi * dH), du=dH[-1], f_ff=jnp.zeros(())),
        )
        y_next = y + m + p.T * f
        return jnp.stack([y_next - new.y_hat, f - new.f_hat])

    return next_errors


@pytest.mark.parametrize("model", ["pg", "nominal"])
@pytest.mark.parametrize("T", [1.0, 0.1])
@pytest.mark.parametrize("Tw", [0.3, 1.0, 1.7])
def test_bandwidth_error_dynamics_double_pole(model, T, Tw):
    """Jacobian of the error map (jax.jacfwd w.r.t. the observer state) has both eigenvalues at
    ``1 − Tω0`` (docs/equations.md §4, bandwidth gains β1 = 2ω0, β2 = ω0²), independent of the operating point,
    and the true state is a fixed point (the observer is unbiased on its own data model)."""
    w0 = Tw / T
    eso = ESO(model=model)
    p = eso.params(omega0=w0, T=T, b0=0.7)
    rng = np.random.default_rng(0)
    jacs = []
    for _ in range(2):
        phi, dH = jnp.asarray(rng.normal(size=6)), jnp.asarray(rng.normal(size=6))
        y, f = jnp.asarray(rng.normal()), jnp.asarray(rng.normal())
        g = _error_map(eso, p, phi, dH, y, f)
        np.testing.assert_allclose(np.asarray(g(jnp.zeros(2))), 0.0, atol=1e-14)
        J = np.asarray(jax.jacfwd(g)(jnp.asarray(rng.normal(size=2))))
        jacs.append(J)
        # Same Jacobian read directly off the observer step w.r.t. z: d(next errors)/dz = −J.
        def z_map(z):
            new, _ = eso.step(
                p, ObserverState(y_hat=z[0], f_hat=z[1]), ObserverInputs(y, jnp.sum(phi * dH), dH[-1], jnp.zeros(()))
            )
            return jnp.stack([new.y_hat, new.f_hat])

        np.testing.assert_allclose(np.asarray(jax.jacfwd(z_map)(jnp.zeros(2))), J, atol=1e-14)
    np.testing.assert_allclose(jacs[0], jacs[1], atol=1e-14)
    J = jacs[0]
    np.testing.assert_allclose(J, [[1 - 2 * Tw, T], [-T * w0**2, 1.0]], atol=1e-13)
    pole = 1.0 - Tw
    assert abs(np.trace(J) - 2 * pole) < 1e-12
    assert abs(np.linalg.det(J) - pole**2) < 1e-12
    eig = np.linalg.eigvals(J)
    np.testing.assert_allclose(eig.real, [pole, pole], atol=1e-6)
    np.testing.assert_allclose(eig.imag, [0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.sort_complex(observer_poles("bandwidth", T, w0)), np.sort_complex(eig), atol=1e-6)


@pytest.mark.parametrize("T,w0", [(0.1, 1.0), (0.1, 3.0), (0.1, 10.0), (0.5, 1.0), (0.5, 2.0)])
def test_paper_gains_error_dynamics_match_observer_poles(T, w0):
    """gains='paper' (β1 = β2 = ω0): Jacobian eigenvalues = ``observer_poles('paper', ...)`` =
    ``1 + w`` with ``w² + Tω0 w + T²ω0 = 0`` (independent characteristic polynomial)."""
    eso = ieso(gains="paper")
    p = eso.params(omega0=w0, T=T)
    rng = np.random.default_rng(1)
    g = _error_map(
        eso, p, jnp.asarray(rng.normal(size=6)), jnp.asarray(rng.normal(size=6)), jnp.asarray(0.3), jnp.asarray(-0.2)
    )
    J = np.asarray(jax.jacfwd(g)(jnp.zeros(2)))
    np.testing.assert_allclose(J, [[1 - T * w0, T], [-T * w0, 1.0]], atol=1e-13)
    eig = np.sort_complex(np.linalg.eigvals(J))
    np.testing.assert_allclose(eig, np.sort_complex(observer_poles("paper", T, w0)), atol=1e-10)
    np.testing.assert_allclose(eig, np.sort_complex(1.0 + np.roots([1.0, T * w0, T * T * w0])), atol=1e-10)
    assert np.max(np.abs(eig)) < 1.0


# =============================================================================== 2. constant d
class DataModelParams(NamedTuple):
    a: jax.Array  # φ_1, coefficient of Δy(k)
    b: jax.Array  # φ_2, coefficient of Δu(k)


class DataModelState(NamedTuple):
    y: jax.Array   # y(k)
    y1: jax.Array  # y(k−1)
    u1: jax.Array  # u(k−1)


class DataModelPlant:
    """FFDL(1,1) data-model plant ``y(k+1) = y(k) + a Δy(k) + b Δu(k) + d(k)`` (integrating).

    A Moore block defined here, outside the package (the block protocol of ``mfacjax.base``).
    State ``(y(k), y(k−1), u(k−1))`` (zero before k = 0, as the controller assumes).
    """

    name = "data_model"

    def __init__(self, a: float = 0.3, b: float = 0.8):
        self.a, self.b = a, b

    def __hash__(self):
        return hash((type(self), self.a, self.b))

    def __eq__(self, other):
        return type(other) is type(self) and (other.a, other.b) == (self.a, self.b)

    def params(self, dtype=None):
        return DataModelParams(jnp.asarray(self.a, dtype), jnp.asarray(self.b, dtype))

    def init(self, params, y0=0.0):
        zero = jnp.zeros((), params.a.dtype)
        return DataModelState(y=zero + y0, y1=zero, u1=zero)

    def output(self, params, state):
        return state.y

    def step(self, params, state, inputs: PlantInputs):
        y, y1, u1 = state
        y_next = y + params.a * (y - y1) + params.b * (inputs.u - u1) + inputs.d
        return DataModelState(y=y_next, y1=y, u1=inputs.u), y_next


def _settling_steps(err: np.ndarray, tol: float) -> int:
    """First ``N`` such that ``|err(k)| < tol`` for every ``k ≥ N`` (len(err) if never)."""
    bad = np.nonzero(np.abs(err) >= tol)[0]
    return 0 if bad.size == 0 else int(bad[-1]) + 1


@pytest.mark.parametrize("T,w0", [(1.0, 0.5), (1.0, 0.2), (1.0, 0.1), (1.0, 1.0), (0.1, 5.0), (0.1, 2.0)])
def test_constant_disturbance_estimated_within_settling_bound(T, w0):
    """Constant data-model disturbance d: d̂(k) → d, |d̂ − d| < 1 % |d| after the settling time.

    Loop: siso(DataModelPlant, FFDL(1,1) with φ̂(1) = true φ and μ = 1e12 so φ̂ stays at the
    true φ, IESO), ``d(k) = d`` for k ≥ 0. Starting from ŷ(0) = y(0), f̂(0) = 0 the error
    ``e_f = d/T − f̂`` follows the double pole ``p = 1 − Tω0``:
    ``e_f(k) = (d/T)(1 + k Tω0/p) p^k`` (the whole d̂ trajectory is checked against it).
    Settling bound used: for ``0 < Tω0 ≤ 1`` the 1 % time of ``(1 + k Tω0/p) p^k`` is at most
    ``10/(Tω0)`` samples (asymptotically 6.64/(Tω0) as Tω0 → 0). Measured: Tω0 = 0.5 → 11 steps,
    0.2 → 31, 0.1 → 64, 1.0 → 2 (deadbeat).
    """
    Tw = T * w0
    bound = math.ceil(10.0 / Tw)
    K = 2 * bound + 20
    d = 0.05
    plant = DataModelPlant()
    ctrl = ffdl(1, 1)
    loop = siso(plant, ctrl, ieso(), Environment("step"))
    cp = ctrl.params(lam=1.0, rho=0.6, mu=1e12, eta=1.0, phi1=jnp.array([plant.a, plant.b]))
    params = loop.params(cp, observer=ieso().params(omega0=w0, T=T), env=loop.env.params(amplitude=d, k0=0.0))
    y_ref = 0.2 * np.sin(np.arange(K + 1) / 10.0)
    r = simulate(loop, params, seed_keys(0, 1), loop.inputs(jnp.asarray(y_ref)))
    dhat = np.asarray(r.trajectory.dhat[0])
    assert not bool(r.failed[0])
    assert np.ptp(np.asarray(r.trajectory.u[0])) > 0.05  # the loop is excited (ΔH ≠ 0)
    np.testing.assert_allclose(np.asarray(r.trajectory.phi[0]), np.tile([plant.a, plant.b], (K, 1)), atol=1e-9)
    # analytic d̂(k) = d − T e_f(k), e(k) = A^k (0, d/T), A = [[1 − 2Tω0, T], [−Tω0², 1]]
    A = np.array([[1 - 2 * Tw, T], [-T * w0 * w0, 1.0]])
    e, ef = np.array([0.0, d / T]), []
    for _ in range(K):
        ef.append(e[1])
        e = A @ e
    np.testing.assert_allclose(dhat, d - T * np.array(ef), atol=1e-9)
    n_meas = _settling_steps(dhat - d, 0.01 * d)
    p = 1.0 - Tw
    ks = np.arange(K)
    closed_form = (1.0 + ks * Tw / p) * p**ks if p != 0 else (ks <= 1).astype(float)
    assert n_meas == _settling_steps(closed_form, 0.01)
    assert 1 <= n_meas <= bound, (n_meas, bound)
    print(f"T={T} w0={w0}: 1% settling {n_meas} steps (bound {bound})")


# =============================================================================== 3. limiter
@pytest.fixture(scope="module")
def limiter_runs():
    """f̂(0…K) on the study's step disturbance (A = 0.05, k0 = 200), K = 300, 2 seeds, for the
    unlimited observer and the rate/magnitude limiters. Measured unlimited: max|Δf̂| = 0.0132
    (at k = 201, the step), max|f̂| = 0.0341 (start-up, k = 9)."""
    K, keys = 300, seed_keys(0, 2)
    XI = {"rate": 0.005, "magnitude": 0.02}
    out = {}
    for lim in ("rate", "magnitude"):
        for xi in (math.inf, XI[lim], 100.0):
            obs = ieso(limiter=lim)
            loop, cp, ep, xs = _study_loop("step", obs, K)
            r = simulate(loop, loop.params(cp, observer=obs.params(omega0=STUDY.omega0, xi=xi), env=ep), keys, xs)
            # f̂(0…K−1) recorded, f̂(K) from the final observer state (Guard → Metrics → SISOLoop)
            f = np.concatenate(
                [np.asarray(r.trajectory.f_hat), np.asarray(r.final.loop.loop.observer.f_hat)[:, None]], axis=1
            )
            out[lim, xi] = (f, r)
    return XI, out


def test_rate_limiter_bounds_per_step_change(limiter_runs):
    XI, runs = limiter_runs
    xi = XI["rate"]
    f_free, _ = runs["rate", math.inf]
    f_lim, r = runs["rate", xi]
    assert not np.any(np.asarray(r.failed))
    df_free, df_lim = np.abs(np.diff(f_free, axis=1)), np.abs(np.diff(f_lim, axis=1))
    assert df_free.max() > 2 * xi                   # the bound is active without the limiter …
    assert df_free[:, 200:].max() > 2 * xi          # … also at the step k0 = 200
    assert np.all(df_lim <= xi * (1 + 1e-12))       # … and holds with it, at every step
    assert np.sum(df_lim >= xi * (1 - 1e-9)) >= 2   # it binds
    assert not np.allclose(f_free, f_lim)


def test_magnitude_limiter_bounds_estimate(limiter_runs):
    XI, runs = limiter_runs
    xi = XI["magnitude"]
    f_free, _ = runs["magnitude", math.inf]
    f_lim, r = runs["magnitude", xi]
    assert not np.any(np.asarray(r.failed))
    assert np.abs(f_free).max() > 1.5 * xi
    assert np.all(np.abs(f_lim) <= xi)
    assert np.sum(np.abs(f_lim) >= xi * (1 - 1e-12)) >= 2
    # the magnitude limiter does not bound the rate: f̂ is allowed to jump inside [−ξ, ξ]
    assert np.abs(np.diff(f_lim, axis=1)).max() > XI["rate"]


@pytest.mark.parametrize("lim", ["rate", "magnitude"])
def test_inactive_limiter_changes_nothing(limiter_runs, lim):
    """ξ = 100 never binds: bit-identical to ξ = inf."""
    _, runs = limiter_runs
    np.testing.assert_array_equal(runs[lim, 100.0][0], runs[lim, math.inf][0])


# =============================================================================== 4. run_trials
def test_run_trials_gamma0_equals_independent_simulate():
    """γ = 0: trial j of seed key s is ``simulate`` with key ``fold_in(s, j)`` (1e-12), and the
    trials differ (90 dB noise + random walk draw new values in every trial)."""
    J, K = 3, 120
    obs = ieso()
    loop, cp, ep, xs = _study_loop("random_walk", obs, K)
    params = loop.params(cp, observer=obs.params(omega0=STUDY.omega0, gamma=0.0), env=ep)
    keys = seed_keys(3, 3)
    tr = run_trials(
        loop, params, keys, xs, J, keep="all", learner=loop.learner(lead=STUDY.lead, q_window=STUDY.q_window)
    )
    np.testing.assert_array_equal(np.asarray(tr.learned[0]), 0.0)  # the learned f_ff (was tr.f_ff)
    np.testing.assert_array_equal(np.asarray(tr.status), 0)
    for j in range(J):
        kj = jax.vmap(lambda s: jax.random.fold_in(s, j))(keys)
        r = simulate(loop, params, kj, xs)
        for name in SISOOutputs._fields:
            np.testing.assert_allclose(
                np.asarray(getattr(tr.trajectory, name)[:, j]),
                np.asarray(getattr(r.trajectory, name)),
                rtol=0,
                atol=1e-12,
                err_msg=name,
            )
        np.testing.assert_allclose(
            np.asarray(tr.metrics["rmse"][:, j]), np.asarray(r.metrics["rmse"]), rtol=1e-12, atol=0
        )
    np.testing.assert_allclose(np.asarray(tr.last.trajectory.y), np.asarray(tr.trajectory.y[:, -1]), atol=0)
    # the trials are genuinely different runs (so the check above is not vacuous)
    diff_y = np.abs(np.asarray(tr.trajectory.y[:, 1] - tr.trajectory.y[:, 0])).max()
    diff_d = np.abs(np.asarray(tr.trajectory.d[:, 1] - tr.trajectory.d[:, 0])).max()
    assert diff_y > 1e-6 and diff_d > 1e-3, (diff_y, diff_d)


@pytest.fixture(scope="module")
def observer_study():
    """The study itself on the repeatable variants of scenario ``observer`` (step, sine), 16 seeds
    (seed_keys(0, 16)), 10 trials, 700 steps. Measured mean RMSE over seeds per trial:

    ============  =====================================================================
    step  IESO    0.02809 0.02512 0.02213 0.01933 0.01702 0.01555 0.01492 0.01475 0.01465 0.01484
    sine  IESO    0.02836 0.02525 0.02217 0.01933 0.01702 0.01556 0.01494 0.01480 0.01471 0.01490
    step  FFDL    0.02028 (every trial);  ESO-FFDL 0.03016;  CFDL not used here
    sine  FFDL    0.02065 (every trial);  ESO-FFDL 0.03035
    ============  =====================================================================

    (Beyond 10 trials — measured up to 40 — the mean stays in 0.0139–0.0163 but individual seeds
    wander up to 0.024: the learned profile is not strictly convergent, only bounded.)
    """
    # The study's default dtype is now float32 (and it flags lost tracking); the numbers above were
    # measured in float64, as this module runs throughout.
    sc = scenarios.get("observer")
    o = sc.options
    assert (o.trials, sc.steps, o.snr_db) == (10, 700, 90.0)
    assert (o.omega0, o.gamma, o.lead, o.q_window) == (0.5, 0.5, 3, 5)
    result = run_observer(sc, variants=("step", "sine"), dtype="float64")
    assert (result.summary["config"]["seeds"], result.summary["config"]["trials"]) == (16, 10)
    return result.arrays, result.summary


@pytest.mark.parametrize("kind", ["step", "sine"])
@pytest.mark.slow  # ~10–35 s: the default run stays near 10 min on 2 cores
def test_learning_decreases_rmse_and_settles(observer_study, kind):
    """Repeatable disturbance, γ = 0.5: the per-trial RMSE decreases strictly over trials 1..5
    (for the seed mean and for each of the 16 seeds) and settles: trials 8–10 within 5 % of each
    other (measured 1.3 % for both), last trial ≤ 0.6 × trial 1 (measured 0.53 / 0.53)."""
    arrays, summary = observer_study
    rmse = arrays[f"{kind}/ieso_ffdl/metrics/rmse"]
    assert rmse.shape == (16, 10)
    assert arrays[f"{kind}/ieso_ffdl/status_trials"].shape == (16, 10)
    assert not arrays[f"{kind}/ieso_ffdl/status_trials"].any()  # every seed and trial valid (was diverged_*)
    mean = rmse.mean(axis=0)
    np.testing.assert_allclose(mean, summary["results"][kind]["ieso_ffdl"]["rmse_per_trial_mean"], rtol=1e-12)
    assert np.all(np.diff(mean[:5]) < 0), mean
    assert np.all(np.diff(rmse[:, :5], axis=1) < 0)
    last3 = mean[-3:]
    assert (last3.max() - last3.min()) / last3.min() < 0.05, last3
    assert mean[-1] <= 0.6 * mean[0], mean
    expected = {"step": 0.01484, "sine": 0.01490}[kind]
    assert mean[-1] == pytest.approx(expected, rel=0.03)
    print(kind, "IESO rmse per trial:", np.round(mean, 5))


@pytest.fixture(scope="module")
def random_walk_trials():
    """Non-repeatable random walk (std 0.002 per step), IESO-FFDL, γ ∈ {0, 0.5}, 16 seeds,
    10 trials, 700 steps. Measured seed-mean RMSE per trial:

    γ = 0     0.02800 0.02784 0.02792 0.02796 0.02789 0.02780 0.02784 0.02774 0.02782 0.02795
    γ = 0.5   0.02800 0.02486 0.02252 0.02197 0.02378 0.02666 0.02860 0.02771 0.02821 0.02883

    γ > 0 first learns the repeatable part (the plant/reference tracking residual), then the
    accumulated profile of past, non-repeating walks costs a little: the worst trial (10) is 3.4 %
    above the γ = 0 level 0.02788 (over 40 trials: at most 8.9 %, mean of trials 11–40 ≈ 0.0293, +5 %).
    """
    obs = ieso()
    loop, cp, ep, xs = _study_loop("random_walk", obs, STUDY.steps)
    keys = seed_keys(0, 16)
    out = {}
    for g in (0.0, STUDY.gamma):
        params = loop.params(cp, observer=obs.params(omega0=STUDY.omega0, gamma=g), env=ep)
        tr = run_trials(
            loop, params, keys, xs, STUDY.trials, learner=loop.learner(lead=STUDY.lead, q_window=STUDY.q_window)
        )
        assert not np.asarray(tr.status).any()
        out[g] = np.asarray(tr.metrics["rmse"])
    return out


def test_random_walk_learning_does_not_grow(random_walk_trials):
    """Per-trial seed-mean RMSE with γ = 0.5 stays within 10 % of the γ = 0 level in every trial
    (margin 10 %; measured worst +3.4 %, trial 10), and it does not trend upwards past that margin at the
    end (mean of trials 8–10 within 10 %)."""
    level = random_walk_trials[0.0].mean()
    mean0 = random_walk_trials[0.0].mean(axis=0)
    mean_g = random_walk_trials[STUDY.gamma].mean(axis=0)
    assert np.ptp(mean0) / level < 0.02  # γ = 0: trials are statistically alike
    assert level == pytest.approx(0.0279, rel=0.03)
    assert np.all(mean_g <= 1.10 * level), mean_g / level
    assert mean_g[-3:].mean() <= 1.10 * level
    np.testing.assert_allclose(random_walk_trials[STUDY.gamma][:, 0], random_walk_trials[0.0][:, 0], rtol=1e-12)
    print("random walk: gamma=0 level", level, "gamma=0.5 / level:", np.round(mean_g / level, 4))


# =============================================================================== 5. IESO vs FFDL
@pytest.mark.parametrize("kind", ["step", "sine"])
def test_ieso_after_learning_beats_ffdl(observer_study, kind):
    """Monte Carlo mean over 16 seeds (seed_keys(0, 16)), last of 10 trials: IESO-FFDL < FFDL.

    Measured: step 0.01484 vs 0.02028 (ratio 0.73), sine 0.01490 vs 0.02065 (0.72).
    Documented finding: the time-axis-only observers (trial 1) are WORSE than plain FFDL on this
    benchmark: IESO trial 1 0.02809 (step) / 0.02836 (sine), ESO-FFDL 0.03016 / 0.03035, i.e.
    1.38× / 1.37× and 1.49× / 1.47× the FFDL RMSE. Only the iteration axis makes IESO pay off.
    """
    arrays, summary = observer_study
    res = summary["results"][kind]
    for s in ("ffdl", "eso_ffdl", "ieso_ffdl"):
        assert res[s]["metrics_last_trial"]["failed"] == 0  # (was "diverged")
        assert res[s]["metrics_first_trial"]["failed"] == 0
    ffdl_last = res["ffdl"]["metrics_last_trial"]["rmse"]["mean"]
    ieso_last = res["ieso_ffdl"]["metrics_last_trial"]["rmse"]["mean"]
    ieso_first = res["ieso_ffdl"]["metrics_first_trial"]["rmse"]["mean"]
    eso_first = res["eso_ffdl"]["metrics_first_trial"]["rmse"]["mean"]
    ffdl_first = res["ffdl"]["metrics_first_trial"]["rmse"]["mean"]
    print(kind, dict(ffdl=ffdl_last, ieso_last=ieso_last, ieso_first=ieso_first, eso_first=eso_first))
    # the claim
    assert ieso_last < 0.8 * ffdl_last
    # per seed too (paired: same keys)
    assert np.all(arrays[f"{kind}/ieso_ffdl/metrics/rmse"][:, -1] < arrays[f"{kind}/ffdl/metrics/rmse"][:, -1])
    # the documented finding: time axis only is worse than plain FFDL
    assert ffdl_first == pytest.approx(ffdl_last, rel=1e-3)
    assert 1.25 * ffdl_first < ieso_first < eso_first
    assert 1.4 * ffdl_first < eso_first
    measured = {"step": (0.02028, 0.02809, 0.03016, 0.01484), "sine": (0.02065, 0.02836, 0.03035, 0.01490)}[kind]
    np.testing.assert_allclose([ffdl_last, ieso_first, eso_first, ieso_last], measured, rtol=0.03)


# =============================================================================== 6. gradients
@pytest.mark.slow  # ~10 s; run by make test-slow (the default run stays under 10 min)
def test_grad_through_run_trials_matches_finite_differences():
    """d/dω0 and d/dγ of the seed-mean last-trial RMSE (sine disturbance, 3 seeds, 100 steps,
    3 trials, float64) are finite and equal central differences (h = 1e-5) to rel 1e-4.
    Measured: d/dω0 = −0.0044474117 (FD −0.0044474117), d/dγ = −0.0058226248 (FD −0.0058226248)."""
    obs = ieso()
    loop, cp, ep, xs = _study_loop("sine", obs, 100)
    keys = seed_keys(0, 3)
    learner = loop.learner(lead=STUDY.lead, q_window=STUDY.q_window)

    def loss(w0, g):
        params = loop.params(cp, observer=obs.params(omega0=w0, gamma=g), env=ep)
        tr = run_trials(loop, params, keys, xs, 3, learner=learner)
        return jnp.mean(tr.metrics["rmse"][:, -1])

    w0, g, h = 0.5, 0.5, 1e-5
    gw, gg = jax.grad(loss, argnums=(0, 1))(w0, g)
    gw, gg = float(gw), float(gg)
    fd_w = (float(loss(w0 + h, g)) - float(loss(w0 - h, g))) / (2 * h)
    fd_g = (float(loss(w0, g + h)) - float(loss(w0, g - h))) / (2 * h)
    print("run_trials grads", gw, fd_w, gg, fd_g)
    assert math.isfinite(gw) and math.isfinite(gg)
    assert abs(gg) > 1e-4 and abs(gw) > 1e-4  # both parameters matter
    assert gw == pytest.approx(fd_w, rel=1e-4)
    assert gg == pytest.approx(fd_g, rel=1e-4)


def test_grad_through_simulate_wrt_omega0():
    """Time axis only: d/dω0 of the seed-mean RMSE through ``simulate`` (step at k0 = 40,
    120 steps, 3 seeds) equals central differences to rel 1e-4. Measured 0.0028886868 (FD same)."""
    obs = ieso()
    y_ref = paper_reference(120)
    env = Environment("step", noise=True)
    std = noise_std_from_snr(90.0, float(np.mean(y_ref**2)))
    ep = env.params(noise_std=std, amplitude=0.05, k0=40.0)
    ctrl = ffdl(3, 3)
    loop = siso(PaperBenchmark(), ctrl, obs, env)
    cp = STUDY.gains.params(ctrl)
    keys = seed_keys(1, 3)
    xs = loop.inputs(jnp.asarray(y_ref))

    def loss(w0):
        r = simulate(loop, loop.params(cp, observer=obs.params(omega0=w0), env=ep), keys, xs, save=METRICS_ONLY)
        return jnp.mean(r.metrics["rmse"])

    w0, h = 0.5, 1e-5
    gw = float(jax.grad(loss)(w0))
    fd = (float(loss(w0 + h)) - float(loss(w0 - h))) / (2 * h)
    print("simulate grad", gw, fd)
    assert math.isfinite(gw) and abs(gw) > 1e-4
    assert gw == pytest.approx(fd, rel=1e-4)


# =============================================================================== 7. validation
@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"omega0": 0.0}, r"^omega0"),
        ({"omega0": -0.5}, r"^omega0"),
        ({"omega0": 2.0, "T": 1.0}, r"T\*omega0"),
        ({"omega0": 2.5, "T": 1.0}, r"T\*omega0"),
        ({"omega0": 20.0, "T": 0.1}, r"T\*omega0"),
        ({"T": 0.0}, r"^T must"),
        ({"xi": 0.0}, r"^xi"),
        ({"xi": -1.0}, r"^xi"),
        ({"gamma": -0.1}, r"^gamma"),
        ({"gamma": 1.5}, r"^gamma"),
    ],
)
def test_observer_params_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ieso().params(**kwargs)


def test_observer_params_boundaries_accepted():
    p = ieso().params(omega0=1.999, T=1.0, xi=1e-9, gamma=1.0)
    assert float(p.gamma) == 1.0 and float(p.xi) == 1e-9
    ieso().params(gamma=0.0, xi=math.inf)
    ieso(gains="paper").params(omega0=1.0, T=0.1)


@pytest.mark.parametrize("T,w0", [(1.0, 5.0), (1.0, 1.0), (0.5, 8.0), (0.1, 45.0)])
def test_unstable_paper_gains_rejected(T, w0):
    assert np.max(np.abs(observer_poles("paper", T, w0))) >= 1.0 - 1e-12
    with pytest.raises(ValueError, match=r"T\*omega0.*gains='paper'"):
        ieso(gains="paper").params(omega0=w0, T=T)


def test_paper_gains_at_T1_are_never_asymptotically_stable_and_must_be_rejected():
    """With T = 1 (the discrete benchmarks' default) the paper gains β1 = β2 = ω0 give
    ``det = 1 − Tω0 + T²ω0 = 1``: the product of the error poles is 1, so |z| = 1 for complex
    poles (ω0 < 4) — the error never decays. ESO.params must reject every such ω0; the check
    ``max|z| >= 1.0`` on numerically computed poles lets some through by rounding
    (|z| = 1 − 2e-16)."""
    accepted = []
    for w0 in (0.1, 0.3, 0.5, 0.7, 0.9, 1.0, 1.3, 1.9, 3.0):
        z = observer_poles("paper", 1.0, w0)
        assert abs(np.prod(z) - 1.0) < 1e-12  # |z1 z2| = 1: not asymptotically stable
        try:
            ieso(gains="paper").params(omega0=w0, T=1.0)
            accepted.append(w0)
        except ValueError:
            pass
    assert accepted == [], f"marginally stable paper gains accepted for T=1, omega0 in {accepted}"


@pytest.mark.parametrize("field", ["model", "gains", "limiter"])
def test_unknown_strings_rejected(field):
    with pytest.raises(ValueError, match=field):
        ESO(**{field: "bogus"})


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"q_window": 2}, "q_window"),
        ({"q_window": 4}, "q_window"),
        ({"q_window": 0}, "q_window"),
        ({"lead": -1}, "lead"),
    ],
)
def test_learn_feedforward_validation(kwargs, match):
    x = jnp.zeros(8)
    with pytest.raises(ValueError, match=match):
        learn_feedforward(x, x, 0.5, **kwargs)


def test_ilc_lead_rule():
    assert ilc_lead(1.0, 0.5) == 3 == STUDY.lead
    assert ilc_lead(1.0, 1.0) == 2
    assert ilc_lead(0.1, 2.0) == 6
    with pytest.raises(ValueError, match=r"T\*omega0"):
        ilc_lead(1.0, 2.0)


# =============================================================================== 8. learn_feedforward
def test_learn_feedforward_literal_spec_update():
    """lead=0, q_window=1 is exactly docs/equations.md §4: f_ff,j+1 = f_ff,j + γ f̂_j (batched too)."""
    rng = np.random.default_rng(2)
    ff, fh = rng.normal(size=(3, 11)), rng.normal(size=(3, 11))
    g = 0.37
    out = np.asarray(learn_feedforward(jnp.asarray(ff), jnp.asarray(fh), jnp.asarray(g), lead=0, q_window=1))
    np.testing.assert_array_equal(out, ff + g * fh)


def test_learn_feedforward_lead_only_and_filter_only_hand_computed():
    fh = jnp.array([1.0, 2.0, 4.0, 8.0, 16.0])
    ff = jnp.array([0.5, 0.0, 0.0, 0.0, -0.5])
    # lead 2, no filter: f̂(k+2), zeros for the last 2 samples
    np.testing.assert_allclose(
        np.asarray(learn_feedforward(ff, fh, 0.5, lead=2, q_window=1)), [0.5 + 2.0, 4.0, 8.0, 0.0, -0.5], atol=1e-15
    )
    # no lead, 3-sample centred average, edge-padded: [1,1,2,4,8,16,16]
    np.testing.assert_allclose(
        np.asarray(learn_feedforward(ff, fh, 1.0, lead=0, q_window=3)),
        np.array([0.5, 0, 0, 0, -0.5]) + np.array([4 / 3, 7 / 3, 14 / 3, 28 / 3, 40 / 3]),
        atol=1e-14,
    )


def test_learn_feedforward_lead2_q3_hand_computed():
    """lead=2, q_window=3, f̂ = [1, 2, 4, 8, 16, 32, 64], γ = 1, f_ff = 0.

    Documented: f_ff,j+1(k) = γ Q[f̂_j(k + lead)], Q a centred 3-sample mean, edge-padded, and
    "the last ``lead`` samples learn nothing". The shifted sequence g(k) = f̂(k+2) is defined for
    k = 0…4: g = [4, 8, 16, 32, 64]; edge-padded Q over it: [16/3, 28/3, 56/3, 112/3, 160/3];
    then k = 5, 6 learn nothing (0).
    """
    fh = jnp.array([1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0])
    out = np.asarray(learn_feedforward(jnp.zeros(7), fh, 1.0, lead=2, q_window=3))
    # k = 0 (start edge-padded: g(−1) := g(0)) and k = 1…3 (window inside the data)
    np.testing.assert_allclose(out[:4], [16 / 3, 28 / 3, 56 / 3, 112 / 3], atol=1e-13)
    np.testing.assert_allclose(out, [16 / 3, 28 / 3, 56 / 3, 112 / 3, 160 / 3, 0.0, 0.0], atol=1e-13)


def test_learn_feedforward_last_lead_samples_learn_nothing():
    """Documented contract of ``lead``: the last ``lead`` samples learn nothing — for every Q."""
    rng = np.random.default_rng(4)
    fh = jnp.asarray(rng.normal(size=40) + 2.0)
    ff = jnp.asarray(rng.normal(size=40))
    for lead, q in [(3, 5), (2, 3), (3, 1)]:
        out = np.asarray(learn_feedforward(ff, fh, 0.5, lead=lead, q_window=q))
        np.testing.assert_array_equal(out[-lead:], np.asarray(ff)[-lead:], err_msg=f"lead={lead}, q_window={q}")


# =============================================================================== 9. causal order
def test_closed_loop_step_order_by_hand():
    """Three SISOLoop.step calls recomputed in plain Python (docs/equations.md §4 order), with the input
    saturation active: d̂(k) = T (f_ff(k) + f̂(k)) from the observer state *before* its update is
    what the law uses, and ŷ(k+1) uses the applied (saturated) ΔH(k), not the raw one."""
    T, w0, u_max, d = 0.5, 0.8, 0.1, 0.02
    lam, rho, mu, eta = 1.0, 0.6, 1.0, 1.0
    Ly, Lu = 1, 2
    ctrl = ffdl(Ly, Lu)
    obs = ieso()
    loop = SISOLoop(PaperBenchmark(), ctrl, obs, Environment("step"))  # the loop step itself (no wrappers)
    cp = ctrl.params(lam=lam, rho=rho, mu=mu, eta=eta, u_max=u_max)
    params = loop.params(cp, observer=obs.params(omega0=w0, T=T), env=loop.env.params(amplitude=d, k0=0.0))
    y_ref_next = [0.5, 0.5, 0.5]
    f_ff = [0.01, -0.02, 0.03]
    state = loop.init(params, jax.random.key(0))

    # plain-Python mirror
    y, y_prev, u_prev, dhat_prev = 0.0, 0.0, 0.0, 0.0
    phi1 = [0.0, 1.0, 0.0]
    phi, dH = list(phi1), [0.0, 0.0, 0.0]
    yh, fh = 0.0, 0.0
    saturated_diffs = []
    for k in range(3):
        before = state
        state, out = loop.step(
            params, state, SISOInputs(jnp.int32(k), jnp.asarray(y_ref_next[k]), jnp.asarray(f_ff[k]))
        )
        # d̂(k) from the observer state before its update
        dhat = T * (f_ff[k] + fh)
        assert float(out.dhat) == pytest.approx(T * (f_ff[k] + float(before.observer.f_hat)), abs=1e-15)
        # PG update (docs/equations.md §2)
        dy = y - y_prev
        h2 = sum(v * v for v in dH)
        innov = dy - sum(a * b for a, b in zip(phi, dH)) - dhat_prev
        phi = [a + eta * innov * b / (mu + h2) for a, b in zip(phi, dH)]
        if sum(v * v for v in phi) <= 1e-10 or h2 <= 1e-10 or math.copysign(1, phi[Ly]) != 1.0:
            phi = list(phi1)
        # law (docs/equations.md §3), Ly = 1, Lu = 2: ΔH(k) = [Δy(k), Δu(k), Δu(k−1)]
        du_past = dH[Ly]  # Δu(k−1)
        corr = rho * phi[0] * dy + rho * phi[2] * du_past
        u_raw = u_prev + phi[1] * (rho * (y_ref_next[k] - y - dhat) - corr) / (lam + phi[1] ** 2)
        u = min(u_raw, u_max)
        dH = [dy, u - u_prev, du_past]
        dH_raw = [dy, u_raw - u_prev, du_past]
        # observer correction with e(k) and prediction with the applied ΔH(k)
        e = y - yh
        m = sum(a * b for a, b in zip(phi, dH))
        yh_next = yh + m + T * (f_ff[k] + fh) + T * 2 * w0 * e
        yh_raw = yh + sum(a * b for a, b in zip(phi, dH_raw)) + T * (f_ff[k] + fh) + T * 2 * w0 * e
        fh_next = fh + T * w0 * w0 * e
        # plant
        a_k = 1.0 + math.sin(2 * math.pi * k / 1500)
        y_next = y / (1 + y * y) + u * u + a_k * u + d

        assert u_raw > u_max  # saturation active
        np.testing.assert_allclose(float(out.u), u, atol=1e-15)
        np.testing.assert_allclose(np.asarray(out.phi), phi, atol=1e-14)
        np.testing.assert_allclose(float(out.dhat), dhat, atol=1e-15)
        np.testing.assert_allclose(float(state.controller.dhat_prev), dhat, atol=1e-15)  # d̂(k) kept for §2 at k+1
        np.testing.assert_allclose(np.asarray(state.controller.dH_vec), dH, atol=1e-14)
        np.testing.assert_allclose([float(state.controller.y_prev), float(state.controller.u_prev)], [y, u], atol=1e-15)
        np.testing.assert_allclose(float(out.du), u - u_prev, atol=1e-15)
        np.testing.assert_allclose(float(out.increment), m, atol=1e-14)
        np.testing.assert_allclose(float(out.f_hat), fh, atol=1e-15)
        np.testing.assert_allclose(
            [float(state.observer.y_hat), float(state.observer.f_hat)], [yh_next, fh_next], atol=1e-14
        )
        np.testing.assert_allclose(float(state.plant.y), y_next, atol=1e-14)
        np.testing.assert_allclose(float(out.y_next), y_next, atol=1e-14)
        saturated_diffs.append(abs(yh_raw - yh_next))
        y_prev, y, u_prev, dhat_prev, yh, fh = y, y_next, u, dhat, yh_next, fh_next
    # the saturation changes the prediction: the test distinguishes applied from raw Δu
    assert min(saturated_diffs) > 1e-3, saturated_diffs


# =============================================================================== Gao's ESO and the CFDL-model ESO
def _gao_run(w0: float, T: float, d: float, K: int, b0_true: float = 1.0):
    """Gao's ESO (b0 = 1) on the integrator ``y(k+1) = y(k) + T (b0_true u(k) + d)``, u a sine."""
    from mfacjax.observers import gao_eso

    obs = gao_eso()
    p = obs.params(omega0=w0, T=T, b0=1.0)
    u = 0.3 * np.sin(np.arange(K) / 13.0)

    def body(c, uk):
        s, y = c
        s, o = obs.step(
            p, s, ObserverInputs(y=y, pg_increment=jnp.zeros(()), du=jnp.zeros(()), f_ff=jnp.zeros(()), u=uk)
        )
        return (s, y + T * (b0_true * uk + d)), o.f_hat

    return np.asarray(jax.lax.scan(body, (obs.init(p, 0.0), jnp.zeros(())), jnp.asarray(u))[1])


@pytest.mark.parametrize("T,w0", [(0.1, 0.5), (0.1, 2.0), (1.0, 0.5)])
def test_gao_eso_estimates_a_constant_input_disturbance(T, w0):
    """f̂ → d within 1 % of d after ``10/(Tω0)`` samples (the double pole at 1 − Tω0, as for the
    IESO above); the input u(k) itself is not mistaken for disturbance (model ``T b0 u``)."""
    d = 0.04
    n = math.ceil(10.0 / (T * w0))
    f = _gao_run(w0, T, d, 2 * n)
    assert np.all(np.abs(f[n:] - d) < 0.01 * d), np.max(np.abs(f[n:] - d))
    # a model input gain off by 20 %: the unmodelled 0.2 u(k) appears in f̂ (so the test can fail)
    f_bad = _gao_run(w0, T, d, 2 * n, b0_true=1.2)
    assert np.max(np.abs(f_bad[n:] - d)) > 0.1 * d


def test_cfdl_model_eso_keeps_its_name_and_the_old_alias():
    from mfacjax.observers import cfdl_model_eso, gao_eso, linear_eso

    assert linear_eso is cfdl_model_eso and cfdl_model_eso() == ESO(model="nominal")
    assert cfdl_model_eso().name == "CFDL-model ESO" and gao_eso().name == "Gao ESO" and ieso().name == "IESO"
    with pytest.raises(ValueError, match="needs the applied input"):
        gao_eso().step(
            gao_eso().params(),
            gao_eso().init(gao_eso().params()),
            ObserverInputs(y=jnp.zeros(()), pg_increment=jnp.zeros(()), du=jnp.zeros(()), f_ff=jnp.zeros(())),
        )


# ===================================================== κ: the estimate applied outside the law (docs/equations.md §3.1)
def _channel_run(kappa, observer, K=120, d=0.05, limit=math.inf):
    """A channel (FFDL(1,1), φ̂ frozen at the true (1, T)) on ``y(k+1) = y(k) + T(u(k) + d)`` (the
    integrator has the data model Δy(k+1) = Δy(k) + T Δu(k)), reference 0."""
    from mfacjax.loops.channel import Channel, ChannelInputs

    T = 0.1
    ch = Channel(ffdl(1, 1), observer)
    cp = ch.controller.params(
        lam=0.3, rho=(1.0, 0.05), mu=1e30, eps=1e-300, phi1=jnp.asarray([1.0, T]), u_min=-limit, u_max=limit
    )
    op = observer.params(omega0=2.0, T=T, b0=1.0 if observer.model == "gao" else T)
    p = ch.params(cp, op, kappa=kappa)

    def body(c, _):
        s, y = c
        s, o = ch.step(p, s, ChannelInputs(y, jnp.zeros(()), jnp.zeros(())))
        return (s, y + T * (o.u + d)), (y, o.u, o.dhat)

    return p, [np.asarray(x) for x in jax.lax.scan(body, (ch.init(p, 0.0), jnp.zeros(())), None, length=K)[1]]


def test_kappa_zero_is_the_paper_channel_and_one_cancels_the_disturbance():
    from mfacjax.observers import gao_eso

    for obs in (ieso(), gao_eso()):
        p0, none = _channel_run(None, obs)
        assert p0.kappa is None
        _, zero = _channel_run(0.0, obs)
        for a, b in zip(none, zero):
            assert np.array_equal(a, b)
    # κ = 1 with Gao's ESO: u = u0 − f̂/b0 cancels the input disturbance d = 0.05, so y stays
    # nearer 0 than through the law's integral action alone (measured: max|y| 0.032 against 0.074)
    _, (y0, _, _) = _channel_run(0.0, gao_eso())
    _, (y1, u1, dh1) = _channel_run(1.0, gao_eso())
    assert np.max(np.abs(y1)) < 0.5 * np.max(np.abs(y0)) and np.sum(np.abs(y1)) < 0.6 * np.sum(np.abs(y0))
    np.testing.assert_allclose(u1[-20:], -0.05, atol=0.01)  # the applied input holds −d
    # the cancellation obeys the controller's limits
    _, (_, u_lim, _) = _channel_run(1.0, gao_eso(), limit=0.02)
    assert np.max(np.abs(u_lim)) <= 0.02 + 1e-15


def test_kappa_validated():
    from mfacjax.loops.channel import Channel

    with pytest.raises(ValueError, match="kappa needs an observer"):
        Channel(ffdl(1, 1)).params(kappa=0.5)
    with pytest.raises(ValueError, match=r"kappa must lie in \[0, 1\]"):
        Channel(ffdl(1, 1), ieso()).params(kappa=1.5)
