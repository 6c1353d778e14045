"""What a claims experiment is (:class:`Experiment`) and what it is run with (:class:`Context`).

An experiment is a value: its ``name`` (the part of ``mfacjax claims --only``), the claims it
tests (``specs``) and ``run(ctx) -> outcomes``, one :class:`~mfacjax.studies.claims.core.Outcome`
per spec in the order of ``specs``. The study's one tuple of experiments
(:data:`mfacjax.studies.claims.EXPERIMENTS`) is where every other list is derived from: the
claims, the parts, the CLI's ``--only`` choices and the table of docs/claims.md.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

from mfacjax.studies.claims.core import ClaimSpec, Outcome, SeedSets


@dataclasses.dataclass
class TuneCache:
    """The fairly tuned gains of a run, once per (scenario, path length [m], controller): E-A, E-B
    and E-C share the Lv.2 controllers' tuning (:func:`mfacjax.studies.claims.auv.tuned`)."""

    entries: dict[tuple[str, Any, str], tuple[dict[str, Any], Any]] = dataclasses.field(default_factory=dict)

    def get(
        self, key: tuple[str, Any, str], make: Callable[[], tuple[dict[str, Any], Any]]
    ) -> tuple[dict[str, Any], Any]:
        """The entry of ``key``, made by ``make()`` the first time."""
        if key not in self.entries:
            self.entries[key] = make()
        return self.entries[key]

    def __len__(self) -> int:
        return len(self.entries)


@dataclasses.dataclass
class Context:
    """What every experiment of a run shares: the key sets (``seeds``, with the sizes), whether the
    arms are tuned (``tune``; off: the stated gains), the tuning cache and the Lv.2 scenario of
    E-A, E-B and E-C (:attr:`lv2`: the feasible path, built on first use)."""

    seeds: SeedSets
    tune: bool = True
    cache: TuneCache = dataclasses.field(default_factory=TuneCache)
    lv2_factory: Callable[[], Any] | None = None
    _lv2: Any = dataclasses.field(default=None, init=False, repr=False)
    _draws: dict[int, Context] = dataclasses.field(default_factory=dict, init=False, repr=False)

    @property
    def sizes(self) -> Any:
        return self.seeds.sizes

    @property
    def lv2(self) -> Any:
        """Lv.2 on its feasible path (:func:`feasible_scenario`, or
        ``lv2_factory()``), built on first use and then shared."""
        if self._lv2 is None:
            self._lv2 = (self.lv2_factory or feasible_scenario)()
        return self._lv2

    def draw(self, j: int) -> Context:
        """The context of tuning draw ``j`` (``mfacjax claims --draws``): the tuning keys of draw ``j``
        (:meth:`~mfacjax.studies.claims.core.SeedSets.draw`), the same held-out keys, a tuning cache of
        its own, shared by every experiment of the draw as the run's is (made once per ``j``), and this run's
        Lv.2 scenario."""
        if j not in self._draws:
            self._draws[j] = Context(self.seeds.draw(j), self.tune, TuneCache(), lambda: self.lv2)
        return self._draws[j]

    @property
    def lv2_built(self) -> bool:
        """Whether an experiment of this run has used :attr:`lv2` (its record goes in the config)."""
        return self._lv2 is not None


@dataclasses.dataclass(frozen=True)
class Experiment:
    """One experiment of the claims study: ``name`` (its ``--only`` part), the claims it tests
    (``specs``, in the order of the table), ``run(ctx)`` returning one outcome per spec, and what
    the table of docs/claims.md says of it (``summary``: the claims in a few words); ``on_lv2``: it runs on
    the context's Lv.2 scenario (``--path`` runs it once per path)."""

    name: str
    specs: tuple[ClaimSpec, ...]
    run: Callable[[Context], Sequence[Outcome]]
    summary: str = ""
    #: whether it is measured on :attr:`Context.lv2` (the Lv.2 rows: ``mfacjax claims --path`` runs it per path)
    on_lv2: bool = False

    def __post_init__(self) -> None:
        if not self.name or not self.name.isidentifier():
            raise ValueError(f"Experiment name must be an identifier (the --only part), got {self.name!r}")
        if not self.specs:
            raise ValueError(f"Experiment {self.name!r}: specs must name at least one claim")

    def outcomes(self, ctx: Context) -> list[Outcome]:
        """``run(ctx)`` checked: one outcome per spec, in the order of ``specs``."""
        out = list(self.run(ctx))
        got = [o.spec.id for o in out]
        if got != [s.id for s in self.specs]:
            raise ValueError(
                f"experiment {self.name!r} must return the outcomes of {[s.id for s in self.specs]}, got {got}"
            )
        return out


def path_scenario(name: str) -> Any:
    """Lv.2 on the built-in path ``name`` (:data:`mfacjax.scenarios.lv2.PATH_NAMES`; its horizon
    planned from the path): the scenario of the Lv.2 rows under ``mfacjax claims --path NAME``."""
    from mfacjax import scenarios
    from mfacjax.scenarios.lv2 import PATH_NAMES, builtin_name

    if builtin_name(name) is None:
        raise ValueError(f"path must be one of the built-in paths {PATH_NAMES}, got {name!r}")
    return scenarios.get("lv2", path=name)


def feasible_scenario() -> Any:
    """Lv.2 on the feasible path (straight legs joined by arcs of the feasible radius): the scenario
    of the AUV claims (E-A, E-B, E-C)."""
    from mfacjax import scenarios
    from mfacjax.scenarios.lv2 import FEASIBLE_RADIUS_M

    return scenarios.get("lv2", turn_radius_m=FEASIBLE_RADIUS_M)
