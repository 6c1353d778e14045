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

**The check after trial 1** (:func:`design`, per seed, before trial 2 runs). The Q-filtered
learning converges monotonically (Bristow, Tharayil & Alleyne 2006) when
``|Q(e^{iω})(1 − L e^{iωℓ} P(e^{iω}))| < 1`` on ``0 < ω ≤ π``; the identified ``P`` is not the
true one, so the check asks it of every plant ``P (1 + Δ)`` with a relative error ``|Δ(ω)| ≤ δ``:

    m_δ = max_{ω ∈ [ω_0, π]} |Q(e^{iω})| ( |1 − L e^{iωℓ} P(e^{iω})| + δ L |P(e^{iω})| ) < 1,

(:func:`robust_margin`; ``δ = 0`` is the nominal :func:`margin`), on :data:`N_FREQ` log-spaced
frequencies from ``ω_0 =`` :data:`W_MIN` to ``π``, ``δ =`` :data:`DELTA` by default. A check on a
far-off model proves nothing, so the fit must also pass: the attitude loop's DC gain
``|T_χ(1) − 1| <`` :data:`DC_TOL` (the course follows a constant change of the heading reference,
in its direction) and the one-step prediction ``R² >`` :data:`R2_MIN` on trial 1's samples. A channel with ``L = 0``
is off (not ok). **Design rule**: ``L = α / |P(e^{iω_0})|`` (α ∈ (0, 1]) and ``ℓ`` the lead in
``0 … ℓ_max`` that minimises ``m_δ`` — the lead that cancels the loop's phase lag over the
learning band. A design that fails the check is *refused* (``refuse=True``: nothing is learned,
the state says why) or only reported.

**The measured-error guard** (from trial 2 on, :func:`mfacjax.learning.base.guarded_update`):
the check is made once, on a model; the trials' own errors decide after that. With
``ρ_j = RMS_C(e_j) / RMS_C(e_{j−1})`` over the grid points ``C`` both trials flew, a channel
whose error rose (``ρ > g``, ``guard``, 1.05 by default) in two consecutive trials ``j − 1``,
``j`` restores ``ψ_ff,j−2`` (the profile before the rise); one whose trial ``j`` failed after a
valid trial ``j − 1`` restores ``ψ_ff,j−1``; either stops learning for that seed (status
``DIVERGED``). One rise alone does not stop it: the trial-to-trial change of a seed's error
from waves and noise alone exceeds 5 % often (measured: +18 % without learning).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from mfacjax.learning import align
from mfacjax.learning.base import (Aligned, Recorded, TrialState, Watch, course_increments, cross_track, guarded_update,
                                   usable, watch_init)

#: frequencies of the check [rad/sample]: N_FREQ log-spaced from W_MIN to π
N_FREQ = 512
W_MIN = 1e-4
#: the relative model error δ the check must tolerate (m_δ < 1)
DELTA = 0.2
#: the fit must pass: |T_χ(1) − 1| < DC_TOL (0 < T_χ(1) < 2) and one-step prediction R² > R2_MIN
#: (better than the mean): sanity bounds; on 8 seeds of the feasible path that all converge
#: (PID and IESO-FFDL) T_χ(1) read 0.32-0.83 and R² 0.08-0.99
DC_TOL = 1.0
R2_MIN = 0.0
#: the measured-error guard's factor g: the error rose when its RMS exceeds g × the previous trial's;
#: two rises in a row stop the channel (:func:`mfacjax.learning.base.guarded_update`)
GUARD = 1.05


class Design(NamedTuple):
    """One channel's design and check (traced, per seed): ``lead`` ℓ [grid points] (int32),
    ``gain`` L [rad/m], ``margin`` the nominal max_ω |Q(1 − L e^{iωℓ}P)| on [ω_0, π], ``robust``
    m_δ (module docstring), ``dc_gain`` |P(e^{iω_0})| [m/rad], ``fit_dc`` T_χ(1) and ``fit_r2``
    the one-step R² of the ARX fit, ``ok``: m_δ < 1, L > 0 and the fit passes."""

    lead: Array
    gain: Array
    margin: Array
    robust: Array
    dc_gain: Array
    fit_dc: Array
    fit_r2: Array
    ok: Array


def _regressors(u: Array, y: Array, valid: Array, na: int, nb: int) -> tuple[Array, Array, Array]:
    """``(X (K, na+nb), y (K,), w (K,))``: the lagged ``y`` and ``u``, the regressand and the
    weight of each row (valid, every lag inside the trial, every entry finite). Rows with a
    non-finite entry are zeroed, not only weighted 0: ``0 · NaN`` is NaN and would spoil the fit."""
    K = u.shape[-1]
    m = max(na, nb - 1)
    cols = [jnp.roll(y, i) for i in range(1, na + 1)] + [jnp.roll(u, i) for i in range(nb)]
    X = jnp.stack(cols, axis=-1)
    ok = valid & (jnp.arange(K) >= m) & jnp.all(jnp.isfinite(X), axis=-1) & jnp.isfinite(y)
    return jnp.where(ok[..., None], X, 0.0), jnp.where(ok, y, 0.0), ok.astype(u.dtype)


def _qr_lstsq(A: Array, b: Array, rtol: float = 1e-5) -> Array:
    """Least squares ``min ‖Aθ − b‖`` for a tall ``A (K, n)`` with a small ``n``, by modified
    Gram–Schmidt QR with one reorthogonalisation (stable like Householder QR; the condition
    number is not squared as in the normal equations) and back substitution, in plain array ops.

    Why not :func:`jax.numpy.linalg.lstsq`: its LAPACK SVD kernel, batched under ``vmap`` (one
    fit per seed), splits the batch over XLA:CPU's intra-op thread pool from inside a pool thread,
    and on two cores two such kernels waited for each other forever (a claims run hung). A column
    whose part orthogonal to the previous ones is below ``rtol`` of its norm drops out (θ_j = 0):
    the regressors of a trial without heading changes are collinear."""
    n = A.shape[-1]
    Q, R = [], [[jnp.zeros((), A.dtype)] * n for _ in range(n)]
    keep = []
    for j in range(n):
        v = A[:, j]
        norm0 = jnp.sqrt(jnp.sum(v * v))
        for _ in range(2):  # the second pass restores orthogonality lost to rounding
            for i, q in enumerate(Q):
                r = jnp.sum(q * v)
                R[i][j] = R[i][j] + r
                v = v - r * q
        rjj = jnp.sqrt(jnp.sum(v * v))
        ok = rjj > rtol * jnp.maximum(norm0, jnp.finfo(A.dtype).tiny)
        R[j][j] = jnp.where(ok, rjj, 1.0)
        Q.append(jnp.where(ok, v / R[j][j], 0.0))
        keep.append(ok)
    c = [jnp.sum(q * b) for q in Q]
    theta = [jnp.zeros((), A.dtype)] * n
    for j in reversed(range(n)):
        t = c[j] - sum((R[j][k] * theta[k] for k in range(j + 1, n)), jnp.zeros((), A.dtype))
        theta[j] = jnp.where(keep[j], t / R[j][j], 0.0)
    return jnp.stack(theta)


def arx(u: Array, y: Array, valid: Array, na: int = 4, nb: int = 4) -> tuple[Array, Array]:
    """Least-squares ARX fit ``y(k) = Σ_{i=1}^{na} a_i y(k−i) + Σ_{i=0}^{nb−1} b_i u(k−i)`` on the
    samples where ``valid`` (and the lags exist); returns ``(a (na,), b (nb,))`` so that
    ``Y/U = (Σ b_i z^{−i}) / (1 − Σ a_i z^{−i})``. Solved as the least squares of
    ``√w X D⁻¹ (Dθ) = √w y`` by QR (:func:`_qr_lstsq`), ``D`` each column's weighted RMS, not by
    the normal equations (their condition number is the square, which float32 does not hold); a
    regressor collinear with the earlier ones drops out (e.g. a trial without heading changes)."""
    X, y, w = _regressors(u, y, valid, na, nb)
    sw = jnp.sqrt(w)[:, None]
    Xw = sw * X
    D = jnp.sqrt(jnp.sum(Xw * Xw, axis=0) / jnp.maximum(jnp.sum(w), 1.0))
    D = jnp.where(D > 0, D, 1.0)
    theta = _qr_lstsq(Xw / D[None, :], sw[:, 0] * y) / D
    return theta[:na], theta[na:]


def arx_quality(a: Array, b: Array, u: Array, y: Array, valid: Array) -> tuple[Array, Array]:
    """``(T(1), R²)`` of an ARX model: its DC gain ``Σb / (1 − Σa)`` and the one-step prediction
    ``R² = 1 − Σ w (y − ŷ)² / Σ w (y − ȳ)²`` on the fit's samples (``ȳ`` their weighted mean)."""
    X, y, w = _regressors(u, y, valid, a.shape[0], b.shape[0])
    res = y - X @ jnp.concatenate([a, b])
    sw = jnp.maximum(jnp.sum(w), 1.0)
    ybar = jnp.sum(w * y) / sw
    var = jnp.sum(w * (y - ybar) ** 2)
    r2 = 1.0 - jnp.sum(w * res * res) / jnp.where(var > 0, var, 1.0)
    return jnp.sum(b) / (1.0 - jnp.sum(a)), jnp.where(var > 0, r2, 0.0)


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
    """The check's frequency grid: :data:`N_FREQ` log-spaced points in ``[W_MIN, π]`` (``q`` is
    not used: the Q-filtered criterion is a supremum over every frequency; kept for the callers)."""
    del q
    return jnp.logspace(math.log10(W_MIN), math.log10(math.pi), N_FREQ, dtype=dtype)


def robust_margin(P: Array, w: Array, q: int, lead: Array, gain: Array, delta: float = DELTA) -> Array:
    """``m_δ = max_ω |Q(e^{iω})| (|1 − L e^{iωℓ} P(e^{iω})| + δ L |P(e^{iω})|)`` over the
    frequencies ``w``: < 1 is monotone convergence of the Q-filtered learning for every plant
    ``P(1 + Δ)``, ``|Δ| ≤ δ`` (``|Q(1 − LeP(1+Δ))| ≤ |Q|(|1 − LeP| + δL|P|)``)."""
    c = P.dtype
    w = jnp.asarray(w)
    Qw = jnp.abs(align.average_response(q, w)).astype(w.dtype)
    lw = w * jnp.asarray(lead).astype(w.dtype)
    LP = jnp.asarray(gain).astype(c) * P
    return jnp.max(Qw * (jnp.abs(jnp.asarray(1.0, c) - _unit(lw) * LP) + jnp.asarray(delta, w.dtype) * jnp.abs(LP)))


def margin(P: Array, w: Array, q: int, lead: Array, gain: Array) -> Array:
    """The nominal ``max_ω |Q(e^{iω}) (1 − L e^{iωℓ} P(e^{iω}))|`` (:func:`robust_margin` with δ = 0)."""
    return robust_margin(P, w, q, lead, gain, 0.0)


def design(P: Array, w: Array, q: int, *, alpha: float, lead: int | None = None, gain: float | None = None,
           max_lead: int = 300, delta: float = DELTA) -> Design:
    """The design rule (module docstring): ``L = α/|P(e^{iω_0})|`` unless ``gain`` is given, ``ℓ``
    the ``m_δ``-minimising lead in ``0 … max_lead`` unless ``lead`` is given; with the check
    ``ok = (m_δ < 1) ∧ (L > 0)`` (the fit's part is :meth:`ChannelDesign.make`'s; here ``fit_dc``
    = 1 and ``fit_r2`` = 1)."""
    dc = jnp.abs(P[0])
    L = alpha / dc if gain is None else jnp.asarray(gain, dc.dtype)
    if lead is None:
        cands = jnp.arange(max_lead + 1)
        m = jax.vmap(lambda l: robust_margin(P, w, q, l, L, delta))(cands)
        ell = cands[jnp.argmin(m)].astype(jnp.int32)
    else:
        ell = jnp.asarray(lead, jnp.int32)
    rb = robust_margin(P, w, q, ell, L, delta).astype(dc.dtype)
    mg = margin(P, w, q, ell, L).astype(dc.dtype)
    one = jnp.ones((), dc.dtype)
    ok = (rb < 1.0) & (L > 0) & jnp.isfinite(rb) & jnp.isfinite(L)
    return Design(ell, L.astype(dc.dtype), mg, rb, dc, one, one, ok)


def identify(rec: Recorded, params: dict, channel: str, q: int, *, na: int = 4,
             nb: int = 4) -> tuple[Array, Array, tuple[Array, Array]]:
    """``(P(e^{iω}), ω, (T(1), R²))`` of one channel (``"heading"`` or ``"pitch"``) from a
    recorded trial: the learning plant on :func:`frequencies` and the fit's quality
    (:func:`arx_quality`)."""
    T = params["sample_time"]
    dr, dchi, U = course_increments(rec, T)
    if channel == "pitch":
        dd = jnp.diff(rec.down, prepend=rec.down[:1])
        c = -jnp.arctan2(dd, U * T)
        dr, dchi = jnp.diff(rec.theta_ref, prepend=rec.theta_ref[:1]), jnp.diff(c, prepend=c[:1])
        look = params["guidance"].lookahead_v
    else:
        look = params["guidance"].lookahead
    valid = usable(rec) & (jnp.arange(rec.s.shape[0]) > 1)
    a, b = arx(dr, dchi, valid, na, nb)
    w = frequencies(q, U.dtype)
    Ubar = jnp.sum(jnp.where(valid, U, 0.0)) / jnp.maximum(jnp.sum(valid), 1).astype(U.dtype)
    return learning_plant(arx_response(a, b, w), w, Ubar, T, look), w, arx_quality(a, b, dr, dchi, valid)


@dataclasses.dataclass(frozen=True)
class ChannelDesign:
    """Static design settings of one channel: ``q`` (odd) the Q width [grid points], ``lead`` ℓ and
    ``gain`` L [rad/m] (``None``: from trial 1 by the design rule), ``alpha`` α of the rule,
    ``max_lead`` the largest lead the rule tries, ``delta`` δ of the check; ``gain = 0`` switches
    the channel off (its :class:`Design` then reads ``ok = False``: nothing is learned)."""

    q: int = 51
    lead: int | None = None
    gain: float | None = None
    alpha: float = 0.5
    max_lead: int = 300
    delta: float = DELTA

    def __post_init__(self) -> None:
        if self.q < 1 or self.q % 2 == 0:
            raise ValueError(f"q must be an odd integer >= 1, got {self.q}")
        if self.lead is not None and self.lead < 0:
            raise ValueError(f"lead must be >= 0, got {self.lead}")
        if not 0.0 < self.alpha <= 1.0:
            raise ValueError(f"alpha must be in (0, 1], got {self.alpha}")
        if self.gain is not None and not (self.gain >= 0 and math.isfinite(self.gain)):
            raise ValueError(f"gain must be finite and >= 0, got {self.gain}")
        if not 0.0 <= self.delta < 1.0:
            raise ValueError(f"delta must be in [0, 1), got {self.delta}")

    def make(self, rec: Recorded, params: dict, channel: str) -> Design:
        """Identify the channel from ``rec`` (trial 1), design and check it (fit included)."""
        P, w, (dc, r2) = identify(rec, params, channel, self.q)
        d = design(P, w, self.q, alpha=self.alpha, lead=self.lead, gain=self.gain, max_lead=self.max_lead,
                   delta=self.delta)
        fit = (jnp.abs(dc - 1.0) < DC_TOL) & (r2 > R2_MIN)
        return d._replace(fit_dc=dc.astype(d.gain.dtype), fit_r2=r2.astype(d.gain.dtype), ok=d.ok & fit)


#: the pilot designs that converged (fast rate loop PID; IESO-FFDL)
PILOT = {"pid": ChannelDesign(q=51, lead=50, gain=0.03), "ieso_ffdl": ChannelDesign(q=101, lead=150, gain=0.01)}

#: the design rule's settings per controller (Q width, α); other controllers take ``ChannelDesign()``
RULE = {"pid": ChannelDesign(q=51, alpha=0.35), "ieso_ffdl": ChannelDesign(q=101, alpha=0.5)}


def rule_design(controller: str | None) -> ChannelDesign:
    """The heading channel's design rule settings for ``controller`` (a name of
    :data:`mfacjax.scenarios.lv2_controllers` rows, e.g. ``"pid"``, ``"ieso_ffdl"``):
    :data:`RULE`, else the default ``ChannelDesign()``."""
    return RULE.get(controller, ChannelDesign()) if controller is not None else ChannelDesign()


def _design0(dt: Any) -> Design:
    z = jnp.zeros((), dt)
    return Design(jnp.zeros((), jnp.int32), z, z, z, z, z, z, jnp.zeros((), bool))


class ILCLearned(NamedTuple):
    psi_ff: Array      # (K,) on the grid [rad]
    theta_ff: Array
    heading: Design
    pitch: Design
    watch_heading: Watch   # the measured-error guard of each channel (status: LEARNING / REFUSED / DIVERGED)
    watch_pitch: Watch


@dataclasses.dataclass(frozen=True)
class GuidanceILC(Aligned):
    """The error-based ILC of the module docstring, for :func:`mfacjax.sim.run_trials` on the
    autopilot. ``heading``/``pitch``: each channel's :class:`ChannelDesign`; ``limit`` the bound of
    ψ_ff, θ_ff [rad]; ``refuse``: a channel whose check fails after trial 1 learns nothing;
    ``guard`` g > 1 of the measured-error guard (``math.inf``: off); ``keep_current``: the seed's
    current over its trials (else redrawn every trial); ``decay`` ``p ∈ [0, 1]``: the gain of the
    update after trial ``j`` is ``L j^{−p}`` (0: constant, the law above; 1: ``L/j``, which
    averages the errors of all trials, so that a non-repeatable error is not accumulated —
    docs/learning.md §2). The check of the first (largest) gain covers the later ones:
    ``|1 − cLe^{iωℓ}P| ≤ (1 − c) + c |1 − Le^{iωℓ}P|`` for ``0 < c ≤ 1``.
    State: :class:`~mfacjax.learning.base.TrialState` with :class:`ILCLearned`."""

    heading: ChannelDesign = ChannelDesign()
    pitch: ChannelDesign = ChannelDesign(gain=0.0)
    limit: float = math.radians(20.0)
    refuse: bool = True
    keep_current: bool = True
    decay: float = 0.0
    guard: float = GUARD

    def __post_init__(self) -> None:
        if not (0.0 <= self.decay <= 1.0 and self.limit > 0):
            raise ValueError(f"decay must be in [0, 1] and limit > 0, got decay={self.decay}, limit={self.limit}")
        if not self.guard > 1.0:
            raise ValueError(f"guard must be > 1 (math.inf: off), got {self.guard}")

    def init(self, params: dict, xs: Any) -> TrialState:
        K, dt = xs.k.shape[0], xs.f_ff_heading.dtype
        d0, w0 = _design0(dt), watch_init(K, dt)
        return self.start(params, xs, ILCLearned(jnp.zeros((K,), dt), jnp.zeros((K,), dt), d0, d0, w0, w0))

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
        grid = self.grid(st, e_y.shape[-1], e_y.dtype)
        c = st.trial.astype(e_y.dtype) ** jnp.asarray(-self.decay, e_y.dtype)
        out = []
        for ff, e, d, q, sign, wt in ((lr.psi_ff, e_y, des["heading"], self.heading.q, -c, lr.watch_heading),
                                      (lr.theta_ff, e_z, des["pitch"], self.pitch.q, c, lr.watch_pitch)):
            ok = d.ok | (not self.refuse)
            out.append(guarded_update(wt, trial=st.trial, ok=ok, grid=grid, e=e, rec=rec, ff=ff,
                                      learned=self.step(ff, e, d, q, sign), factor=self.guard))
        (psi, wh), (theta, wp) = out
        return st._replace(learned=ILCLearned(psi, theta, des["heading"], des["pitch"], wh, wp))

    def step(self, ff: Array, e: Array, d: Design, q: int, sign: Any) -> Array:
        """The learning law ``sat(Q[ff + sign L S_ℓ e])`` (``sign``: ±1 times the gain schedule)."""
        return jnp.clip(
            align.zero_phase_average(ff + sign * d.gain * align.lead(e, d.lead), q), -self.limit, self.limit
        )

    def learn(self, ff: Array, e: Array, d: Design, q: int, sign: Any) -> Array:
        """:meth:`step`, unchanged where the design is refused (``refuse``)."""
        return jnp.where(d.ok | (not self.refuse), self.step(ff, e, d, q, sign), ff)
