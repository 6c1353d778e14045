"""Long-crested, deep-water linear waves from a sea-state spectrum.

Spectrum (``spectrum="pm"``, default): modified Pierson–Moskowitz (ITTC), in terms of the
significant height ``H_s`` and the peak (modal) period ``T_p``::

    S(ω) = A ω⁻⁵ exp(−B ω⁻⁴),   A = 487 H_s² / T_p⁴,   B = 1949 / T_p⁴     [m² s]

(zeroth moment ``m0 = A/(4B) = H_s²/16``, peak at ``ω_p = 2π/T_p``). ``spectrum="jonswap"``:
``S_J(ω) = (1 − 0.287 ln γ) S_PM(ω) γ^exp(−(ω − ω_p)²/(2σ²ω_p²))`` with γ = 3.3,
σ = 0.07 (ω ≤ ω_p) / 0.09 (DNV's normalisation, so that ``m0 ≈ H_s²/16`` again).

Realisation (per seed, in ``init``): ``N`` components (static), one per band of
``[ω_lo, ω_hi] = [0.5, 3.5] ω_p``, phases ``ε_i`` uniform on ``[0, 2π)``, heading ``χ`` (direction
of travel, from north) uniform on ``[0, 2π)``; deep water, ``k_i = ω_i²/g``. Two band layouts:

* ``bands="energy"``: bands of equal energy, each holding ``m0,band/N`` of the spectrum's
  variance over ``[ω_lo, ω_hi]``; the frequency is drawn from the spectrum within its band
  (stratified: ``ω_i = F⁻¹((i + U_i)/N)`` with ``F`` the normalised cumulative spectrum on the band,
  computed on a grid of 1024 points and inverted by interpolation) and every amplitude is
  ``a = √(2 m0,band/N)``. The variance of every realisation is then exactly ``m0,band`` and the
  components crowd around the peak where the energy is: with N = 16 the ensemble statistics of
  the Lv.2 Monte Carlo are those of 64 uniform bands (docs/vehicle.md), but each seed is a
  different realisation.
* ``bands="uniform"`` (default, N = 64: the realisation the accuracy budget's reference uses and
  the one every seed's results are pinned to): bands of equal width ``Δω``, a random point per
  band, ``a_i = √(2 S(ω_i) Δω)``.

At NED position ``(N, E, z)`` (``z`` depth, positive down; ``z`` is clipped at 0 above the mean
surface) and time ``t``, with ``θ_i = ω_i t − k_i (N cos χ + E sin χ) + ε_i``::

    ζ   = Σ a_i cos θ_i                                  (surface elevation, up)
    u_h = Σ a_i ω_i e^{−k_i z} cos θ_i                    (horizontal, along χ)
    w_d = Σ a_i ω_i e^{−k_i z} sin θ_i                    (vertical, down)
    ∂u_h/∂t = −Σ a_i ω_i² e^{−k_i z} sin θ_i,   ∂w_d/∂t = Σ a_i ω_i² e^{−k_i z} cos θ_i

The energy outside ``[ω_lo, ω_hi]`` (0.8 % of ``m0`` for PM) is dropped.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import check_int, float_dtype
from mfacjax.trig import sincos

SPECTRA = ("pm", "jonswap")
BANDS = ("energy", "uniform")
_GRID = 1024  # points of the cumulative spectrum of the equal-energy bands


class WaveParams(NamedTuple):
    """hs [m], tp [s], gamma (JONSWAP peak enhancement), g [m/s²], w_lo, w_hi (band as multiples
    of ω_p), sample_time [s]."""

    hs: Array
    tp: Array
    gamma: Array
    g: Array
    w_lo: Array
    w_hi: Array
    sample_time: Array

    def constraints(self):
        pos = C.positive()
        return {"hs": C.nonnegative(), "tp": pos, "gamma": C.Interval(1.0, math.inf, lo_open=False), "g": pos,
                "w_lo": pos, "w_hi": pos, "sample_time": pos}


class WaveState(NamedTuple):
    """The realisation: amplitude [m], ω [rad/s], k [rad/m], phase [rad] per component (N,),
    heading χ [rad]."""

    amplitude: Array
    omega: Array
    wavenumber: Array
    phase: Array
    heading: Array


class WaveKinematics(NamedTuple):
    elevation: Array
    vn: Array
    ve: Array
    vd: Array
    an: Array
    ae: Array
    ad: Array


def pm_spectrum(omega, hs, tp):
    """Modified Pierson–Moskowitz ``S(ω)`` [m² s]."""
    A = 487.0 * hs**2 / tp**4
    B = 1949.0 / tp**4
    return A * omega**-5 * jnp.exp(-B * omega**-4)


def jonswap_spectrum(omega, hs, tp, gamma=3.3):
    wp = 2.0 * jnp.pi / tp
    sigma = jnp.where(omega <= wp, 0.07, 0.09)
    peak = gamma ** jnp.exp(-((omega - wp) ** 2) / (2.0 * sigma**2 * wp**2))
    return (1.0 - 0.287 * jnp.log(gamma)) * pm_spectrum(omega, hs, tp) * peak


@dataclasses.dataclass(frozen=True)
class Waves:
    """Wave block: ``init(params, key) -> WaveState``; ``kinematics(params, state, t, N, E, z)``."""

    n_components: int = 64
    spectrum: str = "pm"
    bands: str = "uniform"

    def __post_init__(self):
        check_int("n_components", self.n_components, 1)
        if self.spectrum not in SPECTRA:
            raise ValueError(f"spectrum must be one of {SPECTRA}, got {self.spectrum!r}")
        if self.bands not in BANDS:
            raise ValueError(f"bands must be one of {BANDS}, got {self.bands!r}")

    def params(
        self, hs=0.5, tp=3.5, *, gamma=3.3, g=9.81, w_lo=0.5, w_hi=3.5, sample_time=0.1, dtype=None
    ) -> WaveParams:
        dt = float_dtype(dtype)
        p = WaveParams(*(jnp.asarray(v, dt) for v in (hs, tp, gamma, g, w_lo, w_hi, sample_time)))
        from mfacjax._validate import check_order
        check_order("w_lo", w_lo, "w_hi", w_hi)
        return C.validate(p)

    def density(self, params: WaveParams, omega):
        if self.spectrum == "pm":
            return pm_spectrum(omega, params.hs, params.tp)
        return jonswap_spectrum(omega, params.hs, params.tp, params.gamma)

    def init(self, params: WaveParams, key: Array) -> WaveState:
        dt = params.hs.dtype
        N = self.n_components
        k1, k2, k3 = jax.random.split(key, 3)
        wp = 2.0 * jnp.pi / params.tp
        lo, hi = params.w_lo * wp, params.w_hi * wp
        j = jnp.arange(N, dtype=dt) + jax.random.uniform(k1, (N,), dt)  # band index + point in the band
        if self.bands == "uniform":
            dw = (hi - lo) / N
            omega = lo + j * dw
            amp = jnp.sqrt(2.0 * self.density(params, omega) * dw)
        else:
            grid = lo + (hi - lo) * jnp.linspace(0.0, 1.0, _GRID, dtype=dt)
            s = self.density(params, grid)
            cum = jnp.concatenate([jnp.zeros((1,), dt), jnp.cumsum(0.5 * (s[1:] + s[:-1]) * (grid[1] - grid[0]))])
            omega = jnp.interp(j / N * cum[-1], cum, grid)
            amp = jnp.full((N,), 1.0, dt) * jnp.sqrt(2.0 * cum[-1] / N)
        phase = jax.random.uniform(k2, (N,), dt, 0.0, 2.0 * math.pi)
        heading = jax.random.uniform(k3, (), dt, 0.0, 2.0 * math.pi)
        return WaveState(amp, omega, omega**2 / params.g, phase, heading)

    def kinematics(self, params: WaveParams, state: WaveState, t, north, east, depth) -> WaveKinematics:
        sh, ch = sincos(state.heading)
        z = jnp.maximum(depth, 0.0)
        th = state.omega * t - state.wavenumber * (north * ch + east * sh) + state.phase
        s, c = sincos(th)
        decay = state.amplitude * jnp.exp(-state.wavenumber * z)
        aw, aw2 = decay * state.omega, decay * state.omega**2
        uh = jnp.sum(aw * c)
        wd = jnp.sum(aw * s)
        ah = -jnp.sum(aw2 * s)
        ad = jnp.sum(aw2 * c)
        zeta = jnp.sum(state.amplitude * c)
        return WaveKinematics(zeta, uh * ch, uh * sh, wd, ah * ch, ah * sh, ad)
