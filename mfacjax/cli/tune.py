"""``mfacjax tune``: a scenario's gains (its tuning defaults, the controller's declared paths, or
``--paths``) tuned by gradient, random search and CMA-ES at an equal budget (``--budget`` seconds and/or
``--iterations`` per method), then evaluated on
the same held-out seeds; ``DIR/tune.{json,npz}``, ``DIR/gains.json``."""

from __future__ import annotations

import argparse

from mfacjax.cli import _args as A

#: = mfacjax.tuning.gradients.GRAD_MODES, written out so that building the parser imports no JAX
#: (tests/test_tuning_cli.py checks that the two agree)
GRAD_MODES = ("forward", "reverse", "remat", "auto")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default=None, help="controller to tune (default: the scenario's tuning default)")
    p.add_argument(
        "--paths",
        default=None,
        metavar="PATHS",
        help="comma-separated gain paths to tune (default: the controller's, e.g. controller.lam,controller.rho.*)",
    )
    p.add_argument("--method", default=None, metavar="METHODS",
                   help="comma-separated methods, each with the same budget: the names of mfacjax.tuning.search.TABLE "
                        "(gradient, random, cmaes, handoff; handoff: the gradient until its signal-to-noise ratio "
                        "falls below 2, then CMA-ES from its point; default: gradient, random, cmaes)")
    p.add_argument(
        "--budget",
        type=A.finite_float("--budget", 0.0, lo_open=True),
        default=None,
        metavar="SECONDS",
        help="wall-clock seconds per method after its compilation (default: the scenario's, benchmark 30, lv2 150; "
        "with --iterations and no --budget: no wall-clock limit)",
    )
    p.add_argument(
        "--iterations",
        "--steps",
        dest="iterations",
        type=A.int_at_least(1, "--iterations"),
        default=None,
        metavar="N",
        help="at most N iterations per method in all: gradient steps over all restarts and curriculum stages "
        "(split as docs/tuning.md says), random-search batches, CMA-ES generations (--steps: the same; "
        "default: the wall-clock budget decides)",
    )
    p.add_argument("--seeds", type=A.int_at_least(1, "--seeds"), default=None,
                   help="training seeds per iteration, the same for every candidate (benchmark 32, lv2 64)")
    p.add_argument("--validation-seeds", type=A.int_at_least(1, "--validation-seeds"), default=None,
                   help="seeds that choose among a method's candidates (default 64)")
    p.add_argument(
        "--test-seeds", type=A.int_at_least(1, "--test-seeds"), default=None, help="held-out seeds (default 256)"
    )
    p.add_argument(
        "--horizon",
        type=A.int_at_least(2, "--horizon"),
        default=None,
        help="steps K per rollout (benchmark 700, lv2 4200)",
    )
    p.add_argument(
        "--curriculum",
        default=None,
        metavar="K1,K2,...",
        help="shorter training horizons of the gradient before the full one (lv2 1500,3000; 'none': the full horizon "
             "only)",
    )
    p.add_argument(
        "--restarts", type=A.int_at_least(1, "--restarts"), default=None, help="gradient restarts (benchmark 4, lv2 3)"
    )
    p.add_argument("--design", choices=("sobol", "lhs"), default="sobol", help="design of the restarts' starting gains")
    p.add_argument("--popsize", type=A.int_at_least(2, "--popsize"), default=None,
                   help="candidates per random-search batch and CMA-ES generation (default 4 + 3 ln d)")
    p.add_argument(
        "--surrogate",
        type=A.finite_float("--surrogate", 0.0),
        default=0.0,
        metavar="TAU0",
        help="the gradient trains on smooth limits of softness TAU0, annealed geometrically to the exact loop over "
        "80 %% of its budget (mfacjax.tuning.surrogate; 0: the exact loop throughout, the default)",
    )
    p.add_argument("--risk", default="mean", help="mean or cvar:ALPHA, ALPHA in (0, 1)")
    p.add_argument(
        "--lr",
        type=A.finite_float("--lr", 0.0, lo_open=True),
        default=None,
        help="Adam learning rate > 0 (default 0.3)",
    )
    p.add_argument(
        "--grad-mode",
        choices=GRAD_MODES,
        default=None,
        help="gradient mode: forward, reverse (checkpointed steps), remat (checkpointed blocks of steps as well) or "
        "auto (by the number of tuned gains); default forward, docs/tuning.md",
    )
    p.add_argument(
        "--truncate",
        type=A.int_at_least(1, "--truncate"),
        default=None,
        metavar="N",
        help="truncated-horizon gradients, the state's derivatives cut every N steps (default: full horizon)",
    )
    p.add_argument(
        "--robust",
        action="store_true",
        help="train over the scenario's wider robust distribution (benchmark: plant mismatch 15 %%, disturbance "
        "amplitude and noise level drawn per seed) than the held-out test",
    )
    p.add_argument(
        "--replicates",
        type=A.int_at_least(1, "--replicates"),
        default=1,
        metavar="R",
        help="independent tunings per method: replicate r trains on its own seeds and draws its own restarts and "
        "search points (base seed + r * 10007); one validation and one held-out set for all (default 1)",
    )
    p.add_argument(
        "--starts",
        type=A.int_at_least(0, "--starts"),
        default=0,
        metavar="N",
        help="besides the design-rule start (the scenario's gains), N starts drawn in z0 +/- 2.5 (unconstrained "
        "units, seeded by --seed, the same in every replicate); each replicate x start is a run (default 0)",
    )
    p.add_argument(
        "--target",
        type=A.finite_float("--target", 0.0, lo_open=True),
        default=0.02,
        metavar="REL",
        help="time to target: the first second at which a run's best-so-far validation cost is within REL of the "
        "lowest final validation cost of all methods and runs (default 0.02: 2 %%)",
    )
    p.add_argument(
        "--seed",
        type=A.int_at_least(0, "--seed"),
        default=0,
        help="base seed of training, validation, held-out and search keys",
    )
    p.add_argument("--replot", default=None, metavar="DIR",
                   help="redraw the wall-clock and closed-loop figures of a finished run in DIR from its tune.json "
                        "(the closed loop rerun on its held-out seed) and exit; nothing is tuned")
    p.add_argument(
        "--schedule",
        type=A.int_at_least(1, "--schedule"),
        default=None,
        metavar="N",
        help="make every tuned gain a schedule: piecewise-linear in --schedule-var with N knots, each starting "
        "at the constant gain (N = 1: the constant gain; docs/tuning.md, Gain schedules)",
    )
    p.add_argument(
        "--schedule-var",
        default=None,
        metavar="VAR",
        help="the scheduling variable of --schedule: time (every scenario: the step index over the horizon), "
        "or what the scenario provides (lv2: arc_length, curvature, speed; default time)",
    )
    p.add_argument(
        "--resume", action="store_true", help="refused: the equal-budget methods are not resumable (see docs/tuning.md)"
    )
    A.add_common(
        p,
        scenario="benchmark",
        out="results/tune",
        set_help="set a params leaf of the starting point by its dotted path (repeatable), e.g. controller.pg.mu=0.5",
    )


def _curriculum(parser: argparse.ArgumentParser, text: str | None, default: tuple[int, ...]) -> tuple[int, ...]:
    if text is None:
        return tuple(default)
    if text.strip().lower() == "none":
        return ()
    try:
        ks = tuple(int(t) for t in text.split(","))
    except ValueError:
        ks = ()
    if not ks or any(k < 2 for k in ks) or list(ks) != sorted(set(ks)):
        parser.error(f"--curriculum must be increasing horizons >= 2 steps (e.g. 1500,3000) or 'none', got {text!r}")
    return ks


def run(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    if args.replot is not None:
        from pathlib import Path

        from mfacjax.studies import tune as T

        if not (Path(args.replot) / "tune.json").is_file():
            parser.error(f"--replot: no tune.json in {args.replot!r}")
        try:
            for f in T.replot(args.replot):
                print(f)
        except ValueError as exc:
            parser.error(f"--replot: {exc}")
        return 0
    out = A.check_out_dir(parser, args.out)
    A.set_dtype(args)
    from mfacjax import tuning
    from mfacjax.studies import tune as T
    from mfacjax.tuning import search as S

    try:
        methods = S.parse_methods(args.method)
    except ValueError as exc:
        parser.error(f"--{exc}")
    try:
        S.check_available(methods)
    except ImportError as exc:
        parser.error(str(exc))
    if args.resume:
        parser.error(
            "--resume: the equal-budget methods keep no checkpoint (and under a wall-clock --budget their "
            "iterations depend on the machine's speed); rerun it, or resume a step-counted run with "
            "mfacjax.tuning.train"
        )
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
    cur = _curriculum(parser, args.curriculum, d.curriculum)
    ov = A.overrides(parser, args, sc, (ctrl,), steps=args.horizon)
    try:
        prob = T.problem(args.scenario, horizon=args.horizon, risk=args.risk, dtype=args.dtype, robust=args.robust,
                         truncate=args.truncate, controller=ctrl, overrides=ov, options=A.factory_options(parser))
    except ValueError as exc:
        parser.error(str(exc))
    gains = tuple(g.strip() for g in args.paths.split(",")) if args.paths else T.default_paths(prob)
    try:
        tuning.unconstrain(prob.params, gains)
    except ValueError as exc:
        parser.error(f"--paths: {exc}")
    if args.schedule_var is not None and args.schedule is None:
        parser.error("--schedule-var needs --schedule N (the number of knots)")
    if args.schedule is not None:
        try:
            prob = T.schedule_problem(prob, gains, args.schedule, args.schedule_var or "time")
        except ValueError as exc:
            parser.error(str(exc))
    cur = tuple(k for k in cur if k < prob.steps)
    # an iteration budget alone is the budget; the scenario's seconds apply only when neither is given
    budget_s = args.budget if args.budget is not None else (None if args.iterations is not None else d.budget_s)
    config = S.SearchConfig(
        budget_s=budget_s,
        seeds=args.seeds or d.seeds,
        validation_seeds=args.validation_seeds or d.validation_seeds,
        seed=args.seed,
        max_iters=args.iterations,
        restarts=args.restarts or d.restarts,
        design=args.design,
        learning_rate=args.lr or d.lr,
        grad_mode=args.grad_mode or d.grad_mode,
        curriculum=cur,
        popsize=args.popsize,
    )
    anneal = None
    if args.surrogate > 0:
        from mfacjax.tuning.surrogate import Anneal

        anneal = Anneal(args.surrogate, "geometric", final_fraction=0.2)
    res = T.run(prob, gains, config, methods, test_seeds=args.test_seeds or d.test_seeds, plot=not args.no_plot,
                anneal=anneal, replicates=args.replicates, starts=args.starts, target=args.target)
    paths = res.save(out)  # tune.json once, before the figures (a figure that fails loses no result)
    print(f"tune: wrote {', '.join(str(p) for p in paths.values())}")
    print(res.table())
    return 0
