"""The MIMO loop through the project's drivers (docs/mimo.md): equal to the NumPy oracle through
``simulate``, noise from the run key, per-output metrics, the decentralised baseline's adapter,
gradients through ``simulate`` against central differences, tuning by path, and
``mfacjax reproduce mimo`` (files, schema, refused options)."""

from __future__ import annotations

import contextlib
import io
import json

import jax
import jax.numpy as jnp
import matplotlib.image as mpimg
import numpy as np
import optax
import pytest

from mfacjax import rng
from mfacjax.cli import main
from mfacjax.controllers import MFACInputs, MIMOMFAC, pfdl
from mfacjax.loops import MIMOLoop, decentralized_mimo, mimo
from mfacjax.plants import HouCoupled2x2, MIMOPlantInputs, mimo_reference
from mfacjax.sim import METRICS_ONLY, SaveAt, seed_keys, simulate
from mfacjax.tuning import monte_carlo_cost, tune
from oracles import mimo_numpy as oracle

PLANT = HouCoupled2x2()
SCHEMES = {"cfdl": (0, 1), "pfdl": (0, 2), "ffdl": (1, 1)}


def _traj(o):
    return (o.y, o.y_next, o.u, o.u_raw, o.Phi, o.y_meas, o.e, o.du)


def _params(ctrl, g, loop, noise_std=0.0):
    cp = ctrl.params(g["lam"], g["rho"], g["mu"], g["eta"], g["b1"], g["b2"], g["alpha"], jnp.asarray(g["Phi1"]),
                     u_min=jnp.asarray(g["u_min"]), u_max=jnp.asarray(g["u_max"]), du_max=jnp.asarray(g["du_max"]))
    return loop.params(cp, noise_std=noise_std)


# ----------------------------------------------------------------------------- loop vs oracle
@pytest.mark.parametrize("scheme", list(SCHEMES) + ["ffdl_limits_d"])
def test_loop_through_simulate_equals_oracle(scheme):
    Ly, Lu = SCHEMES.get(scheme, (1, 2))
    K = 250
    g = oracle.source_gains(Ly, Lu)
    g.update(b1=0.2, b2=1.4, alpha=1.3)  # tighter bounds: resets fire
    d = None
    if scheme == "ffdl_limits_d":
        g.update(u_min=[-3.0, -2.5], u_max=[3.5, 3.0], du_max=[0.6, 0.8], lam=0.05)
        k = np.arange(K)
        d = np.stack([0.05 * np.sin(k / 7.0), -0.04 * np.cos(k / 11.0)], axis=-1)
    ctrl = MIMOMFAC(2, Ly, Lu)
    loop = mimo(PLANT, ctrl)
    r = mimo_reference(K)
    res = simulate(loop, _params(ctrl, g, loop), seed_keys(0, 2), loop.inputs(jnp.asarray(r), d), save=SaveAt(fn=_traj))
    y, y_next, u, u_raw, Phi, y_meas, e, du = (np.asarray(a) for a in res.trajectory)
    ref = oracle.closed_loop(g, Ly, Lu, r, d=d)
    y_all = np.concatenate([y, y_next[:, -1:]], axis=1)
    for b in range(2):
        np.testing.assert_allclose(y_all[b], ref["y"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(u[b], ref["u"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(u_raw[b], ref["u_raw"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(Phi[b], ref["Phi"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(y_meas, y)  # noise=False: measured = true output
    np.testing.assert_allclose(e, r[None, 1:] - y_next, rtol=0, atol=0)
    np.testing.assert_allclose(
        du, np.diff(np.concatenate([np.zeros((2, 1, 2)), u], axis=1), axis=1), rtol=0, atol=1e-15
    )
    # the run exercises what it claims: resets fire (noise-free cases), limits bind (with d)
    assert ref["resets"].sum() > 0 if d is None else np.any(np.abs(u_raw - u) > 1e-6)
    # streaming metrics per output equal the trajectory's (whole run, k = 1…K)
    for i, n in enumerate(("y1", "y2")):
        np.testing.assert_allclose(res.metrics[f"{n}_rmse"], np.sqrt(np.mean(e[..., i] ** 2, axis=1)), rtol=1e-12)
        np.testing.assert_allclose(res.metrics[f"{n}_effort"], np.sum(np.abs(du[..., i]), axis=1), rtol=1e-12)  # Σ|Δu|
    assert set(res.metrics) >= {"y1_rmse", "y2_rmse", "y1_iae", "y2_max_abs_e"}
    assert np.all(np.asarray(res.status) == 0)


def test_noise_is_drawn_per_output_from_the_run_key():
    ctrl = MIMOMFAC(2, 0, 1)
    loop = mimo(PLANT, ctrl, noise=True)
    std = np.array([0.05, 0.2])
    p = loop.params(noise_std=std)
    keys = seed_keys(3, 2)
    K = 30
    res = simulate(loop, p, keys, loop.inputs(jnp.asarray(mimo_reference(K))), save=SaveAt(fn=_traj))
    y, y_meas = np.asarray(res.trajectory[0]), np.asarray(res.trajectory[5])
    draw = jax.jit(
        jax.vmap(lambda key, k: jnp.stack(rng.normals(rng.stream(key), k, 2, jnp.float64)), in_axes=(None, 0))
    )
    for b in range(2):
        want = std * np.asarray(draw(keys[b], jnp.arange(K)))
        np.testing.assert_allclose(y_meas[b] - y[b], want, rtol=1e-12, atol=1e-15)
    assert not np.allclose(y[0], y[1])  # the noise changes the closed loop, per seed
    with pytest.raises(ValueError, match="^noise_std"):
        loop.params(noise_std=[0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="noise_std"):
        loop.params(noise_std=-0.1)
    with pytest.raises(ValueError, match="^y_ref"):
        loop.inputs(jnp.zeros((10,)))
    with pytest.raises(ValueError, match="controller.m"):
        MIMOLoop(PLANT, MIMOMFAC(3))


def test_decentralized_baseline_equals_siso_channels():
    """The adapter feeds the SISO channels' u to the coupled plant with d = 0: equal to a local
    scan of two SISO MFAC blocks on the plant (measurement noise from the same draw)."""
    sc = pfdl(2)
    loop = decentralized_mimo(PLANT, sc)
    cp = sc.params(lam=0.01, rho=0.5, mu=1.0, eta=0.5, phi_p1=1.5)
    ch = loop.loop.loop.channels[0][1].params(cp)
    std = 0.05
    p = loop.params(y1=ch, y2=ch, noise_std={"y1": std, "y2": std})
    K = 40
    r = mimo_reference(K)
    key = seed_keys(1, 1)
    res = simulate(
        loop,
        p,
        key,
        loop.inputs({"y1": jnp.asarray(r[:, 0]), "y2": jnp.asarray(r[:, 1])}),
        save=SaveAt(fn=lambda o: o.y_next),
    )
    pp = PLANT.params()
    ps, cs = PLANT.init(pp), [sc.init(cp), sc.init(cp)]
    ys = []
    for k in range(K):
        y = PLANT.output(pp, ps)
        v = std * jnp.stack(rng.normals(rng.stream(key[0]), k, 2, jnp.float64))
        u = []
        for i in range(2):
            cs[i], o = sc.step(cp, cs[i], MFACInputs(y[i] + v[i], jnp.asarray(r[k + 1, i]), jnp.zeros(())))
            u.append(o.u)
        ps, y_next = PLANT.step(pp, ps, MIMOPlantInputs(jnp.stack(u), k, jnp.zeros(2)))
        ys.append(np.asarray(y_next))
    got = np.stack([np.asarray(res.trajectory["y1"][0]), np.asarray(res.trajectory["y2"][0])], -1)
    np.testing.assert_allclose(got, np.stack(ys), rtol=0, atol=1e-12)
    assert set(res.metrics) >= {"y1_rmse", "y2_rmse"}


# ----------------------------------------------------------------------------- gradients, tuning
def test_grad_through_simulate_matches_central_differences():
    """FFDL(1,1) (ρ has two blocks); CFDL and FFDL through a local scan in test_mimo.py."""
    ctrl = MIMOMFAC(2, 1, 1)
    loop = mimo(PLANT, ctrl, noise=True)
    K = 60
    xs = loop.inputs(jnp.asarray(mimo_reference(K)))
    keys = seed_keys(0, 2)
    base = loop.params(ctrl.params(lam=0.3, rho=0.5, eta=0.5), noise_std=0.02)

    def cost(lam, rho, eta):
        c = base.controller._replace(lam=lam, rho=rho, eta=eta)
        m = simulate(loop, base._replace(controller=c), keys, xs, save=METRICS_ONLY).metrics
        return jnp.mean(m["y1_rmse"] ** 2 + m["y2_rmse"] ** 2)

    args = (base.controller.lam, base.controller.rho, base.controller.eta)
    grads = jax.jit(jax.grad(cost, argnums=(0, 1, 2)))(*args)
    cost = jax.jit(cost)
    h = 1e-6
    for i, (a, g) in enumerate(zip(args, grads)):
        flat = np.asarray(a).reshape(-1)
        for j in range(flat.size):
            e = np.zeros_like(flat)
            e[j] = h
            plus, minus = list(args), list(args)
            plus[i] = jnp.asarray((flat + e).reshape(np.shape(a)))
            minus[i] = jnp.asarray((flat - e).reshape(np.shape(a)))
            fd = (float(cost(*plus)) - float(cost(*minus))) / (2 * h)
            gj = float(np.asarray(g).reshape(-1)[j])
            assert abs(gj) > 1e-6, (i, j)
            assert gj == pytest.approx(fd, rel=1e-5, abs=1e-9), (i, j)


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_tune_lambda_by_path_on_the_mimo_loop():
    ctrl = MIMOMFAC(2, 0, 1)
    loop = mimo(PLANT, ctrl, noise=True)
    xs = loop.inputs(jnp.asarray(mimo_reference(80)))
    p0 = loop.params(ctrl.params(lam=2.0), noise_std=0.02)
    cost = monte_carlo_cost(loop, seed_keys(0, 2), xs, metric="y1_rmse")  # a per-output metric
    res = tune(cost, p0, gains=[("controller", "lam")], optimizer=optax.adam(0.3), steps=5)
    lam = res.gains["controller.lam"]
    assert res.history[-1] < 0.9 * res.history[0]
    assert np.all(lam > 0) and float(res.params.controller.lam) < 2.0
    assert res.params.controller.rho.shape == (1,) and float(res.params.controller.eta) == float(p0.controller.eta)


# ----------------------------------------------------------------------------- CLI
N, K = 2, 60


def run_main(argv):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(argv)
    return rc, buf.getvalue()


@pytest.fixture(scope="module")
def mimo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mimo")
    rc, text = run_main(["reproduce", "mimo", "--seeds", str(N), "--steps", str(K), "--out", str(out)])
    return out, rc, text


def test_cli_writes_json_npz_png(mimo_run):
    out, rc, text = mimo_run
    assert rc == 0
    for ext in ("json", "npz", "png"):
        assert (out / f"mimo.{ext}").stat().st_size > 0
    img = mpimg.imread(out / "mimo.png")
    assert img.ndim == 3 and img.shape[0] > 500
    for s in ("cfdl", "pfdl", "ffdl"):
        assert f"MIMO {s}" in text and f"SISO {s}" in text
    data = json.loads((out / "mimo.json").read_text())
    cfg = data["config"]
    assert cfg["steps"] == K and cfg["seeds"] == N and cfg["plant"]["name"] == "hou_coupled_2x2"
    assert "inhowe/Matlab-Code" in cfg["plant"]["source"] and cfg["noise"]["std"] == 0.0
    arrays = np.load(out / "mimo.npz")
    r = mimo_reference(K)
    np.testing.assert_allclose(arrays["y_ref"], r)
    assert set(data["schemes"]) == set(SCHEMES)
    for s, (Ly, Lu) in SCHEMES.items():
        c = data["schemes"][s]["controller"]
        L = Ly + Lu
        assert (c["Ly"], c["Lu"]) == (Ly, Lu)
        for key in ("lambda", "rho", "mu", "eta", "b1", "b2", "alpha", "Phi1"):
            assert key in c, key
        assert np.shape(c["Phi1"]) == (2, 2 * L) and len(c["rho"]) == L
        assert c["Phi1"][0][Ly * 2] == 1.5 and c["b2"] == 1.3 and c["lambda"] == pytest.approx(0.01)
        y, u = arrays[f"{s}/y"], arrays[f"{s}/u"]
        assert y.shape == (N, K + 1, 2) and u.shape == (N, K, 2)
        assert arrays[f"{s}/phi"].shape == (N, K, 2, 2 * L)
        m = data["schemes"][s]["metrics"]
        assert m["seeds"] == N and m["failed"] == 0
        for i, n in enumerate(("y1", "y2")):
            want = np.sqrt(np.mean((r[None, 1:, i] - y[:, 1:, i]) ** 2, axis=1))
            assert m[n]["rmse"]["mean"] == pytest.approx(float(want.mean()), rel=1e-4)
            assert m[n]["rmse"]["n"] == N and "iae" in m[n]
        dm = data["decentralized"][s]["metrics"]
        assert dm["y1"]["rmse"]["mean"] > 0 and arrays[f"decentralized/{s}/y"].shape == (N, K + 1, 2)
        assert not np.allclose(arrays[f"decentralized/{s}/y"], y)  # a different controller


@pytest.mark.parametrize(
    "extra,message",
    [
        (["--trials", "2"], "--trials"),
        (["--gains", "GAINS"], "--gains"),  # a valid SISO gains file: refused for mimo all the same
        (["--seeds", "0"], "--seeds"),
    ],
)
def test_cli_refuses_options_by_name(extra, message, tmp_path, capsys):
    gains = tmp_path / "gains.json"
    gains.write_text(
        json.dumps(
            {"scenario": "scenario1", "controller": None, "gains": {"controller.lam": 1.0, "controller.rho.*": 0.6}}
        )
    )
    extra = [str(gains) if a == "GAINS" else a for a in extra]
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "mimo", "--steps", "5", "--seeds", "1", "--no-plot", "--out", str(tmp_path), *extra])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "mimo" in err or message == "--seeds"
    assert message in err
    assert not (tmp_path / "mimo.json").exists()


@pytest.mark.slow  # 13-40 s, one Lv.2 or tuner compile: `make test-slow` (default run under 10 min, 2 cores)
def test_cli_record_metrics_writes_no_trajectories(tmp_path):
    rc, _ = run_main(
        ["reproduce", "mimo", "--seeds", "2", "--steps", "20", "--record", "metrics", "--out", str(tmp_path)]
    )
    assert rc == 0
    assert not (tmp_path / "mimo.png").exists()
    arrays = np.load(tmp_path / "mimo.npz")
    assert "cfdl/y" not in arrays and arrays["cfdl/metrics/y1_rmse"].shape == (2,)
    assert json.loads((tmp_path / "mimo.json").read_text())["config"]["record"] == "metrics"
