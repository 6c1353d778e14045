"""The paper's claims, tested (``mfacjax claims``; docs/claims.md): each claim C1–C6 turned into an
experiment with a paired effect on held-out keys, its 95 % t-interval and a verdict by the rule
of :mod:`mfacjax.stats`.

==========  =====================================================  ================================
claim       statement                                              experiment (module)
==========  =====================================================  ================================
C1a, C1b    FFDL-MFAC beats CFDL- and PFDL-MFAC                     benchmark (``benchmark``)
C2a, C2b    the IESO estimates and compensates the disturbance      E-B observer (``observer``)
C3          it learns from repeated iterations                      E-A learning (``learning``)
C4          the multi closed loop converges faster                  E-C architecture (``architecture``)
C5          and is less sensitive to parameter jumps                E-C architecture
C6          IESO-MFAC is more accurate at sharp corners than CFDL   sharp polygon (``auv``)
==========  =====================================================  ================================

Protocol (:mod:`~mfacjax.studies.claims.core`, :mod:`~mfacjax.studies.claims.fair`): disjoint
training, validation and held-out keys from one root seed; every compared controller tuned by the
same budget on the training keys, chosen on the validation keys; effects measured on the held-out
keys only, every arm on the same keys. An experiment that raises leaves the others standing: its
claims get the verdict ``"error"`` with the exception recorded (``mfacjax claims`` then exits 1).
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from mfacjax import stats
from mfacjax._io import command, versions
from mfacjax.studies.claims import architecture, auv, benchmark, learning, observer
from mfacjax.studies.claims.core import FULL, QUICK, VALID_STATUSES, VERDICTS, ClaimSpec, Outcome, SeedSets, Sizes, timed
from mfacjax.studies.result import StudyResult

#: every claim, in the order of the table
SPECS: tuple[ClaimSpec, ...] = (*benchmark.SPECS, *observer.SPECS, learning.C3, *architecture.SPECS, auv.C6)
#: what each part of a run is called on the command line (``--only``)
PARTS = ("c1", "observer", "learning", "architecture", "corners")
#: the claims of each part
SPECS_OF = {"c1": benchmark.SPECS, "observer": observer.SPECS, "learning": (learning.C3,), "architecture": architecture.SPECS,
            "corners": (auv.C6,)}

__all__ = ["FULL", "PARTS", "QUICK", "SPECS", "VALID_STATUSES", "VERDICTS", "ClaimSpec", "Outcome", "SeedSets", "Sizes",
           "markdown_table", "run_claims", "table"]


def _lv2() -> Any:
    """The AUV scenario of E-A, E-B and E-C: Lv.2 on its feasible path when the tree has one."""
    return auv.feasible_scenario()


def run_claims(sizes: Sizes = FULL, *, seed: int = 0, tune: bool = True, parts: tuple[str, ...] = PARTS,
               progress=None) -> StudyResult:
    """Run the experiments of ``parts`` at ``sizes`` and return the ``claims`` study: summary
    ``{"claims": [...], "verdict_rule", "config", "command", "versions", "wall_s"}``, the arrays of
    every figure (``<claim id>/<name>``) and one figure per claim (``claim_<id>.png``). A claim
    whose part is not run is recorded as not run (verdict *inconclusive*); one whose experiment
    raised gets the verdict *error* with the exception (``summary["errors"]`` lists them)."""
    for p in parts:
        if p not in PARTS:
            raise ValueError(f"parts must be among {PARTS}, got {p!r}")
    t0 = time.perf_counter()
    seeds = SeedSets(seed, sizes)
    cache: dict = {}
    done: dict[str, Outcome] = {}
    lv2 = _lv2() if set(parts) & {"observer", "learning", "architecture"} else None
    steps = {
        "c1": lambda: benchmark.run(seeds, tune=tune),
        "observer": lambda: observer.run(lv2, seeds, tune=tune, cache=cache),
        "learning": lambda: learning.run(lv2, seeds, tune=tune, cache=cache),
        "architecture": lambda: architecture.run(lv2, seeds, tune=tune, cache=cache),
        "corners": lambda: auv.run_c6(seeds, tune=tune, cache=cache),
    }
    for part in PARTS:
        if part not in parts:
            continue
        try:
            for o in timed(steps[part]):
                done[o.spec.id] = o
        except Exception as exc:  # one experiment's error leaves the others' results standing, and is recorded
            for s in SPECS_OF[part]:
                done[s.id] = Outcome.errored(s, exc)
        if progress is not None:
            progress(part, time.perf_counter() - t0)
    outcomes = [done.get(s.id) or Outcome(s, np.zeros(0), None, notes=["not run in this invocation (--only)"]) for s in SPECS]
    records = [o.record() for o in outcomes]
    errors = [r["id"] for r in records if r["verdict"] == "error"]
    arrays = {f"{o.spec.id}/{k}": np.asarray(v) for o in outcomes for k, v in o.arrays.items()}
    figures = {f"claim_{o.spec.id}.png": (lambda o=o: o.figure(o.arrays)) for o in outcomes if o.figure is not None}
    summary = {
        "claims": records, "verdict_rule": stats.VERDICT_RULE,
        "config": {"sizes": dataclasses.asdict(sizes), "seeds": seeds.record(), "tune": tune, "parts": list(parts),
                   "lv2": None if lv2 is None else lv2.describe(), "dtype": "float32",
                   "valid_statuses": list(VALID_STATUSES),
                   "fair_comparison": "each compared controller tuned by the same methods with the same budget on the same training keys "
                                      "(benchmark: the same wall-clock budget and iteration cap per method; AUV: the same number of "
                                      "iterations per method when sizes.auv_iterations is set), the iterations and seconds each method "
                                      "spent recorded under tuning; the candidate with the lowest validation cost kept (the stated gains "
                                      "included); effects on the held-out keys only"},
        "errors": errors, "command": command(), "versions": versions(), "wall_s": time.perf_counter() - t0,
    }
    return StudyResult("claims", summary, arrays, figures, table_fn=table)


def _num(v: Any, fmt: str = ".3g") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def rows(summary: dict[str, Any]) -> list[list[str]]:
    """One row per claim: id, statement, effect, 95 % CI, n, verdict."""
    out = []
    for c in summary["claims"]:
        lo, hi = c["ci95"]
        ci = "—" if lo is None or hi is None else f"[{_num(lo)}, {_num(hi)}]"
        out.append([c["id"], c["statement"], c["metric"], _num(c["effect"]), ci, str(c["n_seeds"]), c["verdict"]])
    return out


HEAD = ("claim", "statement", "effect measured", "effect", "95 % CI", "n", "verdict")


def markdown_table(summary: dict[str, Any]) -> str:
    """The claims table of a ``claims.json`` summary as Markdown."""
    lines = ["| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
    lines += ["| " + " | ".join(x.replace("|", "\\|") for x in r) + " |" for r in rows(summary)]
    return "\n".join(lines)


def table(summary: dict[str, Any]) -> str:
    """The claims table as aligned text (statement and metric left out: see ``claims.json``),
    then the notes of claims not run, raised and of their tuning step's warnings."""
    keep = (0, 3, 4, 5, 6)
    body = [[r[i] for i in keep] for r in rows(summary)]
    head = [HEAD[i] for i in keep]
    w = [max(len(x) for x in col) for col in zip(head, *body)]
    fmt = lambda r: "  ".join(x.ljust(n) for x, n in zip(r, w)).rstrip()  # noqa: E731
    notes = [f"  {c['id']}: {n}" for c in summary["claims"] for n in c.get("notes", ())
             if n.startswith(("not run", "error", "tuning of"))]
    return "\n".join([fmt(head), *map(fmt, body), f"rule: {summary['verdict_rule']}", *notes])
