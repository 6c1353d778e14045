"""Two localhost processes (``jax.distributed``, CPU collectives) give the per-seed metrics of one
process; with two forced host devices per process as well (the local slice sharded)."""

import os
import socket
import subprocess
import sys
import textwrap

import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import METRICS_ONLY, Environment, PaperBenchmark, ffdl, paper_reference, seed_keys, simulate, siso
from mfacjax.sim import distributed

B, K = 13, 120

STUDY = textwrap.dedent(
    f"""
    import sys
    import numpy as np
    from mfacjax.sim import distributed
    distributed.initialize(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]))
    import jax, jax.numpy as jnp
    jax.config.update("jax_enable_x64", True)
    from mfacjax import METRICS_ONLY, Environment, PaperBenchmark, ffdl, paper_reference, seed_keys, siso
    c = ffdl(2, 2)
    loop = siso(PaperBenchmark(), c, env=Environment("random_walk", noise=True))
    p = loop.params(c.params(dtype=jnp.float64), env=loop.env.params(noise_std=1e-2, walk_std=2e-2, dtype=jnp.float64))
    xs = loop.inputs(jnp.asarray(paper_reference({K}), jnp.float64))
    r = distributed.simulate(loop, p, seed_keys(7, {B}), xs, save=METRICS_ONLY)
    assert r.status.shape == ({B},), r.status.shape
    if jax.process_index() == 0:
        np.savez(sys.argv[4], status=r.status, k_fail=r.k_fail, devices=len(jax.local_devices()),
                 **{{"m_" + k: v for k, v in r.metrics.items()}})
    print("done", jax.process_index(), len(jax.local_devices()))
    """
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _launch(tmp_path, n_proc: int, host_devices: int) -> dict:
    script = tmp_path / "study.py"
    script.write_text(STUDY)
    out = tmp_path / f"out_{n_proc}_{host_devices}.npz"
    coord = f"localhost:{_free_port()}"
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=f"--xla_force_host_platform_device_count={host_devices}")
    procs = [
        subprocess.Popen([sys.executable, str(script), coord, str(n_proc), str(i), str(out)], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for i in range(n_proc)
    ]
    logs = [p.communicate(timeout=240)[0] for p in procs]
    for p, log in zip(procs, logs):
        assert p.returncode == 0, log[-3000:]
    with np.load(out) as f:
        return {k: f[k] for k in f.files}


@pytest.fixture(scope="module")
def single():
    c = ffdl(2, 2)
    loop = siso(PaperBenchmark(), c, env=Environment("random_walk", noise=True))
    p = loop.params(c.params(dtype=jnp.float64), env=loop.env.params(noise_std=1e-2, walk_std=2e-2, dtype=jnp.float64))
    xs = loop.inputs(jnp.asarray(paper_reference(K), jnp.float64))
    return simulate(loop, p, seed_keys(7, B), xs, save=METRICS_ONLY)


@pytest.mark.parametrize("host_devices", [pytest.param(1, marks=pytest.mark.slow), 2])  # 2 devices in the default run
def test_two_processes_match_one(tmp_path, single, host_devices):
    got = _launch(tmp_path, 2, host_devices)
    assert int(got["devices"]) == host_devices
    np.testing.assert_array_equal(got["status"], np.asarray(single.status))
    np.testing.assert_array_equal(got["k_fail"], np.asarray(single.k_fail))
    for name, v in single.metrics.items():
        np.testing.assert_array_equal(got["m_" + name], np.asarray(v), err_msg=name)


def test_process_slices_cover_the_batch_once():
    for B_, P, m in [(13, 2, 1), (13, 2, 2), (5, 4, 1), (3, 4, 2), (64, 3, 4)]:
        seen = np.concatenate([np.arange(B_)[distributed.process_slice(B_, i, P, m)] for i in range(P)])
        np.testing.assert_array_equal(seen, np.arange(B_))
    with pytest.raises(ValueError, match="process_id must lie in"):
        distributed.initialize("localhost:1", 2, 2)
    with pytest.raises(ValueError, match="coordinator must be 'host:port'"):
        distributed.initialize("localhost", 2, 0)
