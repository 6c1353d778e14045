"""The printed claims table: from a ``claims.json`` summary (a finished run's, or one read back),
one row per claim — id, role (primary / secondary / control), statement, effect measured, effect,
95 % CI, the declared smallest effect of interest δ, n, the tuning draws, verdict — as Markdown
(:func:`markdown_table`) or aligned text (:func:`table`). A row over N >= 2 tuning draws
(``mfacjax claims --draws N``) shows its pooled effect and interval (over the draw means) and its
pooled verdict, or ``draw-dependent`` where its draws disagree; a Lv.2 row over the paths of ``--path``
its effect pooled over the paths, or ``path-dependent``."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from mfacjax.studies.claims.records import Summary, field_of

HEAD = ("claim", "role", "statement", "effect measured", "effect", "95 % CI", "δ", "n", "draws", "verdict")
#: the columns of the aligned text table (statement and metric left out: see ``claims.json``)
TEXT_COLUMNS = (0, 1, 4, 5, 6, 7, 8, 9)
#: the notes the text table repeats: claims not run, raised, their tuning warnings, their draws' and paths' verdicts
NOTE_PREFIXES = ("not run", "error", "tuning of", "draws:", "paths:")


def _draws(d: Any) -> str:
    """The draws column: the number of tuning draws (``—`` for a claims.json without them)."""
    if d is None:
        return "—"
    return str(field_of(d, "n"))


def _num(v: Any, fmt: str = ".3g") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def rows(summary: Mapping[str, Any]) -> list[list[str]]:
    """One row per claim: id, role, statement, metric, effect, 95 % CI, δ, n, draws, verdict (a claims.json
    of the former rule, without role, δ or draws, reads "—" there; with N >= 2 draws effect and CI are pooled)."""
    out = []
    for c in Summary.read(summary).claims:
        lo, hi = c.ci95
        ci = "—" if lo is None or hi is None else f"[{_num(lo)}, {_num(hi)}]"
        # a claim whose part did not run (--only) or raised shows that, not the rule's "inconclusive"
        shown = next((p for p in ("not run", "error") if any(n.startswith(p) for n in c.notes or ())), c.verdict)
        out.append([c.id, c.role or "—", c.statement, c.metric, _num(c.effect), ci, _num(c.delta), str(c.n_seeds),
                    _draws(c.draws), shown])
    return out


def markdown_table(summary: Mapping[str, Any]) -> str:
    """The claims table of a ``claims.json`` summary as Markdown."""
    lines = ["| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
    lines += ["| " + " | ".join(x.replace("|", "\\|") for x in r) + " |" for r in rows(summary)]
    return "\n".join(lines)


def table(summary: Mapping[str, Any]) -> str:
    """The claims table as aligned text, then the notes of claims not run, raised and of their
    tuning step's warnings."""
    s = Summary.read(summary)
    body = [[r[i] for i in TEXT_COLUMNS] for r in rows(summary)]
    head = [HEAD[i] for i in TEXT_COLUMNS]
    w = [max(len(x) for x in col) for col in zip(head, *body)]
    fmt = lambda r: "  ".join(x.ljust(n) for x, n in zip(r, w)).rstrip()  # noqa: E731
    notes = [f"  {c.id}: {n}" for c in s.claims for n in (c.notes or ()) if n.startswith(NOTE_PREFIXES)]
    return "\n".join([fmt(head), *map(fmt, body), f"rule: {s.verdict_rule}", *notes])


def _ci(ci: Any) -> str:
    if ci is None or ci[0] is None or ci[1] is None:
        return "—"
    return f"[{_num(ci[0])}, {_num(ci[1])}]"


def _cell(x: Any) -> str:
    """``effect [lo, hi]`` of a record with ``effect`` and ``ci95``."""
    return f"{_num(field_of(x, 'effect'))} {_ci(field_of(x, 'ci95'))}"


def paths_markdown(summary: Mapping[str, Any]) -> str:
    """The rows run on several paths (``--path``) as Markdown: per path effect, 95 % CI (over its
    tuning draws where it has several) and verdict alone, then the pooled effect over the paths with
    its interval and the row's verdict (after Holm for a primary row). ``""`` when no row has paths."""
    recs = [c for c in Summary.read(summary).claims if c.paths is not None and (field_of(c.paths, "n") or 0) >= 1]
    if not recs:
        return ""
    names = [field_of(p, "path") for p in field_of(recs[0].paths, "per_path")]
    head = ["claim", "role", *(f"{n}: effect [95 % CI], verdict" for n in names), "over the paths", "verdict"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in recs:
        per = {field_of(p, "path"): p for p in field_of(c.paths, "per_path")}
        cells = [_cell(per[n]) + f", {field_of(per[n], 'verdict')}" if n in per else "—" for n in names]
        pooled = _cell(c.paths) if (field_of(c.paths, "n") or 0) >= 2 else "—"
        lines.append("| " + " | ".join([c.id, c.role or "—", *cells, pooled, c.verdict]) + " |")
    return "\n".join(lines)


def draws_markdown(summary: Mapping[str, Any]) -> str:
    """The rows with several tuning draws (``--draws``) as Markdown: each draw's effect and verdict
    alone (on the first path of ``--path``), the pooled effect over the draw means with its interval,
    the share of draws that agree with it and the verdict over the draws. ``""`` when none has."""
    recs = [c for c in Summary.read(summary).claims if c.draws is not None and (field_of(c.draws, "n") or 0) >= 2]
    if not recs:
        return ""
    n = max(field_of(c.draws, "n") for c in recs)
    head = ["claim", "role", *(f"draw {j + 1}" for j in range(n)), "pooled over the draws", "agreement",
            "over the draws"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in recs:
        d = c.draws
        per = [f"{_num(field_of(r, 'effect'))}, {field_of(r, 'verdict')}" for r in field_of(d, "per_draw")]
        per += ["—"] * (n - len(per))
        p = field_of(d, "pooled")
        pooled = _cell(p) if p is not None else "—"
        agree = field_of(d, "agreement")
        lines.append("| " + " | ".join([c.id, c.role or "—", *per, pooled, "—" if agree is None else f"{agree:.0%}",
                                         str(field_of(d, "verdict"))]) + " |")
    return "\n".join(lines)


def report_markdown(summary: Mapping[str, Any]) -> str:
    """``DIR/claims.md``: the claims table, then (where the run has them) the rows per path and per
    tuning draw (:func:`paths_markdown`, :func:`draws_markdown`)."""
    parts = [markdown_table(summary)]
    if p := paths_markdown(summary):
        parts += ["Per path (`--path`; each path's effect over its tuning draws):", p]
    if d := draws_markdown(summary):
        parts += ["Per tuning draw (`--draws`; on the first path where the row ran on several):", d]
    return "\n\n".join(parts)
