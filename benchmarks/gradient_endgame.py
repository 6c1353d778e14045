"""The line-search gradient with and without its SNR seed growth on the benchmark (docs/tuning.md,
"Time to target"): 5 replicates x 15 s, restarts 1, the two variants alternating per replicate
(so both see the same load). Writes ``benchmarks/results/gradient_endgame.json`` (the runs, the
machine, the XLA flags, the versions).

    python benchmarks/gradient_endgame.py
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from mfacjax import _host, _io, _xla_flags  # noqa: E402  (before JAX starts: the flags apply)
from mfacjax.studies import tune as T  # noqa: E402
from mfacjax.tuning import replicates as RP  # noqa: E402
from mfacjax.tuning import search as S  # noqa: E402

VARIANTS = (("snr_min=0 (no seed growth)", {"snr_min": 0.0}), ("default (snr_min=2, max_seed_factor=8)", {}))


def main() -> int:
    prob = T.problem("benchmark")
    d = prob.scenario.tuning
    base = S.SearchConfig(budget_s=15.0, seeds=d.seeds, validation_seeds=d.validation_seeds, seed=0, restarts=1,
                          learning_rate=d.lr, grad_mode=d.grad_mode)
    runs, eng0 = [], None
    for r in range(5):
        for variant, kw in VARIANTS:
            cfg = dataclasses.replace(base, seed=RP.replicate_seed(0, r), **kw)
            eng = T.engine(prob, T.default_paths(prob), cfg, share=eng0)
            eng0 = eng0 or eng
            load = os.getloadavg()
            g = S.gradient(eng)
            rec = {"variant": variant, "replicate": r, "validation_cost": g.validation_cost, "iterations": g.iterations,
                   "wall_s": g.wall_s, "load": load, "seeds_last": g.history["seeds"][-1]}
            print(json.dumps(rec), flush=True)
            runs.append(rec)
    _io.write_json(
        os.path.join(HERE, "results", "gradient_endgame.json"),
        {
            "command": "python benchmarks/gradient_endgame.py",
            "machine": _host.machine(),
            "xla": _xla_flags.record(),
            "versions": _io.versions(),
            "runs": runs,
        },
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
