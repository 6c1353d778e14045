"""Error-based learning at the guidance level (docs/learning.md §2): the ILC of the AUV's path.

Trial ``j`` runs with ``ψ_ref,j = ψ_R,j + ψ_ff,j`` and ``θ_ref,j = θ_R,j + θ_ff,j`` (ψ_R, θ_R from
the guidance), and between trials, on the arc-length grid (:mod:`mfacjax.learning.align`),

    ψ_ff,j+1 = sat( Q[ ψ_ff,j − L_y S_ℓ e_y,j ] ),     θ_ff,j+1 = sat( Q[ θ_ff,j + L_z S_ℓ e_z,j ] ),
    ψ_ff,1 = θ_ff,1 = 0,

``e_y`` the signed cross-track error (starboard positive), ``e_z`` the depth error (down positive)
[m], ``sat`` the bound ``|·| ≤ limit`` [rad], ``Q`` a ``q``-point zero-phase moving average,
``S_ℓ`` a lead of ``ℓ`` grid points.

**The plant of the learning** ``P``: from the feedforward to the error, with the guidance closed.
Identified from trial 1: an ARX model of the attitude loop on increments (heading: the applied
``Δψ_ref(k)`` to the step's course over ground ``Δχ(k)``; depth: ``Δθ_ref`` to the climb angle
``Δc(k)``), ``A(q⁻¹) Δχ(k) = B(q⁻¹) Δψ_ref(k)``, i.e. ``T_χ = B/A``; the kinematics
``e_y(k+1) − e_y(k) = U T (χ(k) − π_h)`` (U the mean speed over ground of trial 1), and the
guidance's ``ψ_R = π_h − atan(e_y/Δ_h)`` linearised (the slow crab adaptation left out):

    G(z) = U T T_χ(z) / (z − 1),     P(z) = z G(z) / (1 + G(z)/Δ_h)

(the ``z``: the recorded error is the one at ``k+1``). The depth channel is the same with
``Δ_v`` and the sign of ``e_z`` (climbing lowers ``e_z``), so that ``P_z > 0`` too.

**Monotone convergence** (Bristow, Tharayil & Alleyne 2006, the ``Q``-filtered lifted criterion)
needs ``|Q(e^{iω}) (1 − L e^{iωℓ} P(e^{iω}))| < 1``; :func:`margin` is its maximum over
``0 < ω ≤ ω_c`` (Q's cut-off, :func:`mfacjax.learning.align.cutoff`). **Design rule**
(:func:`design`): ``L = α / |P(e^{iω_0})|`` at the lowest frequency of the grid (α ∈ (0, 1]) and
``ℓ`` the lead in ``0 … ℓ_max`` that minimises the margin — the lead that cancels the loop's phase
lag over the learning band, the loop's group delay there. Both are computed from trial 1's data
before trial 2 runs; a design whose margin is ≥ 1 is *refused* (``refuse=True``: nothing is
learned, the state says why) or only reported.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax.learning import align
from mfacjax.learning.base import Aligned, Recorded, TrialState, course_increments, cross_track

#: frequencies of the check [rad/sample]: log-spaced from W_MIN to Q's cut-off
N_FREQ = 256
W_MIN = 1e-4


class Design(NamedTuple):
    """One channel's design and check (traced, per seed): ``lead`` ℓ [grid points] (int32),
    ``gain`` L [rad/m], ``margin`` max |Q(1 − L e^{iωℓ}P)| up to Q's cut-off, ``dc_gain`` |P| at the
    lowest frequency [m/rad], ``ok`` margin < 1."""

    lead: Array
    gain: Array
    margin: Array
    dc_gain: Array
    ok: Array


def arx(u: Array, y: Array, valid: Array, na: int = 4, nb: int = 4) -> tuple[Array, Array]:
    """Least-squares ARX fit ``y(k) = Σ_{i=1}^{na} a_i y(k−i) + Σ_{i=0}^{nb−1} b_i u(k−i)`` on the
    samples where ``valid`` (and the lags exist); returns ``(a (na,), b (nb,))`` so that
    ``Y/U = (Σ b_i z^{−i}) / (1 − Σ a_i z^{−i})``. Ridge 1e-9 of the regressors' scale."""
    K = u.shape[-1]
    m = max(na, nb - 1)
    cols = [jnp.roll(y, i) for i in range(1, na + 1)] + [jnp.roll(u, i) for i in range(nb)]
    X = jnp.stack(cols, axis=-1)
    w = (valid & (jnp.arange(K) >= m)).astype(u.dtype)[:, None]
    A = (X * w).T @ X
    rhs = (X * w).T @ y
    ridge = 1e-9 * jnp.trace(A) / A.shape[0] + 1e-30
    theta = jnp.linalg.solve(A + ridge * jnp.eye(A.shape[0], dtype=A.dtype), rhs)
    return theta[:na], theta[na:]


def _complex(w: Array) -> Any:
    """The complex dtype of the float dtype of ``w`` (no implicit promotion)."""
    return jnp.complex128 if jnp.asarray(w).dtype == jnp.float64 else jnp.complex64


def _unit(w: Array, sign: float = 1.0) -> Array:
    """``e^{±iω}`` in the complex dtype of ``w``."""
    c = _complex(w)
    return jnp.exp(jnp.asarray(sign * 1j, c) * jnp.asarray(w).astype(c))


def arx_response(a: Array, b: Array, w: Array) -> Array:
    """``B(e^{−iω}) / A(e^{−iω})`` of :func:`arx`'s model at frequencies ``w`` [rad/sample]."""
    c = _complex(w)
    zi = _unit(w, -1.0)
    a, b = jnp.asarray(a).astype(c), jnp.asarray(b).astype(c)
    num = sum(b[i] * zi**i for i in range(b.shape[0]))
    den = jnp.asarray(1.0, c) - sum(a[i] * zi ** (i + 1) for i in range(a.shape[0]))
    return num / den


def learning_plant(T_att: Array, w: Array, U: Array, T: Array, lookahead: Array) -> Array:
    """``P(e^{iω}) = z G / (1 + G/Δ)``, ``G = U T T_att / (z − 1)`` (module docstring)."""
    c = T_att.dtype
    z = _unit(w)
    G = jnp.asarray(U * T).astype(c) * T_att / (z - jnp.asarray(1.0, c))
    return z * G / (jnp.asarray(1.0, c) + G / jnp.asarray(lookahead).astype(c))


def frequencies(q: int, dtype: Any = jnp.float32) -> Array:
    """The check's frequency grid: N_FREQ log-spaced points in ``[W_MIN, ω_c(Q)]``."""
    return jnp.logspace(math.log10(W_MIN), math.log10(align.cutoff(q)), N_FREQ, dtype=dtype)


def margin(P: Array, w: Array, q: int, lead: Array, gain: Array) -> Array:
    """``max_ω |Q(e^{iω}) (1 − L e^{iωℓ} P(e^{iω}))|`` over the frequencies ``w`` (< 1: monotone
    convergence of the Q-filtered learning)."""
    c = P.dtype
    w = jnp.asarray(w)
    Qw = align.average_response(q, w).astype(c)
    lw = w * jnp.asarray(lead).astype(w.dtype)
    return jnp.max(jnp.abs(Qw * (jnp.asarray(1.0, c) - jnp.asarray(gain).astype(c) * _unit(lw) * P)))


def design(P: Array, w: Array, q: int, *, alpha: float, lead: int | None = None, gain: float | None = None,
           max_lead: int = 300) -> Design:
    """The design rule (module docstring): ``L = α/|P(e^{iω_0})|`` unless ``gain`` is given, ``ℓ``
    the margin-minimising lead in ``0 … max_lead`` unless ``lead`` is given; with the check."""
    dc = jnp.abs(P[0])
    L = alpha / dc if gain is None else jnp.asarray(gain, dc.dtype)
    if lead is None:
        cands = jnp.arange(max_lead + 1)
        m = jax.vmap(lambda l: margin(P, w, q, l, L))(cands)
        ell = cands[jnp.argmin(m)].astype(jnp.int32)
    else:
        ell = jnp.asarray(lead, jnp.int32)
    mg = margin(P, w, q, ell, L)
    return Design(ell, L.astype(dc.dtype), mg.astype(dc.dtype), dc, mg < 1.0)


def identify(rec: Recorded, params: dict, channel: str, q: int, *, na: int = 4, nb: int = 4) -> tuple[Array, Array]:
    """``(P(e^{iω}), ω)`` of one channel (``"heading"`` or ``"pitch"``) from a recorded trial."""
    T = params["sample_time"]
    dr, dchi, U = course_increments(rec, T)
    if channel == "pitch":
        dd = jnp.diff(rec.down, prepend=rec.down[:1])
        c = -jnp.arctan2(dd, U * T)
        dr, dchi = jnp.diff(rec.theta_ref, prepend=rec.theta_ref[:1]), jnp.diff(c, prepend=c[:1])
        look = params["guidance"].lookahead_v
    else:
        look = params["guidance"].lookahead
    valid = rec.active & (jnp.arange(rec.s.shape[0]) > 1)
    a, b = arx(dr, dchi, valid, na, nb)
    w = frequencies(q, U.dtype)
    Ubar = jnp.sum(jnp.where(valid, U, 0.0)) / jnp.maximum(jnp.sum(valid), 1).astype(U.dtype)
    return learning_plant(arx_response(a, b, w), w, Ubar, T, look), w


@dataclasses.dataclass(frozen=True)
class ChannelDesign:
    """Static design settings of one channel: ``q`` (odd) the Q width [grid points], ``lead`` ℓ and
    ``gain`` L [rad/m] (``None``: from trial 1 by the design rule), ``alpha`` α of the rule,
    ``max_lead`` the largest lead the rule tries; ``gain = 0`` switches the channel off (its
    :class:`Design` then reads ``ok = False``: nothing is learned)."""

    q: int = 51
    lead: int | None = None
    gain: float | None = None
    alpha: float = 0.5
    max_lead: int = 300

    def __post_init__(self) -> None:
        if self.q < 1 or self.q % 2 == 0:
            raise ValueError(f"q must be an odd integer >= 1, got {self.q}")
        if self.lead is not None and self.lead < 0:
            raise ValueError(f"lead must be >= 0, got {self.lead}")
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha}")
        if self.gain is not None and not (self.gain >= 0 and math.isfinite(self.gain)):
            raise ValueError(f"gain must be finite and >= 0, got {self.gain}")

    def make(self, rec: Recorded, params: dict, channel: str) -> Design:
        P, w = identify(rec, params, channel, self.q)
        return design(P, w, self.q, alpha=self.alpha, lead=self.lead, gain=self.gain, max_lead=self.max_lead)


#: the pilot designs that converged (fast rate loop PID; IESO-FFDL)
PILOT = {"pid": ChannelDesign(q=51, lead=50, gain=0.03), "ieso_ffdl": ChannelDesign(q=101, lead=150, gain=0.01)}


class ILCLearned(NamedTuple):
    psi_ff: Array      # (K,) on the grid [rad]
    theta_ff: Array
    heading: Design
    pitch: Design


@dataclasses.dataclass(frozen=True)
class GuidanceILC(Aligned):
    """The error-based ILC of the module docstring, for :func:`mfacjax.sim.run_trials` on the
    autopilot. ``heading``/``pitch``: each channel's :class:`ChannelDesign`; ``limit`` the bound of
    ψ_ff, θ_ff [rad]; ``refuse``: a channel whose check fails after trial 1 learns nothing;
    ``keep_current``: the seed's current over its trials (else redrawn every trial); ``decay``
    ``p ∈ [0, 1]``: the gain of the update after trial ``j`` is ``L j^{−p}`` (0: constant, the law
    above; 1: ``L/j``, which averages the errors of all trials, so that a non-repeatable error is
    not accumulated — docs/learning.md §2). The check of the first (largest) gain covers the later
    ones: ``|1 − cLe^{iωℓ}P| ≤ (1 − c) + c |1 − Le^{iωℓ}P|`` for ``0 < c ≤ 1``.
    State: :class:`~mfacjax.learning.base.TrialState` with :class:`ILCLearned`."""

    heading: ChannelDesign = ChannelDesign()
    pitch: ChannelDesign = ChannelDesign(gain=0.0)
    limit: float = math.radians(20.0)
    refuse: bool = True
    keep_current: bool = True
    decay: float = 0.0

    def __post_init__(self) -> None:
        if not (0.0 <= self.decay <= 1.0 and self.limit > 0):
            raise ValueError(f"decay must be in [0, 1] and limit > 0, got decay={self.decay}, limit={self.limit}")

    def init(self, params: dict, xs: Any) -> TrialState:
        K, dt = xs.k.shape[0], xs.f_ff_heading.dtype
        z, zi = jnp.zeros((), dt), jnp.zeros((), jnp.int32)
        d0 = Design(zi, z, z, z, jnp.zeros((), bool))
        return self.start(params, xs, ILCLearned(jnp.zeros((K,), dt), jnp.zeros((K,), dt), d0, d0))

    def apply(self, state: TrialState, params: dict, xs: Any):
        lr = state.learned
        return self.sea(state, params), xs._replace(psi_ff=self.in_time(state, lr.psi_ff),
                                                    theta_ff=self.in_time(state, lr.theta_ff))

    def update(self, state: TrialState, params: dict, rec: Recorded) -> TrialState:
        lr = state.learned
        first = state.trial == 0
        st = self.advance(state, rec, lr)
        des = {}
        for name, cd in (("heading", self.heading), ("pitch", self.pitch)):
            new = cd.make(rec, params, name)
            des[name] = jax.tree.map(lambda n, o: jnp.where(first, n, o), new, getattr(lr, name))
        e_y = self.onto_grid(st, rec, cross_track(params, rec))
        e_z = self.onto_grid(st, rec, rec.e_z)
        c = st.trial.astype(e_y.dtype) ** jnp.asarray(-self.decay, e_y.dtype)
        psi = self.learn(lr.psi_ff, e_y, des["heading"], self.heading.q, -c)
        theta = self.learn(lr.theta_ff, e_z, des["pitch"], self.pitch.q, c)
        return st._replace(learned=ILCLearned(psi, theta, des["heading"], des["pitch"]))

    def learn(self, ff: Array, e: Array, d: Design, q: int, sign: Any) -> Array:
        """``sat(Q[ff + sign L S_ℓ e])`` (``sign``: ±1 times the gain schedule); unchanged where the
        design is refused."""
        new = jnp.clip(align.zero_phase_average(ff + sign * d.gain * align.lead(e, d.lead), q), -self.limit, self.limit)
        return jnp.where(d.ok | (not self.refuse), new, ff)
