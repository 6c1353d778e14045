"""The construction-time protocol check (mfacjax/protocol.py): each broken-protocol case is named
by method or field, a good block passes, the check is abstract (nothing runs) and the loop calls it."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import pytest

from mfacjax import Environment, ffdl, siso
from mfacjax.controllers import PID, cfdl
from mfacjax.loops import SISOLoop
from mfacjax.observers import ieso, linear_eso
from mfacjax.plants import PaperBenchmark
from mfacjax.protocol import ProtocolError, check_block


class TankParams(NamedTuple):
    a: jax.Array
    b: jax.Array


class TankState(NamedTuple):
    y: jax.Array


@dataclasses.dataclass(frozen=True)
class Tank:
    """y(k+1) = a y(k) + b u(k) + d(k): a good plant block."""

    def params(self, a: float = 0.9, b: float = 0.5, dtype=None) -> TankParams:
        dt = jnp.result_type(float) if dtype is None else dtype
        return TankParams(jnp.asarray(a, dt), jnp.asarray(b, dt))

    def init(self, params):
        return TankState(jnp.zeros((), params.a.dtype))

    def output(self, params, state):
        return state.y

    def step(self, params, state, inputs):
        y = params.a * state.y + params.b * inputs.u + inputs.d
        return TankState(y), y


@dataclasses.dataclass(frozen=True)
class NoDtype(Tank):
    def params(self, a: float = 0.9, b: float = 0.5):  # type: ignore[override]
        return TankParams(jnp.asarray(a), jnp.asarray(b))


@dataclasses.dataclass(frozen=True)
class WrongDtype(Tank):
    def params(self, a: float = 0.9, b: float = 0.5, dtype=None):  # type: ignore[override]
        return TankParams(jnp.asarray(a, dtype), jnp.asarray(b, jnp.float16))


class Tank2State(NamedTuple):
    y: jax.Array
    y1: jax.Array


@dataclasses.dataclass(frozen=True)
class StateChanges(Tank):
    def step(self, params, state, inputs):  # returns a state of another structure than init's
        y = params.a * state.y + params.b * inputs.u + inputs.d
        return Tank2State(y, state.y), y


@dataclasses.dataclass(frozen=True)
class StateDtypeChanges(Tank):
    def step(self, params, state, inputs):
        y = (params.a * state.y + params.b * inputs.u + inputs.d).astype(jnp.float16)
        return TankState(y), y.astype(params.a.dtype)


@dataclasses.dataclass(frozen=True)
class VectorOutput(Tank):
    def output(self, params, state):
        return jnp.stack([state.y, state.y])


@dataclasses.dataclass(frozen=True)
class InitRaises(Tank):
    def init(self, params):
        return TankState(params.missing_field)


@dataclasses.dataclass(frozen=True)
class NoInit:
    def params(self, dtype=None):
        return TankParams(jnp.zeros((), dtype), jnp.zeros((), dtype))

    def output(self, params, state):
        return state.y

    def step(self, params, state, inputs):
        return state, state.y


class Unhashable(Tank):
    __hash__ = None  # type: ignore[assignment]


class OnlyU(NamedTuple):
    u: jax.Array


@dataclasses.dataclass(frozen=True)
class NoDuController:
    def params(self, dtype=None):
        return TankParams(jnp.ones((), dtype), jnp.ones((), dtype))

    def init(self, params):
        return jnp.zeros((), params.a.dtype)

    def step(self, params, state, inputs):
        u = params.a * (inputs.y_ref_next - inputs.y)
        return u, OnlyU(u=u)


def _message(block, kind="plant") -> str:
    with pytest.raises(ProtocolError) as e:
        check_block(block, kind)
    return str(e.value)


def test_good_and_builtin_blocks_pass():
    check_block(Tank(), "plant")
    check_block(PaperBenchmark(), "plant")
    for c in (ffdl(3, 3), cfdl(), PID()):
        check_block(c, "controller")
    for o in (ieso(), linear_eso()):
        check_block(o, "observer")


@pytest.mark.parametrize("method", ["params", "init", "step"])
def test_missing_method_is_named(method):
    attrs = {m: getattr(Tank, m) for m in ("params", "init", "output", "step") if m != method}
    cls = dataclasses.dataclass(frozen=True)(type(f"No_{method}", (), attrs))
    msg = _message(cls())
    assert f"has no method `{method}`" in msg and f"No_{method}" in msg


def test_missing_init_of_a_plain_class_is_named():
    assert "NoInit has no method `init`" in _message(NoInit())


@pytest.mark.parametrize("block,kind,expected", [
    (NoDtype(), "plant", ["NoDtype.params() does not accept dtype="]),
    (WrongDtype(), "plant", ["WrongDtype.params(dtype=", "leaf b as float16"]),
    (StateChanges(), "plant", ["StateChanges.step returns a state whose structure differs",
                               "init: TankState(y: float64[])", "step: Tank2State(y: float64[], y1: float64[])"]),
    (StateDtypeChanges(), "plant", ["StateDtypeChanges.step returns state leaf y as float16[]"]),
    (VectorOutput(), "plant", ["VectorOutput.output(params, state)", "shape ()"]),
    (InitRaises(), "plant", ["InitRaises.init failed", "missing_field"]),
    (NoDuController(), "controller", ["NoDuController.step outputs lack the field `du`", "OnlyU(u)"]),
], ids=["params_without_dtype", "leaf_in_another_dtype", "state_structure_changes", "state_leaf_dtype_changes",
        "plant_output_not_scalar", "init_raises", "controller_output_missing_du"])
def test_broken_protocol_is_named(block, kind, expected):
    msg = _message(block, kind)
    for part in expected:
        assert part in msg, (part, msg)


@dataclasses.dataclass(frozen=True)
class ClaimsDataModel(NoDuController):
    data_model = True  # but its outputs carry no increment

    def step(self, params, state, inputs):
        u = params.a * (inputs.y_ref_next - inputs.y)
        return u, OnlyUDu(u=u, du=u - state)


class OnlyUDu(NamedTuple):
    u: jax.Array
    du: jax.Array


def test_data_model_controller_without_increment_is_named():
    msg = _message(ClaimsDataModel(), "controller")
    assert "ClaimsDataModel.step outputs lack the field `increment`" in msg and "data_model = True" in msg


def test_unhashable_block_is_named():
    assert "Unhashable is not hashable" in _message(Unhashable())


def test_unknown_kind_refused():
    with pytest.raises(ValueError, match="kind must be one of"):
        check_block(Tank(), "actuator")


def test_check_is_abstract_nothing_runs():
    calls = []

    @dataclasses.dataclass(frozen=True)
    class Watched(Tank):
        def step(self, params, state, inputs):
            jax.debug.callback(lambda: calls.append(1))  # would run on any concrete evaluation
            return super().step(params, state, inputs)

    check_block(Watched(), "plant")
    assert calls == []


def test_loop_construction_runs_the_check():
    with pytest.raises(ProtocolError, match=r"NoDtype.params\(\) does not accept dtype="):
        siso(NoDtype(), ffdl(1, 1))
    with pytest.raises(ProtocolError, match="StateChanges.step returns a state whose structure differs"):
        SISOLoop(StateChanges(), cfdl(), env=Environment())
    with pytest.raises(ProtocolError, match="NoDuController.step outputs lack the field `du`"):
        siso(Tank(), NoDuController())
    siso(Tank(), ffdl(1, 1), ieso())  # a good plant builds
