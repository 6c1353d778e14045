"""First gains from a step test (issue 31): the fit, the PG, the rule, the drift diagnostic, and
the proposed gains against tuned ones on held-out seeds.

Default run: the fit recovers the ship's time constant and integrator and the noise level; the
design's held-out cost on the ship is within 2× of gains the project's tuner found (stored
below, found by the slow test's search). Slow: the whole measurement — the tuner
(:func:`mfacjax.tuning.random_search`, three rounds from the design) run now, on the ship and
on the paper benchmark, and the ratio design / tuned ≤ 2 on 256 held-out seeds.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import design as D
from mfacjax import ffdl, scenarios, tuning
from mfacjax.sim import Result

T = 0.5
K = 400
LIMITS = dict(u_min=-35.0, u_max=35.0, du_max=5.0 * T)
SHIP_PATHS = ["controller.lam", "controller.rho.0", "controller.rho.1", "controller.pg.mu", "controller.pg.eta"]
#: gains of the ship's FFDL(1,1) found by the slow test's search (random search, 3 × 256
#: candidates on 32 training seeds, from the design): held-out ISE 4135 deg²·s (256 seeds)
SHIP_TUNED = {
    "controller.lam": 0.0018548,
    "controller.rho.0": 0.17826,
    "controller.rho.1": 0.0057268,
    "controller.pg.mu": 4.0945,
    "controller.pg.eta": 0.0072570,
}


def _ship_step(noise: float = 0.2):
    ship = D.ShipHeading(T)
    return D.step_test(ship, ship.params(), steps=120, k0=10, du=5.0, noise_std=noise)


@pytest.fixture(scope="module")
def ship_design():
    u, y = _ship_step()
    return D.from_step(u, y, T, controller=ffdl(1, 1), reference=D.ship_reference(K, T), limits=LIMITS)


def test_fit_recovers_the_nomoto_ship_and_the_noise():
    for noise in (0.0, 0.2):
        m = D.fit(*_ship_step(noise), T)
        assert m.integrator, m.poles
        assert m.tau == pytest.approx(10.0, rel=0.05)  # T_n = 10 s
        assert m.sign == +1
        if noise:
            assert m.sigma == pytest.approx(noise, rel=0.25)
    # the exact ZOH model: r(k+1) = a r + K(1−a)δ ⇒ Δψ(k+1) = (1+a)Δψ(k) − aΔψ(k−1) + b₁Δδ(k) + b₂Δδ(k−1)
    a = math.exp(-T / 10.0)
    m = D.fit(*_ship_step(0.0), T)
    np.testing.assert_allclose(m.a, [1 + a, -a], atol=2e-3)


def test_fit_of_a_first_order_lag_is_no_integrator():
    plant = D.ModelPlant(1.0)
    p = plant.params(a1=0.9, a2=0.0, b1=0.5, b2=0.0)
    u, y = D.step_test(plant, p, steps=80, k0=5, du=1.0, noise_std=0.0)
    m = D.fit(u, y, 1.0)
    assert not m.integrator
    assert m.tau == pytest.approx(-1.0 / math.log(0.9), rel=0.05)
    assert np.sum(m.b) / (1 - np.sum(m.a)) == pytest.approx(5.0, rel=0.02)  # the DC gain 0.5/(1 − 0.9)
    # CFDL's PG: the response one time constant after a unit step, ≈ 5 (1 − 1/e)
    assert m.pg(0, 1)[0] == pytest.approx(5 * (1 - 0.9 ** round(m.tau)), rel=0.05)


def test_pg_folds_the_lags_into_the_window():
    m = D.fit(*_ship_step(0.0), T)
    np.testing.assert_allclose(m.pg(1, 1), [m.a.sum(), m.b.sum()])
    np.testing.assert_allclose(m.pg(2, 2), [*m.a, *m.b])
    np.testing.assert_allclose(m.pg(3, 1), [m.a[0], m.a[1], 0.0, m.b.sum()])
    with pytest.raises(ValueError, match="CFDL .* integrating plant"):
        m.pg(0, 1)


def test_fit_refuses_records_it_cannot_read():
    u, y = _ship_step()
    with pytest.raises(ValueError, match="u never changes"):
        D.fit(np.zeros_like(u), y, T)
    with pytest.raises(ValueError, match=r"T \(sample period\) must be a finite number > 0"):
        D.fit(u, y, 0.0)
    with pytest.raises(ValueError, match="same length"):
        D.fit(u[:-1], y, T)
    with pytest.raises(ValueError, match="windows Ly >= 0, Lu >= 1"):
        D.from_step(u, y, T, controller=object())


def test_the_design_states_its_rule(ship_design):
    d = ship_design
    m = d.model
    phi_p = d.phi1[1]
    assert set(d.gains) == {"controller.lam", "controller.rho", "controller.pg.mu", "controller.pg.eta"}
    assert d.gains["controller.pg.eta"] == 0.1
    assert d.gains["controller.pg.mu"] == pytest.approx(max(m.dH2, D.MU_NOISE * 2 * m.sigma**2))
    rho_p = d.gains["controller.rho"][1]
    assert d.fraction == pytest.approx(rho_p * phi_p**2 / (d.gains["controller.lam"] + phi_p**2))
    assert d.fraction <= D.F_MAX + 1e-9
    lam_over = d.gains["controller.lam"] / phi_p**2
    assert any(
        math.isclose(lam_over, 10.0**x, rel_tol=1e-6) for x in np.linspace(*D.LAMBDA_DECADES[:2], D.LAMBDA_DECADES[2])
    )
    assert "integrating plant" in repr(d) and "--set controller.rho.1=" in d.set_line()
    assert "--set controller.pg.phi1.1=0.0123" in d.set_line()
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    p = d.apply(D.ship_params(loop, c.params(**LIMITS)))
    np.testing.assert_allclose(np.asarray(p.controller.pg.phi1_vec), d.phi1, rtol=1e-6)
    assert float(p.controller.lam) == pytest.approx(d.gains["controller.lam"], rel=1e-6)
    with pytest.raises(ValueError, match="design with the controller's windows"):
        d.apply(D.ship_params(D.ship_loop(ffdl(2, 2), T=T), ffdl(2, 2).params()))


def test_design_gains_json_is_what_gains_and_set_read(ship_design, tmp_path):
    from mfacjax.studies.settings import GainsFile, set_value

    d = ship_design
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    p0 = D.ship_params(loop, c.params(**LIMITS))
    path = tmp_path / "gains.json"
    path.write_text(d.gains_json("ship", "ffdl"))
    g = GainsFile.read(path)  # the reader of --gains FILE
    assert g.scenario == "ship" and dict(g.gains) == d.scalar_gains()
    p = p0
    for k, v in g.gains:
        p = set_value(p, k, v)  # what --set PATH=VALUE does
    ref = d.apply(p0)
    for k in d.scalar_gains():
        from mfacjax import tree

        assert float(tree.get(p, k)) == pytest.approx(float(tree.get(ref, k)), rel=1e-6), k
    with pytest.raises(ValueError, match="scenario must name the scenario"):
        d.gains_json(None)


def _ship_cost(params, seeds: int):
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    xs = loop.inputs(jnp.asarray(D.ship_reference(K, T)))
    loss = tuning.MonteCarloLoss(loop, tuning.Objective((("ise", 1.0),)))
    return tuning.evaluate(loss, params, xs, tuning.heldout_keys(0, seeds))["cost"]


def test_ship_design_is_within_twice_the_tuned_cost_without_tuning(ship_design):
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    p0 = D.ship_params(loop, c.params(**LIMITS))
    designed = ship_design.apply(p0)
    tuned = tuning.with_gains(designed, SHIP_TUNED)
    default, cd, ct = _ship_cost(p0, 64), _ship_cost(designed, 64), _ship_cost(tuned, 64)
    print(f"ship, held-out ISE (64 seeds): default {default:.4g}, design {cd:.4g}, tuned {ct:.4g}, ratio {cd / ct:.3f}")
    assert cd <= 2.0 * ct
    assert cd < default / 100  # the default gains are orders of magnitude off


def test_drift_counts_seeds_whose_pg_moved_a_thousandfold():
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    p = D.ship_params(loop, c.params(phi1=jnp.asarray([1.0, 0.01])))
    pm = np.ones((4, 50))
    pm[1, 20:] = 2e3  # ×2000 up
    pm[2, 30:] = 5e-4  # ×2000 down
    r = Result(
        trajectory={"phi_max": pm}, final=None, metrics={}, status=np.zeros(4, np.int32), k_fail=np.zeros(4, np.int32)
    )
    d = D.drift(r, p)
    assert d.drifted == 2 and d.seeds == 4 and d.worst == pytest.approx(2000.0)
    assert not d.fixed_gain and "2/4 seeds drifted" in d.text()
    frozen = D.ship_params(loop, c.params(eta=1e-4))
    assert D.drift(r, frozen).fixed_gain and "FIXED-GAIN" in D.drift(r, frozen).text()
    assert D.drift(r._replace(trajectory={"y": pm}), p) is None


@pytest.mark.slow
def test_design_within_twice_the_tuned_cost_on_the_ship_and_the_benchmark():
    """The measurement (printed): tune with the project's tuner from the design and compare
    held-out costs (256 seeds)."""

    def tuned_of(loss, p, xs, paths):
        q = p
        for w in (2.0, 1.0, 0.5):
            q = tuning.random_search(loss, q, xs, paths, budget=256, seeds=32, width=w, batch=64).params
        return q

    held = tuning.heldout_keys(0, 256)
    c = ffdl(1, 1)
    loop = D.ship_loop(c, T=T)
    xs = loop.inputs(jnp.asarray(D.ship_reference(K, T)))
    u, y = _ship_step()
    d = D.from_step(u, y, T, controller=c, reference=D.ship_reference(K, T), limits=LIMITS)
    p = d.apply(D.ship_params(loop, c.params(**LIMITS)))
    loss = tuning.MonteCarloLoss(loop, tuning.Objective((("ise", 1.0),)))
    cd = tuning.evaluate(loss, p, xs, held)["cost"]
    ct = tuning.evaluate(loss, tuned_of(loss, p, xs, SHIP_PATHS), xs, held)["cost"]
    print(f"ship: design {cd:.4g}, tuned {ct:.4g}, ratio {cd / ct:.3f}")
    assert cd <= 2.0 * ct

    sc = scenarios.get("benchmark")
    s = sc.build("ffdl")
    u, y = D.step_test(s.loop.plant, s.params.plant, steps=100, k0=10, du=0.1, noise_std=float(s.params.env.noise_std))
    d = D.from_step(u, y, 1.0, controller=ffdl(3, 3), reference=np.asarray(sc.reference(sc.steps)))
    p = d.apply(s.params)
    loss = tuning.MonteCarloLoss(s.loop, tuning.Objective((("ise", 1.0),)))
    paths = ["controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta"]
    cd = tuning.evaluate(loss, p, s.xs, held)["cost"]
    ct = min(tuning.evaluate(loss, tuned_of(loss, q, s.xs, paths), s.xs, held)["cost"] for q in (p, s.params))
    print(f"benchmark: design {cd:.4g}, tuned {ct:.4g}, ratio {cd / ct:.3f}")
    assert cd <= 2.0 * ct
