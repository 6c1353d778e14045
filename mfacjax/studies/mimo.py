"""The MIMO study (docs/mimo.md; ``mfacjax reproduce mimo``): every MIMO MFAC scheme of scenario
``mimo`` and, on the same seeds, its decentralised SISO twin (one loop per output/input pair,
:func:`mfacjax.scenarios.mimo.decentralized_setup`). MIMO and decentralised runs with the same
seed see the same noise (both draw ``rng.normals(rng.stream(key), k, 2)``).

Results: ``DIR/mimo.json`` (:class:`MimoRecord` plus its ``definitions``), ``DIR/mimo.npz``
(:class:`MimoArrays` by tree path: ``y_ref``, ``<scheme>/{y,u,phi,pivot,b1,b2,alpha,status,k_fail}``,
``<scheme>/metrics/<metric>``, ``decentralized/<scheme>/{y,u,status}``,
``decentralized/<scheme>/metrics/<metric>``), ``DIR/mimo.png``; ``StudyResult.load(dir)`` reads
them back typed.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import jax
import numpy as np

from mfacjax._io import command, versions
from mfacjax.metrics import METRIC_DEFINITIONS, PG_METRIC_DEFINITIONS
from mfacjax.scenarios import MimoOptions, Scenario, options_of
from mfacjax.scenarios.mimo import MIMO_GAINS, decentralized_setup, siso_gains
from mfacjax.sim import SaveAt, seed_keys, simulate, summarize_metrics
from mfacjax.studies.paper import check_sizes
from mfacjax.studies.result import Definition, StudyResult, as_json, definitions, register, unflatten
from mfacjax.studies.settings import Overrides, controller_setups


def _mimo_traj(o):
    return (o.y, o.u, o.Phi, o.y_next)


def _dec_traj(o):
    return (o.y, o.y_next, {n: c.u for n, c in o.channel.items()})


# --------------------------------------------------------------------------- arrays (mimo.npz)
class SchemeArrays(NamedTuple):
    """One MIMO scheme over N seeds (K steps, m outputs, L = Ly + Lu): ``status`` (N,) int (0 =
    valid, else the failure code), ``k_fail`` (N,) int (the step a run failed at; a large sentinel
    for a valid one), ``pivot`` () int (first column of Φ̂'s pivot block, the coefficient of Δu(k)),
    the reset bounds ``b1``, ``b2``, ``alpha`` () (|off-diagonal| ≤ b1, diagonal in [b2, α b2]),
    ``metrics`` (the loop's metric name, ``y1_rmse``, ``y2_iae``, … → (N,)); with ``record="full"``
    also ``y`` (N, K+1, m) the outputs y(0…K), ``u`` (N, K, m) the inputs, ``phi`` (N, K, m, mL) Φ̂(k)
    (``None``: not recorded)."""

    status: np.ndarray
    k_fail: np.ndarray
    pivot: np.ndarray
    b1: np.ndarray
    b2: np.ndarray
    alpha: np.ndarray
    metrics: dict[str, np.ndarray]
    y: np.ndarray | None = None
    u: np.ndarray | None = None
    phi: np.ndarray | None = None


class TwinArrays(NamedTuple):
    """The decentralised SISO twin of one scheme (one loop per output/input pair): ``status`` (N,),
    ``metrics`` (name → (N,)), with ``record="full"`` ``y`` (N, K+1, m) and ``u`` (N, K, m)."""

    status: np.ndarray
    metrics: dict[str, np.ndarray]
    y: np.ndarray | None = None
    u: np.ndarray | None = None


_DEC = "decentralized"  # the NPZ subtree (and JSON field) of the SISO twins
_Y_REF = "y_ref"  # the NPZ key of the reference


class MimoArrays(NamedTuple):
    """``mimo.npz``: ``y_ref`` (K+1, m) the reference y*(0…K); ``schemes`` (name →
    :class:`SchemeArrays`, in the order they ran); ``decentralized`` (name → :class:`TwinArrays`;
    empty when the option is off)."""

    y_ref: np.ndarray
    schemes: dict[str, SchemeArrays]
    decentralized: dict[str, TwinArrays]

    def tree(self) -> dict[str, Any]:
        """The NPZ tree: the schemes (arms) at the top level, beside ``decentralized`` and ``y_ref``."""
        tree: dict[str, Any] = {**self.schemes, _Y_REF: self.y_ref}
        if self.decentralized:
            tree[_DEC] = self.decentralized
        return tree

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> "MimoArrays":
        """The typed arrays of a saved ``mimo.npz`` (its tree paths)."""
        t = unflatten(arrays)
        y_ref = t.pop(_Y_REF)
        dec = {s: TwinArrays(**a) for s, a in t.pop(_DEC, {}).items()}
        return cls(y_ref, {s: SchemeArrays(**a) for s, a in t.items()}, dec)


# --------------------------------------------------------------------------- record (mimo.json)
class SchemeSummary(NamedTuple):
    """One scheme (or its decentralised twin) in ``mimo.json``: ``controller`` — its gains
    (``name``, ``Ly``, ``Lu``, ``lambda``, ``rho`` per window element, ``mu``, ``eta``, and for MIMO
    ``m``, ``b1``, ``b2``, ``alpha``, ``Phi1`` (m × mL), the limits ``u_min``, ``u_max``,
    ``du_max``; for the twin ``per_channel``, ``epsilon``, ``phi_p1``); ``metrics`` — per output
    ``y<i>`` its metrics (``rmse``, ``iae``, …: mean, std, quantiles over the valid seeds, output
    units), and the run's ``seeds``, ``failed`` and failures by status."""

    controller: dict[str, Any]
    metrics: dict[str, Any]


class MimoNoise(NamedTuple):
    """The measurement noise of the MIMO study: ``std`` (per output, output units) and ``kind``."""

    std: float
    kind: str


class MimoConfig(NamedTuple):
    """What the MIMO study records of its run (``config`` of ``mimo.json``, beside the scenario's
    own description, :meth:`~mfacjax.scenarios.Scenario.describe`, in the same object): ``plant``
    (the plant and its source), ``steps`` K, ``seeds`` N, ``seed`` (the base seed), ``noise``
    (:class:`MimoNoise`), ``y_bound`` (|y_i| beyond it: diverged, output units), ``dtype``,
    ``record`` (``full`` or ``metrics``), ``settings`` (the ``--set`` lines),
    ``metric_definitions``, ``params`` (every leaf by path, per scheme), ``command``, ``versions``."""

    plant: Any
    steps: int
    seeds: int
    seed: int
    noise: MimoNoise
    y_bound: float
    dtype: str
    record: str
    settings: list[str]
    metric_definitions: dict[str, str]
    params: dict[str, Any]
    command: str
    versions: dict[str, Any]


class MimoRecord(NamedTuple):
    """``mimo.json``: ``study`` (the scenario's name), ``config`` (plant, horizon, seeds, noise,
    bound, dtype, record, settings, metric definitions, params, command, versions), ``schemes``
    (name → :class:`SchemeSummary`) and ``decentralized`` (name → :class:`SchemeSummary` of the
    SISO twin; ``None``: the option is off)."""

    study: str
    config: dict[str, Any]
    schemes: dict[str, SchemeSummary]
    decentralized: dict[str, SchemeSummary] | None = None

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> "MimoRecord":
        """The typed record of a saved ``mimo.json`` (its ``definitions`` are the table's)."""
        rows = lambda g: None if g is None else {s: SchemeSummary(**r) for s, r in g.items()}  # noqa: E731
        return cls(d["study"], d["config"], rows(d["schemes"]), rows(d.get(_DEC)))


#: field → meaning and units of ``mimo.json`` (written beside the record)
DEFINITIONS: dict[str, Definition] = definitions(
    MimoRecord,
    study=Definition("the scenario's name"),
    config=Definition("the configuration: plant and its source, steps, seeds, noise, y_bound, dtype, record, settings, "
                      "metric definitions, params, command, versions"),
    schemes=Definition("per MIMO scheme: its gains (controller) and per output its metrics over the valid seeds",
                       "output units"),
    decentralized=Definition("per scheme its decentralised SISO twin, the same layout (null: not run)", "output units"),
)


def _per_output(summary: dict[str, Any], names: tuple[str, ...]) -> dict[str, Any]:
    """``summarize_metrics`` of ``y1_rmse, …`` regrouped as ``{"y1": {"rmse": …}, …}`` (the
    failure counts stay at the top: a run fails as a whole)."""
    out: dict[str, Any] = {n: {} for n in names}
    rest: dict[str, Any] = {}
    for key, v in summary.items():
        head, _, metric = key.partition("_")
        if head in out and metric:
            out[head][metric] = v
        else:
            rest[key] = v
    return {**out, **rest}


def _mimo_gains(c: Any, cp: Any) -> dict[str, Any]:
    """The record of a MIMO controller ``c`` with its params ``cp``: the scenario's gains
    (:data:`~mfacjax.scenarios.mimo.MIMO_GAINS`), Φ̂(1) with the pivot block set, the limits."""
    g = MIMO_GAINS
    Phi1 = np.zeros((c.m, c.m * c.L))
    Phi1[:, c.pivot : c.pivot + c.m] = g["Phi_p1"]
    lim = cp.limits
    # "lambda" is a Python keyword: the one field given by a string
    return dict(
        name=c.name,
        m=c.m,
        Ly=c.Ly,
        Lu=c.Lu,
        **{"lambda": g["lam"]},
        rho=[g["rho"]] * c.L,
        mu=g["mu"],
        eta=g["eta"],
        b1=g["b1"],
        b2=g["b2"],
        alpha=g["alpha"],
        Phi1=Phi1.tolist(),
        u_min=np.asarray(lim.u_min).tolist(),
        u_max=np.asarray(lim.u_max).tolist(),
        du_max=np.asarray(lim.du_max).tolist(),
    )


def _twin_gains(sc_ctrl: Any) -> dict[str, Any]:
    """The record of the decentralised twin (per channel the SISO law with the MIMO gains)."""
    g = siso_gains(MIMO_GAINS)
    return dict(name=sc_ctrl.name, Ly=sc_ctrl.Ly, Lu=sc_ctrl.Lu, per_channel=True, **{"lambda": g["lam"]},
                rho=[g["rho"]] * sc_ctrl.L, mu=g["mu"], eta=g["eta"], epsilon=g["eps"], phi_p1=g["phi_p1"])


# --------------------------------------------------------------------------- the study
def run_mimo(sc: Scenario, *, seeds: int = 5, seed: int = 0, steps: int | None = None, record: str = "full",
             dtype: str = "float32", controllers: tuple[str, ...] | None = None, overrides: Overrides = Overrides(),
             progress=None) -> StudyResult:
    """Every MIMO scheme of ``sc`` and (option ``decentralized``) its decentralised twin: the
    :class:`StudyResult` ``<scenario>`` (record :class:`MimoRecord`, data :class:`MimoArrays`, the
    figure with ``record="full"``)."""
    K = sc.steps if steps is None else steps
    check_sizes(seeds, K, seed, record)
    ctrl = sc.controller_names if controllers is None else tuple(controllers)
    if {_DEC, _Y_REF} & set(ctrl):
        raise ValueError(f"controllers: a scheme must not be named {_DEC!r} or {_Y_REF!r} (NPZ subtrees)")
    keys = seed_keys(seed, seeds)
    save = record == "full"
    opt = options_of(sc, MimoOptions)
    noise_std = float(opt.noise_std)
    arms: dict[str, SchemeArrays] = {}
    twins: dict[str, TwinArrays] = {}
    schemes: dict[str, SchemeSummary] = {}
    dec: dict[str, SchemeSummary] = {}
    recorded: dict[str, Any] = {}
    for key, loop, params, xs, rec in controller_setups(sc, ctrl, K, dtype, overrides):
        recorded[key] = rec
        c = loop.loop.loop.controller if hasattr(loop.loop, "loop") else loop.loop.controller
        cp = params.controller
        r = jax.device_get(
            simulate(loop, params, keys, xs, save=SaveAt(fn=_mimo_traj) if save else SaveAt(steps=False))
        )
        traj = {}
        if r.trajectory is not None:
            y, u, Phi, y_next = r.trajectory
            traj = dict(y=np.concatenate([y, y_next[:, -1:]], axis=1), u=u, phi=Phi)
        arms[key] = SchemeArrays(
            np.asarray(r.status),
            np.asarray(r.k_fail),
            np.asarray(c.pivot),
            np.asarray(cp.b1),
            np.asarray(cp.b2),
            np.asarray(cp.alpha),
            {m: np.asarray(v) for m, v in r.metrics.items()},
            **traj,
        )
        schemes[key] = SchemeSummary(
            _mimo_gains(c, cp), _per_output(summarize_metrics(r.metrics, r.status), loop.names)
        )
        if progress is not None:
            progress(key)
        if not opt.decentralized:
            continue
        dloop, dparams, dxs, sc_ctrl = decentralized_setup(sc, key, K, dtype)
        dr = jax.device_get(
            simulate(dloop, dparams, keys, dxs, save=SaveAt(fn=_dec_traj) if save else SaveAt(steps=False))
        )
        dtraj = {}
        if dr.trajectory is not None:
            yd, ynd, ud = dr.trajectory
            names = loop.names
            dtraj = dict(
                y=np.concatenate(
                    [np.stack([yd[n] for n in names], -1), np.stack([ynd[n] for n in names], -1)[:, -1:]], axis=1
                ),
                u=np.stack([ud[n] for n in names], -1),
            )
        twins[key] = TwinArrays(np.asarray(dr.status), {m: np.asarray(v) for m, v in dr.metrics.items()}, **dtraj)
        dec[key] = SchemeSummary(
            _twin_gains(sc_ctrl), _per_output(summarize_metrics(dr.metrics, dr.status), loop.names)
        )
        if progress is not None:
            progress(f"siso_{key}")
    run = MimoConfig(
        plant=dict(sc.record)["plant"], steps=K, seeds=seeds, seed=seed,
        noise=MimoNoise(noise_std,
                        "white Gaussian measurement noise per output, mfacjax.rng.normal(stream(key), k, i, m)"),
        y_bound=opt.y_bound, dtype=dtype, record=record, settings=[str(s) for s in overrides.all],
        metric_definitions={**METRIC_DEFINITIONS, **PG_METRIC_DEFINITIONS},
        params=recorded, command=command(), versions=versions())
    config = {**sc.describe(), **as_json(run)}
    rec_ = MimoRecord(sc.name, config, schemes, dec if opt.decentralized else None)
    data = MimoArrays(np.asarray(sc.reference(K)), arms, twins)
    figures = {}
    if save:
        from mfacjax.figures.paper import plot_mimo

        noise = "noise-free" if noise_std == 0 else f"measurement noise σ = {noise_std:g}"
        figures[f"{sc.name}.png"] = lambda: plot_mimo(
            data, ctrl, labels=sc.labels, title=f"MIMO MFAC on the coupled 2×2 benchmark (HouCoupled2x2), {noise}"
        )
    return StudyResult.of(sc.name, rec_, data, definitions=DEFINITIONS, figures=figures, table_fn=mimo_table)


@register("mimo")
def _load(summary: dict[str, Any], arrays: dict[str, np.ndarray]) -> StudyResult:
    try:
        data = MimoArrays.from_arrays(arrays) if arrays else None  # --no-npz: the record only
    except (KeyError, TypeError, AttributeError):  # an NPZ of the layout before tree paths (y_cfdl, …): arrays only
        data = None
    return StudyResult(
        summary["study"], summary, arrays, table_fn=mimo_table, record=MimoRecord.from_json(summary), data=data
    )


def _fmt(v: Any) -> str:
    return "None" if v is None or v != v else format(v, ".5f")


_RMSE = "rmse"  # the metric the table shows per output


def mimo_table(run: Any) -> str:
    """The printed table (``run``: a :class:`MimoRecord` or the ``mimo.json`` mapping): per MIMO
    scheme and SISO twin the mean RMSE per output over the valid seeds and the failures."""
    rec = run if isinstance(run, MimoRecord) else MimoRecord.from_json(run)
    seeds = rec.config["seeds"]
    lines = []
    for group, rows in (("MIMO", rec.schemes), ("SISO", rec.decentralized or {})):
        for name, res in rows.items():
            m = res.metrics
            outs = [k for k in m if isinstance(m[k], dict) and _RMSE in m[k]]
            cells = ", ".join(f"{o} {_fmt(m[o][_RMSE]['mean'])}" for o in outs)
            lines.append(f"  {group} {name:5s} RMSE {cells}  failed {m['failed']}/{seeds}")
    return "\n".join(lines)
