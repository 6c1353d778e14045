"""Decentralised control of an m-input m-output plant: one named channel per output/input pair.

Each channel ``i`` (a :class:`~mfacjax.loops.channel.Channel`: MFAC or PID, with or without an
observer, its own windows and ``wrap_angle``) measures ``y_i(k) + v_i(k)`` and commands ``u_i(k)``;
the plant couples them. This is how the AUV's heading and pitch loops are composed, and the
honest baseline against MIMO MFAC on a coupled plant.

Params are a dict ``{"plant": …, <channel name>: ChannelParams, …}``, so a gain's path reads
``("heading", "controller", "lam")``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax import rng
from mfacjax._validate import float_dtype
from mfacjax.angles import wrap_pi
from mfacjax.base import dtype_of
from mfacjax.loops.channel import Channel, ChannelInputs, ChannelParams


class NoiseParams(NamedTuple):
    """Measurement noise σ of each channel [units of y_i], shape ()."""

    std: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"std": C.nonnegative()}


class DecentralizedInputs(NamedTuple):
    """Per step: ``k``; ``y*(k+1)`` and ``f_ff(k)``, each a dict over channel names."""

    k: Array
    y_ref_next: dict
    f_ff: dict


class DecentralizedOutputs(NamedTuple):
    """Per step, dicts over channel names: ``y(k)``, ``e = y*(k+1) − y(k+1)``, ``y(k+1)``, and the
    channel outputs (``u``, ``du``, ``d̂``, ``f̂``, ``φ̂``)."""

    y: dict
    e: dict
    y_next: dict
    channel: dict


@dataclasses.dataclass(frozen=True)
class DecentralizedLoop:
    """Channels ``(name, Channel)`` in plant input/output order on an m×m Moore plant whose
    ``output(params, state)`` is a vector (m,) and whose ``step(params, state, (u (m,), k))``
    returns ``(state, y(k+1) (m,))``."""

    plant: Any
    channels: tuple[tuple[str, Channel], ...]

    def __post_init__(self) -> None:
        names = [n for n, _ in self.channels]
        if len(set(names)) != len(names) or "plant" in names or "noise" in names:
            raise ValueError(f"channel names must be unique and not 'plant' or 'noise', got {names}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.channels)

    def params(
        self, plant: Any = None, *, noise_std: dict | None = None, dtype=None, **channels: ChannelParams
    ) -> dict:
        """``{"plant": …, "noise": {name: NoiseParams}, name: ChannelParams}``; channels left out
        get their blocks' defaults."""
        dt = float_dtype(dtype)
        out: dict[str, Any] = {}
        for name, ch in self.channels:
            out[name] = channels.pop(name, None) or ch.params(dtype=dt)
        if channels:
            raise ValueError(f"unknown channel(s) {sorted(channels)}; the loop has {list(self.names)}")
        dt = dtype_of([out[n] for n in self.names])
        out["plant"] = self.plant.params(dtype=dt) if plant is None else plant
        noise_std = noise_std or {}
        out["noise"] = {
            n: C.validate(NoiseParams(jnp.asarray(noise_std.get(n, 0.0), dt)), prefix=f"noise_std[{n}].")
            for n in self.names
        }
        return out

    def inputs(self, y_ref: dict, f_ff: dict | None = None) -> DecentralizedInputs:
        """From references ``{name: y*_i(0…K)}`` (1-D, equal lengths ≥ 2)."""
        refs = {n: jnp.asarray(y_ref[n]) for n in self.names}
        K = {r.shape[0] for r in refs.values()}
        if len(K) != 1 or min(K) < 2 or any(r.ndim != 1 for r in refs.values()):
            raise ValueError(f"y_ref must map every channel {list(self.names)} to a 1-D array of the same length >= 2")
        K = K.pop() - 1
        f_ff = f_ff or {}
        return DecentralizedInputs(
            k=jnp.arange(K, dtype=jnp.int32),
            y_ref_next={n: refs[n][1:] for n in self.names},
            f_ff={n: jnp.asarray(f_ff.get(n, jnp.zeros((K,), refs[n].dtype))) for n in self.names},
        )

    def init(self, params: dict, key: Array):
        plant = self.plant.init(params["plant"])
        y0 = self.plant.output(params["plant"], plant)
        chans = {n: ch.init(params[n], y0[i]) for i, (n, ch) in enumerate(self.channels)}
        return {"plant": plant, "channels": chans, "noise": rng.stream(key)}

    def step(self, params: dict, state: dict, inputs: DecentralizedInputs):
        k = inputs.k
        y = self.plant.output(params["plant"], state["plant"])
        noise = rng.normals(state["noise"], k, len(self.channels), y.dtype)
        chans, outs, u = {}, {}, []
        for i, (n, ch) in enumerate(self.channels):
            y_meas = y[i] + params["noise"][n].std * noise[i]
            chans[n], outs[n] = ch.step(
                params[n], state["channels"][n], ChannelInputs(y_meas, inputs.y_ref_next[n], inputs.f_ff[n])
            )
            u.append(outs[n].u)
        plant, y_next = self.plant.step(params["plant"], state["plant"], (jnp.stack(u), k))
        e = {}
        for i, (n, ch) in enumerate(self.channels):
            e[n] = inputs.y_ref_next[n] - y_next[i]
            if getattr(ch.controller, "wrap_angle", False):
                e[n] = wrap_pi(e[n])
        out = DecentralizedOutputs(
            y={n: y[i] for i, n in enumerate(self.names)},
            e=e,
            y_next={n: y_next[i] for i, n in enumerate(self.names)},
            channel=outs,
        )
        return {"plant": plant, "channels": chans, "noise": state["noise"]}, out


def effort(out: DecentralizedOutputs) -> dict[str, Array]:
    """Selector of every channel's applied ``Δu`` (for :class:`~mfacjax.loops.Metrics`)."""
    return {n: o.du for n, o in out.channel.items()}


def errors(out: DecentralizedOutputs) -> dict[str, Array]:
    """Selector of every channel's tracking error."""
    return out.e


def inputs_of(out: DecentralizedOutputs) -> dict[str, Array]:
    """Selector of every channel's applied ``u`` (for :class:`~mfacjax.loops.Guard`)."""
    return {n: o.u for n, o in out.channel.items()}


def pg_pairs(params: dict, out: DecentralizedOutputs) -> tuple[tuple[Array, Array], ...]:
    """Every channel's PG estimator as ``(φ̂(k) (L,), φ̂(1) (L,))`` (channels without one, a
    PID, left out), for :func:`mfacjax.loops.wrappers.pg_metrics`: the loop's ``pg_motion`` and
    ``pg_drift`` are the largest over its channels."""
    pairs = []
    for n, o in out.channel.items():
        pg = getattr(params[n].controller, "pg", None)
        if pg is not None and len(pg.phi1) and o.phi.shape[-1]:
            pairs.append((o.phi, jnp.stack(pg.phi1, axis=-1)))
    return tuple(pairs)
