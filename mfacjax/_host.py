"""The machine a result was made on: CPU model, vector ISA, cores, memory, load.

Read from ``/proc`` (Linux) without importing JAX, so that :mod:`mfacjax._xla_flags` can choose
its flags before the backend starts. Every benchmark JSON and every study result records
:func:`machine` (the ISA decides which XLA flags were applied and what a throughput means: the
same VM name has been an AVX2 EPYC and an AVX-512 Zen 5).
"""

from __future__ import annotations

import functools
import os
import platform

#: widest vector unit → its width [bits] (what XLA:CPU's and numba's LLVM can target)
SIMD_WIDTH_BITS = {"avx512f": 512, "avx2": 256, "avx": 256, "sse2": 128}


@functools.lru_cache(maxsize=1)
def cpu_flags() -> frozenset[str]:
    """The CPU's feature flags (``/proc/cpuinfo``; empty where it cannot be read)."""
    try:
        with open("/proc/cpuinfo") as f:
            line = next((ln for ln in f if ln.startswith("flags")), "")
    except OSError:
        return frozenset()
    return frozenset(line.split(":", 1)[-1].split())


def simd() -> str:
    """The widest vector ISA the CPU reports: ``"avx512f"``, ``"avx2"``, ``"avx"`` or ``"sse2"``."""
    fl = cpu_flags()
    return next((isa for isa in ("avx512f", "avx2", "avx") if isa in fl), "sse2")


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict:
    """Platform, CPU model, ISA, cores (present and allowed), memory [GiB] and the load average now."""
    isa = simd()
    info = {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_model": cpu_model(),
        "simd": isa,
        "simd_width_bits": SIMD_WIDTH_BITS[isa],
        "avx512f": "avx512f" in cpu_flags(),
        "avx2": "avx2" in cpu_flags(),
        "cpu_count": os.cpu_count(),
        "cpus_allowed": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
    try:
        with open("/proc/meminfo") as f:
            info["mem_total_gib"] = round(int(f.readline().split()[1]) / 2**20, 1)
    except OSError:
        pass
    return info
