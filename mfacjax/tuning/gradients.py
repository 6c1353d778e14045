"""Value and gradient of a scalar loss of a few gains, by forward or reverse mode.

* ``"forward"`` — forward-mode sensitivities (DiffTune's sensitivity propagation): the tangents
  ``∂x(k)/∂θ_j`` of every gain ``θ_j`` are propagated through the scan alongside the state
  (``jax.jvp`` vmapped over the ``n`` basis directions: the primal runs once, the tangents are
  ``n`` columns wide). No residuals are stored, memory is O(n · carry); the cost grows with
  ``n``.
* ``"reverse"`` — ``jax.value_and_grad`` through a checkpointed scan (the step is recomputed in
  the backward pass; memory O(K · carry)), cost independent of ``n``.

Measured on XLA:CPU (``benchmarks/gradients.py``, ``benchmarks/results/gradients.json``,
docs/tuning.md; a loaded 2-core machine, ratios ±50 % between runs): with 4 gains forward mode
with the seed chunk divided by ``n`` (:func:`forward_chunk`) costs ~5 forward passes against
~5–11 for checkpointed reverse mode; on the AUV autopilot (8 gains) 2.8–4.6 against 8–13; with 8
gains on the benchmark reverse mode is the cheaper. :data:`DEFAULT_MODE` is ``"forward"``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
from jax import Array
from jax.flatten_util import ravel_pytree

GRAD_MODES = ("forward", "reverse")
DEFAULT_MODE = "forward"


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


def value_and_grad(f: Callable[[Any], Array], mode: str = DEFAULT_MODE) -> Callable[[Any], tuple[Array, Any]]:
    """``z -> (f(z), ∇f(z))`` for a scalar ``f`` of a pytree ``z`` (the unconstrained gains).

    ``mode="forward"``: one ``jax.jvp`` per leaf element of ``z``, vmapped (the value is the
    shared primal); ``mode="reverse"``: ``jax.value_and_grad``. ``f`` decides itself whether its
    scan is checkpointed (see :class:`mfacjax.tuning.MonteCarloLoss`).
    """
    check_mode(mode)
    if mode == "reverse":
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
    differentiated through a *local Jacobian*: the same values (the primal is the original code),
    the same first derivatives, fewer tangent operations in forward mode.

    The wave field at the vehicle, ``w(x) = Σ_j a_j(·) e^{−k_j z}`` over the ``N`` components
    (seven outputs: elevation, orbital velocities and accelerations), depends on the gains only
    through the vehicle's position ``x = (north, east, depth)``. Plain forward mode with ``n``
    gains propagates ``n`` tangents through every one of the ``N`` components (~7·N·n products per
    step). Here a ``jax.custom_jvp`` rule computes ``J = ∂w/∂x`` (7 × 3: three jvp directions
    through the ``N`` components, independent of ``n``) and returns the tangent ``J ẋ`` (21
    products per tangent): the chain rule of the original. The wave field's own parameters,
    realisation and time carry no derivative through it (nothing of theirs is a gain). Reverse
    mode transposes ``J ẋ`` (the same first derivatives); higher derivatives are not supported.
    A loop without an autopilot ocean is returned unchanged (equal).
    """
    import dataclasses

    from mfacjax.ocean.ocean import Ocean
    from mfacjax.ocean.waves import Waves

    @dataclasses.dataclass(frozen=True)
    class _LocalJacobianWaves(Waves):
        def kinematics(self, params, state, t, north, east, depth):
            base = Waves(self.n_components, self.spectrum, self.bands)
            return _wave_kinematics(base, params, state, t, jnp.stack([north, east, depth]))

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


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _wave_kinematics(waves: Any, params: Any, state: Any, t: Array, x: Array) -> Any:
    return waves.kinematics(params, state, t, x[0], x[1], x[2])


@_wave_kinematics.defjvp
def _wave_kinematics_jvp(waves: Any, primals, tangents):
    params, state, t, x = primals
    dx = tangents[3]

    def w(xx):
        return waves.kinematics(params, state, t, xx[0], xx[1], xx[2])

    w0, J = jax.vmap(lambda d: jax.jvp(w, (x,), (d,)), out_axes=(None, 0))(jnp.eye(3, dtype=x.dtype))
    return w0, type(w0)(*(jnp.dot(Jv, dx) for Jv in J))
