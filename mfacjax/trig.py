"""Vector trigonometry for the simulation step: ``sincos``, ``atan2``, ``arctan`` and ``wrap_pi``.

Why this module exists: on XLA:CPU (jaxlib 0.10) ``sin``, ``cos``, ``atan2`` and ``fmod`` of
float32 are *scalar* calls into the C library, one call per element (10–28 ns each, a slow path
beyond ``|x|`` ≈ 100 rad where the wave phases of a long mission lie), while every other op of
the step runs as ``<8 x float>`` or ``<16 x float>`` vector code. In the Lv.2 autopilot they were
~25 % of the CPU (604 sine/cosine and 18 atan2/fmod element calls per seed-step, compiled census
in ``docs/scale.md``). Written here as element-wise polynomials, XLA fuses and vectorises them
like any other arithmetic.

**Which dtype gets what.** float32 (what the studies run): the polynomial kernels below.
float64 (the references, the oracles, the finite-difference checks): ``jnp.sin``/``cos``/
``arctan2``/``mod`` unchanged, so every float64 reference number of the project is computed
exactly as before and stays an independent check of the float32 kernels.

**sincos** (float32). Cody–Waite reduction by π/2: ``n = round(x·2/π)``,
``r = ((x − n C₁) − n C₂) − n C₃`` with ``C₁ + C₂ + C₃ = π/2`` (``C₁ = 1.5703125`` has 8
significant bits and ``C₂`` 11, so ``n C₁`` and ``n C₂`` are exact for ``|n| < 2¹³``, i.e.
``|x| ≲ 1.29·10⁴`` rad), ``r ∈ [−π/4, π/4]``; on it the minimax polynomials of degree 7 (sine)
and 8 (cosine) (S. L. Moshier's Cephes ``sinf``/``cosf`` coefficients), and the quadrant
``n mod 4`` selects ``(±sin r, ±cos r)``. Measured error against float64 ``numpy.sin``/``cos``
of the same float32 input (``tests/test_trig.py``, 10⁵ points per span): ≤ 9.2e-8 absolute for
``|x| ≤ 3·10⁴`` rad (``jnp.sin``: ≤ 3.3e-8; the test's bound is 1.2e-7); beyond ``1.29·10⁴`` rad
the products ``n C₂`` round, by at most ``|n|·2⁻³⁵`` rad, far below the input's own rounding
(``ulp(x)/2`` ≥ 4.9e-4 rad there). Non-finite inputs give NaN.

**atan2** (float32). ``a = min(|x|, |y|) / max(|x|, |y|) ∈ [0, 1]``; for ``a > tan(π/8)`` the
identity ``atan a = π/4 + atan((a − 1)/(a + 1))``; on ``[−tan(π/8), tan(π/8)]`` Cephes' ``atanf``
polynomial ``t + t³ P(t²)`` (degree 9); the octant restored from ``|y| > |x|``, ``x < 0``,
``y < 0``. Error ≤ 2.6e-7 rad (``jnp.arctan2``: 2.4e-7; ``tests/test_trig.py``). ``atan2(0, 0) = 0``;
``atan2(±0, x < 0)``
is ``+π`` for both zeros (the C library gives ``±π``; every caller wraps or guards the origin).

**wrap_pi** (every dtype): the angle in ``(−π, π]`` (docs/equations.md §5). float64:
``π − mod(π − x, 2π)`` as before; float32: ``x − 2π·round(x/2π)`` with ``2π`` in two parts (no
``fmod``), and ``−π`` mapped to ``π``; error ≤ 1.2e-7 rad for ``|x| ≤ 10³`` (the float32 ``fmod``
form: 3.7e-5, from ``fl(2π)``).

**Derivatives.** ``sincos`` and ``atan2`` carry custom JVPs with the exact derivative evaluated
at the computed values (``d sin = cos dx``, ``d cos = −sin dx``, ``d atan2 = (x dy − y dx)/(x² + y²)``),
so forward and reverse mode differentiate the function, not its polynomial (whose own derivative
would carry the polynomial's error). ``round`` has derivative 0, so ``wrap_pi``'s is 1.

Shapes: every function is element-wise on equal-shape (or broadcastable) arrays; angles in rad.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from jax import Array

# Cody–Waite split of π/2 (C1 + C2 + C3 = π/2 to ~1e-16; C1, C2 short enough for exact products).
_C1 = 1.5703125
_C2 = 4.837512969970703125e-4
_C3 = 7.54978995489188216e-8
_TWO_OVER_PI = 2.0 / math.pi
# sin r = r + r³ (S1 + S2 r² + S3 r⁴), |r| ≤ π/4
_S1, _S2, _S3 = -1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4
# cos r = 1 − r²/2 + r⁴ (K1 + K2 r² + K3 r⁴), |r| ≤ π/4
_K1, _K2, _K3 = 4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5
# atan t = t + t³ (A1 + A2 t² + A3 t⁴ + A4 t⁶), |t| ≤ tan(π/8)
_A1, _A2, _A3, _A4 = -3.33329491539e-1, 1.99777106478e-1, -1.38776856032e-1, 8.05374449538e-2
_TAN_PI_8 = 0.41421356237309503
# 2π in two parts: P1 has 8 significant bits (n·P1 exact for |n| < 2¹⁶)
_P1 = 6.28125
_P2 = 2.0 * math.pi - 6.28125


def _vector(x: Array) -> bool:
    """The polynomial kernels serve float32 (the study dtype); every other dtype keeps ``jnp``."""
    return jnp.result_type(x) == jnp.float32


def _sincos32(x: Array) -> tuple[Array, Array]:
    n = jnp.round(x * _TWO_OVER_PI)
    r = ((x - n * _C1) - n * _C2) - n * _C3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * _S3))
    c = 1.0 - 0.5 * z + z * z * (_K1 + z * (_K2 + z * _K3))
    # the quadrant n mod 4 (n is exact in float32 for |x| < 2^24 · π/2)
    q = jnp.where(jnp.isfinite(n), n, 0.0).astype(jnp.int32) & 3
    swap = (q & 1) == 1
    sin = jnp.where(swap, c, s)
    cos = jnp.where(swap, s, c)
    sin = jnp.where((q & 2) == 2, -sin, sin)
    cos = jnp.where(((q + 1) & 2) == 2, -cos, cos)
    return sin, cos


@jax.custom_jvp
def _sincos_vec(x: Array) -> tuple[Array, Array]:
    return _sincos32(x)


@_sincos_vec.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = _sincos_vec(x)
    return (s, c), (c * dx, -s * dx)


def sincos(x: Array) -> tuple[Array, Array]:
    """``(sin x, cos x)`` [-] of an angle ``x`` [rad], element-wise, computed together (one range
    reduction for both). float32: the vector kernel of the module docstring; else ``jnp``."""
    x = jnp.asarray(x)
    if _vector(x):
        return _sincos_vec(x)
    return jnp.sin(x), jnp.cos(x)


def sin(x: Array) -> Array:
    """``sin x`` (see :func:`sincos`; where both are needed, call :func:`sincos` once)."""
    return sincos(x)[0]


def cos(x: Array) -> Array:
    """``cos x`` (see :func:`sincos`)."""
    return sincos(x)[1]


def _atan2_32(y: Array, x: Array) -> Array:
    ax, ay = jnp.abs(x), jnp.abs(y)
    hi, lo = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    a = lo / jnp.where(hi > 0, hi, 1.0)
    big = a > _TAN_PI_8
    t = jnp.where(big, (a - 1.0) / (a + 1.0), a)
    z = t * t
    r = t + t * z * (_A1 + z * (_A2 + z * (_A3 + z * _A4)))
    r = jnp.where(big, r + 0.25 * math.pi, r)
    r = jnp.where(ay > ax, 0.5 * math.pi - r, r)
    r = jnp.where(x < 0, math.pi - r, r)
    r = jnp.where(y < 0, -r, r)
    # NaN in, NaN out (max/min would drop a NaN of one argument)
    return jnp.where(jnp.isnan(x) | jnp.isnan(y), jnp.nan, r)


@jax.custom_jvp
def _atan2_vec(y: Array, x: Array) -> Array:
    return _atan2_32(y, x)


@_atan2_vec.defjvp
def _atan2_jvp(primals, tangents):
    (y, x), (dy, dx) = primals, tangents
    return _atan2_vec(y, x), (x * dy - y * dx) / (x * x + y * y)


def atan2(y: Array, x: Array) -> Array:
    """``atan2(y, x)`` [rad] in ``[−π, π]``, element-wise (see the module docstring)."""
    y, x = jnp.asarray(y), jnp.asarray(x)
    if _vector(y) and _vector(x):
        return _atan2_vec(*jnp.broadcast_arrays(y, x))
    return jnp.arctan2(y, x)


def arctan(v: Array) -> Array:
    """``atan v`` [rad] in ``(−π/2, π/2)``: :func:`atan2` ``(v, 1)``."""
    v = jnp.asarray(v)
    if _vector(v):
        return _atan2_vec(v, jnp.ones_like(v))
    return jnp.arctan(v)


def wrap_pi(x: Array) -> Array:
    """An angle [rad] wrapped to ``(−π, π]`` (docs/equations.md §5, heading errors)."""
    x = jnp.asarray(x)
    if not _vector(x):
        return jnp.pi - jnp.mod(jnp.pi - x, 2.0 * jnp.pi)
    n = jnp.round(x * (0.5 / math.pi))
    r = (x - n * _P1) - n * _P2
    return jnp.where(r <= -math.pi, r + 2.0 * math.pi, r)
