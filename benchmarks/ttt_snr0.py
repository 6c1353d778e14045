"""``mfacjax tune --scenario benchmark --replicates 5 --restarts 1 --budget 15`` with the
gradient's SNR seed growth off (``SearchConfig.snr_min = 0``; the CLI has no option for it), all
else as the CLI builds it: tuning/benchmark_ttt_r1_snr0 (docs/tuning.md "Time to target").

    PYTHONPATH=. python benchmarks/ttt_snr0.py [OUT]
"""

import sys
from pathlib import Path

from mfacjax.studies import tune as T
from mfacjax.tuning import search as S

out = Path(sys.argv[1] if len(sys.argv) > 1 else "tuning/benchmark_ttt_r1_snr0")
prob = T.problem("benchmark")
d = prob.scenario.tuning
cfg = S.SearchConfig(
    budget_s=15.0,
    seeds=d.seeds,
    validation_seeds=d.validation_seeds,
    seed=0,
    restarts=1,
    design="sobol",
    learning_rate=d.lr,
    grad_mode=d.grad_mode,
    curriculum=tuple(k for k in d.curriculum if k < prob.steps),
    snr_min=0.0,
)
summary = T.run(prob, T.default_paths(prob), cfg, S.METHODS, test_seeds=d.test_seeds, out=out, replicates=5, starts=0,
                cmd="PYTHONPATH=. python benchmarks/ttt_snr0.py " + str(out))
print(T.table(summary))
