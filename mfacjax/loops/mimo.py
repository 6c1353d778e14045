"""The MIMO loop: an m × m plant with one MIMO MFAC block (docs/mimo.md, docs/equations.md §10).

Step ``k`` in causal order: measure ``y(k) + v(k)`` (per output, ``v_i(k) = σ_i n_i(k)`` with
``n_i(k)`` draw ``i`` of width ``m`` of the run's per-step stream (:func:`mfacjax.rng.normal`) — the same draw as
:class:`DecentralizedLoop`, so a MIMO and a decentralised run with the same key see the same noise) → MIMO MFAC
(estimator, reset, law, limits; ``d̂ ≡ 0``: no observer) → plant gives ``y(k+1) = f(…, u(k)) + d(k)`` with an optional
additive output disturbance ``d(k)`` (an exogenous input, zeros by default).

``mimo(...)`` builds the loop the study runs: ``Guard(Metrics(MIMOLoop(...)))`` with metrics per
output (``y1_rmse``, ``y2_rmse``, …), and :func:`decentralized_mimo` the decentralised SISO
baseline on the same plant, with the same metric names.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax import rng
from mfacjax._validate import float_dtype
from mfacjax.base import dtype_of
from mfacjax.controllers.mimo import MIMOInputs, MIMOMFAC
from mfacjax.loops.channel import Channel
from mfacjax.loops.decentralized import DecentralizedLoop
from mfacjax.loops.decentralized import effort as _dec_effort
from mfacjax.loops.decentralized import errors as _dec_errors
from mfacjax.loops.decentralized import inputs_of as _dec_inputs
from mfacjax.loops.decentralized import pg_pairs as _dec_pg_pairs
from mfacjax.loops.wrappers import Guard, Metrics, pg_metrics
from mfacjax.plants.mimo import MIMOPlantInputs
from mfacjax.references import as_reference


class MIMONoiseParams(NamedTuple):
    """Measurement noise σ per output [units of y_i], shape (m,)."""

    std: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"std": C.nonnegative()}


class MIMOLoopParams(NamedTuple):
    """All parameters of a MIMO loop: plant, controller (:class:`MIMOParams`), noise."""

    plant: Any
    controller: Any
    noise: MIMONoiseParams


class MIMOLoopState(NamedTuple):
    plant: Any
    controller: Any
    noise: rng.Stream  # per-step stream of the measurement noise (width m)


class MIMOLoopInputs(NamedTuple):
    """Per step ``k``: ``k``, ``y*(k+1)`` (m,), additive output disturbance ``d(k)`` (m,)."""

    k: Array
    y_ref_next: Array
    d: Array


class MIMOLoopOutputs(NamedTuple):
    """Step ``k``; vectors have shape (m,)."""

    y: Array       # true output y(k)
    y_meas: Array  # measured y(k) + v(k)
    u: Array       # applied u(k)
    du: Array      # applied Δu(k)
    u_raw: Array   # u(k) before limits
    e: Array       # tracking error y*(k+1) − y(k+1)
    y_next: Array  # y(k+1)
    Phi: Array     # Φ̂(k), (m, mL)
    d: Array       # additive output disturbance d(k)


@dataclasses.dataclass(frozen=True)
class MIMOLoop:
    """A MIMO MFAC loop (static configuration): ``plant`` an m × m Moore block whose ``step``
    takes ``(u (m,), k, d (m,))`` (e.g. :class:`~mfacjax.plants.mimo.HouCoupled2x2`),
    ``controller`` a :class:`~mfacjax.controllers.mimo.MIMOMFAC`; ``noise`` switches the
    measurement noise on (static: without it no random number is drawn)."""

    plant: Any
    controller: MIMOMFAC
    noise: bool = False

    def __post_init__(self) -> None:
        pm = getattr(self.plant, "m", self.controller.m)
        if pm != self.controller.m:
            raise ValueError(f"controller.m = {self.controller.m} must equal the plant's m = {pm}")

    @property
    def m(self) -> int:
        return self.controller.m

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the outputs: ``("y1", …, "ym")`` (keys of the per-output metrics)."""
        return output_names(self.m)

    def params(
        self, controller: Any = None, plant: Any = None, *, noise_std: float | Array = 0.0, dtype=None
    ) -> MIMOLoopParams:
        """Bundle the parameters; a block left out gets its defaults in the dtype of
        ``controller`` (or ``dtype``). ``noise_std``: scalar or (m,), ``≥ 0``."""
        if controller is None:
            controller = self.controller.params(dtype=dtype)
        dt = dtype_of(controller, float_dtype(dtype))
        std = jnp.asarray(noise_std, dt)
        if std.ndim == 0:
            std = jnp.full((self.m,), std)
        if std.shape != (self.m,):
            raise ValueError(f"noise_std must be a scalar or have shape (m,) = ({self.m},), got shape {std.shape}")
        return MIMOLoopParams(
            plant=self.plant.params(dtype=dt) if plant is None else plant,
            controller=controller,
            noise=C.validate(MIMONoiseParams(std), prefix="noise_"),
        )

    def inputs(self, y_ref: Any, d: Any = None) -> MIMOLoopInputs:
        """Per-step inputs from the references ``y*(0…K)`` (shape (K+1, m), float, finite,
        K ≥ 1; step ``k`` receives ``y*(k+1)``) and an optional disturbance ``d(0…K−1)`` (K, m)."""
        y_ref = as_reference(y_ref, self.m)
        K = y_ref.shape[0] - 1
        d = jnp.zeros((K, self.m), y_ref.dtype) if d is None else jnp.asarray(d, y_ref.dtype)
        if d.shape != (K, self.m):
            raise ValueError(f"d must have shape (K, m) = ({K}, {self.m}), got {d.shape}")
        return MIMOLoopInputs(k=jnp.arange(K, dtype=jnp.int32), y_ref_next=y_ref[1:], d=d)

    def init(self, params: MIMOLoopParams, key: Array) -> MIMOLoopState:
        plant = self.plant.init(params.plant)
        return MIMOLoopState(plant=plant, controller=self.controller.init(params.controller), noise=rng.stream(key))

    def step(
        self, params: MIMOLoopParams, state: MIMOLoopState, inputs: MIMOLoopInputs
    ) -> tuple[MIMOLoopState, MIMOLoopOutputs]:
        k, y_ref_next, d = inputs
        dt = dtype_of(params)
        y_ref_next, d = y_ref_next.astype(dt), d.astype(dt)
        y = self.plant.output(params.plant, state.plant)
        if self.noise:
            n = jnp.stack(rng.normals(state.noise, k, self.m, y.dtype))
            y_meas = y + params.noise.std * n
        else:
            y_meas = y
        ctrl, c = self.controller.step(
            params.controller, state.controller, MIMOInputs(y_meas, y_ref_next, jnp.zeros_like(y))
        )
        plant, y_next = self.plant.step(params.plant, state.plant, MIMOPlantInputs(c.u, k, d))
        du = c.u - state.controller.u_prev
        out = MIMOLoopOutputs(
            y=y, y_meas=y_meas, u=c.u, du=du, u_raw=c.u_raw, e=y_ref_next - y_next, y_next=y_next, Phi=c.Phi, d=d
        )
        return MIMOLoopState(plant=plant, controller=ctrl, noise=state.noise), out

    @staticmethod
    def y_record(trajectory: MIMOLoopOutputs) -> Array:
        """``y(0…K)`` (…, K+1, m) from a trajectory that kept ``y`` and ``y_next`` (time axis −2)."""
        return jnp.concatenate([trajectory.y, trajectory.y_next[..., -1:, :]], axis=-2)


def output_names(m: int) -> tuple[str, ...]:
    return tuple(f"y{i + 1}" for i in range(m))


# Selectors (module level: hashable, so a loop configured twice compiles once).
def errors(out: MIMOLoopOutputs) -> dict[str, Array]:
    """Per-output tracking errors ``{"y1": e_1, …}`` (for :class:`~mfacjax.loops.Metrics`)."""
    return {n: out.e[i] for i, n in enumerate(output_names(out.e.shape[-1]))}


def efforts(out: MIMOLoopOutputs) -> dict[str, Array]:
    """Per-channel applied increments ``{"y1": Δu_1, …}`` (channel i drives output i)."""
    return {n: out.du[i] for i, n in enumerate(output_names(out.du.shape[-1]))}


def pg_pairs(params: MIMOLoopParams, out: MIMOLoopOutputs) -> tuple[tuple[Array, Array], ...]:
    """The MIMO loop's PPJM as one PG, flattened: ``((vec Φ̂(k) (m·mL,), vec Φ̂(1) (m·mL,)),)``
    (for :func:`mfacjax.loops.wrappers.pg_metrics`: the relative motion over every element
    with ``Φ̂_ij(1) ≠ 0``, the growth of ``max_ij |Φ̂_ij|``)."""
    return ((out.Phi.reshape(out.Phi.shape[:-2] + (-1,)), params.controller.Phi1.reshape(-1)),)


#: The MIMO loop's extra metrics: ``pg_motion`` and ``pg_drift`` of its PPJM (:func:`pg_pairs`).
EXTRA_METRICS = pg_metrics(pg_pairs)
#: The decentralised baseline's: over its channels' PG estimators (:func:`mfacjax.loops.decentralized.pg_pairs`).
DECENTRALIZED_EXTRA_METRICS = pg_metrics(_dec_pg_pairs)


def mimo(plant: Any, controller: MIMOMFAC, *, noise: bool = False, y_bound: float = 1e3, T: float = 1.0) -> Guard:
    """The standard MIMO loop: ``Guard(Metrics(MIMOLoop(...)))``, metrics per output
    (``y1_rmse``, …, IAE/ISE scaled by ``T``) and the PPJM diagnostics ``pg_motion``,
    ``pg_drift`` (:data:`EXTRA_METRICS`, dimensionless); the guard flags non-finite ``u``/``y``
    and any ``|y_i| > y_bound``."""
    loop = MIMOLoop(plant, controller, noise)
    return Guard(
        Metrics(loop, error=errors, effort=efforts, T=T, names=loop.names, extra=EXTRA_METRICS),
        output="y_next", input="u", bound=y_bound,
    )


# ----------------------------------------------------------------------------- decentralised baseline
@dataclasses.dataclass(frozen=True)
class WithoutDisturbance:
    """Adapter of an m × m plant whose ``step`` takes ``(u, k, d)`` to the ``(u, k)`` input that
    :class:`~mfacjax.loops.DecentralizedLoop` passes (``d = 0``)."""

    plant: Any

    @property
    def m(self) -> int:
        return self.plant.m

    def params(self, *args: Any, **kwargs: Any) -> Any:
        return self.plant.params(*args, **kwargs)

    def init(self, params: Any, *args: Any) -> Any:
        return self.plant.init(params, *args)

    def output(self, params: Any, state: Any) -> Array:
        return self.plant.output(params, state)

    def step(self, params: Any, state: Any, inputs: Any) -> tuple[Any, Array]:
        u, k = inputs
        y = self.plant.output(params, state)
        return self.plant.step(params, state, MIMOPlantInputs(u, k, jnp.zeros_like(y)))


def decentralized_mimo(plant: Any, controller: Any, *, y_bound: float = 1e3, T: float = 1.0) -> Guard:
    """Decentralised SISO baseline on an m × m plant: one channel ``"y<i>"`` with the SISO
    ``controller`` (e.g. :func:`mfacjax.controllers.cfdl`) per output/input pair, wrapped as
    :func:`mimo` (same metric names; ``pg_motion``, ``pg_drift`` the largest over the channels'
    PG estimators). Params: ``loop.params(y1=..., y2=..., noise_std={...})``;
    inputs: ``loop.inputs({"y1": y_ref[:, 0], …})``."""
    m = plant.m
    loop = DecentralizedLoop(WithoutDisturbance(plant), tuple((n, Channel(controller)) for n in output_names(m)))
    return Guard(
        Metrics(loop, error=_dec_errors, effort=_dec_effort, T=T, names=loop.names, extra=DECENTRALIZED_EXTRA_METRICS),
        output="y_next",
        input=_dec_inputs,
        bound=y_bound,
    )
