"""The own-plant example of docs/own_plant.md as a scenario of ``mfacjax tune``.

    mfacjax tune --scenario benchmarks.own_plant_scenario:tank --replicates 5 --budget 20 --out tuning/own_plant_ttt

The gravity-drained tank of docs/own_plant.md §1 (``Tank``, the same class), IESO-FFDL(1,1)
with the gains of §3 (λ 1, ρ 0.5, η 0.5, φ̂(1) = (0, 0.5), ω0 0.5), white measurement noise
0.01 m, the set-points 1 → 1.5 → 0.8 m of §3 over K = 300 steps, and the five gains and the
ISE objective of §6 (λ, a shared ρ, μ, η, ω0). What §6 does not state and a tuning study
needs: the failed-seed penalty (10, about twice the initial ISE), the harsher environment
(noise 0.03 m, area and outflow perturbed per seed by 15 %) and the default budget (20 s).
Run from the repository root (the module is found on the working directory).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import Environment, constraints as C, ffdl, ieso, siso
from mfacjax.scenarios import ControllerSpec, Scenario, TuningDefaults

STEPS = 300


class TankParams(NamedTuple):
    """Traced parameters, shape () each: cross-section A [m²], outflow coefficient c [m^2.5/s]."""

    area: jax.Array
    outflow: jax.Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"area": C.positive(), "outflow": C.positive()}


class TankState(NamedTuple):
    h: jax.Array  # level h(k) [m], shape ()


@dataclasses.dataclass(frozen=True)
class Tank:
    """h(k+1) = h(k) + (T/A)(u(k) − c √h(k)) + d(k); y = h [m], u = inflow [m³/s] (docs/own_plant.md §1)."""

    T: float = 1.0
    h0: float = 1.0

    def params(self, area: float = 2.0, outflow: float = 0.3, dtype=None) -> TankParams:
        dt = jnp.result_type(float) if dtype is None else dtype
        return C.validate(TankParams(jnp.asarray(area, dt), jnp.asarray(outflow, dt)))

    def init(self, params: TankParams) -> TankState:
        return TankState(h=jnp.asarray(self.h0, params.area.dtype))

    def output(self, params: TankParams, state: TankState) -> jax.Array:
        return state.h

    def step(self, params: TankParams, state: TankState, inputs) -> tuple[TankState, jax.Array]:
        u, _, d = inputs
        q_out = params.outflow * jnp.sqrt(jnp.maximum(state.h, 1e-6))
        h_next = state.h + self.T / params.area * (u - q_out) + d
        return TankState(h=h_next), h_next


def reference(steps: int) -> np.ndarray:
    """Level set-points y*(0…K) [m] of docs/own_plant.md §3: 1 m, 1.5 m from k = 100, 0.8 m from k = 200."""
    k = np.arange(steps + 1)
    return np.where(k < 100, 1.0, np.where(k < 200, 1.5, 0.8))


def _build(sc: Scenario, dt, variant, steps: int):
    controller = ffdl(1, 1)
    env = Environment("none", noise=True)
    loop = siso(Tank(), controller, ieso(), env, y_bound=10.0)
    gains0 = controller.params(lam=1.0, rho=0.5, eta=0.5, phi1=jnp.array([0.0, 0.5], dt), dtype=dt)
    return loop, loop.params(gains0, env=loop.env.params(noise_std=0.01, dtype=dt), dtype=dt)


def _inputs(loop, steps: int, dt, variant):
    return loop.inputs(jnp.asarray(reference(steps), dt))


def _harsh(params, dt):
    """Noise 0.03 m instead of 0.01 m (with area and outflow perturbed per seed by 15 %)."""
    env = Environment("none", noise=True)
    return params._replace(env=env.params(noise_std=0.03, dtype=dt))


def tank(steps: int = STEPS) -> Scenario:
    tuning = TuningDefaults(
        gains=("controller.lam", "controller.rho.*", "controller.pg.mu", "controller.pg.eta", "observer.omega0"),
        terms=(("ise", 1.0),), seeds=32, horizon=steps, test_seeds=256, fail_cost=10.0,
        harsh_perturbation=(("plant.area", 0.15), ("plant.outflow", 0.15)), controller="ieso_ffdl",
        aliases=(("controller.lam", "lam"), ("controller.rho.*", "rho"), ("controller.pg.mu", "mu"),
                 ("controller.pg.eta", "eta"), ("observer.omega0", "omega0")),
        budget_s=20.0, validation_seeds=64, restarts=4,
    )
    spec = ControllerSpec("ieso_ffdl", "IESO-FFDL(1,1)", _build, color="#d62728",
                          description="FFDL(1,1)-MFAC with IESO on the tank of docs/own_plant.md")
    return Scenario(
        name="own_plant_tank",
        description="gravity-drained tank of docs/own_plant.md, noise 0.01 m",
        controllers=(spec,),
        inputs=_inputs,
        steps=steps,
        main_metric="rmse",
        study="siso",
        tuning=tuning,
        harsh=_harsh,
        reference=reference,
        record=(("plant", "Tank of docs/own_plant.md §1"), ("reference", "1 -> 1.5 (k=100) -> 0.8 m (k=200)")),
    )
