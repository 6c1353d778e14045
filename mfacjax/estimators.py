"""Pseudo-gradient (PG) estimation for the dynamic-linearization data model.

docs/equations.md §1–2, paper (2.8)–(2.9) and (3.1)–(3.2). One estimator serves CFDL, PFDL and
FFDL: the window lengths ``(Ly, Lu)`` only fix the length ``L = Ly + Lu`` of the vectors involved
and the position of the pivot element ``φ_p = φ_{Ly+1}`` (0-based index ``Ly``).

Layout. Vectors of length ``L`` (``φ̂``, ``ΔH``, ``φ̂(1)``) are held natively as *tuples of L
scalars* (one array of shape () each, batch axes in front under ``vmap``), and sums are unrolled
into left folds (:func:`fold_sum`). Why (measured on XLA:CPU with ``benchmarks/closed_loop.py``):
under ``vmap`` a vector leaf becomes an array (B, L) with its short axis minor, and every step then
runs a reduce, a concatenate and a select over that minor axis as separate kernels; as scalars each
element is one batch-contiguous array and a step is a few fused element-wise loops. The arithmetic
of every element is that of the vector form. Use :func:`stack` for a vector view.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import float_dtype, number

Vec = tuple  # a vector of length L in its native layout: a tuple of L arrays of shape (...)


class PGParams(NamedTuple):
    """Gains of the projection PG estimator (all traced leaves).

    eta:  step factor η ∈ (0, 1], shape ().
    mu:   weight factor μ > 0 on the change of φ̂, shape ().
    eps:  reset threshold ε > 0, shape ().
    phi1: initial / reset PG φ̂(1), a tuple of L scalars (``phi1_vec``: shape (L,)); its pivot is
          non-zero.
    scale: nominal scales ``s_i > 0`` of the elements of ``ΔH`` (units of each element), a tuple
          of L scalars, or ``()`` (the default): no normalisation, the estimator of the paper. With
          scales the estimator runs on the normalised increments ``ΔH_i / s_i`` (:func:`projection_update`),
          so that ``μ`` compares with ``‖ΔH / s‖² ≈ 1`` instead of the raw ``‖ΔH‖²`` (≈ 1e-5 on the
          AUV at 10 Hz, where ``μ = 1`` freezes the PG).
    """

    eta: Array
    mu: Array
    eps: Array
    phi1: Vec
    scale: Vec = ()

    @property
    def phi1_vec(self) -> Array:
        return stack(self.phi1)

    def constraints(self) -> dict[str, C.Interval]:
        out = {"eta": C.unit(), "mu": C.positive(), "eps": C.positive()}
        return {**out, "scale": C.positive()} if len(self.scale) else out


def unstack(x: Array | Sequence[Array]) -> tuple[Array, ...]:
    """The elements ``x[..., i]`` of the (short, static) last axis, as a tuple.

    One ``split`` rather than ``L`` indexing ops: under reverse mode the transpose of ``split`` is
    one ``concatenate``, whereas each index op transposes to a zero-``pad`` of the full vector.
    A tuple or list (already in native layout) is returned as a tuple.
    """
    if isinstance(x, (list, tuple)):
        return tuple(x)
    n = x.shape[-1]
    if n == 0:
        return ()
    return tuple(jnp.squeeze(part, -1) for part in jnp.split(x, n, axis=-1))


def stack(v: Sequence[Array]) -> Array:
    """Vector view ``(..., L)`` of a tuple of scalars (shape ``(..., 0)`` for an empty tuple)."""
    if len(v) == 0:
        return jnp.zeros((0,))
    return jnp.stack(v, axis=-1)


def fold_sum(terms: Iterable[Array], like: Array | None = None) -> Array:
    """``(…((t₀ + t₁) + t₂) …)`` — the left fold of XLA's sequential reduce; 0 for no terms."""
    terms = list(terms)
    if not terms:
        return jnp.zeros((), like.dtype if like is not None else None)
    s = terms[0]
    for t in terms[1:]:
        s = s + t
    return s


def pg_params(eta, mu, eps, phi1, *, pivot: int, scale=None, dtype=None) -> PGParams:
    """Validated :class:`PGParams`; ``phi1`` of shape (L,) or a sequence of L numbers; ``pivot``
    is the 0-based index of ``φ_p`` (= ``Ly``); ``scale`` ``None`` (no normalisation) or L
    nominal scales ``s_i > 0`` of ``ΔH`` (``ValueError`` otherwise)."""
    phi1 = number("phi1", phi1, float_dtype(dtype))
    if phi1.ndim != 1 or not (0 <= pivot < phi1.shape[0]):
        raise ValueError(f"phi1 must be a vector of length L > pivot index {pivot}, got shape {phi1.shape}")
    C.Interval().check("phi1", phi1)  # finite (NaN rejected)
    try:
        pivot_value = float(phi1[pivot])
    except Exception:  # traced: cannot check
        pivot_value = None
    if pivot_value is not None and pivot_value == 0.0:
        raise ValueError(f"phi1 pivot element phi1[{pivot}] must be non-zero (in (-inf, 0) or (0, inf)), got 0")
    dt = phi1.dtype
    sc: Vec = ()
    if scale is not None:
        scale = number("scale", scale, dt)
        scale = jnp.broadcast_to(scale, phi1.shape) if scale.ndim == 0 else scale
        if scale.shape != phi1.shape:
            raise ValueError(f"scale must be a scalar or have length L = {phi1.shape[0]}, got shape {scale.shape}")
        sc = unstack(scale)
    p = PGParams(
        eta=number("eta", eta, dt),
        mu=number("mu", mu, dt),
        eps=number("eps", eps, dt),
        phi1=unstack(phi1),
        scale=sc,
    )
    return C.validate(p)


def projection_update(params: PGParams, phi_prev: Vec, dH_prev: Vec, dy: Array, dhat_prev: Array, pivot: int,
                      excitation_reset: bool = True) -> Vec:
    """One step of the projection estimator with the reset rule (docs/equations.md §2, paper 3.2).

        φ̂(k) = φ̂(k−1) + η ΔH(k−1) [Δy(k) − φ̂(k−1)ᵀ ΔH(k−1) − d̂(k−1)] / (μ + ‖ΔH(k−1)‖²)

    Reset to ``φ̂(1)`` if ``‖φ̂(k)‖ ≤ ε`` or ``‖ΔH(k−1)‖ ≤ ε`` or ``sign(φ̂_p(k)) ≠ sign(φ̂_p(1))``.

    ``excitation_reset`` (static): ``True`` (default) the paper's rule above; ``False`` drops its
    middle test ``‖ΔH(k−1)‖ ≤ ε`` — a documented departure: without excitation the update's step,
    proportional to ``ΔH(k−1)``, already vanishes, so φ̂ *holds* (continuously in ``ΔH``) instead
    of jumping back to φ̂(1); the two tests on the estimate itself are kept. Why: in a loop whose
    applied input is rate-limited, ``Δu(k−1) = 0`` exactly while the limit holds, and the test
    then fires when the measured ``|Δy(k−1)| ≤ ε s_y`` (5e-7 rad on the Lv.2 heading: a few
    float32 ulps of ψ, i.e. sensor noise cancelling the motion to round-off) — a chance event that
    a gain change of 1e-3 turns on or off, and with it the rest of the run (docs/tuning.md, "Jumps
    in the Lv.2 cost: cause and removal").

    With nominal scales ``s`` (``params.scale``, L elements) the same update runs on the
    normalised increments ``h_i = ΔH_i(k−1) / s_i`` and the normalised PG ``φ̃_i = φ̂_i s_i / s_y``
    (any output scale ``s_y``: it cancels); back in the raw PG this reads

        φ̂_i(k) = φ̂_i(k−1) + η (h_i / s_i) [Δy(k) − φ̂(k−1)ᵀ ΔH(k−1) − d̂(k−1)] / (μ + ‖h‖²)

    and the reset tests ``‖h‖ ≤ ε``. Without scales (``()``) ``h = ΔH`` and the code path is the
    paper's estimator, bit for bit.

    Args:
      params: estimator gains.
      phi_prev: ``φ̂(k−1)``, L scalars.
      dH_prev: ``ΔH(k−1)``, L scalars.
      dy: ``Δy(k)``, shape ().
      dhat_prev: disturbance estimate ``d̂(k−1)`` (0 without observer), shape ().
      pivot: 0-based index of ``φ_p`` (static).

    Returns:
      ``φ̂(k)``, L scalars.
    """
    scaled = len(params.scale) > 0
    hn = [h / s for h, s in zip(dH_prev, params.scale)] if scaled else list(dH_prev)
    h2 = fold_sum(h * h for h in hn)
    innovation = dy - fold_sum(f * h for f, h in zip(phi_prev, dH_prev)) - dhat_prev
    gain = params.eta * innovation / (params.mu + h2)
    step = [h / s for h, s in zip(hn, params.scale)] if scaled else hn
    phi = [f + gain * h for f, h in zip(phi_prev, step)]
    # Norms are compared squared: the gradient of ‖x‖ is undefined at x = 0 (and ΔH(−1) = 0 at
    # start-up), whereas ‖x‖² is smooth there and the comparison is equivalent.
    eps2 = params.eps * params.eps
    reset = (fold_sum(f * f for f in phi) <= eps2) | (jnp.sign(phi[pivot]) != jnp.sign(params.phi1[pivot]))
    if excitation_reset:
        reset = reset | (h2 <= eps2)
    return tuple(jnp.where(reset, p1, f) for p1, f in zip(params.phi1, phi))
