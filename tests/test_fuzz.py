"""Fuzz of configurations (issue 29, item 7): random, seeded configurations — registered scenarios
× controller rows × options × declared parameter leaves set across and beyond their ranges, plus bad
horizons, seed counts, dtypes, names and driver arguments. Each configuration must either

* run (a few steps, two seeds, on a program compiled once per structure: the gains are traced
  leaves, so a new value never recompiles) with, for every seed the guard calls valid, finite
  metrics and no negative cost — a failed seed is flagged by its status; or
* be refused by a ``ValueError``/``TypeError`` raised in mfacjax whose message names the offending
  argument (the leaf's dotted path, or the argument's name),

never a raw exception from inside JAX/NumPy, a hang, or a silently plausible number.

The default run takes :data:`DEFAULT_CASES` cases on the SISO and MIMO scenarios (a handful of
compiled structures); the rest (:data:`ALL_CASES` in all, the AUV mission included) are marked
``slow``.
"""

from __future__ import annotations

import dataclasses
import math
import traceback
from collections import Counter
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mfacjax import scenarios, tuning
from mfacjax._validate import check_ci_seeds
from mfacjax.constraints import Interval, constraints_of
from mfacjax.sim import METRICS_ONLY, seed_keys, simulate

DEFAULT_CASES = 200
ALL_CASES = 1000
K_FUZZ = 3   # steps of a run: enough for every block to step on its own state twice
B_FUZZ = 2   # seeds of a run
SEED = 29    # the number: the fuzz is reproducible

#: structures (scenario, controller, variant) of the default run: cheap to compile, every kind of
#: block (CFDL/FFDL estimators, the IESO and the CFDL-model ESO, a disturbance, the MIMO loop)
DEFAULT_STRUCTURES = (("benchmark", "cfdl", "sine"), ("observer", "ieso_ffdl", "random_walk"),
                      ("observer", "eso_ffdl", "step"), ("mimo", "pfdl", None))
#: further structures of the slow run (the AUV mission compiles in ~25 s per controller)
SLOW_STRUCTURES = DEFAULT_STRUCTURES + (("scenario1", "pfdl", None), ("scenario2", "ffdl", None),
                                        ("benchmark", "ffdl", "none"), ("lv2", "ieso_ffdl", None), ("lv2", "pid", None))

#: metric names that are costs (≥ 0 whenever the run is valid)
COST_WORDS = ("rmse", "iae", "ise", "max", "effort", "activity", "energy", "deviation")


# ----------------------------------------------------------------------------- what a case is
@dataclasses.dataclass
class Outcome:
    kind: str            # "ran" | "refused" | "BAD"
    detail: str          # exception type, or what was wrong
    case: str            # a readable description of the configuration


_BUILT: dict[tuple, Any] = {}


def _built(structure: tuple) -> Any:
    """``(loop, params, xs)`` of a structure, built once per session (its program compiles once)."""
    if structure not in _BUILT:
        name, ctrl, variant = structure
        _BUILT[structure] = scenarios.get(name).build(ctrl, steps=K_FUZZ, variant=variant)
    return _BUILT[structure]


def declared_leaves(tree: Any, prefix: tuple = ()) -> list[tuple[tuple, Interval]]:
    """Every field of ``tree`` whose params node declares a range (sample periods included), with
    its interval: the leaves the fuzz sets."""
    out = []
    if hasattr(tree, "_fields"):
        cons = constraints_of(tree)
        for f in tree._fields:
            child = getattr(tree, f)
            if (
                f in cons
                and child is not None
                and not hasattr(child, "_fields")
                and all(np.size(x) for x in jax.tree.leaves(child))
                and jax.tree.leaves(child)
            ):
                out.append((prefix + (f,), cons[f]))
            out += declared_leaves(child, prefix + (f,))
    elif isinstance(tree, dict):
        for k, v in tree.items():
            out += declared_leaves(v, prefix + (k,))
    return out


def _names_argument(msg: str, names: tuple[str, ...]) -> bool:
    return any(n in msg for n in names)


def _raised_in_mfacjax(e: BaseException) -> bool:
    """The innermost frame of the exception (or of the one it was raised from) is mfacjax code."""
    tb = traceback.extract_tb(e.__traceback__)
    return bool(tb) and "/mfacjax/" in tb[-1].filename and "/site-packages/" not in tb[-1].filename


def _refusal(e: BaseException, names: tuple[str, ...], case: str) -> Outcome:
    msg = str(e)
    if not isinstance(e, (ValueError, TypeError)):
        return Outcome("BAD", f"{type(e).__name__} is not a ValueError/TypeError: {msg[:200]}", case)
    if not _raised_in_mfacjax(e):
        tb = traceback.extract_tb(e.__traceback__)
        return Outcome("BAD", f"raw {type(e).__name__} from {tb[-1].filename if tb else '?'}: {msg[:200]}", case)
    if not _names_argument(msg, names):
        return Outcome("BAD", f"{type(e).__name__} does not name any of {names}: {msg[:200]}", case)
    return Outcome("refused", type(e).__name__, case)


def _check_run(loop: Any, p: Any, xs: Any, case: str, sc: Any) -> Outcome:
    r = jax.device_get(simulate(loop, p, seed_keys(0, B_FUZZ), xs, save=METRICS_ONLY))
    status = np.asarray(r.status)
    ok = status == 0
    for k, v in r.metrics.items():
        v = np.asarray(v)
        if not np.all(np.isfinite(v[ok])):
            # a metric that is undefined by construction (NaN completion time of an incomplete run) is
            # flagged by the status; a valid run must have every metric finite
            return Outcome("BAD", f"valid seed with non-finite metric {k}={v[ok]}", case)
        if any(w in k for w in COST_WORDS) and np.any(v[ok] < 0):
            return Outcome("BAD", f"negative cost {k}={v[ok]}", case)
    codes = set(int(c) for c in r.statuses)
    if not set(int(s) for s in status[~ok]) <= codes:
        return Outcome("BAD", f"undeclared status {status} (declared {sorted(codes)})", case)
    return Outcome("ran", "ok" if ok.all() else "flagged", case)


# ----------------------------------------------------------------------------- value categories
CATEGORIES = ("inside",) * 8 + ("boundary", "just_outside", "outside", "nan", "inf", "-inf",
              "negative", "huge", "-huge", "tiny", "zero", "string", "wrong_shape", "none")


def _pick(rng: np.random.Generator, c: Interval, x0: float, category: str) -> Any:
    lo = float(c.lo) if np.ndim(c.lo) == 0 else float(np.ravel(c.lo)[0])
    hi = float(c.hi) if np.ndim(c.hi) == 0 else float(np.ravel(c.hi)[0])
    scale = max(1.0, abs(x0)) if math.isfinite(x0) else 1.0
    if category == "inside":
        if math.isfinite(lo) and math.isfinite(hi):
            return lo + (hi - lo) * float(rng.uniform(0.01, 0.99))
        if math.isfinite(lo):
            d = abs(x0 - lo) if math.isfinite(x0) and x0 > lo else 1.0
            return lo + d * float(np.exp(rng.normal(0.0, 1.5)))
        if math.isfinite(hi):
            return hi - scale * float(np.exp(rng.normal(0.0, 1.0)))
        return (x0 if math.isfinite(x0) else 0.0) + scale * float(rng.normal())
    if category == "boundary":
        b = [v for v in (lo, hi) if math.isfinite(v)]
        return float(rng.choice(b)) if b else 1e300
    if category in ("just_outside", "outside"):
        gap = 1e-9 * max(1.0, abs(lo), abs(hi) if math.isfinite(hi) else 1.0) if category == "just_outside" else scale
        sides = ([lo - gap] if math.isfinite(lo) else []) + ([hi + gap] if math.isfinite(hi) else [])
        return float(rng.choice(sides)) if sides else float("nan")
    return {"nan": math.nan, "inf": math.inf, "-inf": -math.inf, "negative": -scale * float(rng.uniform(0.5, 3.0)),
            "huge": 1e30, "-huge": -1e30, "tiny": 1e-30, "zero": 0.0, "string": "1.0",
            "wrong_shape": np.full((3,), x0 if math.isfinite(x0) else 1.0), "none": None}[category]


def _as_leaf_values(old: Any, v: Any) -> Any:
    """``v`` in the dtype of every leaf of ``old`` (a Python float would be weakly typed and
    recompile); a string, ``None`` or a wrongly shaped array go in as they are."""
    if v is None or isinstance(v, str) or isinstance(v, np.ndarray):
        return jax.tree.map(lambda o: v, old) if not isinstance(v, np.ndarray) or v.shape != () else v
    return jax.tree.map(lambda o: jnp.asarray(v, o.dtype), old)


def leaf_case(rng: np.random.Generator, structure: tuple) -> Outcome:
    """Set 1–3 declared leaves of a structure's params to values picked by category, then run."""
    loop, p0, xs = _built(structure)
    leaves = declared_leaves(p0)
    picks = rng.choice(len(leaves), size=int(rng.integers(1, 3)), replace=False)
    p, names, desc = p0, [], []
    sc = scenarios.get(structure[0])
    for i in picks:
        path, c = leaves[int(i)]
        old = tuning.get(p0, path)
        x0 = float(np.ravel(np.asarray(jax.tree.leaves(old)[0], np.float64))[0])
        cat = str(rng.choice(CATEGORIES))
        v = _pick(rng, c, x0, cat)
        name = ".".join(map(str, path))
        names.append(name)
        desc.append(f"{name}={v!r:.40} [{cat}, range {c.describe()}]")
        # a range that depends on another field (ω0 < 2/T) is reported under that field's name
        names += [
            ".".join(map(str, path[:-1] + (f,)))
            for f in constraints_of(tuning.get(p0, path[:-1]) if len(path) > 1 else p0)
        ]
        try:
            p = tuning.set(p, path, _as_leaf_values(old, v))
        except Exception as e:  # noqa: BLE001 - what is raised is the point of the test
            return _refusal(e, tuple(names), f"{structure} " + "; ".join(desc))
    case = f"{structure} " + "; ".join(desc)
    try:
        return _check_run(loop, p, xs, case, sc)
    except Exception as e:  # noqa: BLE001
        return _refusal(e, tuple(names) + ("params", "xs"), case)


# ----------------------------------------------------------------------------- options and driver arguments
BAD_STEPS = (0, -1, 2.5, True, "3", float("nan"))
BAD_SEEDS = (0, -3, 2.5, True, "4", None)
BAD_DTYPES = ("float16", "int32", "complex64", "bfloat16")


def option_case(rng: np.random.Generator, structures: tuple) -> Outcome:
    """One bad (or good) option of a scenario, a block constructor or a driver."""
    from mfacjax.controllers import MFAC, PID
    from mfacjax.environment import Environment
    from mfacjax.loops import siso
    from mfacjax.observers import ESO, ieso
    from mfacjax.plants import PaperBenchmark

    structure = structures[int(rng.integers(len(structures)))]
    name, ctrl, variant = structure
    sc = scenarios.get(name)
    kind = str(rng.choice(("steps", "seeds", "dtype", "controller", "variant", "int_xs", "chunk", "unroll", "T",
                           "disturbance", "eso", "ieso_pid", "ci_seeds", "y_bound")))
    bad_word = "".join(rng.choice(list("abcxyz_"), size=5))

    def refused_or_ran(
        fn: Callable[[], Any], names: tuple[str, ...], case: str, ok: Callable[[Any], Outcome] | None = None
    ) -> Outcome:
        try:
            out = fn()
        except Exception as e:  # noqa: BLE001
            return _refusal(e, names, case)
        return ok(out) if ok is not None else Outcome("ran", "ok", case)

    if kind == "steps":
        s = BAD_STEPS[int(rng.integers(len(BAD_STEPS)))]
        return refused_or_ran(
            lambda: sc.build(ctrl, steps=s, variant=variant),
            ("steps",),
            f"{name}.build(steps={s!r})",
            ok=lambda _: Outcome("BAD", "accepted", f"steps={s!r}"),
        )
    if kind == "seeds":
        n = BAD_SEEDS[int(rng.integers(len(BAD_SEEDS)))]
        return refused_or_ran(lambda: seed_keys(0, n), ("seeds",), f"seed_keys(0, {n!r})",
                              ok=lambda _: Outcome("BAD", "accepted", f"seeds={n!r}"))
    if kind == "ci_seeds":
        n = int(rng.integers(-1, 2))
        return refused_or_ran(lambda: check_ci_seeds("test_seeds", n), ("test_seeds",), f"check_ci_seeds({n})",
                              ok=lambda _: Outcome("BAD", "accepted", f"ci seeds {n}"))
    if kind == "dtype":
        d = BAD_DTYPES[int(rng.integers(len(BAD_DTYPES)))]
        return refused_or_ran(
            lambda: sc.build(ctrl, steps=K_FUZZ, dtype=d, variant=variant),
            ("dtype",),
            f"{name}.build(dtype={d!r})",
            ok=lambda _: Outcome("BAD", "accepted", f"dtype={d!r}"),
        )
    if kind == "controller":
        return refused_or_ran(lambda: sc.build(bad_word, steps=K_FUZZ), ("controller",), f"{name}.build({bad_word!r})",
                              ok=lambda _: Outcome("BAD", "accepted", f"controller {bad_word!r}"))
    if kind == "variant":
        return refused_or_ran(
            lambda: sc.build(ctrl, steps=K_FUZZ, variant=bad_word),
            ("variant",),
            f"{name}.build(variant={bad_word!r})",
            ok=lambda _: Outcome("BAD", "accepted", f"variant {bad_word!r}"),
        )
    loop, p, xs = _built(structure)
    if kind == "int_xs":  # a SISO/MIMO loop needs its inputs, not a step count
        return refused_or_ran(lambda: simulate(loop, p, seed_keys(0, B_FUZZ), K_FUZZ, save=METRICS_ONLY), ("xs",),
                              f"simulate({name}, xs={K_FUZZ})", ok=lambda _: Outcome("ran", "ok", f"int xs on {name}"))
    if kind == "chunk":
        c = (0, -2, 1.5, 3)[int(rng.integers(4))]  # 3 >= B: one chunk, valid
        return refused_or_ran(
            lambda: simulate(loop, p, seed_keys(0, B_FUZZ), xs, save=METRICS_ONLY, chunk_size=c),
            ("chunk_size",),
            f"simulate(chunk_size={c!r})",
            ok=lambda _: Outcome("ran" if c == 3 else "BAD", "ok" if c == 3 else "accepted", f"chunk_size={c!r}"),
        )
    if kind == "unroll":
        u = (0, -1, 1.5)[int(rng.integers(3))]
        return refused_or_ran(
            lambda: simulate(loop, p, seed_keys(0, B_FUZZ), xs, save=METRICS_ONLY, unroll=u),
            ("unroll",),
            f"simulate(unroll={u!r})",
            ok=lambda _: Outcome("BAD", "accepted", f"unroll={u!r}"),
        )
    if kind == "T":
        T = (-0.1, 0.0, math.nan, math.inf, "1", None)[int(rng.integers(6))]
        return refused_or_ran(lambda: siso(PaperBenchmark(), MFAC(), T=T), ("T",), f"siso(T={T!r})",
                              ok=lambda _: Outcome("BAD", "accepted", f"T={T!r}"))
    if kind == "y_bound":
        b = (-1.0, 0.0, math.nan)[int(rng.integers(3))]
        return refused_or_ran(lambda: siso(PaperBenchmark(), MFAC(), y_bound=b), ("bound",), f"siso(y_bound={b!r})",
                              ok=lambda _: Outcome("BAD", "accepted", f"y_bound={b!r}"))
    if kind == "disturbance":
        return refused_or_ran(lambda: Environment(bad_word), ("disturbance",), f"Environment({bad_word!r})",
                              ok=lambda _: Outcome("BAD", "accepted", f"disturbance {bad_word!r}"))
    if kind == "eso":
        field = str(rng.choice(("model", "gains", "limiter")))
        return refused_or_ran(lambda: ESO(**{field: bad_word}), (field,), f"ESO({field}={bad_word!r})",
                              ok=lambda _: Outcome("BAD", "accepted", f"ESO {field}"))
    # an IESO needs a PG data model: a PID is refused at construction
    return refused_or_ran(lambda: siso(PaperBenchmark(), PID(), ieso()), ("observer",), "siso(PID, ieso())",
                          ok=lambda _: Outcome("BAD", "accepted", "ieso on a PID"))


# ----------------------------------------------------------------------------- the cases
def run_cases(start: int, stop: int, structures: tuple) -> list[Outcome]:
    """Cases ``start … stop−1`` of the seeded sequence: 3 in 4 set leaves, 1 in 4 is an option."""
    import warnings

    out = []
    with warnings.catch_warnings():
        warnings.simplefilter(
            "ignore", RuntimeWarning
        )  # NumPy's "overflow in cast" of 1e30 into float32: refused after
        for i in range(start, stop):
            rng = np.random.default_rng([SEED, i])
            if rng.uniform() < 0.75:
                out.append(leaf_case(rng, structures[int(rng.integers(len(structures)))]))
            else:
                out.append(option_case(rng, structures))
    return out


def summary(outcomes: list[Outcome]) -> dict[str, Any]:
    """Counts by outcome and by detail (exception type, ``ok``/``flagged`` for runs)."""
    return {"cases": len(outcomes), "by_kind": dict(Counter(o.kind for o in outcomes)),
            "by_detail": dict(Counter(f"{o.kind}:{o.detail}" for o in outcomes if o.kind != "BAD"))}


def _assert_all_good(outcomes: list[Outcome]) -> None:
    bad = [o for o in outcomes if o.kind == "BAD"]
    assert not bad, f"{len(bad)} of {len(outcomes)} cases misbehaved:\n" + "\n".join(
        f"  {o.case}\n    -> {o.detail}" for o in bad[:15]
    )
    kinds = Counter(o.kind for o in outcomes)
    # the fuzz must exercise both outcomes (a fuzz that only ever refuses tests nothing)
    assert kinds["ran"] > 0 and kinds["refused"] > 0, kinds


def test_fuzz_default():
    outcomes = run_cases(0, DEFAULT_CASES, DEFAULT_STRUCTURES)
    _assert_all_good(outcomes)
    flagged = sum(o.detail == "flagged" for o in outcomes)
    assert flagged > 0, "no configuration made a seed fail: the categories do not reach the guard"


@pytest.mark.slow
@pytest.mark.parametrize("block", range(DEFAULT_CASES, ALL_CASES, 100))
def test_fuzz_slow(block):
    _assert_all_good(run_cases(block, min(block + 100, ALL_CASES), SLOW_STRUCTURES))


def test_fuzz_is_reproducible():
    a = [(o.kind, o.detail, o.case) for o in run_cases(0, 12, DEFAULT_STRUCTURES)]
    b = [(o.kind, o.detail, o.case) for o in run_cases(0, 12, DEFAULT_STRUCTURES)]
    assert a == b


def test_fuzz_detects_a_raw_exception_and_a_negative_cost():
    """The checks can fail: a raw NumPy error, an unnamed refusal and a negative cost are flagged."""
    try:
        np.asarray("x", float)
    except ValueError as e:
        assert _refusal(e, ("x",), "raw").kind == "BAD"
    from mfacjax._validate import check_interval

    try:
        check_interval("other", -1.0, 0.0)  # raised in mfacjax, but names another argument
    except ValueError as e:
        assert _refusal(e, ("lam",), "unnamed").kind == "BAD"
        assert _refusal(e, ("other",), "named").kind == "refused"

    class Neg:
        statuses = ()

        def init(self, params, key):
            return jnp.zeros(())

        def step(self, params, state, x):
            return state - 1.0, None

        def metrics(self, params, state):
            return {"ise": state}

    import mfacjax.sim.montecarlo as mc  # noqa: F401 - the driver runs any loop of the protocol

    assert (
        _check_run(dataclasses.make_dataclass("NegLoop", [], frozen=True, bases=(Neg,))(), {}, 2, "neg", None).kind
        == "BAD"
    )
