"""Sharding the seed axis over several (forced host) devices gives the unsharded result."""

import os
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import jax, jax.numpy as jnp, numpy as np
    assert len(jax.devices()) == 2, jax.devices()
    from mfacjax import ClosedLoop, Environment, PaperBenchmark, ffdl, paper_reference, seed_keys, simulate
    from mfacjax.parallel import shard_seeds, simulate_sharded
    c = ffdl(2, 2)
    loop = ClosedLoop(PaperBenchmark(), c, env=Environment("none", noise=True))
    p = loop.params(c.params(), env=loop.env.params(noise_std=1e-3))
    y_ref = jnp.asarray(paper_reference(80))
    keys = seed_keys(3, 8)
    plain = simulate(loop, p, keys, y_ref)
    sharded = simulate(loop, p, shard_seeds(keys), y_ref)
    assert len(sharded.traj.y.sharding.device_set) == 2, sharded.traj.y.sharding
    np.testing.assert_allclose(np.asarray(sharded.traj.y), np.asarray(plain.traj.y), rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(sharded.metrics["rmse"]), np.asarray(plain.metrics["rmse"]), rtol=1e-6)
    # Large enough that simulate chunks the batch (lax.map over chunks): shard_map keeps the
    # seeds partitioned per device, with the single-device result.
    big = seed_keys(5, 512)
    ref = simulate(loop, p, big, y_ref, record="metrics")
    sh = simulate_sharded(loop, p, big, y_ref, record="metrics")
    assert sh.metrics["rmse"].sharding.spec == jax.sharding.PartitionSpec("seeds")
    assert len(sh.metrics["rmse"].sharding.device_set) == 2
    np.testing.assert_allclose(np.asarray(sh.metrics["rmse"]), np.asarray(ref.metrics["rmse"]), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(sh.diverged), np.asarray(ref.diverged))
    try:
        shard_seeds(seed_keys(0, 3))
    except ValueError as e:
        assert "multiple of the device count" in str(e)
    else:
        raise AssertionError("odd batch accepted")
    print("OK")
    """
)


def test_sharded_seeds_match_unsharded():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.strip().endswith("OK")
