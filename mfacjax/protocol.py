"""A construction-time check of the block protocol (:mod:`mfacjax.base`) for user blocks.

:func:`check_block` runs a block's ``params``/``init``/``step`` (and ``output``) once under
abstract evaluation (``jax.eval_shape``: shapes and dtypes only, nothing compiled or computed)
with the inputs the SISO loop gives it, and raises a ``ValueError`` that names the method or the
field that breaks the protocol:

* a missing method (``params``, ``init``, ``step``; ``output`` for a plant, ``estimate`` and the
  ``model`` attribute for an observer), or a block that is not hashable (the loop is a static
  ``jit`` argument: blocks are frozen dataclasses);
* ``params()`` that does not accept ``dtype=``, or returns floating leaves of another dtype;
* ``init`` or ``step`` that raises, or ``step`` that does not return ``(state, outputs)``;
* a state whose tree structure, or a leaf's shape/dtype, changes between ``init`` and ``step``
  (both structures are given);
* outputs that lack a field the loop reads (a controller's ``u``, ``du``, and ``increment`` when
  it declares ``data_model = True``; an observer's ``f_hat``; an environment's ``d`` and ``v``),
  or a plant output ``y`` that is not a scalar.

An **environment** block (:class:`mfacjax.environment.Environment` or a user's own, e.g. a
random-phase wave) has ``params(dtype=None)``, ``init(params, key)`` and ``step(params, state, k)``
returning ``(state, outputs with d and v)``; it is checked like the others when the loop is built.

:class:`mfacjax.loops.SISOLoop` calls :func:`check_siso` when it is built. Checks are cached per
(block, kind, dtype): a block that passed once costs nothing the next time.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp

from mfacjax import tree
from mfacjax.controllers.base import ControllerInputs, has_data_model
from mfacjax.observers import ObserverInputs
from mfacjax.plants.benchmarks import PlantInputs

KINDS = ("plant", "controller", "observer", "environment", "ocean")

#: Per kind: methods and attributes it must have, and the output fields the loop reads.
REQUIRED = {
    "plant": {"methods": ("params", "init", "output", "step"), "attributes": (), "outputs": ()},
    "controller": {"methods": ("params", "init", "step"), "attributes": (), "outputs": ("u", "du")},
    "observer": {"methods": ("params", "init", "estimate", "step"), "attributes": ("model",), "outputs": ("f_hat",)},
    "environment": {"methods": ("params", "init", "step"), "attributes": (), "outputs": ("d", "v")},
    # the autopilot's environment: the fluid at the vehicle (mfacjax.ocean.FluidAtVehicle) and the sensors
    "ocean": {"methods": ("params", "init", "step", "measure"), "attributes": (),
              "outputs": ("vn", "ve", "vd", "an", "ae", "ad", "elevation", "yaw_moment")},
}

_SIGNATURES = {
    "plant": "params(..., dtype=None) -> P, init(params) -> S, output(params, state) -> y(k) (shape ()), "
    "step(params, state, PlantInputs(u, k, d)) -> (state, y(k+1))",
    "controller": "params(..., dtype=None) -> P, init(params) -> S, "
    "step(params, state, ControllerInputs(y, y_ref_next, dhat)) -> (state, outputs with fields u, du; "
    "with data_model = True also phi (L,) and increment)",
    "observer": "params(..., dtype=None) -> P, init(params, y0) -> S, estimate(params, state, f_ff) -> d_hat, "
    "step(params, state, ObserverInputs(y, pg_increment, du, f_ff)) -> (state, outputs with field f_hat); "
    "attribute model ('pg', 'nominal' or 'gao')",
    "environment": "params(..., dtype=None) -> P, init(params, key) -> S (key: the run's typed PRNG key), "
    "step(params, state, k) -> (state, outputs with fields d (output disturbance d(k)) and v "
    "(measurement noise v(k)), shape () each; k: the int32 step index)",
    "ocean": "params(..., sample_time=0.1, dtype=None) -> P, init(params, key) -> S, "
    "step(params, state, OceanInputs(k, north, east, down)) -> (state, outputs with fields vn, ve, vd, an, ae, ad, "
    "elevation, yaw_moment, shape () each), measure(params, state, k, y) -> y with sensor noise",
}


class ProtocolError(ValueError):
    """A block breaks the protocol; the message names the block, the method and the field."""


def check_block(block: Any, kind: str, *, dtype: Any = None) -> None:
    """Check that ``block`` follows the protocol of a ``kind`` (``"plant"``, ``"controller"``,
    ``"observer"``) block; :class:`ProtocolError` (a ``ValueError``) naming what breaks it.

    ``dtype``: the float dtype ``params(dtype=…)`` is asked for (default: JAX's default float).
    ``params`` is called concretely with its defaults (as the loop does for a block whose params
    are left out); a ``params`` without defaults for every other argument skips the abstract
    checks of ``init``/``step`` (they need a params tree)."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    try:
        hash(block)
    except TypeError:
        raise ProtocolError(
            f"{kind} {type(block).__name__} is not hashable: a block is a static configuration (the loop is a static "
            "jit "
            "argument); declare it with @dataclasses.dataclass(frozen=True)"
        ) from None
    dt = jnp.dtype(jnp.result_type(float) if dtype is None else dtype)
    _check_cached(type(block), block, kind, dt.name)


def check_siso(plant: Any, controller: Any, observer: Any = None, env: Any = None) -> None:
    """:func:`check_block` of the blocks of a SISO loop (what :class:`~mfacjax.loops.SISOLoop` runs),
    its environment block included (``env``; ``None``: not checked)."""
    check_block(plant, "plant")
    check_block(controller, "controller")
    if observer is not None:
        check_block(observer, "observer")
    if env is not None:
        check_block(env, "environment")


@functools.lru_cache(maxsize=256)
def _check_cached(cls: type, block: Any, kind: str, dtype: str) -> None:
    name = f"{kind} {cls.__name__}"
    req = REQUIRED[kind]
    for m in req["methods"]:
        if not callable(getattr(block, m, None)):
            raise ProtocolError(f"{name} has no method `{m}`; a {kind} block has {_SIGNATURES[kind]}")
    for a in req["attributes"]:
        if not hasattr(block, a):
            raise ProtocolError(f"{name} has no attribute `{a}`; a {kind} block has {_SIGNATURES[kind]}")
    dt = jnp.dtype(dtype)
    params = _params(block, name, dt)
    if params is None:
        return
    bad = [(_path(kp), x.dtype) for kp, x in jax.tree_util.tree_flatten_with_path(params)[0]
           if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating) and x.dtype != dt]
    if bad:
        raise ProtocolError(
            f"{name}.params(dtype={dt.name}) returned leaf {bad[0][0]} as {bad[0][1]}: build every float leaf with the "
            "requested dtype (e.g. jnp.asarray(value, dtype)); the run's dtype is the widest float among the params"
        )
    z = jax.ShapeDtypeStruct((), dt)
    k = jax.ShapeDtypeStruct((), jnp.int32)
    init_args: tuple = (z,) if kind == "observer" else (jax.random.key(0),) if kind in ("environment", "ocean") else ()
    state = _abstract(f"{name}.init", lambda p, *a: block.init(p, *a), params, *init_args)
    if kind == "plant":
        y = _abstract(f"{name}.output", block.output, params, state)
        _scalar(y, f"{name}.output(params, state)", "y(k)")
        inputs = PlantInputs(u=z, k=k, d=z)
    elif kind == "controller":
        inputs = ControllerInputs(y=z, y_ref_next=z, dhat=z)
    elif kind == "environment":
        inputs = k
    elif kind == "ocean":
        from mfacjax.ocean.ocean import OceanInputs  # here: the SISO checks need no ocean

        inputs = OceanInputs(k=k, north=z, east=z, down=z)
    else:
        _abstract(f"{name}.estimate", block.estimate, params, state, z)
        inputs = ObserverInputs(
            y=z, pg_increment=z, du=z, f_ff=z, u=z
        )  # the channel passes the applied u (gao needs it)
    ret = _abstract(f"{name}.step", block.step, params, state, inputs)
    if not (isinstance(ret, tuple) and len(ret) == 2):
        raise ProtocolError(f"{name}.step must return a pair (state, outputs), got {_describe(ret)}")
    new, out = ret
    _same_state(name, state, new)
    if kind == "plant":
        _scalar(out, f"{name}.step(...)[1]", "y(k+1)")
    fields = req["outputs"]
    if kind == "controller" and has_data_model(block):
        fields += ("increment",)  # an IESO reads the data model's increment (silently 0 if missing)
    for field in fields:
        if not hasattr(out, field):
            why = " (the class declares data_model = True)" if field == "increment" else ""
            raise ProtocolError(
                f"{name}.step outputs lack the field `{field}` that the loop reads{why} (outputs: {_describe(out)}); "
                f"return a NamedTuple with fields {', '.join(fields)}"
            )
        _scalar(getattr(out, field), f"{name}.step outputs .{field}", field)


def _params(block: Any, name: str, dt: jnp.dtype) -> Any:
    try:
        return block.params(dtype=dt)
    except TypeError as e:
        import inspect

        try:
            sig = inspect.signature(block.params)
        except (TypeError, ValueError):
            sig = None
        takes_dtype = (
            sig is None or "dtype" in sig.parameters or any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
        )
        if not takes_dtype:
            raise ProtocolError(
                f"{name}.params() does not accept dtype=: add a keyword `dtype=None` and build every float leaf with "
                "it "
                "(the loop asks each block for its params in the run's dtype)"
            ) from None
        missing = sig is not None and any(
            p.default is p.empty
            and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
            and p.name != "dtype"
            for p in sig.parameters.values()
        )
        if missing:
            return None  # needs values the check does not have; init/step are checked when they are called
        raise ProtocolError(f"{name}.params(dtype={dt.name}) raised TypeError: {e}") from e
    except ValueError as e:
        raise ProtocolError(f"{name}.params(dtype={dt.name}) with its defaults raised: {e}") from e


def _abstract(what: str, fn, *args: Any) -> Any:
    try:
        return jax.eval_shape(fn, *args)
    except ProtocolError:
        raise
    except Exception as e:  # noqa: BLE001 - any failure of user code is reported with the method named
        raise ProtocolError(f"{what} failed under abstract evaluation: {type(e).__name__}: {e}") from e


def _same_state(name: str, old: Any, new: Any) -> None:
    t_old, t_new = jax.tree.structure(old), jax.tree.structure(new)
    if t_old != t_new:
        raise ProtocolError(
            f"{name}.step returns a state whose structure differs from {name.split()[1]}.init's "
            f"(the loop scans the state: it must keep one structure):\n  init: {_structure(old)}\n  step: "
            f"{_structure(new)}"
        )
    for (kp, a), b in zip(jax.tree_util.tree_flatten_with_path(old)[0], jax.tree.leaves(new)):
        if (a.shape, a.dtype) != (b.shape, b.dtype):
            raise ProtocolError(
                f"{name}.step returns state leaf {_path(kp) or '<root>'} as {b.dtype}{list(b.shape)} where init gives "
                f"{a.dtype}{list(a.shape)}: every state leaf must keep its shape and dtype"
            )


def _structure(x: Any) -> str:
    """A tree as ``Name(field: dtype[shape], …)``: readable where a ``PyTreeDef`` is not."""
    if hasattr(x, "_fields"):
        return f"{type(x).__name__}(" + ", ".join(f"{f}: {_structure(getattr(x, f))}" for f in x._fields) + ")"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{k!r}: {_structure(v)}" for k, v in x.items()) + "}"
    if isinstance(x, (tuple, list)):
        inner = ", ".join(_structure(v) for v in x)
        return (
            f"({inner},)"
            if isinstance(x, tuple) and len(x) == 1
            else (f"({inner})" if isinstance(x, tuple) else f"[{inner}]")
        )
    if x is None:
        return "None"
    return _describe(x)


def _scalar(x: Any, what: str, field: str) -> None:
    if not (hasattr(x, "shape") and hasattr(x, "dtype")) or x.shape != ():
        raise ProtocolError(f"{what}: `{field}` must be one array of shape (), got {_describe(x)}")


def _describe(x: Any) -> str:
    if hasattr(x, "_fields"):
        return f"{type(x).__name__}({', '.join(x._fields)})"
    if hasattr(x, "shape") and hasattr(x, "dtype"):
        return f"{x.dtype}{list(x.shape)}"
    if isinstance(x, tuple):
        return f"a tuple of {len(x)}"
    return type(x).__name__


def _path(kp: Any) -> str:
    return tree.key_name(kp)  # the dotted path that --set and the tuners take
