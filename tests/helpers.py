"""Assertions shared by several test modules."""

import jax
import jax.numpy as jnp
import numpy as np


def assert_trees_equal(a, b):
    """Bit-identical pytrees (typed PRNG keys compared through their key data)."""
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        if jnp.issubdtype(x.dtype, jax.dtypes.prng_key):
            x, y = jax.random.key_data(x), jax.random.key_data(y)
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def small_autopilot(name: str):
    """A small program of an Lv.2 row's loop step: one RK4 sub-step, 8 wave components."""
    from mfacjax.ocean import Ocean
    from mfacjax.plants.auv import AUV
    from mfacjax.scenarios.lv2_controllers import build_autopilot

    return build_autopilot(name, vehicle=AUV("tsea1", n_sub=1), ocean=Ocean(n_waves=8))


def attitude_gradient(loop, p0, steps: int, block: str, key: str, values) -> np.ndarray:
    """d cost / d (heading ``block.key``, pitch ``block.key``) at ``values`` (2,), forward mode
    through ``simulate`` on 2 seeds over ``steps`` steps; cost: cross-track ISE + 100 (heading ISE
    + pitch ISE)."""
    from mfacjax.sim import METRICS_ONLY, seed_keys, simulate

    xs, keys = loop.inputs(steps, dtype=jnp.float32), seed_keys(2, 2)

    def cost(w):
        p = dict(p0)
        for i, part in enumerate(("heading", "pitch")):
            ch = p[part]
            p[part] = ch._replace(**{block: getattr(ch, block)._replace(**{key: w[i]})})
        m = simulate(loop, p, keys, xs, save=METRICS_ONLY).metrics
        return jnp.mean(m["cross_track_ise"] + 100.0 * m["heading_ise"] + 100.0 * m["pitch_ise"])

    return np.asarray(jax.jit(jax.jacfwd(cost))(jnp.asarray(values, jnp.float32)))


def refused(argv: list[str]) -> str:
    """stderr of a refused ``mfacjax`` command line (exit code 2, no traceback)."""
    import contextlib
    import io

    import pytest

    from mfacjax.cli import main

    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err), pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2, err.getvalue()
    assert "Traceback" not in err.getvalue()
    return err.getvalue()
