"""Rotations and small geometry shared by the vehicle, the ocean, the navigation filter and the
guidance: one home for the body-to-NED rotation.

The rotation from body axes to NED (zyx convention: yaw ψ, pitch θ, roll φ; Fossen 2021 §2.2),

    R(φ, θ, ψ) = [[cψ cθ,  −sψ cφ + cψ sθ sφ,   sψ sφ + cψ cφ sθ],
                  [sψ cθ,   cψ cφ + sφ sθ sψ,  −cψ sφ + sθ sψ cφ],
                  [−sθ,     cθ sφ,              cθ cφ           ]],

maps a body-axis vector ``ν = (u, v, w)`` to NED, ``ṗ = R ν``; its transpose maps an NED vector
to body axes. Elements are scalars (or equal-shape arrays): the native layout of the vehicle's
state, which keeps every product element-wise.
"""

from __future__ import annotations

from jax import Array

from mfacjax.trig import sincos

Rotation = tuple[tuple[Array, Array, Array], tuple[Array, Array, Array], tuple[Array, Array, Array]]


def rotation(phi: Array, theta: Array, psi: Array) -> Rotation:
    """``R(φ, θ, ψ)`` [-] as three rows of three elements (angles [rad], any equal shapes)."""
    return rotation_sc(sincos(phi), sincos(theta), sincos(psi))


def rotation_sc(sc_phi: tuple[Array, Array], sc_theta: tuple[Array, Array], sc_psi: tuple[Array, Array]) -> Rotation:
    """``R`` from the ``(sin, cos)`` pairs of ``φ, θ, ψ`` (a caller that needs the sines and
    cosines itself computes them once, :func:`mfacjax.trig.sincos`, and passes them here)."""
    (sphi, cphi), (sth, cth), (spsi, cpsi) = sc_phi, sc_theta, sc_psi
    return (
        (cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth),
        (spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi),
        (-sth, cth * sphi, cth * cphi),
    )


def body_to_ned(R: Rotation, u: Array, v: Array, w: Array) -> tuple[Array, Array, Array]:
    """``R (u, v, w)``: a body-axis vector in NED (same units)."""
    (R11, R12, R13), (R21, R22, R23), (R31, R32, R33) = R
    return R11 * u + R12 * v + R13 * w, R21 * u + R22 * v + R23 * w, R31 * u + R32 * v + R33 * w


def ned_to_body(R: Rotation, n: Array, e: Array, d: Array) -> tuple[Array, Array, Array]:
    """``Rᵀ (n, e, d)``: an NED vector in body axes (same units)."""
    (R11, R12, R13), (R21, R22, R23), (R31, R32, R33) = R
    return R11 * n + R21 * e + R31 * d, R12 * n + R22 * e + R32 * d, R13 * n + R23 * e + R33 * d
