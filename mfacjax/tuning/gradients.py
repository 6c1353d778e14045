"""Value and gradient of a scalar loss of a few gains, by forward or reverse mode.

* ``"forward"`` — forward-mode sensitivities (DiffTune's sensitivity propagation): the tangents
  ``∂x(k)/∂θ_j`` of every gain ``θ_j`` are propagated through the scan alongside the state
  (``jax.jvp`` vmapped over the ``n`` basis directions: the primal runs once, the tangents are
  ``n`` columns wide). No residuals are stored, memory is O(n · carry); the cost grows with
  ``n``.
* ``"reverse"`` — ``jax.value_and_grad`` through a checkpointed scan (the step is recomputed in
  the backward pass; memory O(K · carry)), cost independent of ``n``.
* ``"remat"`` — reverse mode with nested rematerialisation: the blocks of ~128 steps of the time
  scan are checkpointed as well (``simulate(checkpoint="blocks")``, the √K scheme): the forward
  pass stores the carry at the block boundaries only, the backward pass recomputes each block.
  Memory O((K/128 + 128) · carry); one more forward pass of work than ``"reverse"``.
* ``"auto"`` — :func:`resolve_mode`: forward mode up to :data:`AUTO_FORWARD_MAX_GAINS` gains,
  reverse mode beyond (the crossover measured inside the tuner, ``benchmarks/gradient_cost.py``).

Measured on XLA:CPU (``benchmarks/gradients.py``, ``benchmarks/results/gradients.json``,
docs/tuning.md; a loaded 2-core machine, ratios ±50 % between runs): with 4 gains forward mode
with the seed chunk divided by ``n`` (:func:`forward_chunk`) costs ~5 forward passes against
~5–11 for checkpointed reverse mode; on the AUV autopilot (8 gains) 2.8–4.6 against 8–13; with 8
gains on the benchmark reverse mode is the cheaper. :data:`DEFAULT_MODE` is ``"forward"``.
On the Lv.2 loss at B = 64 (K = 600, 8 gains, ``benchmarks/gradients.py --lv2-only``, interleaved,
load average 12–17) forward mode cost 8.0× a forward pass in CPU time (12.4× wall), and 5.4×
(CPU) with the wave field through :func:`local_wave_jacobian`. Dividing the chunk by ``n``
(:func:`forward_chunk`) was slower there (11.7–25.7× wall against 8.1–8.2× for chunk = B).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array
from jax.flatten_util import ravel_pytree

GRAD_MODES = ("forward", "reverse", "remat", "auto")
DEFAULT_MODE = "forward"
#: ``"auto"`` takes forward mode up to this many gains, reverse mode beyond. Measured inside the
#: tuner at the full horizon (benchmarks/results/gradient_cost.json, docs/tuning.md "The gradient
#: step's price and step rule"; a 2-core machine at load 13-19, ratios ±50 %): on the benchmark
#: loop (K = 700, 32 seeds) forward mode cost 5.3x a forward evaluation with 8 gains, reverse
#: 8.4x, about equal with 4 (11.9x, 11.1x); reverse mode's cost did not grow with the number of
#: reals (6-11x from 8 to 512). Forward mode beyond 8 gains was not timed there (its tangents
#: widen every buffer n-fold: benchmarks/gradients.py, docs/tuning.md "Gradients").
AUTO_FORWARD_MAX_GAINS = 8
#: the ``checkpoint`` argument of the loss (:meth:`mfacjax.tuning.MonteCarloLoss.__call__`) per mode
CHECKPOINT_OF = {"forward": False, "reverse": True, "remat": "blocks"}


def forward_chunk(n: int, dtype=jnp.float32) -> int:
    """Seed chunk for forward mode with ``n`` tangents: the default chunk
    (:func:`mfacjax.sim._xla_cpu.auto_chunk_size`) divided by ``n``, so that the ``n``-wide
    tangent buffers stay as small as the forward pass's (measured: 2–4x faster than the default
    chunk at 4 gains)."""
    from mfacjax.sim._xla_cpu import SMALL_BUFFER_BYTES

    return max(1, SMALL_BUFFER_BYTES // (jnp.dtype(dtype).itemsize * max(1, n)))


def seed_chunk(seeds: int, cap: int) -> int:
    """Chunk size for ``seeds`` seeds in chunks of at most ``cap``: the fewest chunks
    ``n = ⌈seeds / cap⌉``, each ``⌈seeds / n⌉`` seeds (50 seeds, cap 32: 2 × 25; 33: 2 × 17, one
    padded seed). ``seeds`` itself when it fits one chunk."""
    n = -(-seeds // max(1, cap))
    return -(-seeds // n)


def check_mode(mode: str) -> str:
    if mode not in GRAD_MODES:
        raise ValueError(f"grad_mode must be one of {GRAD_MODES}, got {mode!r}")
    return mode


def resolve_mode(mode: str, n: int) -> str:
    """The mode that runs for ``n`` tuned reals: ``mode`` itself, or for ``"auto"`` forward mode
    when ``n ≤ AUTO_FORWARD_MAX_GAINS``, else ``"reverse"``."""
    check_mode(mode)
    if mode != "auto":
        return mode
    return "forward" if n <= AUTO_FORWARD_MAX_GAINS else "reverse"


def per_seed_gradients(per_seed: Callable[[Array, Array], Array], mode: str, chunk: int | None = None
                       ) -> Callable[[Array, Array], tuple[Array, Array]]:
    """``(z, keys) -> (J (B,), G (B, n))``: the per-seed costs ``J_i(z)`` of ``per_seed(z, keys)``
    (``z`` a flat vector of ``n`` reals, ``keys`` (B,)) and their gradients ``G_i = ∂J_i/∂z``.

    ``mode="forward"``: one ``jax.jvp`` of the whole vector ``J`` per basis direction, vmapped
    (the tangents *are* the per-seed gradients: the cost of one gradient of the mean).
    ``"reverse"`` / ``"remat"``: ``jax.value_and_grad`` of one seed's cost, vmapped over the seeds
    in chunks of ``chunk`` (``lax.map``; ``None``: one chunk), so the per-seed gradients cost one
    backward pass of the batch, not ``B``. ``per_seed`` chooses its own checkpointing
    (:data:`CHECKPOINT_OF`); ``"auto"`` must be resolved first (:func:`resolve_mode`).
    """
    if mode not in ("forward", "reverse", "remat"):
        raise ValueError(
            f"grad_mode must be one of ('forward', 'reverse', 'remat') here (resolve 'auto' first), got {mode!r}"
        )

    if mode == "forward":
        def fwd(z, keys):
            basis = jnp.eye(z.shape[0], dtype=z.dtype)
            J, T = jax.vmap(lambda t: jax.jvp(lambda v: per_seed(v, keys), (z,), (t,)), out_axes=(None, 0))(basis)
            return J, T.T
        return fwd

    def rev(z, keys):
        B = keys.shape[0]
        C = B if chunk is None else max(1, min(int(chunk), B))
        one = jax.value_and_grad(lambda v, k: per_seed(v, k[None])[0])
        batch = jax.vmap(one, in_axes=(None, 0))
        if C >= B:
            return batch(z, keys)
        n = -(-B // C)
        idx = jnp.minimum(jnp.arange(n * C), B - 1)
        J, G = jax.lax.map(lambda k: batch(z, k), keys[idx].reshape((n, C)))
        return J.reshape(-1)[:B], G.reshape((n * C, -1))[:B]
    return rev


def reduced_gradient(J: Array, G: Array, reduce: Callable[[Array], Array]) -> tuple[Array, Array, Array]:
    """``(value, g, C)`` of the reduced cost ``value = reduce(J)`` (mean, CVaR, …) from the
    per-seed costs ``J`` (B,) and gradients ``G`` (B, n): ``w = ∂reduce/∂J`` (B,), the gradient
    ``g = Gᵀ w`` (n,) and the per-seed contributions ``C_i = B · w_i · G_i`` (B, n), whose mean
    over seeds is ``g`` (for the mean, ``C = G``): their spread over seeds gives the gradient's
    standard error (:func:`snr`)."""
    value, w = jax.value_and_grad(reduce)(J)
    g = G.T @ w
    return value, g, (J.shape[0] * w)[:, None] * G


def snr(C: Any) -> Any:
    """Per-coordinate signal-to-noise ratio of the mean of the per-seed contributions ``C``
    (B, n) (NumPy): ``|mean_i C_ij| / (std_i C_ij / √B)`` (sample std, ``ddof=1``); ``inf`` where
    the spread is 0 and the mean is not, 0 where both are; ``nan`` for ``B < 2``."""
    import numpy as np

    C = np.asarray(C, np.float64)
    B = C.shape[0]
    if B < 2:
        return np.full(C.shape[1:], np.nan)
    m = np.abs(C.mean(0))
    se = C.std(0, ddof=1) / np.sqrt(B)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(se > 0, m / np.where(se > 0, se, 1.0), np.where(m > 0, np.inf, 0.0))


def value_and_grad(f: Callable[[Any], Array], mode: str = DEFAULT_MODE) -> Callable[[Any], tuple[Array, Any]]:
    """``z -> (f(z), ∇f(z))`` for a scalar ``f`` of a pytree ``z`` (the unconstrained gains).

    ``mode="forward"``: one ``jax.jvp`` per leaf element of ``z``, vmapped (the value is the
    shared primal); ``mode="reverse"`` or ``"remat"``: ``jax.value_and_grad``. ``f`` decides
    itself whether its scan is checkpointed (see :class:`mfacjax.tuning.MonteCarloLoss`);
    ``"auto"`` is resolved by the number of reals in ``z`` (:func:`resolve_mode`).
    """
    check_mode(mode)
    if mode == "auto":
        def auto(z):
            return value_and_grad(f, resolve_mode("auto", ravel_pytree(z)[0].shape[0]))(z)
        return auto
    if mode in ("reverse", "remat"):
        return jax.value_and_grad(f)

    def vg(z):
        flat, unravel = ravel_pytree(z)
        basis = jnp.eye(flat.shape[0], dtype=flat.dtype)

        def one(t):
            return jax.jvp(lambda v: f(unravel(v)), (flat,), (t,))

        value, tangents = jax.vmap(one, out_axes=(None, 0))(basis)
        return value, unravel(tangents)

    return vg


# ----------------------------------------------------------------------------- cheaper tangents of the wave field
def local_wave_jacobian(loop: Any) -> Any:
    """``loop`` (a guarded AUV autopilot, any wrappers) with the ocean's wave kinematics
    differentiated through a *local Jacobian*: the same values (to rounding), the same first
    derivatives, fewer tangent operations in forward mode. For the loss that is *differentiated*:
    a forward-only run of it computes the local Jacobian for nothing (evaluate with the original).

    The wave field at the vehicle, ``w(x) = Σ_j a_j(·) e^{−k_j z}`` over the ``N`` components
    (seven outputs: elevation, orbital velocities and accelerations), depends on the gains only
    through the vehicle's position ``x = (north, east, depth)``. Forward mode with ``n`` gains
    propagates ``n`` tangents through every one of the ``N`` components (7·N·n products per
    step). Here the step computes instead, at ``x₀ = stop_gradient(x)``,

        w = w(x₀) + J(x₀) (x − x₀),   J = ∂w/∂x (7 × 3, three jvp directions through the N components)

    whose value is ``w(x₀)`` (``x − x₀ = 0``; equal to the original to rounding: XLA may fuse
    the primal differently) and whose derivative is ``J ∂x/∂θ``: the chain rule of the original,
    with the ``N``-component work done for 3 directions instead of ``n``. (A ``jax.custom_jvp``
    rule with the same Jacobian measured slower than plain forward mode: under the vmapped
    tangents JAX batched the rule's primal part as well.) The wave field's own parameters and realisation carry no
    derivative here (nothing of theirs is a gain); second derivatives are not those of the original. Reverse mode gets
    the same first derivatives. A loop without an autopilot ocean is returned unchanged.
    """
    import dataclasses

    from mfacjax.ocean.ocean import Ocean
    from mfacjax.ocean.waves import Waves

    @dataclasses.dataclass(frozen=True)
    class _LocalJacobianWaves(Waves):
        def kinematics(self, params, state, t, north, east, depth):
            sg = jax.lax.stop_gradient
            p, s, tt = sg(params), sg(state), sg(t)
            x0 = jnp.stack([sg(north), sg(east), sg(depth)])

            def w(x):
                return Waves.kinematics(self, p, s, tt, x[0], x[1], x[2])

            basis = jnp.eye(3, dtype=x0.dtype)
            w0, J = jax.vmap(lambda d: jax.jvp(w, (x0,), (d,)), out_axes=(None, 0))(basis)
            dx = jnp.stack([north, east, depth]) - x0
            return type(w0)(*(v + jnp.dot(Jv, dx) for v, Jv in zip(w0, J)))

    @dataclasses.dataclass(frozen=True)
    class _LocalJacobianOcean(Ocean):
        def _parts(self):
            c, w, s = Ocean._parts(self)
            return c, _LocalJacobianWaves(w.n_components, w.spectrum, w.bands), s

    def swap(node: Any) -> Any:
        if not dataclasses.is_dataclass(node):
            return node
        names = {f.name for f in dataclasses.fields(node)}
        if "ocean" in names and type(node.ocean) is Ocean:
            return dataclasses.replace(node, ocean=_LocalJacobianOcean(**{f.name: getattr(node.ocean, f.name)
                                                                           for f in dataclasses.fields(node.ocean)}))
        if "loop" in names:
            return dataclasses.replace(node, loop=swap(node.loop))
        return node

    return swap(loop)
