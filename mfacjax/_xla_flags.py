"""The XLA:CPU options mfacjax runs under: one table of flag sets, chosen before JAX's backend starts.

XLA reads ``XLA_FLAGS`` once, when the first backend is created; :func:`apply` runs at
``import mfacjax`` (before any JAX import of the package) and appends the chosen set's flags to
``XLA_FLAGS``. It never overrides a flag the user set, and it does nothing (and says so in
:func:`record`) when a JAX backend is already running in the process.

The flag sets (:data:`FLAG_SETS`; ``docs/scale.md``, "XLA flag sets", has the measurements):

``default``
    XLA's own options.
``hoisted``
    ``xla_cpu_small_while_loop_byte_threshold`` (a backend "extra option") raised so that XLA:CPU
    compiles a whole ``while`` loop — the time scan of a simulation — into one kernel instead of
    running its body as ~450 thunks through the asynchronous executor and its thread pool (the
    pass hoists a loop whose cost-analysis bytes are below the threshold; the default threshold
    only admits tiny loops). Results equal the default set's (``tests/test_xla_flags.py``).
``hoisted+512``
    ``hoisted`` and ``--xla_cpu_prefer_vector_width=512``: 16-lane float32 vectors where the CPU
    has AVX-512 (XLA's default prefers 256 bits). Chosen by ``auto`` only on an ``avx512f`` CPU.
``512``
    the 512-bit preference *without* hoisting. **Refused**: on an AVX-512 Zen 5 it changed the
    Lv.2 results (mean cross-track RMSE 1.49 → 3.10 m, with the former libm trigonometry) while
    waves, open-loop vehicle and RNG stayed equal — an XLA:CPU fault not narrowed down
    (``docs/scale.md``, "The 512-bit fault"). It exists here only so that the flag-set test runs it
    and shows whether the fault is present on the machine at hand.

``MFACJAX_XLA_FLAGS`` selects: ``auto`` (default: ``hoisted+512`` on AVX-512, else ``hoisted``),
``off`` (= ``default``), or a set's name. ``512`` is refused unless
``MFACJAX_XLA_FLAGS_ALLOW_UNSAFE=1`` (the flag-set test sets it).
"""

from __future__ import annotations

import os
import sys
from typing import NamedTuple

from mfacjax import _host

ENV = "MFACJAX_XLA_FLAGS"
ENV_UNSAFE = "MFACJAX_XLA_FLAGS_ALLOW_UNSAFE"

#: The loop-hoisting threshold [bytes of the loop's cost analysis]. Any loop of a simulation
#: chunk is below it (a 128-seed Lv.2 chunk over 4 200 steps is ~10⁸ bytes accessed).
HOIST_THRESHOLD = 10**12


class Flag(NamedTuple):
    """One XLA option: ``name`` as XLA spells it; ``extra`` — a backend extra option (inside
    ``--xla_backend_extra_options=k=v,…``) rather than a ``--name=value`` flag."""

    name: str
    value: str
    extra: bool = False

    def present_in(self, xla_flags: str) -> bool:
        return self.name in xla_flags


HOIST = Flag("xla_cpu_small_while_loop_byte_threshold", str(HOIST_THRESHOLD), extra=True)
#: No YNNPACK library fusions (an empty list overwrites XLA's default): this jaxlib turns the
#: wave sums (reductions over f32[B, 64]) into YNN fusion thunks, and a loop holding one is not
#: hoisted — with them the time scan stayed 290 thunks per sample (docs/scale.md, census).
NO_YNN = Flag("xla_cpu_experimental_ynn_fusion_type", "")
WIDE = Flag("xla_cpu_prefer_vector_width", "512")


class FlagSet(NamedTuple):
    name: str
    flags: tuple[Flag, ...]
    safe: bool  # False: refused unless ENV_UNSAFE (a measured miscompile)


FLAG_SETS: dict[str, FlagSet] = {
    s.name: s
    for s in (
        FlagSet("default", (), True),
        FlagSet("hoisted", (HOIST, NO_YNN), True),
        FlagSet("hoisted+512", (HOIST, NO_YNN, WIDE), True),
        FlagSet("512", (WIDE,), False),
    )
}

_APPLIED: dict = {}


def auto_choice() -> str:
    """The set ``auto`` picks on this CPU."""
    return "hoisted+512" if _host.simd() == "avx512f" else "hoisted"


def resolve(choice: str | None = None) -> FlagSet:
    """The flag set named by ``choice`` (default: ``$MFACJAX_XLA_FLAGS`` or ``auto``)."""
    raw = os.environ.get(ENV, "auto") if choice is None else choice
    name = {"auto": auto_choice(), "off": "default", "": auto_choice()}.get(raw, raw)
    if name not in FLAG_SETS:
        raise ValueError(f"{ENV} must be one of auto, off, {', '.join(FLAG_SETS)}; got {raw!r}")
    fs = FLAG_SETS[name]
    if not fs.safe and os.environ.get(ENV_UNSAFE) != "1":
        raise ValueError(f"{ENV}={raw!r} is refused: it changes results on an AVX-512 CPU (docs/scale.md, "
                         f"'The 512-bit fault'); set {ENV_UNSAFE}=1 to run it for a test")
    return fs


def compose(xla_flags: str, fs: FlagSet) -> str:
    """``xla_flags`` with the flags of ``fs`` that it does not already name appended (a user's
    own value of a flag wins); extra options are merged into one ``--xla_backend_extra_options``."""
    parts = xla_flags.split()
    extra = [f for f in fs.flags if f.extra and not f.present_in(xla_flags)]
    plain = [f for f in fs.flags if not f.extra and not f.present_in(xla_flags)]
    if extra:
        kv = ",".join(f"{f.name}={f.value}" for f in extra)
        i = next((j for j, p in enumerate(parts) if p.startswith("--xla_backend_extra_options=")), None)
        if i is None:
            parts.append(f"--xla_backend_extra_options={kv}")
        else:
            parts[i] = f"{parts[i]},{kv}"
    parts += [f"--{f.name}={f.value}" for f in plain]
    return " ".join(parts)


def backend_started() -> bool:
    """Whether a JAX backend already runs in this process (then XLA_FLAGS is read already)."""
    xb = sys.modules.get("jax._src.xla_bridge")
    return bool(xb is not None and getattr(xb, "backends_are_initialized", lambda: False)())


def apply() -> dict:
    """Choose the flag set and append it to ``XLA_FLAGS`` (once per process); returns :func:`record`."""
    if _APPLIED:
        return record()
    before = os.environ.get("XLA_FLAGS", "")
    fs = resolve()
    if backend_started():
        _APPLIED.update(set=None, reason="a JAX backend was running before mfacjax was imported")
    else:
        os.environ["XLA_FLAGS"] = compose(before, fs)
        _APPLIED.update(set=fs.name, reason=f"{ENV}={os.environ.get(ENV, 'auto')}")
    _APPLIED["user_xla_flags"] = before
    return record()


def record() -> dict:
    """What every result records: the applied set (``None`` if not applied), why, the user's own
    ``XLA_FLAGS`` and the effective ``XLA_FLAGS``, the ISA."""
    return {"set": _APPLIED.get("set"), "reason": _APPLIED.get("reason", "not applied"),
            "user_xla_flags": _APPLIED.get("user_xla_flags", ""), "xla_flags": os.environ.get("XLA_FLAGS", ""),
            "simd": _host.simd()}
