"""docs/own_scenario.md runs as written: its ``# my_scenario.py`` code blocks are a module whose
scenario ``mfacjax reproduce my_scenario:wave_benchmark`` reproduces, its environment block is
checked at loop build, its parameters are ``--set`` paths, and its Python snippet runs."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import re
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "own_scenario.md"
MODULE = "# my_scenario.py"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)


@pytest.fixture
def my_scenario(tmp_path, monkeypatch):
    """The page's module, written to ``tmp_path/my_scenario.py`` and importable."""
    code = "".join(b for b in _blocks() if b.startswith(MODULE))
    assert code.count(MODULE) == 2, "the page's module is its two '# my_scenario.py' blocks"
    (tmp_path / "my_scenario.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "my_scenario", raising=False)
    import my_scenario

    yield my_scenario
    sys.modules.pop("my_scenario", None)


def _cli(argv: list[str]) -> tuple[int, str]:
    from mfacjax.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        rc = main(argv)
    return rc, out.getvalue()


def test_the_page_scenario_reproduces_through_the_cli(my_scenario, tmp_path):
    rc, out = _cli(["reproduce", "my_scenario:wave_benchmark", "--seeds", "2", "--steps", "60", "--no-plot",
                    "--out", str(tmp_path / "a")])
    assert rc == 0 and "cfdl" in out and "ffdl" in out
    rec = json.loads((tmp_path / "a" / "wave_benchmark.json").read_text())
    assert rec["config"]["scenario"] == "wave_benchmark" and rec["config"]["steps"] == 60
    assert rec["config"]["environment"].startswith("d(k) = A sin")  # the scenario's record, written with it
    assert rec["config"]["params"]["ffdl"]["env.amplitude"] == pytest.approx(0.02)
    with np.load(tmp_path / "a" / "wave_benchmark.npz") as z:
        assert z["ffdl/y"].shape == (2, 61) and z["y_ref"].shape == (61,)
        rmse_a = {c: z[f"{c}/metrics/rmse"] for c in ("cfdl", "ffdl")}
    # the environment's params are --set paths like any gain, per controller
    rc, _ = _cli(["reproduce", "my_scenario:wave_benchmark", "--seeds", "2", "--steps", "60", "--no-plot",
                  "--set", "ffdl:env.amplitude=0.05", "--out", str(tmp_path / "b")])
    assert rc == 0
    with np.load(tmp_path / "b" / "wave_benchmark.npz") as z:
        np.testing.assert_array_equal(z["cfdl/metrics/rmse"], rmse_a["cfdl"])
        assert np.all(z["ffdl/metrics/rmse"] > rmse_a["ffdl"])  # a larger wave, a larger error


def test_the_page_environment_draws_a_phase_per_run_and_is_checked_at_build(my_scenario):
    import jax
    import jax.numpy as jnp

    from mfacjax import seed_keys, siso
    from mfacjax.protocol import check_block

    env = my_scenario.RandomPhaseWave()
    check_block(env, "environment")
    p = env.params(noise_std=0.0, dtype=jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)
    keys = seed_keys(0, 2)
    d = [[float(env.step(p, env.init(p, key), jnp.int32(k))[1].d) for k in range(40)] for key in keys]
    assert max(map(abs, d[0])) <= 0.02 + 1e-6 and not np.allclose(d[0], d[1])  # amplitude A, a phase per seed
    np.testing.assert_allclose(d[0][0], 0.02 * np.sin(float(env.init(p, keys[0]).phase)), rtol=1e-5)

    class OnlyD(NamedTuple):
        d: jax.Array

    @dataclasses.dataclass(frozen=True)
    class NoNoise(my_scenario.RandomPhaseWave):
        def step(self, params, state, k):
            s, o = super().step(params, state, k)
            return s, OnlyD(o.d)

    quoted = re.search(r"that lack `v`: ``(.*?) …``", DOC.read_text(), re.S).group(1)
    with pytest.raises(ValueError) as exc:
        siso(my_scenario.PaperBenchmark(), my_scenario.cfdl(), env=NoNoise())
    assert str(exc.value).startswith(quoted)


def test_the_page_python_snippet_runs(my_scenario, capsys):
    (snippet,) = [b for b in _blocks() if not b.startswith(MODULE)]
    exec(compile(snippet.replace("steps=200", "steps=50"), str(DOC), "exec"), {})
    rmse = float(capsys.readouterr().out)
    assert 0 < rmse < 0.5
