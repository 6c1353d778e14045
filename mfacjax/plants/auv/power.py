"""Shaft power of the AUV's propeller, from the vehicle's parameters and shaft speed.

The propeller torque at zero advance is ``Q = ρ D⁵ K_Q0 |n| n`` (``n`` [rev/s], the open-water
torque coefficient ``K_Q0`` at ``J = 0``; :mod:`mfacjax.plants.auv.vehicle`), so the shaft power is

    P = 2π |n| |Q| = 2π ρ D⁵ K_Q0 |n|³     [W],     n = rpm / 60.

The advance-ratio term of ``K_Q`` is left out, which keeps ``P`` a function of the shaft speed
only: at constant rpm it is the same for every controller, so the energy metric ``Σ P T`` measures
the time spent on the path.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from mfacjax.plants.auv.vehicle import AUVParams


def shaft_power(params: AUVParams, rpm: Array) -> Array:
    """``P = 2π ρ D⁵ K_Q0 |rpm/60|³`` [W] at shaft speed ``rpm`` [rev/min] (any shape)."""
    n_rps = rpm / 60.0
    return 2.0 * jnp.pi * params.rho * params.prop_diameter**5 * params.kq0 * jnp.abs(n_rps) ** 3
