"""``mfacjax tune``: gradient tuning of a scenario's gains (its tuning defaults, or ``--paths``),
held-out evaluation, random search at equal budget; ``DIR/tune.{json,npz}``, ``DIR/gains.json``."""

from __future__ import annotations

import argparse

from mfacjax.cli import _args as A


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default=None, help="controller to tune (default: the scenario's tuning default)")
    p.add_argument("--paths", default=None, metavar="PATHS",
                   help="comma-separated gain paths to tune (default: the scenario's, e.g. controller.lam,controller.rho.*)")
    p.add_argument("--steps", type=A.int_at_least(1, "--steps"), default=None, help="optimizer steps (default 50)")
    p.add_argument("--seeds", type=A.int_at_least(1, "--seeds"), default=None, help="training seeds per step (benchmark 32, lv2 8)")
    p.add_argument("--test-seeds", type=A.int_at_least(1, "--test-seeds"), default=None, help="held-out seeds (benchmark 256, lv2 16)")
    p.add_argument("--horizon", type=A.int_at_least(2, "--horizon"), default=None, help="steps K per rollout (benchmark 700, lv2 1500)")
    p.add_argument("--risk", default="mean", help="mean or cvar:ALPHA, ALPHA in (0, 1)")
    p.add_argument("--lr", type=A.finite_float("--lr", 0.0, lo_open=True), default=None, help="Adam learning rate > 0 (default 0.3)")
    p.add_argument("--grad-mode", choices=("forward", "reverse"), default=None,
                   help="gradient mode (default forward: measured faster for these gains, docs/tuning.md)")
    p.add_argument("--truncate", type=A.int_at_least(1, "--truncate"), default=None, metavar="N",
                   help="truncated-horizon gradients, the state's derivatives cut every N steps (default: full horizon)")
    p.add_argument("--robust", action="store_true",
                   help="train over the scenario's wider robust distribution (benchmark: plant mismatch 15 %%, disturbance "
                        "amplitude and noise level drawn per seed) than the held-out test")
    p.add_argument("--fixed-seeds", action="store_true", help="one fixed training seed set (default: fresh seeds every step)")
    p.add_argument("--patience", type=A.int_at_least(0, "--patience"), default=0, help="early stop after N steps without improvement (0: off)")
    p.add_argument("--checkpoint-every", type=A.int_at_least(1, "--checkpoint-every"), default=5, help="checkpoint every N steps (default 5)")
    p.add_argument("--seed", type=A.int_at_least(0, "--seed"), default=0, help="base seed of training, held-out and search keys")
    p.add_argument("--resume", action="store_true", help="continue the run checkpointed in DIR")
    A.add_common(p, scenario="benchmark", out="results/tune",
                 set_help="set a params leaf of the starting point by its dotted path (repeatable), e.g. controller.pg.mu=0.5")


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    out = A.check_out_dir(parser, args.out)
    A.set_dtype(args)
    from mfacjax import tuning
    from mfacjax.studies import tune as T

    sc = A.scenario_of(parser, args.scenario)
    d = sc.tuning
    if d is None:
        parser.error(f"--scenario {sc.name!r} declares no tuning defaults (Scenario.tuning)")
    try:
        tuning.parse_risk(args.risk)
    except ValueError as exc:
        parser.error(f"--risk: {exc}")
    if args.robust and d.robust_perturbation is None:
        parser.error(f"--robust: scenario {sc.name!r} declares no robust training distribution")
    ctrl = args.controller or d.controller or sc.defaults[0]
    if ctrl not in sc.controller_names:
        parser.error(f"--controller must be one of {sc.controller_names}, got {ctrl!r}")
    ov = A.overrides(parser, args, sc, (ctrl,), steps=args.horizon)
    try:
        prob = T.problem(sc, horizon=args.horizon, risk=args.risk, dtype=args.dtype, robust=args.robust, truncate=args.truncate,
                         controller=ctrl, overrides=ov)
    except ValueError as exc:
        parser.error(str(exc))
    gains = tuple(g.strip() for g in args.paths.split(",")) if args.paths else T.default_paths(prob)
    try:
        tuning.unconstrain(prob.params, gains)
    except ValueError as exc:
        parser.error(f"--paths: {exc}")
    if args.resume and not (out / "tune_checkpoint.npz").exists():
        parser.error(f"--resume: no checkpoint {str(out / 'tune_checkpoint.npz')!r}")
    config = tuning.TrainConfig(steps=args.steps or d.steps, learning_rate=args.lr or d.lr, seeds=args.seeds or d.seeds,
                                seed=args.seed, fresh_seeds=not args.fixed_seeds, grad_mode=args.grad_mode or d.grad_mode,
                                patience=args.patience, checkpoint_every=args.checkpoint_every)
    summary = T.run(prob, gains, config, test_seeds=args.test_seeds or d.test_seeds, out=out, resume=args.resume,
                    progress=True, plot=not args.no_plot)
    print(T.table(summary))
    return 0
