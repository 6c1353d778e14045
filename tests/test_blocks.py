"""The block protocol and the generic drivers (issue: composable blocks).

* the paper benchmark trajectories are unchanged by the redesign (pinned before it, float64);
* a block defined here, outside the package, runs through ``simulate`` and ``run_trials``;
* a PID and a two-loop decentralised loop run through the same drivers, batched and
  differentiated (grad vs central differences);
* tuning picks gains by path in the two-loop loop, compiles once, stays inside the ranges;
* one status code per failure kind.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from mfacjax import constraints as C
from mfacjax import tuning
from mfacjax.base import Status
from mfacjax.controllers import PID, cfdl, ffdl, pfdl
from mfacjax.environment import Environment
from mfacjax.loops import Channel, DecentralizedLoop, Guard, LostTracking, Metrics, siso
from mfacjax.loops.decentralized import effort, errors, inputs_of
from mfacjax.observers import ieso, linear_eso
from mfacjax.plants import PaperBenchmark, PlantInputs
from mfacjax.references import paper_reference
from mfacjax.sim import METRICS_ONLY, NEVER, SaveAt, rollout, run_trials, seed_keys, simulate

DATA = Path(__file__).parent / "data"


# ----------------------------------------------------------------------------- pinned
@pytest.mark.parametrize("name, ctrl", [("cfdl", cfdl()), ("pfdl", pfdl(3)), ("ffdl", ffdl(3, 3))])
def test_paper_benchmark_trajectories_unchanged(name, ctrl):
    """Values computed with the code before the redesign (tests/data, float64): equal to 1e-12."""
    ref = np.load(DATA / "paper_benchmark_float64.npz")
    loop = siso(PaperBenchmark(), ctrl)
    p = loop.params(ctrl.params(lam=1.0, rho=0.6, mu=1.0, eta=1.0, eps=1e-5, dtype=jnp.float64))
    r = simulate(loop, p, seed_keys(0, 1), loop.inputs(jnp.asarray(paper_reference(700))))
    np.testing.assert_allclose(np.asarray(loop.y_record(r.trajectory))[0], ref[f"y_{name}"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(r.trajectory.u[0]), ref[f"u_{name}"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(r.trajectory.phi[0]), ref[f"phi_{name}"], rtol=0, atol=1e-12)
    assert abs(float(r.metrics["rmse"][0]) - float(ref[f"rmse_{name}"])) < 1e-12


@pytest.mark.parametrize("name", ["ieso", "eso"])
def test_observer_trials_unchanged(name):
    # Pinned from ed3ba58 like the benchmark above; re-pinned once when the per-step noise moved
    # from threefry fold_in draws to mfacjax.rng's counter stream (the noise-free pins unchanged).
    ref = np.load(DATA / "observer_trials_float64.npz")
    obs, op = (ieso(), dict(omega0=0.5, gamma=0.5)) if name == "ieso" else (linear_eso(), dict(omega0=0.5, b0=1.0))
    env = Environment("sine", noise=True)
    c = ffdl(3, 3)
    loop = siso(PaperBenchmark(), c, obs, env)
    p = loop.params(c.params(dtype=jnp.float64), observer=obs.params(dtype=jnp.float64, **op),
                    env=env.params(noise_std=1e-3, amplitude=0.05, period=60.0, dtype=jnp.float64))
    tr = run_trials(loop, p, seed_keys(3, 2), loop.inputs(jnp.asarray(paper_reference(700))), 3, learner=loop.learner(),
                    save=SaveAt(fn=_y_dhat))
    np.testing.assert_allclose(np.asarray(tr.metrics["rmse"]), ref[f"rmse_trials_{name}"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(tr.last.trajectory[0]), ref[f"y_last_{name}"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(tr.last.trajectory[1]), ref[f"dhat_last_{name}"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(tr.learned[0]), ref[f"f_ff_{name}"], rtol=0, atol=1e-12)


def _y_dhat(o):
    return (o.y, o.dhat)


# ----------------------------------------------------------------------------- a block from outside
class LeakyParams(NamedTuple):
    a: jax.Array
    b: jax.Array

    def constraints(self):
        return {"a": C.Interval(-1.0, 1.0), "b": C.positive()}


class LeakyState(NamedTuple):
    y: jax.Array


@dataclasses.dataclass(frozen=True)
class Leaky:
    """A first-order plant y(k+1) = a y(k) + b u(k) + d(k), written against the protocol only."""

    def params(self, a=0.7, b=0.5, dtype=None):
        dt = jnp.result_type(float) if dtype is None else dtype
        return C.validate(LeakyParams(jnp.asarray(a, dt), jnp.asarray(b, dt)))

    def init(self, params, y0=0.0):
        return LeakyState(jnp.zeros((), params.a.dtype) + y0)

    def output(self, params, state):
        return state.y

    def step(self, params, state, inputs: PlantInputs):
        y = params.a * state.y + params.b * inputs.u + inputs.d
        return LeakyState(y), y


class ConstantLearner(NamedTuple):
    """A learner of our own: adds the mean tracking error of a trial to the next trial's reference."""

    gain: float = 0.5

    def init(self, params, xs):
        return jnp.zeros((), xs.y_ref_next.dtype)

    def apply(self, state, params, xs):
        return params, xs._replace(y_ref_next=xs.y_ref_next + state)

    def save(self, out):
        return out.e

    def update(self, state, params, recorded):
        return state + self.gain * jnp.mean(recorded)


def test_outside_block_runs_through_simulate_and_run_trials():
    loop = siso(Leaky(), cfdl(), env=Environment(noise=True))
    p = loop.params(cfdl().params(lam=0.5, rho=0.8), env=loop.env.params(noise_std=1e-3))
    y_ref = jnp.full((201,), 1.0)
    r = simulate(loop, p, seed_keys(0, 4), loop.inputs(y_ref))
    assert r.trajectory.y.shape == (4, 200) and bool(jnp.all(r.valid))
    assert float(jnp.mean(jnp.abs(r.trajectory.e[:, -50:]))) < 0.02  # it tracks
    tr = run_trials(loop, p, seed_keys(0, 3), loop.inputs(y_ref), 3, learner=ConstantLearner())
    assert tr.metrics["rmse"].shape == (3, 3) and bool(jnp.all(tr.valid))
    assert float(jnp.abs(tr.learned).max()) > 0  # the learner saw every trial


# ----------------------------------------------------------------------------- PID
def test_pid_incremental_form_by_hand():
    pid = PID()
    p = pid.params(kp=0.4, ki=0.2, kd=0.3, T=0.5, tf=0.25)
    s = pid.init(p)
    from mfacjax.controllers import MFACInputs

    s, o = pid.step(p, s, MFACInputs(jnp.asarray(0.0), jnp.asarray(1.0), jnp.asarray(0.0)))
    # first step: e(−1) = e(0) = 1, y(−1) = y(0): u = Ki T e = 0.2·0.5·1
    assert abs(float(o.u) - 0.1) < 1e-15
    s, o = pid.step(p, s, MFACInputs(jnp.asarray(0.2), jnp.asarray(1.0), jnp.asarray(0.0)))
    a = 0.25 / 0.75
    d1 = -0.3 * (1 - a) / 0.5 * 0.2
    u1 = 0.1 + 0.4 * (0.8 - 1.0) + 0.2 * 0.5 * 0.8 + d1
    assert abs(float(o.u) - u1) < 1e-15


def test_pid_limits_shared_with_mfac_and_no_windup():
    loop = siso(PaperBenchmark(), PID())
    p = loop.params(PID().params(kp=0.3, ki=0.4, u_min=-0.05, u_max=0.05, du_max=0.01))
    r = rollout(loop, p, jax.random.key(0), loop.inputs(jnp.asarray(paper_reference(300))))
    u = np.asarray(r.trajectory.u)
    assert u.max() <= 0.05 + 1e-15 and u.min() >= -0.05 - 1e-15
    assert np.abs(np.diff(np.concatenate([[0.0], u]))).max() <= 0.01 + 1e-15
    # anti-windup: once the error changes sign the input leaves the bound at once (velocity form)
    assert (np.abs(u) < 0.05 - 1e-9).sum() > 50


def _central(f, x, h=1e-6):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_pid_batched_and_differentiable():
    loop = siso(PaperBenchmark(), PID(), env=Environment(noise=True))
    xs = loop.inputs(jnp.asarray(paper_reference(150)))
    keys = seed_keys(1, 8)

    def cost(kp):
        p = loop.params(PID().params(kp=kp, ki=0.3), env=loop.env.params(noise_std=1e-3))
        return simulate(loop, p, keys, xs, save=METRICS_ONLY).valid_mean("rmse")

    g = jax.grad(cost)(jnp.asarray(0.3))
    fd = _central(cost, 0.3)
    assert math.isfinite(float(g)) and abs(float(g) - fd) < 1e-6 * max(1.0, abs(fd))


# ----------------------------------------------------------------------------- two loops
class CoupledParams(NamedTuple):
    c: jax.Array

    def constraints(self):
        return {"c": C.Interval(-0.5, 0.5)}


@dataclasses.dataclass(frozen=True)
class Coupled:
    """Two outputs: an angle y1 (wrapping) and y2, coupled through c:
    y1(k+1) = y1 + 0.5 u1 + c u2,  y2(k+1) = 0.6 y2 + 0.8 u2 + c sin(y1)."""

    def params(self, c=0.2, dtype=None):
        dt = jnp.result_type(float) if dtype is None else dtype
        return C.validate(CoupledParams(jnp.asarray(c, dt)))

    def init(self, params):
        z = jnp.zeros((), params.c.dtype)
        return (z, z)

    def output(self, params, state):
        return jnp.stack(state)

    def step(self, params, state, inputs):
        u, k = inputs
        y1, y2 = state
        n1 = y1 + 0.5 * u[0] + params.c * u[1]
        n2 = 0.6 * y2 + 0.8 * u[1] + params.c * jnp.sin(y1)
        return (n1, n2), jnp.stack([n1, n2])


def _two_loop():
    inner = DecentralizedLoop(Coupled(), (("heading", Channel(cfdl(wrap_angle=True))), ("depth", Channel(ffdl(1, 2), ieso()))))
    return Guard(Metrics(inner, error=errors, effort=effort, names=("heading", "depth")), output=_y_next, input=inputs_of, bound=1e3)


def _y_next(out):
    return out.y_next


def _two_loop_case(K=120):
    loop = _two_loop()
    p = loop.params(noise_std={"heading": 1e-3, "depth": 1e-3})
    k = np.arange(K + 1)
    xs = loop.inputs({"heading": 0.8 * np.sin(k / 15.0), "depth": 0.5 * np.sign(np.sin(k / 40.0))})
    return loop, p, xs


def test_two_loop_runs_batched_with_per_channel_metrics():
    loop, p, xs = _two_loop_case()
    r = simulate(loop, p, seed_keys(0, 6), xs)
    assert bool(jnp.all(r.valid))
    for n in ("heading", "depth"):
        assert r.metrics[f"{n}_rmse"].shape == (6,)
        assert float(jnp.mean(r.metrics[f"{n}_rmse"])) < 0.35
    # the heading channel wraps: a reference through ±π gives no 2π jump in its error
    assert float(jnp.max(jnp.abs(r.trajectory.e["heading"]))) < math.pi


@pytest.mark.parametrize("path", [("heading", "controller", "lam"), pytest.param(("depth", "observer", "omega0"), marks=pytest.mark.slow),
                                  pytest.param(("plant", "c"), marks=pytest.mark.slow)])
def test_two_loop_grad_matches_central_differences(path):
    loop, p, xs = _two_loop_case(80)
    keys = seed_keys(2, 4)
    x0 = float(tuning.get(p, path))

    def cost(x):
        q = tuning.set(p, path, x)
        r = simulate(loop, q, keys, xs, save=METRICS_ONLY)
        return jnp.mean(r.metrics["heading_ise"] + r.metrics["depth_ise"])

    g = float(jax.grad(cost)(jnp.asarray(x0)))
    fd = _central(cost, x0, 1e-6)
    assert math.isfinite(g) and g != 0.0
    assert abs(g - fd) <= 1e-5 * max(1.0, abs(fd)), (g, fd)


def test_tuning_by_path_compiles_once_and_stays_in_range():
    loop, p, xs = _two_loop_case(80)
    keys = seed_keys(3, 4)
    traces = []

    def cost(q):
        traces.append(1)
        r = simulate(loop, q, keys, xs, save=METRICS_ONLY, checkpoint=True)
        return jnp.mean(r.metrics["heading_ise"] + r.metrics["depth_ise"])

    paths = [("heading", "controller", "lam"), ("depth", "observer", "omega0")]
    res = tuning.tune(cost, p, paths, optimizer=optax.adam(0.5), steps=6)
    assert len(traces) == 2  # the jitted update traced once, the final evaluation once
    assert res.history[-1] < res.history[0]
    lam = res.gains["heading.controller.lam"]
    w0 = res.gains["depth.observer.omega0"]
    assert lam.shape == (7,) and np.all(lam > 0)
    T = float(p["depth"].observer.T)
    assert np.all((w0 > 0) & (w0 < 2.0 / T))
    assert not np.allclose(lam, lam[0]) and not np.allclose(w0, w0[0])


def test_tuning_paths_are_checked_by_name():
    loop, p, _ = _two_loop_case(10)
    with pytest.raises(ValueError, match="unknown parameter path 'heading.controller.lamda'"):
        tuning.unconstrain(p, [("heading", "controller", "lamda")])
    with pytest.raises(ValueError, match="has no declared range"):
        tuning.unconstrain(p, [("heading", "controller", "limits", "u_min")])
    found = tuning.tunable_paths(p, lambda path: path[-1] == "lam")
    assert found == [("heading", "controller", "lam"), ("depth", "controller", "lam")]


# ----------------------------------------------------------------------------- status codes
def _bench(ctrl=None, **kw):
    ctrl = ctrl or cfdl()
    return siso(PaperBenchmark(), ctrl, **kw), ctrl


def test_status_bound_exceeded():
    loop, ctrl = _bench(y_bound=0.2)
    r = rollout(loop, loop.params(ctrl.params()), jax.random.key(0), loop.inputs(jnp.asarray(paper_reference(200))))
    assert int(r.status) == Status.BOUND_EXCEEDED and 0 < int(r.k_fail) < 200
    assert np.all(np.isfinite(np.asarray(r.trajectory.y)))
    # frozen at the last valid state: the output stays at its last valid value
    y = np.asarray(r.trajectory.y)
    assert np.all(y[int(r.k_fail):] == y[int(r.k_fail) - 1]) and abs(y[int(r.k_fail) - 1]) <= 0.2


def test_status_nonfinite_output():
    """A finite input (PID, u(0) = Ki T e = 2) drives a plant of gain 1e308 to inf."""
    loop = siso(Leaky(), PID(), y_bound=math.inf)
    p = loop.params(PID().params(kp=0.0, ki=2.0), plant=Leaky().params(b=1e308, dtype=jnp.float64))
    r = rollout(loop, p, jax.random.key(0), loop.inputs(jnp.full((30,), 1.0)))
    assert int(r.status) == Status.NONFINITE_OUTPUT and int(r.k_fail) == 1
    assert np.all(np.isfinite(np.asarray(r.trajectory.y)))


class BrokenOut(NamedTuple):
    u: jax.Array
    du: jax.Array


@dataclasses.dataclass(frozen=True)
class Broken:
    """A controller that returns u = log(y* − 2): NaN for y* < 2 (a stand-in for a bad law)."""

    def params(self, dtype=None):
        return LeakyParams(jnp.asarray(0.0), jnp.asarray(1.0))

    def init(self, params):
        return jnp.zeros(())

    def step(self, params, state, inputs):
        u = jnp.where(inputs.y_ref_next < 0.5, 0.0, jnp.log(inputs.y_ref_next - 2.0))
        return u, BrokenOut(u=u, du=u - state)


def test_status_nonfinite_input():
    loop = siso(Leaky(), Broken())
    p = loop.params(Broken().params())
    y_ref = jnp.concatenate([jnp.zeros(5), jnp.ones(20)])
    r = rollout(loop, p, jax.random.key(0), loop.inputs(y_ref))
    assert int(r.status) == Status.NONFINITE_INPUT and int(r.k_fail) == 5  # u(4) = log(−1)
    assert np.all(np.isfinite(np.asarray(r.trajectory.y)))


def test_status_lost_tracking_and_valid_run_never_fails():
    loop, ctrl = _bench(pfdl(3), tracking=LostTracking(threshold=0.5, window=50, patience=50))
    xs = loop.inputs(jnp.asarray(paper_reference(1500)))
    r = simulate(loop, loop.params(pfdl(3).params(lam=1.0, rho=0.6)), seed_keys(0, 2), xs, save=METRICS_ONLY)
    assert np.all(np.asarray(r.status) == Status.LOST_TRACKING)
    r = simulate(loop, loop.params(pfdl(3).params()), seed_keys(0, 2), loop.inputs(jnp.asarray(paper_reference(700))), save=METRICS_ONLY)
    assert np.all(np.asarray(r.status) == Status.OK) and np.all(np.asarray(r.k_fail) == NEVER)


def test_run_invalid_at_step_one_has_no_rmse():
    loop, ctrl = _bench(y_bound=1e-12)
    p = loop.params(ctrl.params(phi_p1=5.0))
    y_ref = jnp.full((20,), 0.5)
    r = simulate(loop, p, seed_keys(0, 2), loop.inputs(y_ref), save=METRICS_ONLY)
    assert np.all(np.asarray(r.k_fail) == 1)
    assert np.all(np.isnan(np.asarray(r.metrics["rmse"])))
    s = r.summary()
    assert math.isnan(s["rmse"]["mean"]) and s["failed"] == 2 and s["failures"]["bound_exceeded"] == 2


def test_single_run_equals_same_key_in_batch_float64():
    """A run alone and inside a batch agree exactly in float64 (XLA's FMA contraction can differ
    between the two layouts in float32 by rounding only: documented in the README)."""
    loop, ctrl = _bench(ffdl(3, 3), env=Environment(noise=True))
    p = loop.params(ctrl.params(), env=loop.env.params(noise_std=1e-3))
    xs = loop.inputs(jnp.asarray(paper_reference(300)))
    keys = seed_keys(5, 16)
    batch = simulate(loop, p, keys, xs, save=METRICS_ONLY)
    one = simulate(loop, p, keys[3:4], xs, save=METRICS_ONLY)
    np.testing.assert_allclose(float(one.metrics["rmse"][0]), float(batch.metrics["rmse"][3]), rtol=1e-12)
