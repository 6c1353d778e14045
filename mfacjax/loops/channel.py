"""One control channel: a controller (MFAC or PID), optionally with an extended state observer,
around one measured signal — the unit every loop is wired from (the SISO loop, each channel of a
decentralised loop, the AUV's heading and pitch loops).

Causal order of one step ``k`` (docs/equations.md §4): the observer's ``d̂(k)`` from its state →
controller (PG update, law, limits) → [the estimate applied outside the law, below] → observer
correction with ``e(k)`` and prediction of ``ŷ(k+1)`` with the applied ``ΔH(k)``.

**The estimate applied outside the law** (``κ``, a traced leaf ``kappa ∈ [0, 1]`` of
:class:`ChannelParams`; ``None``, the default, leaves it out and the channel is the paper's):

    u(k) = lim( u0(k) − κ d̂(k) / g(k) )

``u0`` the controller's output, ``g`` the one-step input gain of the observer's model
(:meth:`mfacjax.observers.ESO.input_gain`: ``φ̂_p(k)`` for the IESO, ``T b0`` for Gao's ESO, so
that ``d̂/g = f̂/b0``), ``lim`` the controller's own limits (:mod:`mfacjax.controllers.limits`)
about the previously applied ``u(k−1)``. ``κ = 1`` is a one-step cancellation (ADRC-style); the
paper's in-law term alone is ``κ = 0``. The controller keeps ``u0`` as its own state (its PG sees
``Δu0``: from ``u0`` the compensated plant is the nominal one); the observer sees the applied
``u(k)`` and ``Δu(k)`` (its model increment is corrected by ``φ̂_p (Δu − Δu0)``), so that ``f̂``
estimates the disturbance, not its own cancellation.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax.base import dtype_of
from mfacjax.controllers.base import ControllerInputs, has_data_model
from mfacjax.controllers.limits import apply_limits
from mfacjax.observers import ESO, ObserverInputs


class ChannelParams(NamedTuple):
    """Controller and observer parameters (``observer`` is ``None`` without observer); ``kappa``
    ``κ ∈ [0, 1]``, the weight of the estimate applied outside the law (``None``: not applied,
    the paper's channel; see the module docstring)."""

    controller: Any
    observer: Any
    kappa: Any = None

    def constraints(self) -> dict[str, C.Interval]:
        return {} if self.kappa is None else {"kappa": C.unit(lo_open=False, hi_open=False)}


class ChannelState(NamedTuple):
    """Controller and observer states; ``u_prev`` the applied ``u(k−1)`` when ``κ`` is applied."""

    controller: Any
    observer: Any
    u_prev: Any = None


class ChannelInputs(NamedTuple):
    """Measured ``y(k)``, reference ``y*(k+1)``, feedforward ``f_ff(k)`` (shape () each)."""

    y: Array
    y_ref_next: Array
    f_ff: Array


class ChannelOutputs(NamedTuple):
    """``u(k)`` and ``Δu(k)`` applied; ``d̂(k)``; the observer's ``f̂(k)``; ``φ̂(k)`` (L,); the data
    model's predicted ``Δy(k+1) = φ̂(k)ᵀΔH(k)`` — zero-sized or zero where the controller or
    observer has none."""

    u: Array
    du: Array
    dhat: Array
    f_hat: Array
    phi: Array
    increment: Array


@dataclasses.dataclass(frozen=True)
class Channel:
    """Controller (+ observer) around one signal (static configuration).

    ``controller`` follows :mod:`mfacjax.controllers.base`. ``observer=ieso()`` needs a
    controller with a data model (``data_model = True``, e.g. MFAC: its outputs carry the
    increment ``φ̂(k)ᵀΔH(k)``); ``cfdl_model_eso()`` and ``gao_eso()`` work with any controller.
    """

    controller: Any
    observer: ESO | None = None

    def __post_init__(self) -> None:
        if (
            self.observer is not None
            and getattr(self.observer, "model", None) == "pg"
            and not has_data_model(self.controller)
        ):
            raise ValueError(
                f"observer=ieso() (ESO(model='pg')) needs a controller with a PG data model (data_model = True: "
                f"mfacjax.controllers.MFAC, cfdl/pfdl/ffdl); got controller {type(self.controller).__name__}: use "
                "observer=cfdl_model_eso() (ESO(model='nominal')), observer=gao_eso() (ESO(model='gao')) or "
                "observer=None"
            )

    @property
    def name(self) -> str:
        c = getattr(self.controller, "name", type(self.controller).__name__)
        return c if self.observer is None else f"{self.observer.name}-{c}"

    def params(
        self, controller: Any = None, observer: Any = None, *, kappa: float | None = None, dtype=None
    ) -> ChannelParams:
        """Bundle the parameters; defaults are each block's own defaults (dtype of ``controller``);
        ``kappa`` ``κ ∈ [0, 1]`` needs an observer (``ValueError`` otherwise)."""
        if controller is None:
            controller = self.controller.params(dtype=dtype)
        dt = dtype_of(controller)
        if self.observer is None and observer is not None:
            raise ValueError("observer params given, but the channel has observer=None")
        if self.observer is not None and observer is None:
            observer = self.observer.params(dtype=dt)
        if kappa is not None and self.observer is None:
            raise ValueError("kappa needs an observer (the estimate it applies); the channel has observer=None")
        k = None if kappa is None else jnp.asarray(kappa, dt)
        return C.validate(ChannelParams(controller=controller, observer=observer, kappa=k))

    def init(self, params: ChannelParams, y0: Array | float = 0.0) -> ChannelState:
        """Start-up convention (docs/equations.md §6): ``y(−1) = u(−1) = 0``; the observer starts
        at ``ŷ(0) = y(0)``, ``f̂(0) = 0``."""
        obs = None if self.observer is None else self.observer.init(params.observer, y0)
        ctrl = self.controller.init(params.controller)
        u_prev = None if params.kappa is None else jnp.zeros_like(params.kappa)
        return ChannelState(controller=ctrl, observer=obs, u_prev=u_prev)

    def step(
        self, params: ChannelParams, state: ChannelState, inputs: ChannelInputs
    ) -> tuple[ChannelState, ChannelOutputs]:
        y, y_ref_next, f_ff = inputs
        zero = jnp.zeros_like(y)
        if self.observer is None:
            dhat = zero
        else:
            dhat = self.observer.estimate(params.observer, state.observer, f_ff)
        ctrl, c = self.controller.step(params.controller, state.controller, ControllerInputs(y, y_ref_next, dhat))
        obs, f_hat = None, zero
        increment = getattr(c, "increment", zero)
        phi = getattr(c, "phi", jnp.zeros((0,), y.dtype))
        u, du, u_prev = c.u, c.du, None
        if params.kappa is not None:
            phi_p = phi[self.controller.pivot] if has_data_model(self.controller) else None
            g = self.observer.input_gain(params.observer, phi_p)
            u = apply_limits(params.controller.limits, c.u - params.kappa * dhat / g, state.u_prev)
            du, u_prev = u - state.u_prev, u
            if phi_p is not None:
                increment = increment + phi_p * (du - c.du)
        if self.observer is not None:
            obs, o = self.observer.step(params.observer, state.observer,
                                        ObserverInputs(y=y, pg_increment=increment, du=du, f_ff=f_ff, u=u))
            f_hat = o.f_hat
        return (ChannelState(controller=ctrl, observer=obs, u_prev=u_prev),
                ChannelOutputs(u=u, du=du, dhat=dhat, f_hat=f_hat, phi=phi, increment=increment))
