"""A repeatable, position-dependent yaw moment on the vehicle: a sum of Gaussian bumps.

    N_d(p) = A Σ_j w_j exp(−|p − c_j|² / (2 σ_j²))      [N·m]

with ``p`` the vehicle's horizontal position (north, east) [m], ``c_j`` the bump centres, ``σ_j``
their widths [m], ``w_j`` their weights (signed) and ``A`` the amplitude [N·m]. Placed at points
of a path (:func:`bumps_along`), it is a profile ``N_d(s)`` along the path for a vehicle near it —
the same in every trial (a disturbance the trial learning and an observer can see, which a
random current is not). The vehicle takes it as the yaw component of its external moment
(``AUVInputs.tau_ext``). Without bumps (the default) nothing is computed.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import float_dtype


class YawMomentParams(NamedTuple):
    """amplitude A [N·m] in [−5, 5] (traced: tuning, Monte Carlo and worst-case search reach it by
    ``ocean.yaw_moment.amplitude``; the T-SEA I's rudder gives ≈ 0.17 N·m per degree at 1.29 m/s,
    so 0.5 N·m is the moment of a 3° rudder); centers (n, 2) north/east [m]; width σ_j (n,) [m]; weight
    w_j (n,) (signed)."""

    amplitude: Array
    centers: Array
    width: Array
    weight: Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"amplitude": C.Interval(-5.0, 5.0, False, False), "width": C.positive()}


def yaw_moment_params(amplitude: float = 0.0, centers: Any = (), width: Any = 10.0, weight: Any = 1.0,
                      dtype=None) -> YawMomentParams:
    """Validated :class:`YawMomentParams`; ``width`` and ``weight`` broadcast to the number of
    centres (none: no moment)."""
    dt = float_dtype(dtype)
    c = np.asarray(centers, np.float64).reshape(-1, 2) if np.size(centers) else np.zeros((0, 2))
    n = c.shape[0]
    w = np.broadcast_to(np.asarray(width, np.float64), (n,))
    g = np.broadcast_to(np.asarray(weight, np.float64), (n,))
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(g))):
        raise ValueError("yaw_moment: centers and weight must be finite")
    return C.validate(
        YawMomentParams(jnp.asarray(amplitude, dt), jnp.asarray(c, dt), jnp.asarray(w, dt), jnp.asarray(g, dt)),
        "yaw_moment.",
    )


def yaw_moment(params: YawMomentParams, north: Array, east: Array) -> Array:
    """``N_d`` [N·m] at the horizontal position (module docstring); 0 without bumps."""
    if params.centers.shape[0] == 0:  # static: no bumps
        return jnp.zeros_like(params.amplitude)
    dn, de = north - params.centers[:, 0], east - params.centers[:, 1]
    return params.amplitude * jnp.sum(params.weight * jnp.exp(-(dn * dn + de * de) / (2.0 * params.width**2)))


def bumps_along(path: Any, s: Any) -> np.ndarray:
    """The horizontal points (n, 2) [m] at arc lengths ``s`` (n,) [m] along ``path`` (a
    :class:`mfacjax.guidance.Path` or waypoints): where to centre bumps for a profile ``N_d(s)``."""
    from mfacjax.guidance.paths import as_path

    p = as_path(path)
    return np.asarray([p.point(float(x))[:2] for x in np.atleast_1d(np.asarray(s, np.float64))]).reshape(-1, 2)

