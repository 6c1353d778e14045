"""What a user changes in a scenario's params tree, checked before anything runs: ``--set
PATH=VALUE`` and ``--gains FILE``, and the record of the params that ran.

* A **setting** is ``[CONTROLLER:]PATH=VALUE``: the params leaf at the dotted ``PATH`` (e.g.
  ``heading.controller.lam``, ``sea.current_direction``, ``controller.rho.*`` for every element)
  set to ``VALUE`` in every controller of the scenario that has that path, or only in
  ``CONTROLLER``. A path that no controller has, a value outside the declared range, or a
  non-finite value is refused by name (``ValueError``).
* A **gains file** is the ``gains.json`` that ``mfacjax tune`` writes:
  ``{"scenario": name, "controller": name | null, "gains": {"<dotted path>": value, …}}``.
  It applies to its controller (every controller when ``null``), and must belong to the scenario
  it is used with.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mfacjax import tree


def finite_number(text: str, what: str) -> float:
    """``float(text)``, refused by name (``what``) when it is not a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{what}: {text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{what}: the value must be finite, got {text.strip()!r}")
    return value


def controller_setups(sc: Any, controllers: tuple[str, ...], steps: int, dtype: Any, overrides: "Overrides"):
    """``(name, loop, params, xs, record)`` of each controller of a study, the user's overrides
    applied and the params that will run recorded by path."""
    for name in controllers:
        loop, params, xs = overrides.build(sc, name, steps=steps, dtype=dtype)
        yield name, loop, params, xs, params_record(params)


@dataclasses.dataclass(frozen=True)
class Setting:
    """One ``[CONTROLLER:]PATH=VALUE`` (``controller`` ``None``: every controller with the path)."""

    path: str
    value: float
    controller: str | None = None
    #: where it came from, named by every error about it (``--set``, or ``--gains 'FILE'``)
    origin: str = dataclasses.field(default="--set", compare=False)

    @classmethod
    def parse(cls, text: str) -> "Setting":
        if "=" not in text:
            raise ValueError(f"--set {text!r}: expected PATH=VALUE (e.g. heading.controller.lam=0.5)")
        lhs, _, rhs = text.partition("=")
        ctrl, _, path = lhs.rpartition(":")
        path = path.strip()
        if not path:
            raise ValueError(f"--set {text!r}: no parameter path before '='")
        return cls(path, finite_number(rhs, f"--set {path}"), ctrl.strip() or None)

    def __str__(self) -> str:
        return f"{self.controller + ':' if self.controller else ''}{self.path}={self.value:g}"


def leaf_paths(params: Any) -> list[str]:
    """Every leaf of a params tree as a dotted path (``controller.rho.0`` …)."""
    return list(tree.leaves_by_name(params))


def set_value(params: Any, path: str, value: float, *, what: str = "--set") -> Any:
    """``params`` with the scalar leaf (or every element, ``.*``) at the dotted ``path`` set to
    ``value`` by :func:`mfacjax.tree.set_checked` (``ValueError`` naming ``what``, the path and the
    declared range; :class:`~mfacjax.tree.UnknownPath` with the closest paths)."""
    return tree.set_checked(params, path, value, what=f"{what} {path}")


class _GainsJson(NamedTuple):
    """The fields of a ``gains.json`` that :meth:`GainsFile.read` reads, as found (unchecked;
    ``None``: absent): ``scenario``, ``controller``, ``gains`` (dotted path → value or knots),
    ``schedule`` (the record of a scheduled file)."""

    scenario: Any = None
    controller: Any = None
    gains: Any = None
    schedule: Any = None

    @classmethod
    def of(cls, data: Any) -> "_GainsJson":
        """The fields of the parsed JSON ``data`` (empty for anything but an object). A
        ``tune.json`` of earlier versions (its gains under ``tuned``) gives its tuned gains, vector
        gains split into their elements."""
        if not isinstance(data, dict):
            return cls()
        tuned = data.get(_TUNED)
        if isinstance(tuned, dict) and _GAINS not in data:
            old = cls(data.get(_SCENARIO), **{k: tuned.get(k) for k in (_CONTROLLER, _GAINS)})
            vector = isinstance(old.gains, dict) and all(_number_like(v) for v in old.gains.values())
            return old._replace(gains=scalar_gains(old.gains)) if vector else old
        return cls(**{k: data.get(k) for k in cls._fields})


_SCENARIO, _CONTROLLER, _GAINS, _SCHEDULE = _GainsJson._fields
_TUNED = "tuned"  # where a tune.json of earlier versions kept its gains


@dataclasses.dataclass(frozen=True)
class GainsFile:
    """A parsed ``gains.json`` (see the module docstring). A file with a ``"schedule"`` record
    (``mfacjax tune --schedule N``) holds knot lists for its scheduled gains: ``scheduled``
    (path → nested list of knot values), ``schedule`` (the record: ``variable``, ``knots``,
    ``paths``, ``variable_spec.range``); its numbers are constant settings as in any file."""

    scenario: str
    controller: str | None
    gains: tuple[tuple[str, float], ...]
    source: str = ""
    scheduled: tuple[tuple[str, Any], ...] = ()
    schedule: Any = None

    @classmethod
    def read(cls, path: str | Path) -> "GainsFile":
        """Parse and check ``path``: JSON, the keys, finite numbers (``ValueError`` by name)."""
        try:
            data = json.loads(Path(path).read_text())
        except OSError as exc:
            raise ValueError(f"cannot read it ({exc.strerror})") from None
        except json.JSONDecodeError as exc:
            raise ValueError(f"not JSON ({exc})") from None
        f = _GainsJson.of(data)
        if not isinstance(f.gains, dict) or not isinstance(f.scenario, str):
            raise ValueError("not a gains.json: expected {\"scenario\": name, \"controller\": name or null, "
                             "\"gains\": {\"<dotted path>\": value, …}} (mfacjax tune writes one into its --out)")
        sched = _read_schedule(f.schedule) if f.schedule is not None else None
        gains, knots = [], []
        for k, v in f.gains.items():
            if sched is not None and isinstance(v, list):
                a = _knot_list(k, v)
                if a.shape[-1] != sched["knots"]:
                    raise ValueError(
                        f"gain {k!r}: the schedule has {sched['knots']} knots, got {a.shape[-1]} value(s) per leaf"
                    )
                if not any(k == p or k.startswith(p + ".") for p in sched["paths"]):
                    raise ValueError(f"gain {k!r} holds knots but is not under a scheduled path {sched['paths']}")
                knots.append((str(k), v))
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise ValueError(f"gain {k!r} must be a finite number, got {v!r}")
            gains.append((str(k), float(v)))
        if not gains and not knots:
            raise ValueError("no gains in the file")
        if f.controller is not None and not isinstance(f.controller, str):
            raise ValueError(f"'controller' must be a name or null, got {f.controller!r}")
        return cls(f.scenario, f.controller, tuple(gains), str(path), tuple(knots), sched)

    def setup(self, scenario: Any, loop: Any, params: Any, steps: int) -> tuple[Any, Any]:
        """``(loop, params)`` with this file's schedules: the loop wrapped in
        :class:`~mfacjax.loops.schedule.Scheduled` (its variable from ``scenario``, its range the
        file's) and the knots set; unchanged for a file without schedules. ``ValueError`` naming
        the file for a variable the scenario does not provide or a knot list that does not fit."""
        if self.schedule is None:
            return loop, params
        from mfacjax.loops import schedule as SC
        from mfacjax.tuning.train import with_gains

        what = f"--gains {self.source!r}"
        sch = self.schedule
        try:
            var = SC.variable_of(scenario, sch["variable"], steps, what=f"{what}: schedule variable")
            lo, hi = sch["range"] if sch.get("range") is not None else (var.lo, var.hi)
            var = dataclasses.replace(var, lo=float(lo), hi=float(hi))
            loop, params = SC.schedule(loop, params, sch["paths"], var, sch["knots"])
            params = with_gains(params, dict(self.scheduled))
        except ValueError as exc:
            raise ValueError(str(exc) if str(exc).startswith(what) else f"{what}: {exc}") from None
        return loop, params

    def settings(self) -> tuple[Setting, ...]:
        return tuple(Setting(p, v, self.controller, f"--gains {self.source!r}") for p, v in self.gains)


def _read_schedule(rec: Any) -> dict:
    """The ``"schedule"`` record of a gains file, checked (``ValueError`` by name)."""
    if not isinstance(rec, dict):
        raise ValueError(f"'schedule' must be an object {{\"variable\", \"knots\", \"paths\"}}, got {rec!r}")
    var, n, paths = rec.get("variable"), rec.get("knots"), rec.get("paths")
    if not isinstance(var, str) or not var:
        raise ValueError(f"schedule.variable must be a name, got {var!r}")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"schedule.knots must be an integer >= 1, got {n!r}")
    if not isinstance(paths, list) or not paths or not all(isinstance(p, str) and p for p in paths):
        raise ValueError(f"schedule.paths must be a non-empty list of dotted paths, got {paths!r}")
    spec = rec.get("variable_spec") or {}
    rng = spec.get("range") if isinstance(spec, dict) else None
    if rng is not None:
        if not (
            isinstance(rng, list)
            and len(rng) == 2
            and all(_number_like(x) for x in rng)
            and float(rng[1]) > float(rng[0])
        ):
            raise ValueError(f"schedule.variable_spec.range must be [lo, hi] with hi > lo, got {rng!r}")
        rng = (float(rng[0]), float(rng[1]))
    return {**rec, "variable": var, "knots": n, "paths": list(paths), "range": rng}


def _knot_list(name: str, v: Any) -> np.ndarray:
    try:
        a = np.asarray(v, float)
    except (TypeError, ValueError):
        raise ValueError(f"gain {name!r}: the knots must be a (nested) list of numbers, got {v!r}") from None
    if a.ndim < 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"gain {name!r}: the knots must be a non-empty list of finite numbers, got {v!r}")
    return a


def has_path(params: Any, path: str) -> bool:
    """Whether the dotted ``path`` exists in ``params``."""
    try:
        tree.get(params, path[:-2] if path.endswith(".*") else path)
        return True
    except tree.UnknownPath:
        return False


def _number_like(v: Any) -> bool:
    try:
        return bool(np.all(np.isfinite(np.asarray(v, float))))
    except (TypeError, ValueError):
        return False


def _kin(name: str) -> str | None:
    """The family of a registered scenario (``None`` if it is not one)."""
    from mfacjax import scenarios

    try:
        return scenarios.get(name).kin
    except (ValueError, TypeError):
        return None


def scalar_gains(gains: dict[str, Any]) -> dict[str, float]:
    """``{dotted path: value}`` with every vector gain split into its elements (``….rho.0``)."""
    out: dict[str, float] = {}
    for n, v in gains.items():
        a = np.asarray(v, float)
        if a.ndim == 0:
            out[n] = float(a)
        else:
            base = n[:-2] if n.endswith(".*") else n
            out.update({f"{base}.{i}": float(x) for i, x in enumerate(a.reshape(-1))})
    return out


def write_gains(path: str | Path, scenario: str, controller: str | None, gains: dict[str, float], **extra: Any) -> Path:
    """Write a ``gains.json`` (atomically)."""
    from mfacjax._io import write_json

    def value(v: Any) -> Any:  # a number, or a scheduled gain's knots (nested lists)
        return float(v) if np.ndim(v) == 0 else np.asarray(v, float).tolist()

    return write_json(
        path,
        {"scenario": scenario, "controller": controller, "gains": {k: value(v) for k, v in gains.items()}, **extra},
    )


@dataclasses.dataclass(frozen=True)
class Overrides:
    """The user's changes to a scenario's params: ``--gains`` first, then each ``--set``."""

    settings: tuple[Setting, ...] = ()
    gains: GainsFile | None = None

    @property
    def all(self) -> tuple[Setting, ...]:
        return (self.gains.settings() if self.gains is not None else ()) + self.settings

    def apply(self, controller: str, params: Any) -> Any:
        """``params`` of ``controller`` with every setting that addresses it. A setting without a
        controller prefix skips a controller that lacks its path (a PID has no ``controller.lam``);
        :meth:`check` has made sure that some controller of the run has it."""
        for s in self._for(controller, params):
            params = set_value(params, s.path, s.value, what=s.origin)
        return params

    def setup(self, scenario: Any, controller: str, loop: Any, params: Any, steps: int) -> tuple[Any, Any]:
        """``(loop, params)`` of ``controller`` with every setting (:meth:`apply`) and the gains
        file's schedules (:meth:`GainsFile.setup`: the loop wrapped) when it holds any."""
        params = self.apply(controller, params)
        g = self.gains
        if g is not None and g.schedule is not None and (g.controller is None or g.controller == controller):
            loop, params = g.setup(scenario, loop, params, steps)
        return loop, params

    def build(self, scenario: Any, controller: str, *, steps: int | None = None, dtype: Any = "float32",
              variant: str | None = None) -> Any:
        """``Setup(loop, params, xs)`` of ``controller`` in ``scenario`` with these overrides
        (:meth:`setup`): what every command runs."""
        from mfacjax.scenarios.base import Setup

        loop, params, xs = scenario.build(controller, steps=steps, dtype=dtype, variant=variant)
        loop, params = self.setup(scenario, controller, loop, params, steps or scenario.steps)
        return Setup(loop, params, xs)

    def _for(self, controller: str, params: Any) -> list[Setting]:
        out = []
        for s in self.all:
            if s.controller is not None and s.controller != controller:
                continue
            if s.controller is None and not has_path(params, s.path):
                continue
            out.append(s)
        return out

    def applied(self, controller: str, params: Any) -> dict[str, float]:
        """``{path: value}`` that :meth:`apply` sets in ``controller``'s params."""
        return {s.path: s.value for s in self._for(controller, params)}

    def check(
        self, scenario: Any, controllers: tuple[str, ...], *, steps: int | None = None, dtype: Any = "float32"
    ) -> None:
        """Refuse, before anything runs, a gains file of another scenario or controller, a
        controller prefix not in the run, a path that none of ``controllers`` has and an
        out-of-range value (``ValueError`` naming it). Builds the params only (no simulation)."""
        if self.gains is not None:
            g = self.gains
            if g.scenario != scenario.name and _kin(g.scenario) != scenario.kin:
                raise ValueError(
                    f"--gains {g.source!r}: the gains are for scenario {g.scenario!r}, not {scenario.name!r}"
                )
            if g.controller is not None and g.controller not in controllers:
                raise ValueError(f"--gains {g.source!r}: the gains are for controller {g.controller!r}, which this run "
                                 f"does not include ({', '.join(controllers)})")
        for s in self.all:
            if s.controller is not None and s.controller not in scenario.controller_names:
                raise ValueError(
                    f"{s.origin} {s}: controller must be one of {scenario.controller_names}, got {s.controller!r}"
                )
        hit: dict[Setting, bool] = {s: False for s in self.all}
        errors: dict[Setting, str] = {}
        for c in controllers:
            loop, params, _ = scenario.build(c, steps=min(steps or scenario.steps, 2), dtype=dtype)
            for s in self.all:
                if s.controller is not None and s.controller != c:
                    continue
                try:
                    params = set_value(params, s.path, s.value, what=s.origin)
                    hit[s] = True
                except ValueError as exc:
                    if "unknown parameter path" in str(exc):
                        errors.setdefault(s, str(exc))
                        continue
                    raise
            if scenario.check is not None:
                scenario.check(params)
            inner = loop
            while inner is not None and not callable(getattr(inner, "check", None)):
                inner = getattr(inner, "loop", None)  # through the Guard/Metrics wrappers
            if inner is not None:  # a loop that validates its whole tree (the autopilot)
                try:
                    inner.check(params)
                except ValueError as exc:
                    raise ValueError(f"{' / '.join(sorted({s.origin for s in self.all}))}: {exc}") from None
            if self.gains is not None and self.gains.schedule is not None and self.gains.controller in (None, c):
                self.gains.setup(
                    scenario, loop, params, steps or scenario.steps
                )  # variable, paths, knots (ValueError by name)
        for s, ok in hit.items():
            if not ok:
                raise ValueError(
                    errors.get(s, f"{s.origin} {s.path}: no controller of this run has that path")
                    + f" (controllers {', '.join(controllers if s.controller is None else (s.controller,))})"
                )


def params_record(params: Any) -> dict[str, Any]:
    """Every leaf of ``params`` by dotted path (scalars as numbers, arrays as lists): the record of
    what ran."""
    from mfacjax._io import jsonable

    return {p: jsonable(np.asarray(v)) for p, v in tree.leaves_by_name(params).items()}
