"""Bad configurations refused by name before any work (issue 29, item 6): each case a user found,
with the message that names the argument and what is allowed."""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import constraints as C
from mfacjax import tuning
from mfacjax.controllers import MFAC, PID
from mfacjax.environment import Environment
from mfacjax.loops import siso
from mfacjax.loops.wrappers import Metrics
from mfacjax.observers import ESO, GAINS_TABLE, LIMITER_TABLE, MODEL_TABLE, cfdl_model_eso, gao_eso, ieso
from mfacjax.plants import PaperBenchmark
from mfacjax.protocol import ProtocolError
from mfacjax.references import paper_reference
from mfacjax.sim import METRICS_ONLY, rollout, seed_keys, simulate
from mfacjax.sim.montecarlo import MIN_CI_SEEDS, FewSeedsWarning, check_ci_seeds

K = 12


def _setup(**kw):
    loop = siso(PaperBenchmark(), MFAC(), **kw)
    return loop, loop.params(), loop.inputs(jnp.asarray(paper_reference(K)))


# ----------------------------------------------------------------------------- sample period
@pytest.mark.parametrize("T", [-0.1, 0.0, math.nan, math.inf, -math.inf])
def test_siso_sample_period_refused_by_name(T):
    with pytest.raises(ValueError, match=r"T \(sample period \[s\]\) must lie in \(0, inf\)"):
        siso(PaperBenchmark(), MFAC(), T=T)
    with pytest.raises(ValueError, match=r"T \(sample period \[s\]\)"):
        Metrics(object(), T=T)


def test_siso_sample_period_not_a_number_refused():
    with pytest.raises(TypeError, match="T .*must be a number"):
        siso(PaperBenchmark(), MFAC(), T="1")


def test_siso_positive_sample_period_scales_ise():
    loop1, p, xs = _setup(T=1.0)
    loop2, _, _ = _setup(T=0.5)
    a = simulate(loop1, p, seed_keys(0, 2), xs, save=METRICS_ONLY).metrics["ise"]
    b = simulate(loop2, p, seed_keys(0, 2), xs, save=METRICS_ONLY).metrics["ise"]
    assert np.all(np.asarray(a) > 0)
    np.testing.assert_allclose(np.asarray(b), 0.5 * np.asarray(a), rtol=1e-6)


# ----------------------------------------------------------------------------- raw arrays into the drivers
def test_raw_array_as_xs_refused_naming_xs():
    loop, p, _ = _setup()
    with pytest.raises(
        TypeError, match=r"^xs must be the loop's per-step inputs.*loop\.inputs\(y_ref\).*raw ndarray of shape \(3,\)"
    ):
        simulate(loop, p, seed_keys(0, 2), np.zeros(3))
    with pytest.raises(TypeError, match=r"^xs must be"):
        rollout(loop, p, jax.random.key(0), np.zeros(3))


def test_raw_array_as_params_refused_naming_params():
    loop, _, xs = _setup()
    with pytest.raises(TypeError, match=r"^params must be the loop's parameter tree.*raw ndarray"):
        simulate(loop, np.zeros(3), seed_keys(0, 2), xs)
    with pytest.raises(TypeError, match=r"^params must be"):
        rollout(loop, np.zeros(3), jax.random.key(0), xs)


def test_string_leaf_refused_naming_the_leaf():
    loop, p, xs = _setup()
    bad = p._replace(controller=p.controller._replace(lam="1.0"))
    with pytest.raises(TypeError, match=r"params\.controller\.lam"):
        simulate(loop, bad, seed_keys(0, 2), xs)


def test_raw_array_as_keys_refused_naming_keys():
    loop, p, xs = _setup()
    with pytest.raises(ValueError, match="keys must be a typed PRNG key array"):
        simulate(loop, p, np.zeros(2), xs)


# ----------------------------------------------------------------------------- tuning.set
@pytest.mark.parametrize("path,value,match", [
    ("controller.lam", -1.0, r"controller\.lam must lie in \(0, inf\)"),
    ("controller.lam", math.nan, r"controller\.lam: the value must be finite"),
    ("controller.rho", (0.5, 1.5, 0.5), r"controller\.rho: expected one number, got 3 value\(s\)"),
    ("controller.rho.*", 1.5, r"controller\.rho\.\* must lie in \(0, 1\]"),
    ("controller.pg.eta", 0.0, r"controller\.pg\.eta must lie in \(0, 1\]"),
    ("env.noise_std", -0.1, r"env\.noise_std must lie in \[0, inf\)"),
])
def test_tuning_set_checks_the_declared_range(path, value, match):
    loop, p, _ = _setup()
    with pytest.raises(ValueError, match=match):
        tuning.set(p, path, value)


def test_tuning_set_range_that_depends_on_another_field():
    loop = siso(PaperBenchmark(), MFAC(), ieso())
    p = loop.params()
    with pytest.raises(ValueError, match=r"observer\.omega0 must lie in \(0, 0\.2\)"):
        tuning.set(p, "observer.T", 10.0)  # ω0 = 0.5 is no longer < 2/T


def test_tuning_set_unknown_path_and_bad_type_named():
    _, p, _ = _setup()
    with pytest.raises(ValueError, match="unknown .*path 'controller.lamx'.*did you mean 'controller.lam'"):
        tuning.set(p, "controller.lamx", 1.0)
    with pytest.raises(ValueError, match="controller.lam: expected a number"):
        tuning.set(p, "controller.lam", "big")


def test_tuning_set_in_range_and_traced_values_pass():
    _, p, _ = _setup()
    assert float(tuning.set(p, "controller.lam", jnp.float32(3.0)).controller.lam) == 3.0
    # under grad the value is a tracer: not checked (as every params constructor)
    g = jax.grad(lambda x: tuning.set(p, "controller.lam", x).controller.lam * 2.0)(jnp.float32(-1.0))
    assert float(g) == 2.0


# ----------------------------------------------------------------------------- observer on a PID
@pytest.mark.parametrize("build", [lambda: siso(PaperBenchmark(), PID(), ieso()),
                                   lambda: siso(PaperBenchmark(), PID(), ESO(model="pg"))])
def test_ieso_on_a_pid_refused_at_construction_with_current_names(build):
    with pytest.raises(ValueError) as e:
        build()
    msg = str(e.value)
    assert "observer=ieso()" in msg and "PID" in msg
    assert "cfdl_model_eso()" in msg and "gao_eso()" in msg
    assert "linear_eso" not in msg


@pytest.mark.parametrize("obs", [cfdl_model_eso(), gao_eso()])
def test_other_esos_on_a_pid_build(obs):
    siso(PaperBenchmark(), PID(), obs)


# ----------------------------------------------------------------------------- environment blocks
class _WaveParams(NamedTuple):
    amplitude: jax.Array
    period: jax.Array


class _OnlyD(NamedTuple):
    d: jax.Array


class _WaveOut(NamedTuple):
    d: jax.Array  # output disturbance d(k)
    v: jax.Array  # measurement noise v(k)


@dataclasses.dataclass(frozen=True)
class RandomPhaseWave:
    """A user environment: ``d(k) = A sin(2πk/P + φ)``, ``φ`` drawn per run from the key."""

    def params(self, amplitude=0.1, period=50.0, dtype=None):
        dt = jnp.result_type(float) if dtype is None else dtype
        return _WaveParams(jnp.asarray(amplitude, dt), jnp.asarray(period, dt))

    def init(self, params, key):
        return jax.random.uniform(key, (), params.amplitude.dtype, 0.0, 2.0 * math.pi)

    def step(self, params, state, k):
        d = params.amplitude * jnp.sin(2.0 * jnp.pi * k.astype(state.dtype) / params.period + state)
        return state, _WaveOut(d, jnp.zeros_like(d))


@dataclasses.dataclass(frozen=True)
class _NoNoiseWave(RandomPhaseWave):
    def step(self, params, state, k):  # forgets the measurement noise v the loop reads
        return state, _OnlyD(params.amplitude * jnp.sin(k.astype(state.dtype) + state))


@dataclasses.dataclass(frozen=True)
class _GrowingState(RandomPhaseWave):
    def step(self, params, state, k):
        return jnp.stack([state, state]), _WaveOut(state, state)


@dataclasses.dataclass(frozen=True)
class _NoStep:
    def params(self, dtype=None):
        return ()

    def init(self, params, key):
        return ()


def test_a_conforming_environment_block_runs():
    loop = siso(PaperBenchmark(), MFAC(), env=RandomPhaseWave())
    p = loop.params()
    xs = loop.inputs(jnp.asarray(paper_reference(K)))
    r = simulate(loop, p, seed_keys(0, 3), xs, save=METRICS_ONLY)
    ise = np.asarray(r.metrics["ise"])
    assert np.all(np.isfinite(ise)) and len(set(ise.tolist())) == 3  # the phase differs per seed


@pytest.mark.parametrize("env,match", [
    (_NoNoiseWave(), r"environment _NoNoiseWave\.step outputs lack the field `v`"),
    (_GrowingState(), r"environment _GrowingState\.step returns state leaf"),
    (_NoStep(), r"environment _NoStep has no method `step`"),
])
def test_environment_blocks_checked_at_loop_build(env, match):
    with pytest.raises(ProtocolError, match=match):
        siso(PaperBenchmark(), MFAC(), env=env)


def test_the_builtin_environment_passes_the_check():
    for d in ("none", "step", "sine", "random_walk"):
        siso(PaperBenchmark(), MFAC(), env=Environment(d, noise=True))


# ----------------------------------------------------------------------------- seeds for a CI
def test_seeds_for_a_confidence_interval():
    with pytest.raises(ValueError, match="test_seeds must be an integer >= 2 for a confidence interval"):
        check_ci_seeds("test_seeds", 1)
    with pytest.raises(TypeError, match="test_seeds must be an integer"):
        check_ci_seeds("test_seeds", 3.0)
    for n in (2, 3, MIN_CI_SEEDS - 1):
        with pytest.warns(
            FewSeedsWarning, match=f"test_seeds={n}: a confidence interval over fewer than {MIN_CI_SEEDS}"
        ):
            assert check_ci_seeds("test_seeds", n) == n
    with warnings.catch_warnings():
        warnings.simplefilter("error", FewSeedsWarning)
        assert check_ci_seeds("test_seeds", MIN_CI_SEEDS) == MIN_CI_SEEDS


def test_t_interval_warns_on_few_samples():
    from mfacjax import stats

    with pytest.warns(FewSeedsWarning, match="n=4"):
        m, lo, hi = stats.t_interval([1.0, 2.0, 3.0, 4.0])
    assert lo < m < hi
    with warnings.catch_warnings():
        warnings.simplefilter("error", FewSeedsWarning)
        stats.t_interval(np.arange(12.0))


# ----------------------------------------------------------------------------- floors
def test_positive_gain_floor_is_scale_aware():
    c = C.positive()
    for x in (1e-5, 1e-7, 1e-9, 1e-12):  # the former absolute floor 1e-6 lifted the last three
        back = float(c.forward(c.inverse(jnp.float32(x))))
        assert back == pytest.approx(x, rel=1e-4), (x, back)
    # a value put on the floor warns (concrete values)
    with pytest.warns(C.FloorWarning, match=r"reached the floor .* open lower bound 0"):
        c.forward(jnp.float32(-200.0))
    # relative to the bound: (1, inf) keeps the least float step above 1
    x = float(C.Interval(1.0, math.inf).forward(jnp.float32(-30.0)))
    assert x > 1.0


def test_no_floor_warning_inside_the_range():
    c = C.positive()
    with warnings.catch_warnings():
        warnings.simplefilter("error", C.FloorWarning)
        c.forward(jnp.linspace(-20.0, 20.0, 41))
        c.inverse(jnp.asarray([1e-8, 1.0, 1e3]))


# ----------------------------------------------------------------------------- ESO variant tables
def test_eso_variants_come_from_the_tables():
    for m in MODEL_TABLE:
        for g in GAINS_TABLE:
            for lim in LIMITER_TABLE:
                e = ESO(model=m, gains=g, limiter=lim)
                assert e._model is MODEL_TABLE[m] and e._gains is GAINS_TABLE[g] and e._limit is LIMITER_TABLE[lim]
                assert e.name == MODEL_TABLE[m].label
    assert ESO() == ESO() and hash(ESO()) == hash(ESO())  # resolution does not change equality


@pytest.mark.parametrize(
    "field,value", [("model", "luenberger"), ("gains", "fast"), ("limiter", "none"), ("model", None)]
)
def test_eso_unknown_names_refused_with_the_allowed_list(field, value):
    table = {"model": MODEL_TABLE, "gains": GAINS_TABLE, "limiter": LIMITER_TABLE}[field]
    import re

    with pytest.raises(ValueError, match=re.escape(f"ESO {field} must be one of {tuple(table)!r}")):
        ESO(**{field: value})


def test_eso_step_has_no_string_branch():
    import ast
    import inspect
    import textwrap

    src = textwrap.dedent(inspect.getsource(ESO.step))
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.Compare):
            consts = [c for c in ast.walk(node) if isinstance(c, ast.Constant) and isinstance(c.value, str)]
            assert not consts, f"ESO.step compares against a string: {ast.unparse(node)}"


def test_eso_b0_must_be_finite():
    with pytest.raises(ValueError, match="b0 must lie in"):
        cfdl_model_eso().params(b0=math.nan)


@dataclasses.dataclass(frozen=True)
class _OceanWithoutSensors:
    """A user's ocean that forgot ``measure`` (the autopilot reads its sensors through it)."""

    def params(self, *, sample_time=0.1, dtype=None):
        return ()

    def init(self, params, key):
        return ()

    def step(self, params, state, inputs):
        return state, ()


def test_the_autopilot_checks_its_ocean_at_build():
    from mfacjax.ocean import Ocean
    from mfacjax.scenarios.lv2_controllers import build_autopilot

    with pytest.raises(ProtocolError, match="ocean _OceanWithoutSensors has no method `measure`"):
        build_autopilot("pid", ocean=_OceanWithoutSensors())
    build_autopilot("pid", ocean=Ocean(n_waves=4))


# ----------------------------------------------------------------------------- non-numeric values and switches
@pytest.mark.parametrize("make,arg", [
    (lambda v: PID().params(kp=v), "kp"), (lambda v: PID().params(du_max=v), "du_max"),
    (lambda v: MFAC(1, 1).params(lam=v), "lam"), (lambda v: MFAC(1, 1).params(eta=v), "eta"),
    (lambda v: MFAC(1, 1).params(rho=v), "rho"), (lambda v: ieso().params(omega0=v), "omega0"),
    (lambda v: Environment("sine").params(period=v), "period"), (lambda v: PaperBenchmark().params(a_amp=v), "a_amp"),
])
@pytest.mark.parametrize("value", ["0.5", None, object()])
def test_non_numeric_parameter_values_refused_by_name(make, arg, value):
    with pytest.raises(TypeError, match=rf"^{arg} must be a real number"):
        make(value)


def test_phi_p1_must_be_a_scalar():
    with pytest.raises(ValueError, match="phi_p1 must be a scalar"):
        MFAC(1, 1).params(phi_p1=np.ones(3))


@pytest.mark.parametrize(
    "make,arg",
    [
        (lambda v: PID(wrap_angle=v), "wrap_angle"),
        (lambda v: MFAC(wrap_angle=v), "wrap_angle"),
        (lambda v: MFAC(excitation_reset=v), "excitation_reset"),
        (lambda v: Environment(noise=v), "noise"),
        (lambda v: ESO(wrap_angle=v), "wrap_angle"),
    ],
)
def test_switches_must_be_bools(make, arg):
    with pytest.raises(TypeError, match=f"{arg} must be a bool"):
        make("False")  # a non-empty string is truthy: it would switch the feature on


@pytest.mark.parametrize("dtype", [None, "bogus", 3, "int32"])
def test_scenario_build_refuses_a_dtype_by_name(dtype):
    from mfacjax import scenarios

    with pytest.raises(ValueError, match=r"dtype must be float32 or float64, got"):
        scenarios.get("benchmark").build(dtype=dtype, steps=5)
