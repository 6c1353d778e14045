"""Kernels and bytes per executed step, read from a compiled XLA module's HLO text.

A *kernel* is an instruction that XLA:CPU runs as its own loop over the data: a fusion, or an
unfused non-trivial op (parameter, constant, tuple, get-tuple-element, bitcast and the control
ops themselves are free). ``while`` loops count their body (and condition) times the trip count
XLA annotates (``known_trip_count``); a loop without one counts once and is reported. Bytes of a
kernel = its output plus its operands (array shapes as printed in the HLO text): the traffic if
nothing stays in cache between kernels (an upper bound on what a step moves).

    count(compiled.as_text(), entry_loop_trips=K)  # -> dict(kernels=..., bytes=..., ...)
"""

from __future__ import annotations

import re

_FREE = {"parameter", "constant", "tuple", "get-tuple-element", "bitcast", "while", "call", "conditional",
         "after-all", "add-dependency", "opt-barrier", "partition-id", "replica-id", "copy-start", "copy-done"}
_ITEM = {"f64": 8, "f32": 4, "s32": 4, "u32": 4, "pred": 1, "s64": 8, "u64": 8, "f16": 2, "bf16": 2, "s8": 1, "u8": 1}
_SHAPE = re.compile(r"\b(f64|f32|s32|u32|pred|s64|u64|f16|bf16|s8|u8)\[([0-9,]*)\]")
_COMP = re.compile(r"^(?:ENTRY\s+)?%?([\w.\-]+)\s.*\{\s*$")
_INSTR = re.compile(r"^\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=\s*(.*?)\s([a-z][\w\-]*)\((.*)$")


def _bytes(text: str) -> int:
    n = 0
    for dt, dims in _SHAPE.findall(text):
        size = 1
        for d in dims.split(","):
            if d:
                size *= int(d)
        n += size * _ITEM[dt]
    return n


def parse(hlo: str) -> tuple[dict[str, list[tuple[str, str, str]]], str]:
    """``{computation: [(opcode, result shape text, rest of line)]}`` and the entry's name."""
    comps: dict[str, list] = {}
    cur, entry = None, None
    for line in hlo.splitlines():
        if cur is None:
            m = _COMP.match(line)
            if m and not line.startswith(" "):
                cur = m.group(1)
                comps[cur] = []
                if line.startswith("ENTRY"):
                    entry = cur
            continue
        if line.strip() == "}":
            cur = None
            continue
        m = _INSTR.match(line)
        if m:
            comps[cur].append((m.group(3), m.group(2), m.group(4)))
    return comps, entry


def count(hlo: str) -> dict:
    """Kernels and bytes of one execution of the entry computation (loops expanded by their
    trip counts), plus the number of loops without a known trip count."""
    comps, entry = parse(hlo)
    unknown = []
    shapes = {}  # instruction name → bytes of its result (operands are printed by name only)
    for line in hlo.splitlines():
        m = _INSTR.match(line)
        if m:
            shapes[m.group(1)] = _bytes(m.group(2))

    def walk(name: str, seen=()) -> tuple[int, int]:
        k = b = 0
        for op, shape, rest in comps.get(name, []):
            if op == "while":
                body = re.search(r"body=%?([\w.\-]+)", rest).group(1)
                cond = re.search(r"condition=%?([\w.\-]+)", rest).group(1)
                m = re.search(r'"known_trip_count":\{"n":"(\d+)"', rest)
                n = int(m.group(1)) if m else 1
                if not m:
                    unknown.append(body)
                kb, bb = walk(body, seen + (name,))
                kc, bc = walk(cond, seen + (name,))
                k += n * (kb + kc)
                b += n * (bb + bc)
            elif op in ("call", "conditional"):
                for c in re.findall(
                    r"(?:to_apply|branch_computations=\{|true_computation|false_computation)=?%?([\w.\-]+)", rest
                ):
                    kc, bc = walk(c, seen + (name,))
                    k += kc
                    b += bc
            elif op not in _FREE:
                k += 1
                operands = rest.split("), ")[0].split(")")[0]
                b += _bytes(shape) + sum(shapes.get(o, 0) for o in re.findall(r"%([\w.\-]+)", operands))
        return k, b

    k, b = walk(entry)
    return dict(kernels=k, bytes=b, loops_without_trip_count=len(unknown),
                fusions_in_module=sum(1 for c in comps.values() for op, _, _ in c if op == "fusion"))


def step_cost(fn, *args) -> dict:
    """:func:`count` of ``jax.jit(fn)`` compiled for ``args`` (one call of ``fn``)."""
    import jax

    return count(jax.jit(fn).lower(*args).compile().as_text())
