"""Scenario ``mimo``: MIMO MFAC (CFDL, PFDL(2), FFDL(1,1); docs/mimo.md) on the coupled 2 × 2
benchmark :class:`~mfacjax.plants.mimo.HouCoupled2x2` with its references
``y1*(k) = 2 sin(k/50) + 5 cos(k/20)``, ``y2*(k) = 5 sin(k/50) + 2 cos(k/20)`` and the source's
gains (:data:`MIMO_GAINS`), and the decentralised SISO twin of each scheme
(:func:`decentralized_setup`: one SISO loop per output/input pair with the same λ, ρ, μ, η and
φ̂_p(1) = the mean diagonal of Φ̂_p(1)).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from mfacjax.controllers import MIMOMFAC, cfdl, ffdl, pfdl
from mfacjax.loops import decentralized_mimo, mimo as mimo_loop
from mfacjax.plants import HouCoupled2x2, mimo_reference
from mfacjax.scenarios import register
from mfacjax.scenarios.base import ControllerSpec, Scenario
from mfacjax.scenarios.options import MimoOptions, options_of

#: The source's MIMO gains (docs/mimo.md), recorded exactly as given; Φ̂(1) is ``Phi_p1`` in the
#: pivot block and 0 elsewhere.
MIMO_GAINS = {
    "lam": 0.01,
    "rho": 0.5,
    "mu": 1.0,
    "eta": 0.5,
    "b1": 0.3,
    "b2": 1.3,
    "alpha": 1.5,
    "Phi_p1": [[1.5, 0.1], [0.1, 1.5]],
}
#: scheme → (MIMO controller, its decentralised SISO twin)
SCHEMES = {"cfdl": (lambda: MIMOMFAC(2, 0, 1), cfdl), "pfdl": (lambda: MIMOMFAC(2, 0, 2), lambda: pfdl(2)),
           "ffdl": (lambda: MIMOMFAC(2, 1, 1), lambda: ffdl(1, 1))}
LABELS = {"cfdl": "MIMO-CFDL", "pfdl": "MIMO-PFDL(2)", "ffdl": "MIMO-FFDL(1,1)"}
COLORS = {"cfdl": "#1f77b4", "pfdl": "#ff7f0e", "ffdl": "#2ca02c"}


def siso_gains(g: dict[str, Any]) -> dict[str, float]:
    """The decentralised loops' SISO gains from the MIMO gains: λ, ρ, μ, η and φ̂_p(1) = the mean
    diagonal of Φ̂_p(1) (1.5 for the source's gains); ε = 1e-5 (the SISO default)."""
    return {
        "lam": g["lam"],
        "rho": g["rho"],
        "mu": g["mu"],
        "eta": g["eta"],
        "eps": 1e-5,
        "phi_p1": float(np.mean(np.diag(g["Phi_p1"]))),
    }


def _spec(name: str) -> ControllerSpec:
    def build(sc: Scenario, dt: Any, variant: str | None, steps: int):
        ctrl = SCHEMES[name][0]()
        opt = options_of(sc, MimoOptions)
        noise = float(opt.noise_std)
        loop = mimo_loop(HouCoupled2x2(), ctrl, noise=noise > 0.0, y_bound=opt.y_bound)
        return loop, loop.params(ctrl.params(**MIMO_GAINS, dtype=dt), noise_std=noise, dtype=dt)

    return ControllerSpec(name, LABELS[name], build, color=COLORS[name])


def _inputs(loop: Any, steps: int, dt: Any, variant: str | None) -> Any:
    return loop.inputs(jnp.asarray(mimo_reference(steps), dt))


def decentralized_setup(sc: Scenario, name: str, steps: int, dt: Any) -> tuple[Any, Any, Any, Any]:
    """``(loop, params, xs, siso controller)`` of the decentralised SISO twin of scheme ``name``."""
    plant = HouCoupled2x2()
    c = SCHEMES[name][1]()
    opt = options_of(sc, MimoOptions)
    noise = float(opt.noise_std)
    dloop = decentralized_mimo(plant, c, y_bound=opt.y_bound)
    chp = dloop.loop.loop.channels[0][1].params(c.params(**siso_gains(MIMO_GAINS), dtype=dt))
    names = tuple(n for n, _ in dloop.loop.loop.channels)
    params = dloop.params(dtype=dt, noise_std={n: noise for n in names}, **{n: chp for n in names})
    y_ref = mimo_reference(steps)
    xs = dloop.inputs({n: jnp.asarray(y_ref[:, i], dt) for i, n in enumerate(names)})
    return dloop, params, xs, c


def mimo(*, steps: int = 800, noise_std: float = 0.0, y_bound: float = 1e3, decentralized: bool = True) -> Scenario:
    """The MIMO scenario; ``noise_std`` is the measurement noise σ per output (0: noise-free)."""
    if not (np.isfinite(noise_std) and noise_std >= 0.0):
        raise ValueError(f"noise_std must be a finite number >= 0, got {noise_std!r}")
    plant = HouCoupled2x2()
    return Scenario(
        name="mimo",
        description="MIMO MFAC on the coupled 2x2 benchmark (HouCoupled2x2)",
        controllers=tuple(_spec(n) for n in SCHEMES),
        inputs=_inputs,
        steps=steps,
        main_metric="y1_rmse",
        study="multivariable",
        reference=mimo_reference,
        options=MimoOptions(float(noise_std), y_bound, decentralized),
        record=(
            (
                "plant",
                {
                    "name": plant.name,
                    "m": plant.m,
                    "source": plant.source,
                    "params": {k: float(v) for k, v in plant.params()._asdict().items()},
                    "reference": "y1*(k) = 2 sin(k/50) + 5 cos(k/20), y2*(k) = 5 sin(k/50) + 2 cos(k/20)",
                },
            ),
        ),
    )


register("mimo", mimo)
