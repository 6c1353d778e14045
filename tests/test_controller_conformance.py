"""Every SISO controller against the contract of :mod:`mfacjax.controllers.base`: jit, vmap,
grad w.r.t. every declared gain, dtype preserved, declared ranges refused by name, limits
honoured, and a run in :class:`~mfacjax.loops.SISOLoop`, :class:`~mfacjax.loops.Channel` and
:class:`~mfacjax.loops.DecentralizedLoop`. Adding a controller is one line in :data:`CASES`.

Not in the list: :class:`mfacjax.controllers.MIMOMFAC` — its ``y`` and ``u`` are vectors (m,),
outside the SISO contract; it runs in :class:`mfacjax.loops.MIMOLoop` (tests/test_mimo_loop.py).

The sliding-mode controller below is defined here, outside the package: it passes the same
battery and runs as the heading channel of the Lv.2 autopilot with no package edit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import constraints as C
from mfacjax import tuning
from mfacjax._validate import float_dtype
from mfacjax.angles import wrap_pi
from mfacjax.controllers import PID, ControllerInputs, Limits, apply_limits, cfdl, ffdl, limits, pfdl
from mfacjax.loops import Channel, DecentralizedLoop, siso
from mfacjax.loops.channel import ChannelInputs
from mfacjax.observers import linear_eso
from mfacjax.plants import PaperBenchmark
from mfacjax.references import paper_reference
from mfacjax.sim import METRICS_ONLY, seed_keys, simulate
from test_blocks import Coupled


# ----------------------------------------------------------------------------- a controller outside the package
class SMCParams(NamedTuple):
    k: jax.Array       # switching gain [units of u], > 0
    c: jax.Array       # surface slope on Δe [-], ≥ 0
    width: jax.Array   # boundary layer [units of y], > 0
    limits: Limits

    def constraints(self):
        return {"k": C.positive(), "c": C.nonnegative(), "width": C.positive()}


class SMCState(NamedTuple):
    e_prev: jax.Array
    u_prev: jax.Array


class SMCOutputs(NamedTuple):
    u: jax.Array
    u_raw: jax.Array
    du: jax.Array


@dataclasses.dataclass(frozen=True)
class SlidingMode:
    """Boundary-layer sliding mode on the error: ``s = e(k) + c (e(k) − e(k−1))``,
    ``u(k) = u(k−1) + k tanh(s / width)`` (incremental), then the shared limits."""

    wrap_angle: bool = False
    data_model: ClassVar[bool] = False

    def params(self, k=0.2, c=1.0, width=0.5, *, u_min=-math.inf, u_max=math.inf, du_max=math.inf, dtype=None):
        dt = float_dtype(dtype)
        return C.validate(
            SMCParams(
                jnp.asarray(k, dt), jnp.asarray(c, dt), jnp.asarray(width, dt), limits(u_min, u_max, du_max, dtype=dt)
            )
        )

    def init(self, params):
        z = jnp.zeros((), params.k.dtype)
        return SMCState(z, z)

    def step(self, params, state, inputs: ControllerInputs):
        e = inputs.y_ref_next - inputs.y
        if self.wrap_angle:
            e = wrap_pi(e)
        s = e + params.c * (e - state.e_prev)
        u_raw = state.u_prev + params.k * jnp.tanh(s / params.width)
        u = apply_limits(params.limits, u_raw, state.u_prev)
        return SMCState(e, u), SMCOutputs(u, u_raw, u - state.u_prev)


# ----------------------------------------------------------------------------- the list
@dataclasses.dataclass(frozen=True)
class Case:
    """``make(wrap_angle) -> controller``; ``gains`` for ``params``; ``bad``: an out-of-range
    ``(argument, value, field named in the error)``."""

    name: str
    make: Callable[[bool], Any]
    gains: tuple[tuple[str, Any], ...]
    bad: tuple[str, Any, str]


CASES = [
    Case("cfdl", lambda w: cfdl(wrap_angle=w), (("lam", 1.0), ("rho", 0.6), ("eta", 0.5)), ("lam", -1.0, "lambda")),
    Case("pfdl3", lambda w: pfdl(3, wrap_angle=w), (("lam", 1.0), ("rho", 0.5), ("eta", 0.5)), ("rho", 1.5, "rho")),
    Case(
        "ffdl22",
        lambda w: ffdl(2, 2, wrap_angle=w),
        (("lam", 2.0), ("rho", 0.6), ("eta", 0.5), ("mu", 1.0)),
        ("eta", 0.0, "eta"),
    ),
    Case("pid", lambda w: PID(wrap_angle=w), (("kp", 0.4), ("ki", 0.1), ("kd", 0.05), ("tf", 0.5)), ("kp", -0.1, "kp")),
    Case("smc", lambda w: SlidingMode(wrap_angle=w), (("k", 0.1), ("c", 1.0), ("width", 0.5)), ("width", 0.0, "width")),
]
IDS = [c.name for c in CASES]


def _params(case, dtype=jnp.float64, **kw):
    return case.make(False).params(**dict(case.gains), **kw, dtype=dtype)


def _signals(n=40, seed=0):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0.0, 0.3, n)), np.sin(np.arange(n) / 5.0) + rng.normal(0.0, 0.1, n)


def _run(ctrl, p, ys, refs):
    def body(s, x):
        s, o = ctrl.step(p, s, ControllerInputs(x[0], x[1], jnp.zeros((), x.dtype)))
        return s, (o.u, o.du)
    xs = jnp.stack([jnp.asarray(ys, p.limits.u_min.dtype), jnp.asarray(refs, p.limits.u_min.dtype)], 1)
    return jax.lax.scan(body, ctrl.init(p), xs)[1]


# ----------------------------------------------------------------------------- the battery
@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_contract_fields(case):
    ctrl = case.make(False)
    assert hash(ctrl) == hash(case.make(False)) and isinstance(getattr(ctrl, "data_model", None), bool)
    p = _params(case)
    _, o = ctrl.step(p, ctrl.init(p), ControllerInputs(jnp.asarray(0.1), jnp.asarray(0.5), jnp.asarray(0.0)))
    assert {"u", "du"} <= set(o._fields)
    if ctrl.data_model:
        assert {"phi", "increment"} <= set(o._fields)


@pytest.mark.parametrize("case", CASES, ids=IDS)
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_jit_and_dtype(case, dtype):
    ctrl, p = case.make(False), _params(case, dtype)
    assert {x.dtype for x in jax.tree.leaves(p) if jnp.issubdtype(x.dtype, jnp.floating)} == {jnp.dtype(dtype)}
    ys, refs = _signals()
    eager = _run(ctrl, p, ys, refs)
    jitted = jax.jit(_run, static_argnums=0)(ctrl, p, ys, refs)
    for a, b in zip(eager, jitted):
        assert a.dtype == jnp.dtype(dtype)
        np.testing.assert_allclose(
            np.asarray(a), np.asarray(b), rtol=1e-5 if dtype == jnp.float32 else 1e-12, atol=1e-6
        )
    s = ctrl.step(p, ctrl.init(p), ControllerInputs(*(jnp.asarray(v, dtype) for v in (0.1, 0.2, 0.0))))[0]
    assert all(x.dtype == jnp.dtype(dtype) for x in jax.tree.leaves(s) if jnp.issubdtype(x.dtype, jnp.floating))


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_vmap_over_gain_sets(case):
    ctrl = case.make(False)
    pa = _params(case)
    pb = tuning.set(
        pa, tuning.tunable_paths(pa)[0], jax.tree.map(lambda x: 0.7 * x, tuning.get(pa, tuning.tunable_paths(pa)[0]))
    )
    ys, refs = _signals()
    both = jax.tree.map(lambda *x: jnp.stack(x), pa, pb)
    u2 = jax.vmap(lambda p: _run(ctrl, p, ys, refs)[0])(both)
    np.testing.assert_allclose(np.asarray(u2[0]), np.asarray(_run(ctrl, pa, ys, refs)[0]), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(u2[1]), np.asarray(_run(ctrl, pb, ys, refs)[0]), rtol=1e-12)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_grad_wrt_every_declared_gain(case):
    """On the paper's benchmark plant (40 steps), the ISE has a finite derivative w.r.t. every
    gain the params declare a range for."""
    ctrl = case.make(False)
    loop = siso(PaperBenchmark(), ctrl)
    p0 = loop.params(_params(case))
    xs = loop.inputs(jnp.asarray(paper_reference(40)))
    key = seed_keys(0, 1)
    paths = [("controller",) + q for q in tuning.tunable_paths(p0.controller)]
    assert paths

    def J(gains):
        p = p0
        for q, g in zip(paths, gains):
            p = tuning.set(p, q, g)
        return simulate(loop, p, key, xs, save=METRICS_ONLY).metrics["ise"][0]

    g = jax.grad(J)([tuning.get(p0, q) for q in paths])
    for q, gi in zip(paths, g):
        assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(gi)), (tuning.path_name(q), gi)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_declared_ranges_refused_by_name(case):
    arg, value, field = case.bad
    with pytest.raises(ValueError, match=field):
        case.make(False).params(**{**dict(case.gains), arg: value})
    p = _params(case)
    for path in tuning.tunable_paths(p):
        assert isinstance(tuning.constraint(p, path), C.Interval)


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_limits_honoured(case):
    ctrl = case.make(False)
    p = _params(case, u_min=-0.3, u_max=0.5, du_max=0.05)
    ys, refs = _signals(80, seed=1)
    u, du = (np.asarray(a) for a in _run(ctrl, p, 5.0 * ys, 5.0 * refs))
    assert u.min() >= -0.3 - 1e-12 and u.max() <= 0.5 + 1e-12
    np.testing.assert_allclose(du, np.diff(np.concatenate([[0.0], u])), atol=1e-12)
    assert np.abs(du).max() <= 0.05 + 1e-12
    assert np.abs(du).max() >= 0.05 - 1e-9 or u.max() >= 0.5 - 1e-9  # the limits were reached


@pytest.mark.parametrize("case", CASES, ids=IDS)
def test_runs_in_siso_channel_and_decentralized_loops(case):
    ys, refs = _signals()
    # Channel (with a classic ESO: it works with any controller)
    ch = Channel(case.make(True), linear_eso(wrap_angle=True))
    cp = ch.params(_params(case))
    s = ch.init(cp, 0.0)
    for y, r in zip(ys[:10], refs[:10]):
        s, o = ch.step(cp, s, ChannelInputs(jnp.asarray(y), jnp.asarray(r), jnp.asarray(0.0)))
        assert np.isfinite(float(o.u))
    # SISOLoop
    loop = siso(PaperBenchmark(), case.make(False))
    r = simulate(
        loop,
        loop.params(_params(case)),
        seed_keys(0, 2),
        loop.inputs(jnp.asarray(paper_reference(60))),
        save=METRICS_ONLY,
    )
    assert np.all(np.isfinite(np.asarray(r.metrics["rmse"])))
    # DecentralizedLoop on a coupled 2×2 plant (an angle and a level: tests/test_blocks.py)
    dl = DecentralizedLoop(Coupled(), (("a", Channel(case.make(True))), ("b", Channel(case.make(False)))))
    dp = dl.params(a=Channel(case.make(True)).params(_params(case)), b=Channel(case.make(False)).params(_params(case)),
                   dtype=jnp.float64)
    k = np.arange(31)
    xs = dl.inputs({"a": 0.5 * np.sin(k / 6.0), "b": 0.3 * np.ones(31)})
    st = dl.init(dp, seed_keys(0, 1)[0])
    _, out = jax.lax.scan(lambda s, x: dl.step(dp, s, x), st, xs)
    assert all(np.all(np.isfinite(np.asarray(v))) for v in out.y_next.values())


# ----------------------------------------------------------------------------- the new controller in the autopilot
def _r_cmd(out):
    return out.r_cmd


def test_new_controller_runs_as_the_heading_channel_of_the_lv2_autopilot():
    """The sliding-mode controller of this file as the heading channel of the Lv.2 autopilot
    (IESO-FFDL in pitch), gains and limits passed as params: 40 steps, finite, every flag clear,
    and its rate command stays within its ±2°/s limit."""
    from mfacjax.base import Status
    from mfacjax.guidance import waypoints
    from mfacjax.loops.channel import ChannelParams
    from mfacjax.ocean import Ocean
    from mfacjax.plants.auv import AUV
    from mfacjax.scenarios.lv2_controllers import build_autopilot, build_params
    from mfacjax.sim import SaveAt

    smc = SlidingMode(wrap_angle=True)
    loop = build_autopilot("ieso_ffdl", heading=Channel(smc), vehicle=AUV("tsea1", n_sub=1), ocean=Ocean(n_waves=8))
    lim = math.radians(2.0)
    hp = ChannelParams(smc.params(k=0.002, c=5.0, width=0.2, u_min=-lim, u_max=lim, dtype=jnp.float32), None)
    p = build_params(loop, waypoints(), heading=hp, dtype=jnp.float32)
    r = simulate(loop, p, seed_keys(0, 2), loop.inputs(40, dtype=jnp.float32), save=SaveAt(fn=_r_cmd))
    assert np.all(np.asarray(r.status) == Status.NOT_COMPLETED)  # valid throughout; 4 s do not finish the path
    rc = np.asarray(r.trajectory)
    assert np.all(np.isfinite(rc)) and np.abs(rc).max() <= lim + 1e-7 and np.abs(rc).max() > 0
