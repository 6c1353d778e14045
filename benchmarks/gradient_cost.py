"""The price of one gradient step *inside the tuner* (``mfacjax.tuning.search``), at the full
horizon, against one batched forward evaluation on the same seeds (docs/tuning.md, "The gradient
step's price and step rule").

For each case (a scenario's tuning problem, its gains, ``B`` seeds, the full horizon ``K``) the
tuner's own compiled calls are timed, interleaved, as medians of ``--repeats`` calls after one
warm-up call each (wall clock; CPU time of the process beside it):

* ``forward_eval``: :meth:`Engine.batch` with one candidate: the loss at ``z₀`` on ``B`` seeds
  (what every ratio is relative to);
* ``adam_step``: the shipped step rule's compiled update (:func:`mfacjax.tuning.gradient_step`,
  Adam, forward mode with the tuner's seed chunk ``forward_chunk``): what one step cost before;
* ``grad_<mode>``: :meth:`Engine.gradient_fn` (value, gradient and per-seed contributions) in
  forward, reverse (checkpointed steps) and remat (checkpointed blocks of steps as well) mode;
* ``line_batch``: :meth:`Engine.line_batch` with ``line_steps + 1 = 9`` candidates × the same
  ``B`` seeds (the line search of one step);
* ``line_step_<mode>``: ``grad_<mode> + line_batch``: one step of the line-search rule.

Cases: ``benchmark-4`` (the benchmark scenario's tuning problem, FFDL(3,3), K = 700, 32 seeds,
its 4 default gains λ, ρ (one shared), μ, η), ``benchmark-8`` (the same with 8 gains: λ, ρ₁…ρ₆,
μ), ``lv2`` (the Lv.2 IESO-FFDL autopilot from its design gains, K = 4200 or ``--lv2-steps``,
16 seeds, its 8 default gains), ``wide-N`` (synthetic many gains: the benchmark loss with λ
driven by a vector of N reals, ``λ = λ₀ exp(mean w)``: the simulation is the benchmark's, the
number of tuned reals N; reverse and remat modes, forward for N ≤ 32).

    python benchmarks/gradient_cost.py --out benchmarks/results/gradient_cost.json
    python benchmarks/gradient_cost.py --cases benchmark-8,wide-64,wide-512 --repeats 5
    python benchmarks/gradient_cost.py --cases lv2 --lv2-steps 2100 --repeats 3
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from closed_loop import machine_info  # noqa: E402


class Wide(NamedTuple):
    """Synthetic params: the loop's params and a vector ``w`` of N unbounded reals."""

    loop: Any
    w: Any

    def constraints(self) -> dict:
        from mfacjax.constraints import Interval

        return {"w": Interval()}


@dataclasses.dataclass(frozen=True)
class WideLoss:
    """The benchmark loss of ``Wide`` params: the loop's λ set to ``λ₀ · exp(mean(w))``."""

    base: Any
    lam0: float = 1.0
    chunk_size: int | None = None

    @property
    def objective(self) -> Any:
        return self.base.objective

    def _params(self, p: Wide) -> Any:
        c = p.loop.controller
        lam = jnp.asarray(self.lam0, c.lam.dtype) * jnp.exp(jnp.mean(p.w)).astype(c.lam.dtype)
        return p.loop._replace(controller=c._replace(lam=lam))

    def per_seed(self, p: Wide, keys: Any, xs: Any, *, checkpoint: Any = False) -> Any:
        return dataclasses.replace(self.base, chunk_size=self.chunk_size).per_seed(
            self._params(p), keys, xs, checkpoint=checkpoint
        )

    def __call__(self, p: Wide, keys: Any, xs: Any, *, checkpoint: Any = False) -> Any:
        return self.objective.reduce(self.per_seed(p, keys, xs, checkpoint=checkpoint))


def case(name: str, seeds: int | None, lv2_steps: int | None = None) -> tuple[Any, list[str], int]:
    """``(Engine, gains, B)`` of a case."""
    from mfacjax.studies import tune as T
    from mfacjax.tuning import search as S

    if name == "lv2":
        prob = T.problem("mfacjax.scenarios.lv2:lv2_design", controller="ieso_ffdl", horizon=lv2_steps)
        gains = list(T.default_paths(prob))
        B = seeds or 16
    else:
        prob = T.problem("benchmark")
        gains = (
            list(T.default_paths(prob))
            if name == "benchmark-4"
            else ["controller.lam", "controller.rho", "controller.pg.mu"]
        )
        B = seeds or 32
    cfg = S.SearchConfig(seeds=B, validation_seeds=B, budget_s=None, max_iters=1, restarts=1)
    if name.startswith("wide-"):
        n = int(name.split("-", 1)[1])
        p = Wide(prob.params, jnp.zeros((n,), prob.dtype))
        eng = S.Engine(
            WideLoss(prob.training), p, prob.xs_at, prob.steps, ["w"], cfg, validation_loss=WideLoss(prob.loss)
        )
        return eng, ["w"], B
    return S.Engine(prob.training, prob.params, prob.xs_at, prob.steps, gains, cfg, validation_loss=prob.loss), gains, B


def adam_step(eng: Any) -> Any:
    """The shipped rule's update (search.gradient with step_rule="adam"), compiled."""
    import optax

    from mfacjax.tuning.gradients import forward_chunk, seed_chunk
    from mfacjax.tuning.optimize import constrain, gradient_step, project

    cfg = eng.config
    loss = eng.gradient_loss
    if getattr(loss, "chunk_size", 0) is None:
        loss = dataclasses.replace(loss, chunk_size=seed_chunk(cfg.seeds, forward_chunk(eng.d, eng.dtype)))
    opt = optax.chain(
        optax.clip_by_global_norm(cfg.clip_norm), optax.inject_hyperparams(optax.adam)(learning_rate=cfg.learning_rate)
    )
    base = eng.params
    step = gradient_step(opt, lambda zz, keys, p, x: loss(constrain(zz, p), keys, x, checkpoint=False), "forward",
                         lambda zz: project(zz, base))
    z = project(eng.unravel(jnp.asarray(eng.z0, eng.dtype)), base)
    with jax.numpy_dtype_promotion("standard"):
        st = opt.init(z)
    c, dt = eng._compile(("adam-bench",), step, z, st, eng.keys(0), eng.params, eng.xs(eng.K))
    return (lambda: c(z, st, eng.keys(0), eng.params, eng.xs(eng.K))), dt


def measure(name: str, repeats: int, seeds: int | None, modes: list[str], lv2_steps: int | None = None) -> dict:
    eng, gains, B = case(name, seeds, lv2_steps)
    load_before = list(os.getloadavg())
    K, d = eng.K, eng.d
    keys = eng.keys(0)
    z = jnp.asarray(eng.z0, eng.dtype)
    calls: dict[str, Any] = {}
    compile_s: dict[str, float] = {}
    f1, compile_s["forward_eval"] = eng.batch(1, K)
    calls["forward_eval"] = lambda: f1(eng.z0[None, :], keys)
    if not name.startswith("wide-"):
        calls["adam_step"], compile_s["adam_step"] = adam_step(eng)
    for m in modes:
        if m == "forward" and name.startswith("wide-") and d > 32:
            continue
        g, compile_s[f"grad_{m}"] = eng.gradient_fn(K, m)
        calls[f"grad_{m}"] = (lambda g=g: g(z, keys, eng.params, eng.xs(K)))
    P = eng.config.line_steps + 1
    lb, compile_s["line_batch"] = eng.line_batch(P, K)
    Z = np.repeat(eng.z0[None, :], P, axis=0)
    calls["line_batch"] = lambda: lb(Z, keys)
    for c in calls.values():  # warm-up
        jax.block_until_ready(c())
    wall: dict[str, list[float]] = {k: [] for k in calls}
    cpu: dict[str, list[float]] = {k: [] for k in calls}
    for _ in range(repeats):
        for k, c in calls.items():
            t0, c0 = time.perf_counter(), time.process_time()
            jax.block_until_ready(c())
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    med = {k: float(np.median(v)) for k, v in wall.items()}
    medc = {k: float(np.median(v)) for k, v in cpu.items()}
    f = med["forward_eval"]
    fc = medc["forward_eval"]
    ratios = {k: v / f for k, v in med.items()}
    ratios_cpu = {k: v / fc for k, v in medc.items()}
    for m in modes:
        if f"grad_{m}" in med:
            ratios[f"line_step_{m}"] = (med[f"grad_{m}"] + med["line_batch"]) / f
            ratios_cpu[f"line_step_{m}"] = (medc[f"grad_{m}"] + medc["line_batch"]) / fc
    out = {
        "case": name,
        "gains": gains,
        "reals": d,
        "seeds": B,
        "horizon": K,
        "repeats": repeats,
        "median_wall_s": med,
        "median_cpu_s": medc,
        "ratio_wall": ratios,
        "ratio_cpu": ratios_cpu,
        "compile_s": compile_s,
        "load_before": load_before,
        "load_after": list(os.getloadavg()),
    }
    print(
        json.dumps(
            {
                "case": name,
                "d": d,
                "B": B,
                "K": K,
                "forward_eval_s": f,
                "ratio_wall": {k: round(v, 2) for k, v in ratios.items()},
                "ratio_cpu": {k: round(v, 2) for k, v in ratios_cpu.items()},
                "load": os.getloadavg()[0],
            }
        ),
        flush=True,
    )
    return out


def lscpu() -> dict:
    """Model, cores and caches as ``lscpu`` reports them."""
    import subprocess

    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return {}
    keep = ("Model name", "CPU(s)", "Thread(s) per core", "Core(s) per socket", "L2 cache", "L3 cache", "CPU max MHz",
            "Hypervisor vendor")
    out = {}
    for line in text.splitlines():
        k, _, v = line.partition(":")
        if k.strip() in keep:
            out[k.strip()] = v.strip()
    return out


def alignment(name: str, taus: list[float], seeds: int | None, lv2_steps: int | None, mode: str) -> dict:
    """The alignment check of the line-search rule (search._line_gradient) for the smooth
    surrogate: the cosine between the surrogate's gradient (``training_params`` at τ, the corridor
    barrier in the objective) and the exact gradient, both at the initial gains on the keys of
    iteration 0 at the full horizon, for each τ (one compiled call each: τ is a traced leaf)."""
    from mfacjax.studies import tune as T
    from mfacjax.tuning import search as S
    from mfacjax.tuning import surrogate
    from mfacjax.tuning.surrogate import Anneal

    eng0, gains, B = case(name, seeds, lv2_steps)
    prob = T.problem("mfacjax.scenarios.lv2:lv2_design", controller="ieso_ffdl", horizon=lv2_steps) if name == "lv2" \
        else T.problem("benchmark")
    eng = T.engine(prob, gains, eng0.config, anneal=Anneal(max(taus), "geometric", final_fraction=0.2))
    K = eng.K
    z = jnp.asarray(eng.z0, eng.dtype)
    keys = eng.keys(0)
    exact, _ = eng.gradient_fn(K, mode, exact=True)
    sur, _ = eng.gradient_fn(K, mode)
    ref = np.asarray(exact(z, keys, eng.params, eng.xs(K))[1], np.float64)
    rows = []
    for tau in taus:
        g = np.asarray(sur(z, keys, surrogate.training_params(eng.params, tau), eng.xs(K))[1], np.float64)
        c = S._cosine(g, ref)
        rows.append({"tau": tau, "cosine": c, "kept": bool(c >= eng.config.min_alignment),
                     "norm_ratio": float(np.linalg.norm(g) / np.linalg.norm(ref))})
        print(json.dumps({"alignment": name, **rows[-1], "load": os.getloadavg()[0]}), flush=True)
    return {"case": name, "horizon": K, "seeds": B, "mode": mode, "min_alignment": eng.config.min_alignment,
            "rows": rows, "load_after": list(os.getloadavg())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="benchmark-4,benchmark-8,wide-8,wide-64,wide-512,lv2")
    ap.add_argument("--lv2-steps", type=int, default=None, help="the Lv.2 horizon (default: the mission's 4200 steps)")
    ap.add_argument("--modes", default="forward,reverse,remat")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seeds", type=int, default=None, help="seeds per call (default: benchmark 32, lv2 16)")
    ap.add_argument("--out", default="benchmarks/results/gradient_cost.json")
    ap.add_argument(
        "--taus",
        default="",
        help="also the surrogate's alignment check at these τ (comma-separated), on --alignment-case",
    )
    ap.add_argument("--alignment-case", default="lv2")
    a = ap.parse_args(argv)
    res = {
        "machine": {
            **machine_info(),
            "lscpu": lscpu(),
            "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
            "jax": jax.__version__,
            "load_average_at_start": list(os.getloadavg()),
        },
        "command": " ".join(["python", "benchmarks/gradient_cost.py", *(argv if argv is not None else sys.argv[1:])]),
        "cases": [],
    }
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for name in [c for c in a.cases.split(",") if c.strip()]:
        res["cases"].append(measure(name.strip(), a.repeats, a.seeds, a.modes.split(","), a.lv2_steps))
        res["machine"]["load_average_at_end"] = list(os.getloadavg())
        out.write_text(json.dumps(res, indent=1))
    if a.taus:
        res["alignment"] = alignment(
            a.alignment_case, [float(t) for t in a.taus.split(",")], a.seeds, a.lv2_steps, "forward"
        )
        res["machine"]["load_average_at_end"] = list(os.getloadavg())
        out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
