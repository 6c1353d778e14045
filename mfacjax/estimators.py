"""Pseudo-gradient (PG) estimation for the dynamic-linearization data model.

SPEC §1–2, paper (2.8)–(2.9) and (3.1)–(3.2). One estimator serves CFDL, PFDL and FFDL: the
window lengths ``(Ly, Lu)`` only fix the length ``L = Ly + Lu`` of the vectors involved and the
position of the pivot element ``φ_p = φ_{Ly+1}`` (0-based index ``Ly``).

Shapes: ``phi``, ``dH_prev``, ``phi1`` are ``(..., L)``; ``dy``, ``dhat_prev`` are ``(...)``.
The functions are written with element-wise products and sums (no ``dot``), so that under
``vmap`` XLA fuses them into one loop instead of dispatching tiny batched matrix products. The
update is moreover computed element by element of the short, static last axis (sums unrolled into
left folds of adds, :func:`fold_sum`): a ``reduce`` over a minor axis of length ``L`` would be a
kernel of its own per step under ``vmap``, and vector-valued intermediates would be materialized
as (B, L) arrays, whereas the element-wise form fuses with everything around it and lets
:func:`mfacjax.sim.rollout` carry each element of ``φ̂`` and ``ΔH`` as a separate
batch-contiguous array. The arithmetic of every element is the same as in the vector form.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from mfacjax._validate import check_interval, float_dtype


class PGParams(NamedTuple):
    """Gains of the projection PG estimator (all traced leaves).

    eta:  step factor η ∈ (0, 1], shape ().
    mu:   weight factor μ > 0 on the change of φ̂, shape ().
    eps:  reset threshold ε > 0, shape ().
    phi1: initial / reset PG φ̂(1), shape (L,); its pivot must be non-zero.
    """

    eta: Array
    mu: Array
    eps: Array
    phi1: Array


def unstack(x: Array) -> list[Array]:
    """The elements ``x[..., i]`` of the (short, static) last axis, as a list.

    One ``split`` rather than ``L`` indexing ops: under reverse mode the transpose of ``split`` is
    one ``concatenate`` (which XLA folds against the consumer's ``split``), whereas each index op
    transposes to a zero-``pad`` of the full vector, summed over the elements (vector-sized
    temporaries in every backward step).
    """
    if isinstance(x, (list, tuple)):  # already split (see mfacjax.sim.rollout)
        return list(x)
    n = x.shape[-1]
    if n == 0:
        return []
    return [jnp.squeeze(part, -1) for part in jnp.split(x, n, axis=-1)]


def fold_sum(terms, like: Array | None = None) -> Array:
    """``(…((t₀ + t₁) + t₂) …)`` — the left fold of XLA's sequential reduce; 0 for no terms."""
    terms = list(terms)
    if not terms:
        return jnp.zeros((), like.dtype if like is not None else None)
    s = terms[0]
    for t in terms[1:]:
        s = s + t
    return s


def pg_params(eta, mu, eps, phi1, *, pivot: int, dtype=None) -> PGParams:
    """Validated :class:`PGParams`; ``pivot`` is the 0-based index of ``φ_p`` (= ``Ly``)."""
    check_interval("eta", eta, 0.0, 1.0, hi_open=False)
    check_interval("mu", mu, 0.0)
    check_interval("epsilon", eps, 0.0)
    phi1 = jnp.asarray(phi1, dtype=float_dtype(dtype))
    if phi1.ndim != 1 or not (0 <= pivot < phi1.shape[0]):
        raise ValueError(f"phi1 must be a vector of length L > pivot index {pivot}, got shape {phi1.shape}")
    try:
        pivot_value = float(phi1[pivot])
    except Exception:  # traced: cannot check
        pivot_value = None
    if pivot_value is not None and pivot_value == 0.0:
        raise ValueError(f"phi1 pivot element phi1[{pivot}] must be non-zero (in (-inf, 0) or (0, inf)), got 0")
    return PGParams(
        eta=jnp.asarray(eta, dtype=phi1.dtype),
        mu=jnp.asarray(mu, dtype=phi1.dtype),
        eps=jnp.asarray(eps, dtype=phi1.dtype),
        phi1=phi1,
    )


def projection_update(
    params: PGParams,
    phi_prev: Array,
    dH_prev: Array,
    dy: Array,
    dhat_prev: Array,
    *,
    pivot: int,
) -> Array:
    """One step of the projection estimator with the reset rule (SPEC §2, paper 3.2).

        φ̂(k) = φ̂(k−1) + η ΔH(k−1) [Δy(k) − φ̂(k−1)ᵀ ΔH(k−1) − d̂(k−1)] / (μ + ‖ΔH(k−1)‖²)

    Reset to ``φ̂(1)`` if ``‖φ̂(k)‖ ≤ ε`` or ``‖ΔH(k−1)‖ ≤ ε`` or
    ``sign(φ̂_p(k)) ≠ sign(φ̂_p(1))``.

    Args:
      params: estimator gains.
      phi_prev: ``φ̂(k−1)``, shape (L,).
      dH_prev: ``ΔH(k−1)``, shape (L,).
      dy: ``Δy(k)``, shape ().
      dhat_prev: disturbance estimate ``d̂(k−1)`` (0 without observer), shape ().
      pivot: 0-based index of ``φ_p`` (static).

    Returns:
      ``φ̂(k)``, shape (L,).
    """
    return jnp.stack(_projection_update(params, unstack(phi_prev), unstack(dH_prev), dy, dhat_prev, pivot), axis=-1)


def _projection_update(params: PGParams, phi_prev: list, dH_prev: list, dy, dhat_prev, pivot: int) -> list:
    """:func:`projection_update` on the lists of elements of ``φ̂(k−1)`` and ``ΔH(k−1)``.

    Written element by element so that nothing of shape (…, L) is formed between the carried
    elements and the returned ones (see :func:`mfacjax.sim.rollout`); the arithmetic of every
    element is exactly that of the vector form.
    """
    h2 = fold_sum(h * h for h in dH_prev)
    innovation = dy - fold_sum(f * h for f, h in zip(phi_prev, dH_prev)) - dhat_prev
    gain = params.eta * innovation / (params.mu + h2)
    phi = [f + gain * h for f, h in zip(phi_prev, dH_prev)]
    # Norms are compared squared: the gradient of ‖x‖ is undefined at x = 0 (and ΔH(−1) = 0 at
    # start-up), whereas ‖x‖² is smooth there and the comparison is equivalent.
    eps2 = params.eps * params.eps
    phi1 = unstack(params.phi1)
    reset = (
        (fold_sum(f * f for f in phi) <= eps2)
        | (h2 <= eps2)
        | (jnp.sign(phi[pivot]) != jnp.sign(phi1[pivot]))
    )
    return [jnp.where(reset, p1, f) for p1, f in zip(phi1, phi)]
