"""The SISO loop: plant + one channel (controller, optional observer) in an environment.

Step ``k`` in causal order (docs/equations.md §4, §6): environment draws ``d(k)``, ``v(k)`` →
measure ``y(k) + v(k)`` → channel (``d̂(k)``, PG update, law, limits, observer) → plant gives
``y(k+1)``. Without observer the channel is Hou's classic MFAC (``d̂ ≡ 0``); with ``ieso()`` it is
IESO-MFAC; with a :class:`~mfacjax.controllers.PID` it is the PID baseline — the same loop.

``siso(...)`` builds the loop the studies run: ``Guard(Metrics(SISOLoop(...)))``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax._validate import check_interval
from mfacjax.angles import wrap_pi
from mfacjax.base import dtype_of
from mfacjax.environment import Environment
from mfacjax.estimators import stack, unstack
from mfacjax.loops.channel import Channel, ChannelInputs, ChannelParams, ChannelState
from mfacjax.loops.wrappers import Guard, LostTracking, Metrics, pg_metrics
from mfacjax.observers import ESO, learn_feedforward
from mfacjax.plants.benchmarks import PlantInputs
from mfacjax.protocol import check_siso
from mfacjax.references import as_reference


def _check_period(name: str, T: Any) -> None:
    """A static sample period [s]: a real number, finite and > 0 (``TypeError``/``ValueError`` naming it)."""
    if isinstance(T, (bool, str, bytes)) or T is None or np.ndim(T) != 0:
        raise TypeError(f"{name} (sample period [s]) must be a number in (0, inf), got {type(T).__name__} {T!r}")
    check_interval(f"{name} (sample period [s])", T, 0.0, math.inf)


class SISOParams(NamedTuple):
    """All parameters of a SISO loop (``observer`` is ``None`` without observer)."""

    plant: Any
    controller: Any
    observer: Any
    env: Any


class SISOState(NamedTuple):
    plant: Any
    controller: Any
    observer: Any
    env: Any


class SISOInputs(NamedTuple):
    """Per step ``k``: ``k``, ``y*(k+1)``, feedforward ``f_ff(k)`` and an optional input
    disturbance ``d_u(k)`` [units of u] added to the plant's input, ``u_plant(k) = u(k) + d_u(k)``
    (``None``: none; see :meth:`SISOLoop.inputs`)."""

    k: Array
    y_ref_next: Array
    f_ff: Array
    d_u: Array | None = None


class SISOOutputs(NamedTuple):
    """Step ``k`` (shapes () unless stated)."""

    y: Array       # true output y(k)
    y_meas: Array  # measured output y(k) + v(k)
    u: Array       # applied input u(k)
    du: Array      # applied Δu(k)
    e: Array       # tracking error y*(k+1) − y(k+1) (wrapped for angles)
    y_next: Array  # y(k+1)
    phi: Array     # PG estimate φ̂(k), (L,) ((0,) for a PID)
    dhat: Array    # disturbance estimate d̂(k) (0 without observer)
    d: Array       # true additive disturbance d(k)
    f_hat: Array   # observer's f̂(k) (0 without observer)
    increment: Array  # the data model's predicted Δy(k+1) = φ̂(k)ᵀΔH(k) (0 for a PID)


@dataclasses.dataclass(frozen=True)
class SISOLoop:
    """A SISO loop (static configuration); see the module docstring for the step order."""

    plant: Any
    controller: Any
    observer: ESO | None = None
    env: Environment = Environment()

    def __post_init__(self) -> None:  # a user block that breaks the protocol is named here (mfacjax/protocol.py)
        check_siso(self.plant, self.controller, self.observer, self.env)
        self.channel  # noqa: B018 - builds the Channel now: an observer the controller cannot serve is refused at construction

    @property
    def channel(self) -> Channel:
        return Channel(self.controller, self.observer)

    @property
    def wrap_angle(self) -> bool:
        return bool(getattr(self.controller, "wrap_angle", False))

    def params(
        self, controller: Any = None, plant: Any = None, observer: Any = None, env: Any = None, *, dtype=None
    ) -> SISOParams:
        """Bundle the parameters; a block left out gets its defaults in the dtype of
        ``controller`` (or ``dtype``)."""
        ch = self.channel.params(controller, observer, dtype=dtype)
        dt = dtype_of(ch)
        return SISOParams(
            plant=self.plant.params(dtype=dt) if plant is None else plant,
            controller=ch.controller,
            observer=ch.observer,
            env=self.env.params(dtype=dt) if env is None else env,
        )

    def inputs(self, y_ref: Any, f_ff: Any = None, d_u: Any = None) -> SISOInputs:
        """Per-step inputs from the reference ``y*(0…K)`` (1-D, float, ≥ 2 samples, finite; step
        ``k`` receives ``y*(k+1)``), an optional feedforward ``f_ff(0…K−1)`` and an optional input
        disturbance ``d_u(0…K−1)`` (both shape (K,); ``d_u`` is traced, e.g. the variable of
        :func:`mfacjax.robustness.worst_case.search`)."""
        y_ref = as_reference(y_ref)
        K = y_ref.shape[0] - 1
        dt = y_ref.dtype
        if f_ff is None:
            f_ff = jnp.zeros((K,), dt)
        f_ff = jnp.asarray(f_ff, dt)
        if f_ff.shape != (K,):
            raise ValueError(f"f_ff must have shape (K,) = ({K},), got {f_ff.shape}")
        if d_u is not None:
            d_u = jnp.asarray(d_u, dt)
            if d_u.shape != (K,):
                raise ValueError(f"d_u must have shape (K,) = ({K},), got {d_u.shape}")
        return SISOInputs(k=jnp.arange(K, dtype=jnp.int32), y_ref_next=y_ref[1:], f_ff=f_ff, d_u=d_u)

    def init(self, params: SISOParams, key: Array) -> SISOState:
        plant = self.plant.init(params.plant)
        ch = self.channel.init(
            ChannelParams(params.controller, params.observer), self.plant.output(params.plant, plant)
        )
        return SISOState(
            plant=plant, controller=ch.controller, observer=ch.observer, env=self.env.init(params.env, key)
        )

    def step(self, params: SISOParams, state: SISOState, inputs: SISOInputs) -> tuple[SISOState, SISOOutputs]:
        k, y_ref_next, f_ff, d_u = inputs
        dt = dtype_of(params)
        y_ref_next, f_ff = y_ref_next.astype(dt), f_ff.astype(dt)
        env, dist = self.env.step(params.env, state.env, k)
        y = self.plant.output(params.plant, state.plant)
        y_meas = y + dist.v
        ch_state, c = self.channel.step(
            ChannelParams(params.controller, params.observer),
            ChannelState(state.controller, state.observer),
            ChannelInputs(y=y_meas, y_ref_next=y_ref_next, f_ff=f_ff),
        )
        u_plant = c.u if d_u is None else c.u + d_u.astype(dt)
        plant, y_next = self.plant.step(params.plant, state.plant, PlantInputs(u_plant, k, dist.d))
        e = y_ref_next - y_next
        if self.wrap_angle:
            e = wrap_pi(e)
        new = SISOState(plant=plant, controller=ch_state.controller, observer=ch_state.observer, env=env)
        out = SISOOutputs(
            y=y,
            y_meas=y_meas,
            u=c.u,
            du=c.du,
            e=e,
            y_next=y_next,
            phi=c.phi,
            dhat=c.dhat,
            d=dist.d,
            f_hat=c.f_hat,
            increment=c.increment,
        )
        return new, out

    @staticmethod
    def y_record(trajectory: SISOOutputs) -> Array:
        """``y(0…K)`` (…, K+1) from a trajectory that kept ``y`` and ``y_next`` (time axis last)."""
        return jnp.concatenate([trajectory.y, trajectory.y_next[..., -1:]], axis=-1)

    def learner(self, *, lead: int = 3, q_window: int = 5, carry_pg: bool = False) -> "FeedforwardLearner":
        """The iteration axis of the IESO (docs/equations.md §4) for :func:`mfacjax.sim.run_trials`."""
        return FeedforwardLearner(
            lead=lead, q_window=q_window, carry_pg=carry_pg, has_observer=self.observer is not None
        )


@dataclasses.dataclass(frozen=True)
class FeedforwardLearner:
    """Trial-to-trial learning of the IESO feedforward (docs/equations.md §4):

        f_ff,j+1(k) = f_ff,j(k) + γ · Q[ f̂_j(k + lead) ]

    (:func:`mfacjax.observers.learn_feedforward`; ``lead=0, q_window=1`` is the literal update).
    With ``carry_pg`` the next trial also starts from (and resets to) this trial's last PG
    estimate instead of ``φ̂(1)``. Without observer nothing is learned (``γ = 0``).
    State: ``(f_ff (K,), φ̂(1) as L scalars)``.
    """

    lead: int = 3
    q_window: int = 5
    carry_pg: bool = False
    has_observer: bool = True

    def init(self, params: SISOParams, xs: SISOInputs):
        return (xs.f_ff, tuple(params.controller.pg.phi1) if self.carry_pg else ())

    def apply(self, state, params: SISOParams, xs: SISOInputs):
        f_ff, phi1 = state
        if self.carry_pg:
            c = params.controller
            params = params._replace(controller=c._replace(pg=c.pg._replace(phi1=phi1)))
        return params, xs._replace(f_ff=f_ff)

    def save(self, out: SISOOutputs):
        return (out.f_hat, out.phi) if self.carry_pg else (out.f_hat,)

    def update(self, state, params: SISOParams, recorded):
        f_ff, phi1 = state
        gamma = params.observer.gamma if self.has_observer else jnp.zeros((), f_ff.dtype)
        f_next = learn_feedforward(f_ff, recorded[0], gamma, lead=self.lead, q_window=self.q_window)
        # φ̂ after the last step; the reset at k = 0 (ΔH(−1) = 0) makes it the next trial's φ̂(0).
        phi_next = unstack(recorded[1][-1]) if self.carry_pg else phi1
        return (f_next, phi_next)


def pg_pairs(params: SISOParams, out: SISOOutputs) -> tuple[tuple[Array, Array], ...]:
    """The SISO loop's PG estimator as ``((φ̂(k) (L,), φ̂(1) (L,)),)`` — ``()`` for a controller
    without one (a PID) — for :func:`mfacjax.loops.wrappers.pg_metrics`."""
    pg = getattr(params.controller, "pg", None)
    if pg is None or not len(pg.phi1) or out.phi.shape[-1] == 0:
        return ()
    return ((out.phi, stack(pg.phi1)),)


#: The SISO loop's extra metrics: ``pg_motion`` and ``pg_drift`` (:func:`mfacjax.loops.wrappers.pg_metrics`).
EXTRA_METRICS = pg_metrics(pg_pairs)


def siso(
    plant: Any,
    controller: Any,
    observer: ESO | None = None,
    env: Environment = Environment(),
    *,
    y_bound: float = 1e3,
    tracking: LostTracking | None = None,
    T: float = 1.0,
) -> Guard:
    """The standard SISO loop: ``Guard(Metrics(SISOLoop(...)))``.

    Metrics over ``e = y* − y`` and ``Δu`` (IAE/ISE scaled by ``T``) and the PG diagnostics
    ``pg_motion``, ``pg_drift`` (:data:`EXTRA_METRICS`: dimensionless, 0 and 1 for a PID); the guard flags
    non-finite ``u``/``y``, ``|y| > y_bound`` and, with ``tracking``, lost tracking.

    ``T``: sample period [s], finite and > 0 (``ValueError`` naming ``T`` otherwise: a negative
    one would make the ISE negative, a zero one every cost 0). ``y_bound`` in ``(0, inf]``.
    """
    _check_period("T", T)
    return Guard(
        Metrics(SISOLoop(plant, controller, observer, env), T=T, extra=EXTRA_METRICS), bound=y_bound, tracking=tracking
    )
