"""mfacjax.tree: the one module that reads, writes, checks and names a params leaf by path."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import tree
from mfacjax.controllers import ffdl


@pytest.fixture(scope="module")
def params():
    c = ffdl(Ly=1, Lu=2)
    return {"controller": c.params(lam=0.5, rho=(0.6, 0.4, 0.3)), "note": {"gain": jnp.float32(2.0)}}


def test_paths_names_and_leaves_by_name_agree_with_jax(params):
    names = tree.leaves_by_name(params)
    assert "controller.lam" in names and "controller.rho.0" in names and "controller.pg.mu" in names
    # the same leaves as jax's flattening, named like the paths that set them
    flat = {tree.key_name(kp): v for kp, v in jax.tree_util.tree_flatten_with_path(params)[0]}
    assert set(flat) == set(names)
    for n, v in names.items():
        assert tree.get(params, n) is v
    assert tree.as_path("heading.controller.rho.1") == ("heading", "controller", "rho", 1)
    assert tree.name(("a", 0, "b")) == "a.0.b"


def test_unknown_path_is_a_key_error_with_close_matches(params):
    with pytest.raises(tree.UnknownPath) as e:
        tree.get(params, "controller.mu")
    assert isinstance(e.value, KeyError) and isinstance(e.value, ValueError)
    assert e.value.close[0] == "controller.pg.mu"
    assert "unknown parameter path 'controller.mu'" in str(e.value) and "did you mean 'controller.pg.mu'" in str(
        e.value
    )
    with pytest.raises(tree.UnknownPath, match="--set controller.rho.7: unknown parameter path"):
        tree.set_checked(params, "controller.rho.7", 0.5, what="--set controller.rho.7")


def test_set_checked_checks_range_finiteness_and_count(params):
    q = tree.set_checked(params, "controller.lam", 0.25)
    assert float(q["controller"].lam) == 0.25 and q["controller"].lam.dtype == params["controller"].lam.dtype
    assert float(params["controller"].lam) == 0.5  # a copy: the input is unchanged
    with pytest.raises(ValueError, match=r"controller.lam must lie in"):
        tree.set_checked(params, "controller.lam", -1.0)
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="finite"):
            tree.set_checked(params, "controller.lam", bad)
    with pytest.raises(ValueError, match="expected a number"):
        tree.set_checked(params, "controller.lam", "big")
    # a vector: .* shares one value, a list gives each, a bare number is refused by name
    q = tree.set_checked(params, "controller.rho.*", 0.9)
    assert [float(r) for r in q["controller"].rho] == pytest.approx([0.9] * 3)
    q = tree.set_checked(params, "controller.rho", [0.1, 0.2, 0.3])
    assert [float(r) for r in q["controller"].rho] == pytest.approx([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match=r"holds 3 parameters, not one.*controller.rho.\*"):
        tree.set_checked(params, "controller.rho", 0.5)
    with pytest.raises(ValueError, match="got 2 value"):
        tree.set_checked(params, "controller.rho", [0.1, 0.2])
    with pytest.raises(ValueError, match=r"'\.\*' needs a sequence"):
        tree.set_checked(params, "controller.lam.*", 0.5)
    # no declared range: finiteness only, unless a range is required (a gain)
    assert float(tree.set_checked(params, "note.gain", -3.0)["note"]["gain"]) == -3.0
    with pytest.raises(ValueError, match="no declared range"):
        tree.set_checked(params, "note.gain", 1.0, require_range=True)


def test_set_checked_keeps_python_numbers_and_passes_tracers():
    kwargs = {"heading": {"controller": {"lam": 0.3, "rho": (1.0, 0.5)}}}
    out = tree.set_many(kwargs, {"heading.controller.rho.1": 0.25})
    assert out["heading"]["controller"]["rho"] == (1.0, 0.25) and isinstance(
        out["heading"]["controller"]["rho"][1], float
    )
    assert kwargs["heading"]["controller"]["rho"] == (1.0, 0.5)

    c = ffdl(Ly=1, Lu=1)
    base = c.params(lam=0.5, rho=(0.6, 0.4))

    def f(lam):
        return tree.set_checked(base, "lam", lam).lam * 2.0

    assert float(jax.grad(f)(0.7)) == 2.0  # a traced value is set (its check waits for a concrete one)


def test_scheduled_knots_set_shared_or_in_order():
    leaves = {"g": {"a": jnp.zeros(3), "b": jnp.zeros(3)}}
    q = tree.set_checked(leaves, "g", [1.0, 2.0, 3.0])  # one leaf's knots, shared by both
    np.testing.assert_array_equal(q["g"]["a"], [1, 2, 3])
    np.testing.assert_array_equal(q["g"]["b"], [1, 2, 3])
    q = tree.set_checked(leaves, "g", [[1, 2, 3], [4, 5, 6]])  # every leaf's knots in order
    np.testing.assert_array_equal(q["g"]["b"], [4, 5, 6])
    with pytest.raises(ValueError, match="knot value"):
        tree.set_checked(leaves, "g", [1.0, 2.0])


def test_a_one_element_sequence_takes_a_one_element_list_and_a_scalar_leaf_refuses_one():
    """A CFDL's ρ is a 1-tuple: a gains.json list ``[v]`` (how a tuned vector gain is written) sets
    it; a scalar leaf (λ) still refuses a list."""
    from mfacjax.controllers import cfdl

    p = {"controller": cfdl().params(lam=0.5, rho=0.6)}
    assert len(p["controller"].rho) == 1
    for v in ([0.3], (0.3,), np.array([0.3]), 0.3):
        q = tree.set_checked(p, "controller.rho", v)
        assert float(q["controller"].rho[0]) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="controller.lam: expected one number, got 1 value"):
        tree.set_checked(p, "controller.lam", [0.3])
    with pytest.raises(ValueError, match=r"controller.rho must lie in \(0, 1\], got 1.5"):
        tree.set_checked(p, "controller.rho", [1.5])
