"""Disturbances and sensor noise as pure components.

``Environment.step(params, state, k)`` returns, for step ``k``, the additive output disturbance
``d(k)`` (enters ``y(k+1)``, docs/equations.md §1) and the measurement noise ``v(k)`` (``y_meas(k) = y(k) + v(k)``).
Which disturbance shape is present is static configuration; amplitudes, periods and noise level are
traced parameters. Randomness is drawn from the run's per-step stream (:mod:`mfacjax.rng`:
width 2 — draw 0 of step ``k`` is the measurement noise, draw 1 the random-walk increment):
nothing of size ``O(K)`` is pre-generated, a seed's draws do not depend on the batch it runs in, and deterministic
disturbance shapes (step, sine) repeat exactly from trial to trial while random ones (noise,
random walk) do not — the distinction the iterative observer relies on (§4).
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax import rng
from mfacjax import trig
from mfacjax._validate import check_bool, check_interval, float_dtype, numbers

DISTURBANCES = ("none", "step", "sine", "random_walk")


def noise_std_from_snr(snr_db: float, signal_power: float) -> float:
    """Standard deviation of white noise at ``snr_db`` relative to ``signal_power``.

    ``SNR = 10 log10(P_signal / σ²)``, so ``σ = sqrt(P_signal · 10^(−SNR/10))``. The studies use the
    mean power of the reference ``y*`` over the horizon as ``P_signal`` (it is known before the run
    and identical for every scheme, unlike the closed-loop output).
    """
    check_interval("signal_power", signal_power, 0.0, math.inf, lo_open=False)
    return math.sqrt(signal_power * 10.0 ** (-snr_db / 10.0))


class EnvParams(NamedTuple):
    """Traced environment parameters (all shape ()).

    noise_std: σ of the white Gaussian measurement noise [units of y].
    amplitude: step height / sine amplitude / — of the output disturbance [units of y].
    k0:        first step of the step disturbance.
    period:    sine period [steps].
    walk_std:  random-walk increment σ per step [units of y].
    """

    noise_std: Array
    amplitude: Array
    k0: Array
    period: Array
    walk_std: Array

    def constraints(self) -> dict[str, C.Interval]:
        nn = C.nonnegative()
        return {"noise_std": nn, "amplitude": C.Interval(), "k0": C.Interval(), "period": C.positive(), "walk_std": nn}


class EnvState(NamedTuple):
    stream: rng.Stream  # per-step random stream of this run (trial)
    walk: Array         # random-walk value w(k), shape ()


class EnvOutputs(NamedTuple):
    d: Array  # output disturbance d(k)
    v: Array  # measurement noise v(k)


@dataclasses.dataclass(frozen=True)
class Environment:
    """Static choice of the disturbance shape and whether measurement noise is present.

    disturbance: one of ``"none"``, ``"step"`` (``d = A·[k ≥ k0]``), ``"sine"``
      (``d = A sin(2πk/period)``, repeatable), ``"random_walk"`` (``d = w(k)``,
      ``w(k+1) = w(k) + walk_std·N(0,1)``, non-repeatable).
    noise: add white Gaussian measurement noise of std ``noise_std``.
    """

    disturbance: str = "none"
    noise: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.disturbance, str) or self.disturbance not in DISTURBANCES:
            raise ValueError(f"disturbance must be one of {DISTURBANCES}, got {self.disturbance!r}")
        check_bool("noise", self.noise)

    def params(
        self,
        noise_std: float = 0.0,
        amplitude: float = 0.0,
        k0: float = 0.0,
        period: float = 100.0,
        walk_std: float = 0.0,
        dtype=None,
    ) -> EnvParams:
        """Validated parameters (``ValueError`` naming the argument and its range).

        A parameter that has no effect in this configuration (``noise_std`` without noise, the
        amplitude of no disturbance, ``walk_std`` of a deterministic one, ...) must keep its
        default: a non-default value is refused rather than silently ignored.
        """
        p = C.validate(
            EnvParams(
                *numbers(
                    float_dtype(dtype),
                    noise_std=noise_std,
                    amplitude=amplitude,
                    k0=k0,
                    period=period,
                    walk_std=walk_std,
                )
            )
        )
        uses = {
            "noise_std": self.noise,
            "amplitude": self.disturbance in ("step", "sine"),
            "k0": self.disturbance == "step",
            "period": self.disturbance == "sine",
            "walk_std": self.disturbance == "random_walk",
        }
        given = {"noise_std": noise_std, "amplitude": amplitude, "k0": k0, "period": period, "walk_std": walk_std}
        defaults = {"noise_std": 0.0, "amplitude": 0.0, "k0": 0.0, "period": 100.0, "walk_std": 0.0}
        for name, used in uses.items():
            v = C.concrete_float(given[name])
            if not used and v is not None and v != defaults[name]:
                raise ValueError(
                    f"{name}={v:g} has no effect with Environment(disturbance={self.disturbance!r}, "
                    f"noise={self.noise}); "
                    f"leave it at its default {defaults[name]:g} or choose a configuration that uses it"
                )
        return p

    def init(self, params: EnvParams, key: Array) -> EnvState:
        return EnvState(stream=rng.stream(key), walk=jnp.zeros((), params.amplitude.dtype))

    def step(self, params: EnvParams, state: EnvState, k: Array) -> tuple[EnvState, EnvOutputs]:
        dt = params.amplitude.dtype
        zero = jnp.zeros((), dt)
        walk = state.walk
        kk = k.astype(dt)
        if self.disturbance == "step":
            d = jnp.where(kk >= params.k0, params.amplitude, zero)
        elif self.disturbance == "sine":
            d = params.amplitude * trig.sin(2.0 * jnp.pi * kk / params.period)
        elif self.disturbance == "random_walk":
            d = walk
            walk = walk + params.walk_std * rng.normal(state.stream, k, 1, 2, dt)
        else:
            d = zero
        if self.noise:
            v = params.noise_std * rng.normal(state.stream, k, 0, 2, dt)
        else:
            v = zero
        return state._replace(walk=walk), EnvOutputs(d=d, v=v)

