"""Typed options of a scenario's own study, one frozen dataclass per study kind
(:attr:`mfacjax.scenarios.Scenario.study`), each with its one set of defaults and validated on
construction (a ``ValueError`` names the field and its allowed range):

* :class:`SisoOptions` (``"siso"``: the paper's benchmark scenarios);
* :class:`TrialsOptions` (``"trials"``: the observer study, repeated trials);
* :class:`MimoOptions` (``"multivariable"``);
* :class:`MissionOptions` (``"mission"``: the AUV mission Lv.2).

A scenario carries one as :attr:`~mfacjax.scenarios.Scenario.options`; :func:`options_of` reads
them back with the kind's defaults where a scenario (e.g. one of your own) gives none.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TypeVar

T = TypeVar("T")


def _int(name: str, v: Any, lo: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")


def _number(name: str, v: Any, lo: float = -math.inf, *, lo_open: bool = False, none: bool = False) -> None:
    if v is None and none:
        return
    ok = (
        isinstance(v, (int, float))
        and not isinstance(v, bool)
        and math.isfinite(v)
        and (v > lo if lo_open else v >= lo)
    )
    if not ok:
        rng = "number" if math.isinf(lo) else f"number {'>' if lo_open else '>='} {lo:g}"
        raise ValueError(f"{name} must be a finite {rng}{' or None' if none else ''}, got {v!r}")


@dataclasses.dataclass(frozen=True)
class SisoOptions:
    """The benchmark loop of the paper's SISO scenarios.

    ``snr_db``: measurement-noise SNR [dB] relative to the mean power of y* (``None``: no noise);
    ``gains``: the controllers' :class:`~mfacjax.scenarios.paper.Gains` (``None``: the paper's);
    ``y_bound``: |y| beyond which a run fails [output units] (> 0); ``tracking``: the lost-tracking
    check on; ``disturbances``: variant name → its environment parameters, ``((name, {…}), …)``."""

    snr_db: float | None = None
    gains: Any = None
    y_bound: float = 1e3
    tracking: bool = True
    disturbances: tuple[tuple[str, dict[str, float]], ...] = ()

    def __post_init__(self) -> None:
        _number("snr_db", self.snr_db, none=True)
        _number("y_bound", self.y_bound, 0.0, lo_open=True)
        if not isinstance(self.tracking, bool):
            raise ValueError(f"tracking must be True or False, got {self.tracking!r}")


@dataclasses.dataclass(frozen=True)
class TrialsOptions(SisoOptions):
    """The observer study: :class:`SisoOptions` plus ``trials`` J per seed (>= 1); the observers'
    ``omega0`` bandwidth [rad/step] (> 0), ``b0`` input gain (> 0), ``gamma`` learning gain (>= 0);
    the learning's ``lead`` [steps] (>= 0) and ``q_window`` [steps] (>= 1)."""

    trials: int = 10
    omega0: float = 0.5
    b0: float = 1.0
    gamma: float = 0.5
    lead: int = 3
    q_window: int = 5

    def __post_init__(self) -> None:
        super().__post_init__()
        _int("trials", self.trials, 1)
        _int("lead", self.lead, 0)
        _int("q_window", self.q_window, 1)
        _number("omega0", self.omega0, 0.0, lo_open=True)
        _number("b0", self.b0, 0.0, lo_open=True)
        _number("gamma", self.gamma, 0.0)


@dataclasses.dataclass(frozen=True)
class MimoOptions:
    """The MIMO study: ``noise_std`` measurement noise σ per output (>= 0; 0: noise-free),
    ``y_bound`` failure bound on |y| (> 0), ``decentralized``: also run the SISO twins."""

    noise_std: float = 0.0
    y_bound: float = 1e3
    decentralized: bool = True

    def __post_init__(self) -> None:
        _number("noise_std", self.noise_std, 0.0)
        _number("y_bound", self.y_bound, 0.0, lo_open=True)
        if not isinstance(self.decentralized, bool):
            raise ValueError(f"decentralized must be True or False, got {self.decentralized!r}")


@dataclasses.dataclass(frozen=True)
class MissionOptions:
    """The AUV mission: ``seeds`` Monte Carlo seeds (>= 1), ``trials`` J on the repeated path
    (>= 1), ``controllers`` the rows the demo runs (``()``: every controller of the scenario)."""

    seeds: int = 32
    trials: int = 3
    controllers: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _int("seeds", self.seeds, 1)
        _int("trials", self.trials, 1)
        if not all(isinstance(c, str) for c in self.controllers):
            raise ValueError(f"controllers must be a tuple of names, got {self.controllers!r}")


def options_of(scenario: Any, kind: type[T]) -> T:
    """The scenario's options as ``kind`` (its own when they are one, else ``kind()``'s
    defaults; ``ValueError`` when it carries options of another kind)."""
    got = getattr(scenario, "options", None)
    if got is None or got == ():
        return kind()
    if not isinstance(got, kind):
        raise ValueError(f"scenario {scenario.name!r}: options must be {kind.__name__}, got {type(got).__name__}")
    return got
