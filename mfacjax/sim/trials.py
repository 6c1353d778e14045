"""The iteration axis: the same task repeated over trials, learning between them.

:func:`run_trials` repeats a rollout ``J`` times per seed (a host loop over one compiled trial, or an
outer ``lax.scan`` when traced), and between
trials lets a :class:`~mfacjax.base.Learner` update what the next trial runs with (for the IESO
loops, the feedforward profile of docs/equations.md §4: ``mfacjax.loops.FeedforwardLearner``; for
the AUV's repeated path, the learners of :mod:`mfacjax.learning`, aligned by arc length,
docs/learning.md). The driver knows only the loop and learner protocols.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax._validate import check_int
from mfacjax.sim.result import Result
from mfacjax.sim.rollout import SaveAt, _check_key, as_inputs, horizon, run, traced


class Trials(NamedTuple):
    """Result of :func:`run_trials` (batch axis (B,) in front of every field).

    metrics:    per-trial metrics, each (B, J).
    status:     per-trial status codes, (B, J); ``k_fail`` likewise.
    last:       :class:`~mfacjax.sim.result.Result` of the last trial (its trajectory per ``save``).
    learned:    the learner's state after the last trial (e.g. the feedforward profile).
    trajectory: per-trial saved signals (B, J, K, …) when ``keep="all"``, else ``None``.
    """

    metrics: dict
    status: Array
    k_fail: Array
    last: Result
    learned: Any
    trajectory: Any

    @property
    def valid(self) -> Array:
        """Per seed and trial: valid to the end of the trial."""
        return self.status == 0


def _trial_fn(loop, learner, params, key, xs, save, checkpoint):
    """``trial(lstate, j) -> (lstate, Result)``: trial ``j`` of one seed (its randomness from
    ``fold_in(key, j)``), then the learner's update; the one definition both drivers run."""
    rec = SaveAt(fn=_Both(learner, save))

    def trial(lstate, j):
        p_j, xs_j = learner.apply(lstate, params, xs)
        r = run(loop, p_j, jax.random.fold_in(key, j), xs_j, rec, checkpoint, 1)
        for_learner, kept = r.trajectory
        lstate = learner.update(lstate, p_j, for_learner)
        return lstate, r._replace(trajectory=kept)

    return trial


def _outputs(r: Result, keep: str) -> tuple:
    """What a trial adds to the per-trial record: metrics, status, k_fail (and its trajectory)."""
    return r.metrics, r.status, r.k_fail, r.trajectory if keep == "all" else None


def _run_trials(loop, learner, params, key, xs, n_trials, save, keep, checkpoint):
    trial = _trial_fn(loop, learner, params, key, xs, save, checkpoint)

    # One copy of the mission in the program: every trial runs in the one scan, and the last
    # trial's result rides in the carry (starting from zeros of its shape), where the former
    # driver ran the last trial again after the scan. Two copies doubled the compile of every
    # trials program (the Lv.2 demo's 19 s -> 48 s with the hoisted flag set, docs/scale.md).
    def body(carry, j):
        lstate, _ = carry
        lstate, r = trial(lstate, j)
        return (lstate, r), _outputs(r, keep)

    lstate = learner.init(params, xs)
    shapes = jax.eval_shape(trial, lstate, jnp.uint32(0))[1]
    last0 = jax.tree.map(lambda s: _zeros(s, key), shapes)
    (lstate, last), (m, st, kf, traj) = jax.lax.scan(body, (lstate, last0), jnp.arange(n_trials, dtype=jnp.uint32))
    return Trials(metrics=m, status=st, k_fail=kf, last=last, learned=lstate, trajectory=traj)


@functools.partial(jax.jit, static_argnames=("learner",))
def _init_batch(learner, params, keys, xs):
    """The learner's initial state, one per seed (B, …)."""
    return jax.vmap(lambda _: learner.init(params, xs))(keys)


@functools.partial(jax.jit, static_argnames=("loop", "learner", "save", "keep", "checkpoint"))
def _one_trial_batch(loop, learner, params, keys, xs, lstate, j, *, save, keep, checkpoint):
    """Trial ``j`` (traced: one program for every trial) of every seed: the learner states after
    it, the trial's record (:func:`_outputs`) and its :class:`Result`."""
    def one(key, ls):
        ls, r = _trial_fn(loop, learner, params, key, xs, save, checkpoint)(ls, j)
        return ls, _outputs(r, keep), r

    return jax.vmap(one)(keys, lstate)


def _run_trials_host(loop, learner, params, keys, xs, *, n_trials, save, keep, checkpoint):
    """The trials as a host loop over one compiled trial (concrete calls): the same ``trial`` as
    the scan of :func:`_run_trials`, its numbers equal to rounding (compiled as its own program,
    XLA fuses it otherwise: float64 to 1e-9 in ``tests/test_sim.py``; the Lv.2 ILC demo's float32
    metrics within 7e-6 relative).

    Why: XLA:CPU's hoisted flag set compiles a ``while`` loop whose body holds the whole mission
    and a learner's update as one kernel; for the arc-length learners (ILC, MFAILC) that compile
    ran past 15 min for three trials where one trial compiles in 28 s (docs/scale.md). A host loop
    over the trials compiles the trial once and costs one dispatch per trial."""
    lstate = _init_batch(learner, params, keys, xs)
    recs = []
    for j in range(n_trials):
        lstate, out, last = _one_trial_batch(loop, learner, params, keys, xs, lstate, jnp.uint32(j), save=save,
                                             keep=keep, checkpoint=checkpoint)
        recs.append(out)
    m, st, kf, traj = jax.tree.map(lambda *a: jnp.stack(a, axis=1), *recs)
    return Trials(metrics=m, status=st, k_fail=kf, last=last, learned=lstate, trajectory=traj)


def _zeros(s: jax.ShapeDtypeStruct, key: Array) -> Array:
    """Zeros of shape and dtype ``s``; a typed PRNG key leaf gets zero key data of ``key``'s
    implementation (the initial carry of a trial's result, overwritten by the first trial)."""
    if jnp.issubdtype(s.dtype, jax.dtypes.prng_key):
        data = jax.random.key_data(key)
        return jax.random.wrap_key_data(jnp.zeros(s.shape + data.shape, data.dtype), impl=jax.random.key_impl(key))
    return jnp.zeros(s.shape, s.dtype)


class _Both(NamedTuple):
    """Hashable pair selector: what the learner needs and what the user keeps."""

    learner: Any
    save: SaveAt

    def __call__(self, out):
        return self.learner.save(out), self.save.select(out)


@functools.partial(jax.jit, static_argnames=("loop", "learner", "n_trials", "save", "keep", "checkpoint"))
def _run_trials_batch(loop, learner, params, keys, xs, *, n_trials, save, keep, checkpoint):
    f = lambda key: _run_trials(loop, learner, params, key, xs, n_trials, save, keep, checkpoint)
    return jax.vmap(f)(keys)


def run_trials(
    loop: Any,
    params: Any,
    keys: Array,
    xs: Any,
    n_trials: int,
    *,
    learner: Any,
    save: SaveAt = SaveAt(),
    keep: str = "last",
    checkpoint: bool = False,
) -> Trials:
    """Repeat the same task for ``n_trials`` trials per seed, learning between trials.

    Trials ``j`` in turn (carry: the learner's state), inner scan over time, vmapped over
    ``keys`` (shape (B,)), jitted: a concrete call runs a host loop over one compiled trial, a
    traced one (inside a user's ``jit`` or ``grad``) an outer ``lax.scan`` — the same trial,
    the same numbers to rounding. Trial ``j`` of seed key ``s`` draws its
    randomness from ``fold_in(s, j)``: repeatable disturbances (step, sine) are identical in every
    trial, random ones (noise, random walk) are new.

    Args:
      loop, params, xs: as for :func:`~mfacjax.sim.simulate` (``xs`` shared by all seeds).
      n_trials: J ≥ 1 (static).
      learner: a :class:`~mfacjax.base.Learner` (static, hashable), e.g.
        ``SISOLoop.learner(lead=3, q_window=5)``.
      save: what to keep of each step of the last trial (and of every trial with ``keep="all"``).
      keep: ``"last"`` or ``"all"``.
    """
    check_int("trials", n_trials, 1)
    if keep not in ("last", "all"):
        raise ValueError(f"keep must be 'last' or 'all', got {keep!r}")
    _check_key(keys, None)
    if keys.ndim != 1:
        raise ValueError(f"keys must have shape (B,) (one typed key per run), got shape {keys.shape}")
    xs = as_inputs(xs)
    horizon(xs)
    kw = dict(n_trials=n_trials, save=save, keep=keep, checkpoint=checkpoint)
    if traced(params, keys, xs):
        return _run_trials_batch(loop, learner, params, keys, xs, **kw)  # inside a user's jit/grad: one program
    return _run_trials_host(loop, learner, params, keys, xs, **kw)
