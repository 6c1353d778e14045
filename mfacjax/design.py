"""First gains from data: a step test (or any open-loop record) → a data model → MFAC gains.

The rule (stated once here and in docs/own_plant.md, "First gains from a step test"):

1. **Data model, by output error.** Over a log grid of time constants τ ∈ [T/2, 2KT] (poles
   ``p = exp(−T/τ)``, pairs ``(p1, p2)``, ``p1`` also exactly 1: an integrator), the simulated
   response ``ŷ(k) = b_1 x(k−1) + b_2 x(k−2) + c`` with ``(1 − p1 q⁻¹)(1 − p2 q⁻¹) x = u − u(0)``
   is linear in ``(b_1, b_2, c)``; the pair with the least squared error wins (:func:`fit`).
   Output error is unbiased under white measurement noise, where an equation-error (ARX) fit
   of the same record is not (on the ship example ARX found no dynamics at all).
   Differenced, the model is ``Δy(k+1) = a_1 Δy(k) + a_2 Δy(k−1) + b_1 Δu(k) + b_2 Δu(k−1)``,
   ``a = (p1 + p2, −p1 p2)``: a full-form dynamic linearisation with ``Ly = Lu = 2`` whose
   coefficients are the PG.
2. **PG φ̂(1) and its sign.** For windows ``(Ly, Lu)`` the lags beyond a window fold into its
   last element (FFDL(1,1): ``φ̂(1) = (a_1 + a_2, b_1 + b_2)``); CFDL (``Ly = 0``):
   ``φ̂(1)`` = the step response after one dominant time constant (refused for an integrating
   plant). The sign is the pivot's, ``sign(b_1 + b_2)``.
3. **Noise level and time constant.** σ̂ = the fit's residual RMS (or
   ``1.4826·MAD(Δ²y)/√6`` where smaller); τ = the slowest lag ``−T/ln p`` [s].
4. **Estimator.** ``μ = max(median ‖ΔH‖² over the excited samples, 100 · 2 Ly σ̂²)`` (the PG
   moves at about half speed where the test excited it, and noise alone — ``‖ΔH‖² ≈ 2Lyσ̂²`` —
   moves it 100 times slower); ``η = 0.1`` (the step test's PG is good to tens of percent; the
   estimator only tracks what changes).
5. **Law: λ and ρ on the identified model.** The MFAC law runs on the identified model
   (:class:`ModelPlant`) over the reference the loop will track, with the measured noise σ̂,
   the controller's actuator limits and the estimator of step 4, in 16 runs that each perturb
   the model — input gain ×{0.6, 0.8, 1.25, 1.6}, lag ×{0.7, 0.85, 1.2, 1.4} — over the grid
   ``λ = φ_p²·10^x``, ``x ∈ [−3, 7]`` (41 values), pivot ρ_p ∈ {1, 0.75, 0.5, 0.3, 0.1, 0.03,
   0.01}, the other ρ ∈ {1, 0.75, 0.5}, keeping only ``f = ρ_p φ_p²/(λ + φ_p²) ≤ 0.75`` (the
   share of the predicted one-step error corrected per step: a deadbeat law on a model of a
   plant that is not the model has no margin). The pair with the least mean ISE, every run
   valid, wins. For an observer: ``ω0 = min(1, 10 T/τ)``.

**Drift diagnostic** (:func:`drift`): over a closed-loop result — its streamed ``pg_drift`` and
``pg_motion`` metrics (:func:`mfacjax.loops.wrappers.pg_metrics`; a result that saved only
``phi_max = max_i |φ̂_i(k)|`` per step is read from that) — a seed *drifted* when its PG
magnitude moved by more than ``DRIFT_FACTOR`` (×1000) up or down from ``‖φ̂(1)‖_∞``
(``pg_drift > 1000``, :func:`mfacjax.metrics.drifted`); the controller is *fixed-gain* when η is
on its floor (:func:`mfacjax.tuning.adaptation.eta_at_floor`) or its PG moved less than 2 % in
every seed (``pg_motion < 0.02``, :func:`mfacjax.metrics.fixed_gain`).

The ship of docs/own_plant.md (:class:`ShipHeading`, :class:`ShipWaves`, :func:`ship_loop`) is
here too, so that tests, notebooks and the docs use one definition.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mfacjax import constraints as C
from mfacjax import metrics as M
from mfacjax import rng

__all__ = [
    "DRIFT_FACTOR",
    "Design",
    "Drift",
    "ShipHeading",
    "ShipWaves",
    "StepModel",
    "drift",
    "fit",
    "from_record",
    "from_step",
    "step_test",
]

#: A pole this close to 1 (|z − 1| < tol) is read as an integrator.
INTEGRATOR_TOL = 2e-3
#: μ is at least this many times the noise-only ‖ΔH‖².
MU_NOISE = 100.0
#: A PG magnitude moved by this factor (up or down) from |φ̂(1)| is a drift (:data:`mfacjax.metrics.DRIFT_FACTOR`).
DRIFT_FACTOR = M.DRIFT_FACTOR


# ----------------------------------------------------------------------------- the data model
class StepModel(NamedTuple):
    """The fitted data model of an open-loop record (module docstring, steps 1–3).

    a: (2,) output coefficients ``a_1, a_2``; b: (2,) input coefficients ``b_1, b_2``; c: offset;
    T: sample period [s]; sigma: the noise std σ̂ [units of y]; tau: the dominant time constant
    [s] (``inf`` for an integrator only); integrator: whether a pole sits at 1; poles: the two
    poles; dH2: median ‖ΔH‖² over the excited samples (``Ly = Lu = 2``); fit_rmse: the
    one-step residual's RMS [units of y].
    """

    a: np.ndarray
    b: np.ndarray
    c: float
    T: float
    sigma: float
    tau: float
    integrator: bool
    poles: np.ndarray
    dH2: float
    fit_rmse: float

    @property
    def sign(self) -> int:
        """The sign of the input gain (the pivot ``b_1 + b_2``)."""
        return 1 if float(np.sum(self.b)) > 0 else -1

    def pg(self, Ly: int, Lu: int) -> np.ndarray:
        """The PG of an ``(Ly, Lu)`` data model, lags folded (module docstring, step 2), (Ly+Lu,)."""
        a, b = np.asarray(self.a, float), np.asarray(self.b, float)
        if Ly == 0 and Lu == 1:
            if self.integrator:
                raise ValueError(
                    "CFDL (Ly = 0, Lu = 1) has no PG for an integrating plant (Δy does not return to 0 "
                    "after a step in u): use ffdl(1, 1) or ffdl(2, 2)"
                )
            n = max(1, round(self.tau / self.T))
            # the response to a unit Δu after one dominant time constant: Σ_{k<n} h(k)
            return np.array([_step_after(a, b, n)])
        ya = np.zeros(Ly)
        ub = np.zeros(Lu)
        for i, ai in enumerate(a):
            if Ly:
                ya[min(i, Ly - 1)] += ai
        for j, bj in enumerate(b):
            ub[min(j, Lu - 1)] += bj
        return np.concatenate([ya, ub])


def _step_after(a: np.ndarray, b: np.ndarray, n: int) -> float:
    """y(n) of the increment model from rest after a unit step in u at 0."""
    y = [0.0, 0.0]
    u = lambda k: 1.0 if k >= 0 else 0.0
    for k in range(n):
        y.append(a[0] * y[-1] + a[1] * y[-2] + b[0] * u(k) + b[1] * u(k - 1))
    return float(y[-1])


def noise_level(y: Any) -> float:
    """σ̂ = 1.4826 · median|Δ²y − median Δ²y| / √6 (module docstring, step 1) [units of y]."""
    y = np.asarray(y, float).reshape(-1)
    if y.size < 5:
        raise ValueError(f"y must hold at least 5 samples, got {y.size}")
    d2 = np.diff(y, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / math.sqrt(6.0))


def _filter2(u: np.ndarray, p1: float, p2: float) -> np.ndarray:
    """x(k) with (1 − p1 q⁻¹)(1 − p2 q⁻¹) x = u, from rest (NumPy recursion)."""
    from scipy.signal import lfilter

    return lfilter([1.0], [1.0, -(p1 + p2), p1 * p2], u)


def fit(u: Any, y: Any, T: float, *, grid: int = 48) -> StepModel:
    """The :class:`StepModel` of an open-loop record by **output error** (unbiased under white
    measurement noise, unlike an equation-error ARX fit): over a log grid of ``grid`` time
    constants τ ∈ [T/2, 2·K·T] the poles ``p = exp(−T/τ)``, pairs ``(p1, p2)`` with ``p1`` also 1
    (an integrator), the simulated output

        ŷ(k) = b_1 x(k−1) + b_2 x(k−2) + c,   (1 − p1 q⁻¹)(1 − p2 q⁻¹) x = u − u(0)

    is linear in ``(b_1, b_2, c)`` (least squares); the pair with the smallest residual wins,
    ``a = (p1 + p2, −p1 p2)``. ``u`` (K,) the applied input, ``y`` (K,) the measured output with
    ``y[k]`` measured before ``u[k]`` acts; ``T`` the sample period [s] > 0. σ̂ is the residual's
    RMS (:func:`noise_level` where smaller: a model error inflates the residual)."""
    u = np.asarray(u, float).reshape(-1)
    y = np.asarray(y, float).reshape(-1)
    if u.shape != y.shape:
        raise ValueError(f"u and y must have the same length, got {u.size} and {y.size}")
    if not (isinstance(T, (int, float)) and T > 0 and math.isfinite(T)):
        raise ValueError(f"T (sample period) must be a finite number > 0 [s], got {T!r}")
    if u.size < 10:
        raise ValueError(f"the record must hold at least 10 samples, got {u.size}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise ValueError("u and y must be finite")
    if np.ptp(u) == 0:
        raise ValueError("u never changes: a step test needs at least one step in u")
    K = u.size
    taus = np.geomspace(T / 2, 2 * K * T, grid)
    poles = np.exp(-T / taus)
    du = u - u[0]
    best = (math.inf, None)
    for i, p1 in enumerate(np.concatenate([[1.0], poles])):
        for p2 in poles[: (i if i else len(poles))]:
            x = _filter2(du, p1, p2)
            X = np.stack([np.concatenate([[0.0], x[:-1]]), np.concatenate([[0.0, 0.0], x[:-2]]), np.ones(K)], axis=1)
            coef, *_ = np.linalg.lstsq(X, y, rcond=None)
            r = float(np.mean((y - X @ coef) ** 2))
            if r < best[0]:
                best = (r, (p1, p2, coef))
    mse, (p1, p2, coef) = best
    a = np.array([p1 + p2, -p1 * p2])
    b = np.array(coef[:2])
    sigma = min(math.sqrt(mse), noise_level(y))
    integrator = bool(abs(p1 - 1.0) < INTEGRATOR_TOL)
    lags = [p for p in (p1, p2) if abs(p - 1.0) >= INTEGRATOR_TOL]
    tau = float(max(-T / math.log(p) for p in lags)) if lags else math.inf
    dy, dU = np.diff(y), np.diff(u)
    H = np.stack([dy[1:-1], dy[:-2], dU[1:-1], dU[:-2]], axis=1)
    n2 = np.sum(H * H, axis=1)
    excited = n2[n2 > 4 * (2 * 2 * sigma**2) + 1e-300]
    dH2 = float(np.median(excited)) if excited.size else float(np.median(n2))
    return StepModel(
        a, b, float(coef[2]), float(T), float(sigma), tau, integrator, np.array([p1, p2]), dH2, math.sqrt(mse)
    )


# ----------------------------------------------------------------------------- the identified plant
class ModelParams(NamedTuple):
    """Coefficients of :class:`ModelPlant`, shape () each (no declared range: not a gain)."""

    a1: jax.Array
    a2: jax.Array
    b1: jax.Array
    b2: jax.Array


class ModelState(NamedTuple):
    y: jax.Array
    y_prev: jax.Array
    u_prev: jax.Array


@dataclasses.dataclass(frozen=True)
class ModelPlant:
    """The fitted data model as a plant block: ``y(k+1) = a_1 y(k) + a_2 y(k−1) + b_1 u(k) +
    b_2 u(k−1) + d(k)`` (from rest; the offset ``c`` dropped: the design is about increments)."""

    T: float = 1.0

    def params(self, a1: float = 1.0, a2: float = 0.0, b1: float = 1.0, b2: float = 0.0, dtype=None) -> ModelParams:
        dt = jnp.result_type(float) if dtype is None else dtype
        return ModelParams(*(jnp.asarray(v, dt) for v in (a1, a2, b1, b2)))

    def init(self, params: ModelParams) -> ModelState:
        z = jnp.zeros((), params.a1.dtype)
        return ModelState(z, z, z)

    def output(self, params: ModelParams, state: ModelState) -> jax.Array:
        return state.y

    def step(self, params: ModelParams, state: ModelState, inputs) -> tuple[ModelState, jax.Array]:
        u, _, d = inputs
        y = params.a1 * state.y + params.a2 * state.y_prev + params.b1 * u + params.b2 * state.u_prev + d
        return ModelState(y, state.y, u), y


# ----------------------------------------------------------------------------- the design
#: λ grid of the design, in units of φ_p²: λ = φ_p² · 10^x for x on this grid.
LAMBDA_DECADES = (-3.0, 7.0, 41)
#: ρ of the pivot (the error term) on the design grid.
RHO_PIVOT = (1.0, 0.75, 0.5, 0.3, 0.1, 0.03, 0.01)
#: The largest share of the predicted one-step error the law may correct per step,
#: ``f = ρ_p φ_p² / (λ + φ_p²) ≤ F_MAX``: a deadbeat law (f → 1) on the model of a plant that is
#: not that model has no margin.
F_MAX = 0.75
#: ρ shared by the other elements (the Δy and past-Δu terms) on the design grid.
RHO_OTHER = (1.0, 0.75, 0.5)
#: The model errors the design must tolerate: per design run, the input gain ``b`` times one of
#: GAIN_FACTORS and the lag's time constant times one of TAU_FACTORS (every pair: 16 runs).
GAIN_FACTORS = (0.6, 0.8, 1.25, 1.6)
TAU_FACTORS = (0.7, 0.85, 1.2, 1.4)


class Design(NamedTuple):
    """Proposed first gains (module docstring, step 4).

    gains: ``{dotted path: value}`` of the ranged gains, for ``tuning.with_gains``, ``--set`` and
        ``gains.json`` (``controller.lam``, ``controller.rho`` (a list: the pivot's ρ differs),
        ``controller.pg.mu``, ``controller.pg.eta`` and, with ``observer=True``,
        ``observer.omega0``);
    phi1: the PG φ̂(1), (Ly+Lu,) — it has no declared range, so ``tuning.with_gains`` does not
        take it; ``--set``/``--gains`` do (:meth:`scalar_gains`: ``controller.pg.phi1.0``, …),
        and :meth:`apply` sets everything;
    model: the fitted :class:`StepModel`; fraction: the share ``f = ρ_p φ_p²/(λ + φ_p²)`` of
        the predicted one-step error the law corrects per step; cost: the design's cost on the
        identified model (mean ISE over :data:`DESIGN_SEEDS` noisy runs); notes: what the rule
        did (warnings included).
    """

    gains: dict
    phi1: np.ndarray
    model: StepModel
    fraction: float
    cost: float
    notes: tuple[str, ...]

    def apply(self, params: Any, prefix: str = "controller") -> Any:
        """``params`` with :attr:`gains` (``tuning.with_gains``, range-checked) and φ̂(1) set
        (``prefix.pg.phi1``, every element, in the leaves' dtype)."""
        from mfacjax import tree

        old = tree.get(params, f"{prefix}.pg.phi1")
        if len(old) != self.phi1.size:
            raise ValueError(
                f"the design's φ̂(1) has {self.phi1.size} elements, {prefix}.pg.phi1 has {len(old)}: "
                "design with the controller's windows (Ly, Lu)"
            )
        for k, v in self.gains.items():
            path = prefix + k[len("controller") :] if k.startswith("controller") else k
            params = tree.set_checked(params, path, v, require_range=True)
        return tree.set_checked(params, f"{prefix}.pg.phi1", [float(v) for v in self.phi1])

    def scalar_gains(self) -> dict[str, float]:
        """Every proposed value as one scalar per dotted path — the ranged gains (a vector as
        ``controller.rho.0``, ``controller.rho.1``, …) and φ̂(1) as ``controller.pg.phi1.0``, … —
        the form ``--set`` and a ``gains.json`` (``--gains``) take (both set a path by
        :func:`mfacjax.tree.set_checked`, which checks a ranged path against its range and φ̂(1)
        for finiteness)."""
        out: dict[str, float] = {}
        for p, v in self.gains.items():
            if isinstance(v, (list, tuple)):
                out.update({f"{p}.{i}": float(x) for i, x in enumerate(v)})
            else:
                out[p] = float(v)
        out.update({f"controller.pg.phi1.{i}": float(x) for i, x in enumerate(self.phi1)})
        return out

    def set_line(self, controller: str | None = None) -> str:
        """:meth:`scalar_gains` as ``--set [CONTROLLER:]PATH=VALUE`` options."""
        pre = f"{controller}:" if controller else ""
        return " ".join(f"--set {pre}{p}={v:.6g}" for p, v in self.scalar_gains().items())

    def gains_json(self, scenario: str, controller: str | None = None) -> str:
        """The ``gains.json`` that ``--gains FILE`` reads: ``{"scenario", "controller", "gains":
        {path: value}}`` with :meth:`scalar_gains`."""
        import json

        if not isinstance(scenario, str) or not scenario:
            raise ValueError(
                f"scenario must name the scenario the gains are for (a gains.json records it), got {scenario!r}"
            )
        return json.dumps({"scenario": scenario, "controller": controller, "gains": self.scalar_gains()}, indent=2)

    def __repr__(self) -> str:
        m = self.model
        lines = [
            (
                f"Design from a step test: PG sign {m.sign:+d}, φ̂(1) = {np.array2string(self.phi1, precision=4)}, "
                f"τ = {m.tau:.4g} s{' (+ integrator)' if m.integrator else ''}, σ̂ = {m.sigma:.3g}, "
                f"f = {self.fraction:.3g}, "
                f"model cost {self.cost:.4g}"
            )
        ]
        lines += [f"  {p} = {v}" for p, v in self.gains.items()]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _default_reference(m: StepModel, y: np.ndarray, steps: int) -> np.ndarray:
    k = np.arange(steps + 1)
    size = 0.5 * float(np.ptp(y)) or 1.0
    return np.where(k >= steps // 10, size, 0.0)


def from_record(
    u: Any,
    y: Any,
    T: float,
    *,
    controller: Any = None,
    reference: Any = None,
    limits: dict | None = None,
    observer: bool = False,
    eta: float = 0.1,
) -> Design:
    """Gains for the MFAC ``controller`` (default ``ffdl(1, 1)``; any ``MFAC(Ly, Lu)``) from an
    open-loop record ``u``, ``y`` (K,) at sample period ``T`` [s] (rule: module docstring).

    ``reference``: the y*(0…K') the loop will track (default: a step of half the record's
    output range at K'/10, K' = 4K); ``limits``: the controller's actuator limits
    (``{"u_min", "u_max", "du_max"}``) used in the design's runs; ``observer``: propose ω0 too.
    """
    from mfacjax import Environment, ffdl, siso
    from mfacjax.sim import METRICS_ONLY, seed_keys, simulate

    controller = ffdl(1, 1) if controller is None else controller
    Ly, Lu = int(getattr(controller, "Ly", -1)), int(getattr(controller, "Lu", -1))
    if Ly < 0 or Lu < 1:
        raise ValueError(f"controller must be an MFAC controller with windows Ly >= 0, Lu >= 1, got {controller!r}")
    C.unit().check("eta", eta)
    y = np.asarray(y, float).reshape(-1)
    m = fit(u, y, T)
    notes: list[str] = []
    phi = m.pg(Ly, Lu)
    phi_p = float(phi[Ly])
    if phi_p == 0 or not math.isfinite(phi_p):
        raise ValueError("the record shows no input gain (the fitted b_1 + b_2 is 0): apply a larger step")
    if m.integrator:
        notes.append(
            "integrating plant (a pole at 1): the PG is that of the increments; CFDL/PFDL cannot hold it, use FFDL"
        )
    mu_noise = MU_NOISE * 2 * max(Ly, 1) * m.sigma**2
    mu = max(m.dH2, mu_noise, 1e-12)
    if mu_noise > m.dH2:
        notes.append(f"μ set by the noise (σ̂ = {m.sigma:.3g}): the step test excited ‖ΔH‖² ≈ {m.dH2:.3g} only")
    snr = (m.dH2 / (2 * max(Ly, 1) * m.sigma**2)) if m.sigma > 0 else math.inf
    if snr < 10:
        notes.append(f"low excitation over noise (‖ΔH‖²/noise ≈ {snr:.3g}): repeat the step test with a larger step")
    ref = _default_reference(m, y, 4 * y.size) if reference is None else np.asarray(reference, float).reshape(-1)
    lim = dict(limits or {})
    plant = ModelPlant(float(T))
    env = Environment("none", noise=m.sigma > 0)
    loop = siso(plant, controller, None, env, y_bound=1e3 * max(float(np.max(np.abs(ref))), 1.0), T=float(T))
    dt = jnp.float32
    cp = controller.params(lam=1.0, rho=1.0, mu=mu, eta=eta, phi1=jnp.asarray(phi, dt), dtype=dt, **lim)
    # the perturbed models, one per design run: b·g, the lag pole p2 → exp(−T/(τ·t))
    p1, p2 = (float(np.real(z)) for z in m.poles)
    g, tf = np.meshgrid(np.asarray(GAIN_FACTORS), np.asarray(TAU_FACTORS), indexing="ij")
    g, tf = g.reshape(-1), tf.reshape(-1)
    tau2 = -T / math.log(p2) if 0 < p2 < 1 else math.inf
    q2 = np.exp(-T / (tau2 * tf)) if math.isfinite(tau2) else np.full(tf.shape, p2)
    a1, a2 = p1 + q2, -p1 * q2
    n = g.size
    vec = lambda v: jnp.asarray(np.broadcast_to(v, (n,)), dt)
    plant_p = ModelParams(vec(a1), vec(a2), vec(g * m.b[0]), vec(g * m.b[1]))
    env_p = env.params(noise_std=m.sigma, dtype=dt) if m.sigma > 0 else env.params(dtype=dt)
    base = loop.params(cp, plant=plant.params(dtype=dt), env=env_p)
    base = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + jnp.shape(x)), base)._replace(plant=plant_p)
    xs = loop.inputs(jnp.asarray(ref, dt))
    keys = seed_keys(0, n)
    x = np.linspace(*LAMBDA_DECADES[:2], int(LAMBDA_DECADES[2]))
    lams = phi_p**2 * 10.0**x
    L = Ly + Lu
    G = np.array(
        [
            (lam, rp, ro)
            for lam in lams
            for rp in RHO_PIVOT
            for ro in RHO_OTHER
            if rp * phi_p**2 / (lam + phi_p**2) <= F_MAX + 1e-12
        ]
    )
    grid_lam, grid_rho, grid_other = G[:, 0], G[:, 1], G[:, 2]

    def cost(lam, rho_p, rho_o):
        c = base.controller
        rho = tuple(jnp.broadcast_to(rho_p if i == Ly else rho_o, (n,)) for i in range(L))
        p = base._replace(controller=c._replace(lam=jnp.broadcast_to(lam, (n,)), rho=rho))
        r = simulate(loop, p, keys, xs, save=METRICS_ONLY, params_axis=0)
        ise = r.metrics["ise"]
        ok = (r.status == 0) & jnp.isfinite(ise)
        return jnp.where(jnp.all(ok), jnp.mean(jnp.where(ok, ise, 0.0)), jnp.inf)

    costs = np.asarray(
        jax.jit(jax.vmap(cost))(jnp.asarray(grid_lam, dt), jnp.asarray(grid_rho, dt), jnp.asarray(grid_other, dt))
    )
    if not np.any(np.isfinite(costs)):
        raise ValueError(
            "no gains on the design grid keep the identified model's loop valid: check the record "
            "(sign and size of the step) and the limits"
        )
    i = int(np.nanargmin(np.where(np.isfinite(costs), costs, np.nan)))
    lam, rho_p, rho_o = float(grid_lam[i]), float(grid_rho[i]), float(grid_other[i])
    if lam in (lams[0], lams[-1]):
        notes.append(f"λ at the edge of the design grid (λ/φ_p² = {lam / phi_p**2:.3g})")
    gains: dict[str, Any] = {
        "controller.lam": lam,
        "controller.rho": [rho_p if j == Ly else rho_o for j in range(L)],
        "controller.pg.mu": float(mu),
        "controller.pg.eta": float(eta),
    }
    if observer:
        tau = m.tau if math.isfinite(m.tau) else 10 * T
        gains["observer.omega0"] = float(min(1.0, 10 * T / tau))
    f = rho_p * phi_p**2 / (lam + phi_p**2)
    return Design(gains, phi, m, float(f), float(costs[i]), tuple(notes))


def from_step(u: Any, y: Any, T: float, **kw: Any) -> Design:
    """:func:`from_record` of a step test: ``u`` (K,) the input with (at least) one step,
    ``y`` (K,) the measured output (keywords of :func:`from_record`)."""
    return from_record(u, y, T, **kw)


def step_test(
    plant: Any,
    plant_params: Any,
    *,
    steps: int,
    k0: int,
    du: float,
    u0: float = 0.0,
    noise_std: float = 0.0,
    key: Any = None,
) -> tuple[np.ndarray, np.ndarray]:
    """An open-loop step test of a plant block: ``u(k) = u0 + du·[k ≥ k0]`` for ``k < steps``,
    ``y(k)`` the plant's output before ``u(k)`` acts, plus white noise of std ``noise_std``
    (drawn from ``key``). Returns ``(u, y)``, (steps,) each, NumPy."""
    from mfacjax.plants.benchmarks import PlantInputs

    if not (isinstance(steps, int) and steps >= 10):
        raise ValueError(f"steps must be an integer >= 10, got {steps!r}")
    if not (isinstance(k0, int) and 0 <= k0 < steps):
        raise ValueError(f"k0 must be an integer in [0, steps), got {k0!r}")
    dt = jax.tree.leaves(plant_params)[0].dtype
    u = u0 + du * (jnp.arange(steps) >= k0).astype(dt)

    def body(s, xk):
        uk, k = xk
        y = plant.output(plant_params, s)
        s, _ = plant.step(plant_params, s, PlantInputs(uk.astype(dt), k, jnp.zeros((), dt)))
        return s, y

    _, y = jax.lax.scan(body, plant.init(plant_params), (u, jnp.arange(steps, dtype=jnp.int32)))
    y = np.asarray(y, float)
    if noise_std > 0:
        k = jax.random.key(0) if key is None else key
        y = y + noise_std * np.asarray(jax.random.normal(k, y.shape), float)
    return np.asarray(u, float), y


# ----------------------------------------------------------------------------- drift diagnostic
class Drift(NamedTuple):
    """PG drift over a closed-loop result (module docstring): per seed the growth factor
    ``pg_drift = max_k max(‖φ̂(k)‖_∞ / ‖φ̂(1)‖_∞, ‖φ̂(1)‖_∞ / ‖φ̂(k)‖_∞)`` (dimensionless,
    :func:`mfacjax.metrics.pg_growth`) in ``factor`` (shape: the result's seeds); ``drifted``
    the seeds beyond :data:`DRIFT_FACTOR`; ``worst`` the largest factor; ``eta_floor`` the
    estimators whose η is on its floor (fixed-gain); ``motion`` the per-seed ``pg_motion``
    (:func:`mfacjax.metrics.pg_deviation`'s running maximum; ``None`` where the result has none)."""

    factor: np.ndarray
    drifted: int
    seeds: int
    worst: float
    eta_floor: tuple[str, ...]
    motion: np.ndarray | None = None

    @property
    def fixed_gain(self) -> bool:
        """η on its floor, or the PG moved less than 2 % in every seed (:func:`mfacjax.metrics.fixed_gain`)."""
        if self.eta_floor:
            return True
        mo = None if self.motion is None else np.asarray(self.motion, float)
        mo = None if mo is None else mo[np.isfinite(mo)]
        return bool(mo is not None and mo.size and M.fixed_gain(np.max(mo)))

    def text(self) -> str:
        s = (f"PG drift: worst ×{self.worst:.3g} of |φ̂(1)|; {self.drifted}/{self.seeds} seeds drifted "
             f"beyond ×{DRIFT_FACTOR:g}")
        if self.motion is not None:
            mo = np.asarray(self.motion, float)
            mo = mo[np.isfinite(mo)]
            if mo.size:
                top = float(np.max(mo))
                s += f"; moved up to {100 * top:.3g} %" if top < 10 else f"; moved up to {top:.3g}×|φ̂_i(1)|"
        if self.eta_floor:
            s += "; FIXED-GAIN: " + "; ".join(self.eta_floor)
        elif self.fixed_gain:
            s += f"; {M.FIXED_GAIN_LABEL.upper()}: the PG moved < {100 * M.FIXED_GAIN_THRESHOLD:g} %"
        return s


def drift(result: Any, params: Any) -> Drift | None:
    """The :class:`Drift` of a result: from its streamed ``pg_drift`` and ``pg_motion`` metrics
    (every loop with a PG estimator streams them, :func:`mfacjax.loops.wrappers.pg_metrics`),
    else from a trajectory that saved ``phi_max`` (``max_i |φ̂_i(k)|`` per step, against the
    first estimator's φ̂(1), the same :func:`mfacjax.metrics.pg_growth`); ``None`` when it has
    neither or the params hold no PG estimator. The η-at-floor part reads ``params``."""
    from mfacjax.tuning.adaptation import eta_at_floor, pg_estimators

    ests = list(pg_estimators(params))
    if not ests:
        return None
    metrics = getattr(result, "metrics", None) or {}
    motion = None
    if "pg_drift" in metrics:
        factor = np.asarray(jax.device_get(metrics["pg_drift"]), float).reshape(-1)
        if "pg_motion" in metrics:
            motion = np.asarray(jax.device_get(metrics["pg_motion"]), float).reshape(-1)
    else:
        t = result.trajectory
        pm = None if t is None else (t.get("phi_max") if isinstance(t, dict) else getattr(t, "phi_max", None))
        if pm is None:
            return None
        pm = np.asarray(pm, float)
        mag1 = np.max(np.abs(np.asarray(ests[0][1].phi1_vec, float)), keepdims=True)  # ‖φ̂(1)‖_∞, (1,)
        g = np.asarray(M.pg_growth(jnp.asarray(pm)[..., None], jnp.asarray(mag1)), float)
        with np.errstate(invalid="ignore"):
            factor = np.nanmax(np.where(np.isfinite(pm), g, np.nan), axis=-1).reshape(-1)
    return Drift(
        factor,
        int(np.sum(M.drifted(factor))),
        int(factor.size),
        float(np.nanmax(factor)) if factor.size and not np.all(np.isnan(factor)) else math.nan,
        tuple(eta_at_floor(params)),
        motion,
    )


# ----------------------------------------------------------------------------- the ship example
class ShipParams(NamedTuple):
    """Nomoto ship, shape () each: gain K [1/s] (yaw rate per rudder angle), time constant T_n [s]."""

    K: jax.Array
    T_n: jax.Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"K": C.Interval(), "T_n": C.positive()}


class ShipState(NamedTuple):
    psi: jax.Array  # heading ψ [deg]
    r: jax.Array  # yaw rate r [deg/s]


@dataclasses.dataclass(frozen=True)
class ShipHeading:
    """First-order Nomoto ship heading, ``T_n ṙ + r = K δ``, ``ψ̇ = r``, discretised exactly with
    a zero-order hold over ``T`` [s] (``a = exp(−T/T_n)``):

        r(k+1) = a r(k) + K (1 − a) δ(k)
        ψ(k+1) = ψ(k) + T_n (1 − a) r(k) + K (T − T_n (1 − a)) δ(k) + d(k)

    y = ψ [deg], u = rudder δ [deg] (its ±35°, 5 °/s limits are the controller's), d(k) [deg]
    the environment's heading disturbance (:class:`ShipWaves`: the increment of the wave-induced
    heading)."""

    T: float = 0.5

    def params(self, K: float = 0.5, T_n: float = 10.0, dtype=None) -> ShipParams:
        dt = jnp.result_type(float) if dtype is None else dtype
        return C.validate(ShipParams(jnp.asarray(K, dt), jnp.asarray(T_n, dt)))

    def init(self, params: ShipParams) -> ShipState:
        z = jnp.zeros((), params.K.dtype)
        return ShipState(z, z)

    def output(self, params: ShipParams, state: ShipState) -> jax.Array:
        return state.psi

    def step(self, params: ShipParams, state: ShipState, inputs) -> tuple[ShipState, jax.Array]:
        u, _, d = inputs
        a = jnp.exp(-self.T / params.T_n)
        r = a * state.r + params.K * (1 - a) * u
        psi = state.psi + params.T_n * (1 - a) * state.r + params.K * (self.T - params.T_n * (1 - a)) * u + d
        return ShipState(psi, r), psi


class WaveParams(NamedTuple):
    """Waves and heading noise, shape () each: ``amplitude`` of each wave component [deg],
    ``noise_std`` σ of the heading measurement noise [deg]."""

    amplitude: jax.Array
    noise_std: jax.Array

    def constraints(self) -> dict[str, C.Interval]:
        return {"amplitude": C.nonnegative(), "noise_std": C.nonnegative()}


class WaveState(NamedTuple):
    stream: Any
    phase: tuple  # random phases φ_i [rad] of the components, drawn per run


class WaveOutputs(NamedTuple):
    d: jax.Array
    v: jax.Array


@dataclasses.dataclass(frozen=True)
class ShipWaves:
    """Random-phase waves on the heading and white heading noise (an environment block):

        ψ_w(t) = A Σ_i sin(2π t / P_i + φ_i),   φ_i ~ U(0, 2π) per run,
        d(k) = ψ_w((k+1)T) − ψ_w(kT)  [deg],    v(k) ~ N(0, σ²)  [deg]

    ``periods`` P_i [s] and ``T`` [s] are static."""

    T: float = 0.5
    periods: tuple[float, ...] = (7.0, 9.0, 11.0)

    def params(self, amplitude: float = 0.5, noise_std: float = 0.2, dtype=None) -> WaveParams:
        dt = jnp.result_type(float) if dtype is None else dtype
        return C.validate(WaveParams(jnp.asarray(amplitude, dt), jnp.asarray(noise_std, dt)))

    def init(self, params: WaveParams, key: jax.Array) -> WaveState:
        dt = params.amplitude.dtype
        ph = jax.random.uniform(jax.random.fold_in(key, 7), (len(self.periods),), dt, 0.0, 2 * jnp.pi)
        return WaveState(rng.stream(key), tuple(ph[i] for i in range(len(self.periods))))

    def _psi(self, params: WaveParams, state: WaveState, t: jax.Array) -> jax.Array:
        return params.amplitude * sum(
            jnp.sin(2 * jnp.pi * t / period + ph) for period, ph in zip(self.periods, state.phase)
        )

    def step(self, params: WaveParams, state: WaveState, k: jax.Array) -> tuple[WaveState, WaveOutputs]:
        dt = params.amplitude.dtype
        t = k.astype(dt) * self.T
        d = self._psi(params, state, t + self.T) - self._psi(params, state, t)
        v = params.noise_std * rng.normal(state.stream, k, 0, 2, dt)
        return state, WaveOutputs(d, v)


def ship_reference(steps: int, T: float = 0.5, k0: int = 20, heading: float = 20.0) -> np.ndarray:
    """The ship's heading reference y*(0…steps) [deg]: 0, then ``heading`` from sample ``k0``."""
    k = np.arange(steps + 1)
    return np.where(k >= k0, heading, 0.0)


def ship_loop(controller: Any, observer: Any = None, T: float = 0.5) -> Any:
    """The guarded SISO loop of the ship example (heading bound 720°)."""
    from mfacjax.loops import siso

    return siso(ShipHeading(T), controller, observer, ShipWaves(T), y_bound=720.0, T=T)


def ship_params(
    loop: Any, controller_params: Any, K: float = 0.5, T_n: float = 10.0, waves: float = 0.5, noise_std: float = 0.2
) -> Any:
    """Params of :func:`ship_loop` with the rudder limits ±35° and 5 °/s."""
    dt = jax.tree.leaves(controller_params)[0].dtype
    return loop.params(
        controller_params,
        plant=loop.plant.params(K=K, T_n=T_n, dtype=dt),
        env=loop.env.params(amplitude=waves, noise_std=noise_std, dtype=dt),
    )
