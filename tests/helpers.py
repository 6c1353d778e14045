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
