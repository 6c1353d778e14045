"""Gradient-based tuning of MFAC / IESO gains through the whole batched closed loop.

The tuned gains live in an unconstrained space (``λ, μ = softplus(z)``, ``ρ, η = sigmoid(z)``,
``ω0 = (2/T)·sigmoid(z)``, ``γ = sigmoid(z)``), so every optax step lands on a configuration
that the constructors would accept; the cost is any differentiable function of
:class:`mfacjax.sim.LoopParams` (for instance the Monte Carlo mean RMSE of
:func:`mfacjax.sim.simulate` with ``record="metrics"``).
"""

from tuning.gains import GAINS, TuningResult, constrain, monte_carlo_cost, tune, unconstrain

__all__ = ["GAINS", "TuningResult", "constrain", "monte_carlo_cost", "tune", "unconstrain"]
