"""The line-search gradient with and without its SNR seed growth on the benchmark (docs/tuning.md
"Time to target"): 5 replicates x 15 s, restarts 1, the two variants alternating per replicate.
Writes benchmarks/results/gradient_endgame.json.  PYTHONPATH=. python benchmarks/gradient_endgame.py"""
import dataclasses, os, time, json
from mfacjax.studies import tune as T
from mfacjax.tuning import search as S, replicates as RP
prob = T.problem("benchmark")
d = prob.scenario.tuning
base = S.SearchConfig(budget_s=15.0, seeds=d.seeds, validation_seeds=d.validation_seeds, seed=0, restarts=1, learning_rate=d.lr, grad_mode=d.grad_mode)
out = []
eng0 = None
for r in range(5):
    for variant, kw in (("snr_min=0 (no seed growth)", {"snr_min": 0.0}), ("default (snr_min=2, max_seed_factor=8)", {})):
        cfg = dataclasses.replace(base, seed=RP.replicate_seed(0, r), **kw)
        eng = T.engine(prob, T.default_paths(prob), cfg, share=eng0)
        if eng0 is None: eng0 = eng
        l0 = os.getloadavg()
        g = S.gradient(eng)
        rec = {"variant": variant, "replicate": r, "validation_cost": g.validation_cost, "iterations": g.iterations, "wall_s": g.wall_s,
               "load": l0, "seeds_last": g.history["seeds"][-1]}
        print(json.dumps(rec), flush=True); out.append(rec)
json.dump(out, open("benchmarks/results/gradient_endgame.json", "w"))
