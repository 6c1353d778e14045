"""One control channel: a controller (MFAC or PID), optionally with an extended state observer,
around one measured signal — the unit every loop is wired from (the SISO loop, each channel of a
decentralised loop, the AUV's heading and pitch loops).

Causal order of one step ``k`` (docs/equations.md §4): the observer's ``d̂(k)`` from its state →
controller (PG update, law, limits) → observer correction with ``e(k)`` and prediction of
``ŷ(k+1)`` with the applied ``ΔH(k)``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax.base import dtype_of
from mfacjax.controllers.base import ControllerInputs, has_data_model
from mfacjax.observers import ESO, ObserverInputs


class ChannelParams(NamedTuple):
    """Controller and observer parameters (``observer`` is ``None`` without observer)."""

    controller: Any
    observer: Any


class ChannelState(NamedTuple):
    controller: Any
    observer: Any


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
    increment ``φ̂(k)ᵀΔH(k)``); ``linear_eso()`` works with any controller.
    """

    controller: Any
    observer: ESO | None = None

    def __post_init__(self) -> None:
        if self.observer is not None and self.observer.model == "pg" and not has_data_model(self.controller):
            raise ValueError(
                f"observer=ieso() (model='pg') needs an MFAC controller (its PG data model); got {type(self.controller).__name__}: "
                "use linear_eso() or no observer"
            )

    @property
    def name(self) -> str:
        c = getattr(self.controller, "name", type(self.controller).__name__)
        return c if self.observer is None else f"{self.observer.name}-{c}"

    def params(self, controller: Any = None, observer: Any = None, *, dtype=None) -> ChannelParams:
        """Bundle the parameters; defaults are each block's own defaults (dtype of ``controller``)."""
        if controller is None:
            controller = self.controller.params(dtype=dtype)
        dt = dtype_of(controller)
        if self.observer is None and observer is not None:
            raise ValueError("observer params given, but the channel has observer=None")
        if self.observer is not None and observer is None:
            observer = self.observer.params(dtype=dt)
        return ChannelParams(controller=controller, observer=observer)

    def init(self, params: ChannelParams, y0: Array | float = 0.0) -> ChannelState:
        """Start-up convention (docs/equations.md §6): ``y(−1) = u(−1) = 0``; the observer starts
        at ``ŷ(0) = y(0)``, ``f̂(0) = 0``."""
        obs = None if self.observer is None else self.observer.init(params.observer, y0)
        return ChannelState(controller=self.controller.init(params.controller), observer=obs)

    def step(self, params: ChannelParams, state: ChannelState, inputs: ChannelInputs) -> tuple[ChannelState, ChannelOutputs]:
        y, y_ref_next, f_ff = inputs
        zero = jnp.zeros_like(y)
        if self.observer is None:
            dhat = zero
        else:
            dhat = self.observer.estimate(params.observer, state.observer, f_ff)
        ctrl, c = self.controller.step(params.controller, state.controller, ControllerInputs(y, y_ref_next, dhat))
        obs, f_hat = None, zero
        increment = getattr(c, "increment", zero)
        if self.observer is not None:
            obs, o = self.observer.step(params.observer, state.observer, ObserverInputs(y=y, pg_increment=increment, du=c.du, f_ff=f_ff))
            f_hat = o.f_hat
        phi = getattr(c, "phi", jnp.zeros((0,), y.dtype))
        return ChannelState(controller=ctrl, observer=obs), ChannelOutputs(u=c.u, du=c.du, dhat=dhat, f_hat=f_hat, phi=phi, increment=increment)
