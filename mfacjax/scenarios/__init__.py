"""Scenarios: named missions that every study and command runs by name.

* :func:`register` ``(name, factory)`` — ``factory(**overrides) -> Scenario``;
* :func:`get` ``(name, **overrides)`` — the scenario; ``name`` is a registered name or
  ``package.module:factory`` (the ``module:attr`` convention), so a scenario in the user's own
  module is available to every command with no package edit;
* :func:`names` — the registered names.

Built in: ``scenario1``, ``scenario2``, ``observer`` and ``benchmark`` (the paper's nonlinear
benchmark, :mod:`~mfacjax.scenarios.paper`), ``mimo`` (:mod:`~mfacjax.scenarios.mimo`), ``lv2``
(the AUV mission, :mod:`~mfacjax.scenarios.lv2`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from mfacjax.scenarios.base import (
    ControllerSpec, Horizon, HorizonWarning, MetricSpec, Scenario, Setup, TuningDefaults, WorstCaseSpace,
)
from mfacjax.scenarios.options import MimoOptions, MissionOptions, SisoOptions, TrialsOptions, options_of

_REGISTRY: dict[str, Callable[..., Scenario]] = {}
#: modules that register the built-in scenarios, imported on first use (keeps ``import mfacjax`` light)
_BUILTIN = ("mfacjax.scenarios.paper", "mfacjax.scenarios.mimo", "mfacjax.scenarios.lv2")
_loaded = False


def _load_builtins() -> None:
    global _loaded
    if not _loaded:
        _loaded = True
        for m in _BUILTIN:
            importlib.import_module(m)


def register(name: str, factory: Callable[..., Scenario], *, replace: bool = False) -> Callable[..., Scenario]:
    """Register ``factory`` under ``name`` (``replace=True`` to override an existing one)."""
    if not isinstance(name, str) or not name or ":" in name:
        raise ValueError(f"scenario name must be a non-empty string without ':', got {name!r}")
    if not callable(factory):
        raise ValueError(f"scenario factory for {name!r} must be callable, got {type(factory).__name__}")
    if name in _REGISTRY and not replace and _REGISTRY[name] is not factory:
        raise ValueError(f"scenario {name!r} is already registered (pass replace=True to override it)")
    _REGISTRY[name] = factory
    return factory


def names() -> tuple[str, ...]:
    """The registered scenario names (built-in first)."""
    _load_builtins()
    return tuple(_REGISTRY)


def resolve(name: str) -> Callable[..., Scenario]:
    """The factory of ``name``: a registered name, or ``package.module:factory``."""
    _load_builtins()
    if name in _REGISTRY:
        return _REGISTRY[name]
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:
            raise ValueError(f"scenario {name!r}: cannot import module {module!r} ({exc})") from None
        factory = getattr(mod, attr, None)
        if factory is None or not callable(factory):
            raise ValueError(f"scenario {name!r}: module {module!r} has no callable {attr!r}")
        return factory
    raise ValueError(f"scenario must be one of {names()} or 'package.module:factory', got {name!r}")


def get(name: str | Scenario, **overrides: Any) -> Scenario:
    """The scenario ``name`` (registered, or ``package.module:factory``) built with ``overrides``
    (``None`` values are left out). A :class:`Scenario` passes through unchanged."""
    if isinstance(name, Scenario):
        return name.replace(**{k: v for k, v in overrides.items() if v is not None}) if overrides else name
    factory = resolve(name)
    sc = factory(**{k: v for k, v in overrides.items() if v is not None})
    if not isinstance(sc, Scenario):
        raise ValueError(f"scenario factory {name!r} must return a mfacjax.scenarios.Scenario, got {type(sc).__name__}")
    return sc


__all__ = [
    "ControllerSpec",
    "Horizon",
    "HorizonWarning",
    "MetricSpec",
    "MimoOptions",
    "MissionOptions",
    "Scenario",
    "Setup",
    "SisoOptions",
    "TrialsOptions",
    "TuningDefaults",
    "WorstCaseSpace",
    "get",
    "names",
    "options_of",
    "register",
    "resolve",
]
