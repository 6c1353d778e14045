"""Extended state observers: the IESO of the paper, the CFDL-model ESO and Gao's classic ESO.

docs/equations.md §4, paper (3.6)–(3.7). The observer tracks the output and the disturbance *rate*
``f = d/T`` [units of y per second]:

    e(k)     = y(k) − ŷ(k)
    ŷ(k+1)   = ŷ(k) + m(k) + T (f_ff(k) + f̂(k)) + T β1 e(k)
    f̂(k+1)   = lim_ξ( f̂(k) + T β2 e(k) )
    d̂(k)     = T (f_ff(k) + f̂(k))

The model increment ``m(k)`` is what distinguishes the two observers (a static choice):

* ``model="pg"`` — the data-driven IESO: ``m(k) = φ̂(k)ᵀ ΔH(k)``, the MFAC data model with the
  pseudo-gradient of the controller it serves. Used with the trial-to-trial feedforward ``f_ff``
  (:func:`mfacjax.sim.run_trials` with the loop's learner, learning gain ``γ``).
* ``model="nominal"`` — the **CFDL-model ESO** (:func:`cfdl_model_eso`): ``m(k) = b0 Δu(k)``,
  the compact-form data model ``Δy(k+1) = b0 Δu(k)`` with a fixed ``b0``, no PG, and (in the
  studies) no trial axis (``γ = 0``). Not Gao's ESO: on an integrating channel (``y = ψ``,
  ``u = r``) its model misses the ``T u(k−1)`` part of ``Δy(k+1)``, which then appears as
  "disturbance" (≈ 94 % of the commanded rate on the AUV heading loop).
* ``model="gao"`` — **Gao's ESO for an integrating channel** (:func:`gao_eso`):
  ``m(k) = T b0 u(k)``, i.e. ``ŷ(k+1) = ŷ(k) + T (b0 u(k) + f̂(k)) + T β1 e(k)``,
  ``f̂(k+1) = f̂(k) + T β2 e(k)``; the channel applies ``u = u0 − f̂ / b0`` (``κ = 1`` of
  :class:`~mfacjax.loops.channel.Channel`). ``b0 = 1`` for (ψ, r): the rate command integrates
  to the heading. It needs the applied input ``u(k)`` (:class:`ObserverInputs` ``u``).

Gains (static ``gains``): ``"bandwidth"`` (default) ``β1 = 2ω0, β2 = ω0²`` puts both poles of the
error dynamics at ``z = 1 − Tω0`` (stable for ``0 < Tω0 < 2``); ``"paper"`` is the paper's literal
``β1 = β2 = ω0`` (error poles are the roots of ``w² + Tω0 w + T²ω0``, ``z = 1 + w``).
Limiter (static ``limiter``): ``"rate"`` (default) bounds the per-step change of ``f̂`` by ``ξ``
(the paper's (3.6) case split read as a rate limit); ``"magnitude"`` bounds ``|f̂| ≤ ξ``.

Order inside step ``k``: :meth:`ESO.estimate` gives ``d̂(k)`` from the state (it needs no
``e(k)``), the controller runs, then :meth:`ESO.step` does the correction with ``e(k)`` and the
prediction of ``ŷ(k+1)`` with the *applied* ``ΔH(k)``. This is the causal order of §4.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from mfacjax import constraints as C
from mfacjax._validate import _concrete, check_interval, float_dtype, numbers
from mfacjax.angles import wrap_pi

MODELS = ("pg", "nominal", "gao")
#: display name of each model (the labels of :data:`MODEL_TABLE`)
MODEL_NAMES = {"pg": "IESO", "nominal": "CFDL-model ESO", "gao": "Gao ESO"}
GAINS = ("bandwidth", "paper")
LIMITERS = ("rate", "magnitude")


class ObserverParams(NamedTuple):
    """Traced observer parameters (all shape ()).

    omega0: bandwidth ω0 [rad/s], ``0 < T ω0 < 2`` for bandwidth gains.
    T:      sample period [s] (1 for the discrete benchmarks).
    xi:     limiter bound ξ > 0 (inf: no limit) [units of y / s, per step for ``"rate"``].
    b0:     nominal input gain of the classic ESO (unused by ``model="pg"``).
    gamma:  trial-to-trial learning gain γ ∈ [0, 1] (used by the loop's trial learner).
    """

    omega0: Array
    T: Array
    xi: Array
    b0: Array
    gamma: Array

    def constraints(self) -> dict[str, C.Interval]:
        # Bandwidth gains: both error poles at z = 1 − Tω0, stable iff 0 < Tω0 < 2. A loop that
        # holds one sample period for all its blocks leaves T out (None) and checks ω0 once it
        # has put T back (e.g. mfacjax.loops.autopilot.Autopilot.check).
        if self.T is None:
            return {"omega0": C.positive(), "xi": C.Interval(0.0, math.inf, hi_open=False),
                    "gamma": C.unit(lo_open=False, hi_open=False)}
        return {
            "omega0": C.Interval(0.0, 2.0 / self.T),
            "T": C.positive(),
            "xi": C.Interval(0.0, math.inf, hi_open=False),
            "gamma": C.unit(lo_open=False, hi_open=False),
        }


class PaperGainsParams(ObserverParams):
    """:class:`ObserverParams` of an observer with the paper's literal gains ``β1 = β2 = ω0``.

    Stable (Jury test of ``z² − (2 − Tω0) z + (1 − Tω0 + T²ω0)``) iff ``T < 1`` and
    ``ω0 < min(2 / (T (1 − T)), 4 / (T (2 − T)))``; never at ``T = 1``.
    """

    def constraints(self) -> dict[str, C.Interval]:
        T = self.T
        if T is None:
            return super().constraints()
        hi = jnp.minimum(2.0 / (T * (1.0 - T)), 4.0 / (T * (2.0 - T)))
        return {**super().constraints(), "omega0": C.Interval(0.0, hi)}


class ObserverState(NamedTuple):
    """``ŷ(k)`` and ``f̂(k)``, shape () each."""

    y_hat: Array
    f_hat: Array


class ObserverInputs(NamedTuple):
    """At step ``k``: measured ``y(k)``, PG model increment ``φ̂(k)ᵀΔH(k)``, applied ``Δu(k)``,
    feedforward ``f_ff(k)``, applied ``u(k)`` (needed by ``model="gao"`` only); each shape ()."""

    y: Array
    pg_increment: Array
    du: Array
    f_ff: Array
    u: Array | None = None


class ObserverOutputs(NamedTuple):
    e: Array      # innovation e(k) = y(k) − ŷ(k)
    f_hat: Array  # f̂(k), the value that made d̂(k)


def observer_poles(gains: str, T: float, omega0: float) -> np.ndarray:
    """Poles ``z`` of the linear error dynamics ``[[1 − Tβ1, T], [−Tβ2, 1]]`` (§4)."""
    b1, b2 = _gain_rule(gains).betas(omega0)
    return np.linalg.eigvals(np.array([[1.0 - T * b1, T], [-T * b2, 1.0]]))


def observer_stable(gains: str, T: float, omega0: float, margin: float = 1e-12) -> bool:
    """Jury test of ``z² − (2 − Tβ1) z + (1 − Tβ1 + T²β2)``: both poles strictly inside |z| < 1.

    Decided on the coefficients, not on computed roots: with the paper's gains at ``T = 1`` the
    constant term is exactly 1 (poles on the unit circle) and root-finding rounding would let
    half of those configurations through.
    """
    b1, b2 = _gain_rule(gains).betas(omega0)
    a1 = -(2.0 - T * b1)
    a0 = 1.0 - T * b1 + T * T * b2
    return abs(a0) < 1.0 - margin and 1.0 + a1 + a0 > margin and 1.0 - a1 + a0 > margin


# ----------------------------------------------------------------------------- variant tables
# Each static string of an ESO names one entry of one of these tables; the ESO resolves its
# entries when it is built, so `step` calls functions and branches on no string.
def _increment_pg(params: ObserverParams, inputs: ObserverInputs) -> Array:
    """``m(k) = φ̂(k)ᵀΔH(k)``: the MFAC data model of the controller served (IESO)."""
    return inputs.pg_increment


def _increment_nominal(params: ObserverParams, inputs: ObserverInputs) -> Array:
    """``m(k) = b0 Δu(k)``: the fixed compact-form data model (CFDL-model ESO)."""
    return params.b0 * inputs.du


def _increment_gao(params: ObserverParams, inputs: ObserverInputs) -> Array:
    """``m(k) = T b0 u(k)``: Gao's ESO of an integrating channel (needs the applied ``u(k)``)."""
    if inputs.u is None:
        raise ValueError("observer model='gao' needs the applied input u(k) (ObserverInputs.u)")
    return params.T * params.b0 * inputs.u


def _input_gain_pg(params: ObserverParams, phi_p: Array | None) -> Array:
    if phi_p is None:
        raise ValueError("model='pg' needs the controller's pivot PG phi_p")
    return phi_p


def _input_gain_nominal(params: ObserverParams, phi_p: Array | None) -> Array:
    return params.b0


def _input_gain_gao(params: ObserverParams, phi_p: Array | None) -> Array:
    return params.T * params.b0


def _gains_bandwidth(w: Array) -> tuple[Array, Array]:
    """``β1 = 2ω0, β2 = ω0²``: both error poles at ``z = 1 − Tω0``."""
    return 2.0 * w, w * w


def _gains_paper(w: Array) -> tuple[Array, Array]:
    """The paper's literal ``β1 = β2 = ω0``."""
    return w, w


def _limit_rate(f_hat: Array, increment: Array, xi: Array) -> Array:
    """``|f̂(k+1) − f̂(k)| ≤ ξ``."""
    return f_hat + jnp.clip(increment, -xi, xi)


def _limit_magnitude(f_hat: Array, increment: Array, xi: Array) -> Array:
    """``|f̂(k+1)| ≤ ξ``."""
    return jnp.clip(f_hat + increment, -xi, xi)


class ModelVariant(NamedTuple):
    """One observer model: its display name, its model increment ``m(k)`` and the one-step input
    gain a channel divides ``d̂`` by (:meth:`ESO.input_gain`)."""

    label: str
    increment: Callable[[ObserverParams, ObserverInputs], Array]
    input_gain: Callable[[ObserverParams, Array | None], Array]


#: ``model`` name → implementation (the module docstring describes each).
MODEL_TABLE: dict[str, ModelVariant] = {
    "pg": ModelVariant("IESO", _increment_pg, _input_gain_pg),
    "nominal": ModelVariant("CFDL-model ESO", _increment_nominal, _input_gain_nominal),
    "gao": ModelVariant("Gao ESO", _increment_gao, _input_gain_gao),
}


class GainsVariant(NamedTuple):
    """One gain rule: ``(β1, β2)`` from ``ω0`` and the params type that declares its stable range."""

    betas: Callable[[Array], tuple[Array, Array]]
    params_type: type


#: ``gains`` name → gain rule.
GAINS_TABLE: dict[str, GainsVariant] = {
    "bandwidth": GainsVariant(_gains_bandwidth, ObserverParams),
    "paper": GainsVariant(_gains_paper, PaperGainsParams),
}

def _gain_rule(gains: str) -> GainsVariant:
    if not isinstance(gains, str) or gains not in GAINS_TABLE:
        raise ValueError(f"gains must be one of {tuple(GAINS_TABLE)}, got {gains!r}")
    return GAINS_TABLE[gains]


#: ``limiter`` name → ``f̂(k+1)`` from ``f̂(k)``, the correction ``T β2 e(k)`` and ``ξ``.
LIMITER_TABLE: dict[str, Callable[[Array, Array, Array], Array]] = {"rate": _limit_rate, "magnitude": _limit_magnitude}

assert (
    tuple(MODEL_TABLE) == MODELS and tuple(GAINS_TABLE) == GAINS and tuple(LIMITER_TABLE) == LIMITERS
)  # one list of names


@dataclasses.dataclass(frozen=True)
class ESO:
    """Second-order extended state observer on the MFAC data model (static configuration).

    ``model`` (one of :data:`MODELS`), ``gains`` (:data:`GAINS`) and ``limiter``
    (:data:`LIMITERS`) name entries of :data:`MODEL_TABLE`, :data:`GAINS_TABLE` and
    :data:`LIMITER_TABLE`, resolved when the ESO is built (``ValueError`` naming the field and the
    allowed names for an unknown one), so that :meth:`step` branches on no string.
    """

    model: str = "pg"
    gains: str = "bandwidth"
    limiter: str = "rate"
    wrap_angle: bool = False

    def __post_init__(self) -> None:
        for name, value, table in (("model", self.model, MODEL_TABLE), ("gains", self.gains, GAINS_TABLE),
                                   ("limiter", self.limiter, LIMITER_TABLE)):
            if not isinstance(value, str) or value not in table:
                raise ValueError(f"ESO {name} must be one of {tuple(table)}, got {value!r}")
        if not isinstance(self.wrap_angle, bool):
            raise TypeError(f"ESO wrap_angle must be a bool, got {type(self.wrap_angle).__name__} {self.wrap_angle!r}")
        # Resolved once here (not dataclass fields: equality and hashing stay those of the names).
        object.__setattr__(self, "_model", MODEL_TABLE[self.model])
        object.__setattr__(self, "_gains", GAINS_TABLE[self.gains])
        object.__setattr__(self, "_limit", LIMITER_TABLE[self.limiter])

    @property
    def name(self) -> str:
        return self._model.label

    def input_gain(self, params: ObserverParams, phi_p: Array | None) -> Array:
        """The one-step gain ``g`` of ``u(k)`` on ``y(k+1)`` in this observer's model, by which a
        channel divides ``d̂`` to cancel it (``u = u0 − κ d̂ / g``): ``φ̂_p(k)`` for ``"pg"`` (its
        controller's pivot PG), ``b0`` for ``"nominal"``, ``T b0`` for ``"gao"`` (so that
        ``d̂ / g = f̂ / b0``)."""
        return self._model.input_gain(params, phi_p)

    def params(
        self,
        omega0: float = 0.5,
        T: float = 1.0,
        xi: float = math.inf,
        b0: float = 1.0,
        gamma: float = 0.0,
        dtype=None,
    ) -> ObserverParams:
        """Validated observer parameters; raises ``ValueError`` naming the parameter and range.

        omega0 [rad/s] > 0 with ``T ω0`` in the stable range of the gain rule; T [s] > 0;
        xi ≥ 0 (inf: no limit); b0 finite; gamma ∈ [0, 1]."""
        check_interval("omega0", omega0, 0.0)
        check_interval("T", T, 0.0)
        check_interval("xi", xi, 0.0, math.inf, hi_open=False)
        check_interval("b0", b0)
        check_interval("gamma", gamma, 0.0, 1.0, lo_open=False, hi_open=False)
        w, t = _concrete(omega0), _concrete(T)
        if w is not None and t is not None:
            if self.gains == "bandwidth":
                check_interval("T*omega0", float(t * w), 0.0, 2.0)
            elif not observer_stable(self.gains, float(t), float(w)):
                raise ValueError(
                    f"T*omega0 = {float(t * w):g} (T={float(t):g}, omega0={float(w):g}) with gains='paper' gives poles "
                    f"{observer_poles(self.gains, float(t), float(w))}; |z| must be < 1 "
                    "(stable iff T < 1, T*omega0*(1 - T) < 2 and T*omega0*(2 - T) < 4; never at T = 1)"
                )
        cls = self._gains.params_type
        return C.validate(cls(*numbers(float_dtype(dtype), omega0=omega0, T=T, xi=xi, b0=b0, gamma=gamma)))

    def init(self, params: ObserverParams, y0: float | Array = 0.0) -> ObserverState:
        """``ŷ(0) = y0`` (the first measurement), ``f̂(0) = 0``."""
        zero = jnp.zeros((), params.omega0.dtype)
        return ObserverState(y_hat=zero + y0, f_hat=zero)

    def estimate(self, params: ObserverParams, state: ObserverState, f_ff: Array) -> Array:
        """``d̂(k) = T (f_ff(k) + f̂(k))`` — the estimate used by the PG update and the law."""
        return params.T * (f_ff + state.f_hat)

    def step(
        self, params: ObserverParams, state: ObserverState, inputs: ObserverInputs
    ) -> tuple[ObserverState, ObserverOutputs]:
        """Correction with ``e(k)`` and prediction of ``ŷ(k+1)``, ``f̂(k+1)`` (§4, paper 3.6)."""
        T = params.T
        b1, b2 = self._gains.betas(params.omega0)
        y_hat, f_hat = state.y_hat, state.f_hat
        e = inputs.y - y_hat
        if self.wrap_angle:
            e = wrap_pi(e)
        m = self._model.increment(params, inputs)
        y_hat_next = y_hat + m + T * (inputs.f_ff + f_hat) + T * b1 * e
        if self.wrap_angle:
            y_hat_next = wrap_pi(y_hat_next)
        f_next = self._limit(f_hat, T * b2 * e, params.xi)
        return ObserverState(y_hat=y_hat_next, f_hat=f_next), ObserverOutputs(e=e, f_hat=f_hat)


def ieso(**kwargs) -> ESO:
    """The paper's data-driven iterative ESO (``model="pg"``)."""
    return ESO(model="pg", **kwargs)


def cfdl_model_eso(**kwargs) -> ESO:
    """The CFDL-model ESO: a fixed compact-form data model ``Δy(k+1) = b0 Δu(k)`` (``model="nominal"``)."""
    return ESO(model="nominal", **kwargs)


#: Former name of :func:`cfdl_model_eso` (kept for one release; it is not Gao's ESO, see :func:`gao_eso`).
linear_eso = cfdl_model_eso


def gao_eso(**kwargs) -> ESO:
    """Gao's linear ESO for an integrating channel ``y(k+1) = y(k) + T (b0 u(k) + f(k))``
    (``model="gao"``; the classic ESO baseline, ``b0 = 1`` for heading with a rate command)."""
    return ESO(model="gao", **kwargs)


def ilc_lead(T: float, omega0: float) -> int:
    """Rule of thumb for the learning lead: ``1 + round(1 / (T ω0))`` samples.

    ``f̂`` responds to the residual through ``(Tω0)² / (z − (1 − Tω0))²``: a pure delay of
    two samples at ``Tω0 = 1`` (lead 2) and a longer group delay ``≈ 1/(Tω0)`` per pole at lower
    bandwidths. Measured on the paper benchmark: ω0 = 0.5 → 3 and ω0 = 1 → 2 give the fastest
    monotone learning.
    """
    check_interval("T*omega0", T * omega0, 0.0, 2.0)
    return 1 + int(round(1.0 / (T * omega0)))


def learn_feedforward(f_ff: Array, f_hat: Array, gamma: Array, *, lead: int = 3, q_window: int = 5) -> Array:
    """Iteration-axis update of the IESO feedforward (§4, with a documented departure).

        f_ff,j+1(k) = f_ff,j(k) + γ · Q[ f̂_j(k + lead) ]

    docs/equations.md §4 writes ``f_ff,j+1(k) = f_ff,j(k) + γ f̂_j(k)``: that is ``lead=0, q_window=1`` here.
    Departure, and why: ``f̂_j(k)`` is a *lagged* estimate of the residual at ``k`` (the observer
    sees ``d(k−1)`` only through ``e(k)`` and filters it by two poles at ``1 − Tω0``), so adding it
    at the same ``k`` learns a phase-shifted profile; on the paper benchmark the literal update
    makes the per-trial RMSE *grow* for every ω0 and γ tried (e.g. sine disturbance, ω0 = 0.5,
    γ = 0.3: 0.030 → 0.048 over 8 trials). The standard remedy of iterative learning control is a
    phase lead (use ``f̂_j(k + lead)``, non-causal in k but causal across trials) and a zero-phase
    low-pass ``Q`` (centred moving average of ``q_window`` samples, edge-padded) that stops
    high-frequency components from accumulating over trials. See :func:`ilc_lead`.

    Args:
      f_ff: current profile, shape (..., K).
      f_hat: the trial's ``f̂_j(0…K−1)``, shape (..., K).
      gamma: learning gain γ ∈ [0, 1], shape ().
      lead: samples of phase lead (static, ≥ 0); the last ``lead`` samples learn nothing.
      q_window: odd width of the zero-phase moving average (static, ≥ 1; 1 = no filter).
    """
    if lead < 0:
        raise ValueError(f"lead must be an integer >= 0, got {lead}")
    if q_window < 1 or q_window % 2 == 0:
        raise ValueError(f"q_window must be an odd integer >= 1, got {q_window}")
    K = f_hat.shape[-1]
    pad = [(0, 0)] * (f_hat.ndim - 1)
    # Filter the led signal on its own support (edge-padded), then append the `lead` samples that
    # learn nothing: filtering after the zero padding would leak those zeros into the last samples.
    led = f_hat[..., min(lead, K):]
    if q_window > 1 and led.shape[-1] > 0:
        h = q_window // 2
        padded = jnp.pad(led, pad + [(h, h)], mode="edge")
        c = jnp.cumsum(jnp.pad(padded, pad + [(1, 0)]), axis=-1)
        led = (c[..., q_window:] - c[..., :-q_window]) / q_window
    shifted = jnp.concatenate([led, jnp.zeros(f_hat.shape[:-1] + (min(lead, K),), f_hat.dtype)], axis=-1)
    return f_ff + gamma * shifted
