"""Figures of the paper studies: the benchmark (paper Figs. 3/4), the observer study, the MIMO
study, and one saved signal of a batch (:func:`plot_runs`, what ``Result.plot`` draws).

Every function takes plain arrays (the ``arrays`` dict of a study, or the contents of its
``.npz``) and returns a :class:`matplotlib.figure.Figure` made with :mod:`matplotlib.pyplot`:
in Jupyter it is displayed inline at the end of the cell (do not also echo it as the cell's last
expression, or it shows twice), in a script ``plt.show()`` shows it, and :func:`save` writes it
atomically and closes it. Equations behind the plotted quantities: ``docs/equations.md``
(§1 data model, §2 PG estimator, §4 observer, §6 benchmark, metrics in §6).

Monte Carlo convention (all figures; :mod:`mfacjax.figures.common`)
    * **Seed band.** A line is the **mean**, the shaded band the **p05–p95** quantiles over the
      seeds still valid at each sample (:data:`~mfacjax.figures.common.BAND_RULE`); with one
      valid seed there is no band.
    * **Validity.** A seed is valid at step k while ``k < <tag>/k_fail`` (first invalid step,
      int32 max if never). A failed seed (``<tag>/status != 0``; without a status array,
      ``<tag>/diverged`` true in any trial) without a ``<tag>/k_fail`` is valid nowhere. A
      drawn seed whose plotted arrays turn non-finite is failed from that sample on.
    * **Bounded cost.** At most :data:`MAX_PLOT_SEEDS` (64) seeds are drawn per scheme: the
      *first* 64 in seed order, so drawing cost does not grow with the number of seeds (the
      status vector is the only array read in full). Titles and legends state how many seeds
      are drawn and how many failed (``failed m/N``); the failure steps of failed seeds are
      marked by ``|`` ticks along the bottom of the tracking / error panels (at most 64).

Array schemas (``K`` steps, ``N`` seeds, ``J`` trials, ``L = Ly + Lu`` PG length). The keys are
the tree paths of the studies' NPZ (:func:`mfacjax.tree.array_key`: ``<scheme>/y``), so a
study's ``arrays`` or its loaded ``.npz`` is what these functions take.

Benchmark (:func:`plot_benchmark`; :class:`~mfacjax.studies.paper.PaperArrays`), ``tag = <scheme>``
    ``y_ref``          (K+1,)     y*(k), k = 0..K
    ``<scheme>/y``     (N, K+1)   y(k)
    ``<scheme>/u``     (N, K)     u(k), k = 0..K-1 (optional: panel left empty without it)
    ``<scheme>/phi``   (N, K, L)  φ̂(k)
    ``<scheme>/pivot`` scalar     0-based index of φ̂_p = Ly (default 0); fixes the component labels
    ``<scheme>/status``, ``<scheme>/k_fail``, ``<scheme>/diverged``   (N,) optional

Observer (:func:`plot_observer`; :class:`~mfacjax.studies.paper.ObserverArrays`),
``tag = <dist>/<scheme>`` (last trial's trajectories)
    ``y_ref``                (K+1,)
    ``<tag>/y``              (N, K+1)
    ``<tag>/dhat``           (N, K)    d̂(k); all zeros for schemes without observer
    ``<tag>/resid``          (N, K)    optional: data-model residual y(k+1) − y(k) − φ̂(k)ᵀΔH(k)
    ``<tag>/u``, ``<tag>/phi`` (N, K), (N, K, L)  used to compute the residual when it is absent
    (``<tag>/pivot``: the pivot, default L // 2)
    ``<tag>/metrics/rmse``   (N, J)    RMSE of trial j = 1..J
    ``<dist>/d``             (N, K)    additive disturbance d(k)
    ``<tag>/status``, ``<tag>/k_fail`` (N,), ``<tag>/diverged`` (N,) or (N, J)   optional

A seed axis may be omitted (``(K+1,)`` instead of ``(1, K+1)``, etc.); it is then ``N = 1``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from mfacjax.figures.common import (
    BAND_ALPHA,
    BAND_RULE,
    INT32_MAX,
    limit_to_bands,
    mask_after,
    new_figure,
    seed_band,
    style,
)
from mfacjax.figures.common import draw_band as _draw_band
from mfacjax.figures.common import legend_right as _legend_right
from mfacjax.tree import array_key as _key

__all__ = [
    "BAND_DESCRIPTION",
    "LOG_MIN_SPAN",
    "MAX_PLOT_SEEDS",
    "PAPER_SWITCH",
    "SWITCH_ZOOM",
    "SeedSelection",
    "data_model_residual",
    "plot_benchmark",
    "plot_mimo",
    "plot_observer",
    "plot_runs",
    "select_arm",
    "select_seeds",
    "sliding_variance",
]

#: What the shaded bands show (used in titles).
BAND_DESCRIPTION = "band: p05–p95 over the seeds still valid at each sample"
#: At most this many seeds' trajectories are read and drawn per scheme (the first ones).
MAX_PLOT_SEEDS = 64
#: A log y-axis is used only when the plotted positive values span at least this ratio.
LOG_MIN_SPAN = 10.0
#: Window of the zoom on the reference switch (paper 4.2 switches after k = 360).
SWITCH_ZOOM = (350, 430)
#: Step of the paper's reference switch (dotted in the zoom panel).
PAPER_SWITCH = 361

_LEGEND = {"fontsize": 8, "frameon": False}
# PG components other than the pivot: Δy lags in warm colours, Δu lags in cool ones.
_DY_COLORS = ("#d62728", "#9467bd", "#8c564b", "#e377c2")
_DU_COLORS = ("#17becf", "#7f7f7f", "#bcbd22", "#1f77b4")


# --------------------------------------------------------------------------
# numeric helpers (public so that tests and callers can reuse the numbers)
# --------------------------------------------------------------------------


def sliding_variance(e: np.ndarray, window: int, *, block: int = 4096) -> np.ndarray:
    """Variance of ``e`` over sliding windows ``[i, i + w)``, per seed.

    Population variance (``ddof=0``), two-pass per window in float64 (the same numbers as
    :func:`mfacjax.metrics.sliding_variance`, without its ``N·K·w`` temporary): memory is
    ``block · w`` floats whatever ``N`` and ``K``. A window holding a NaN (a masked sample)
    gives NaN.

    Args:
        e: shape ``(N, M)`` (or ``(M,)``, treated as ``N = 1``).
        window: window length; clamped to ``1 <= w <= M``.
        block: windows processed at once (memory bound).

    Returns:
        shape ``(N, M - w + 1)``; entry ``[n, i]`` is ``var(e[n, i:i + w])``.
    """
    e = np.atleast_2d(np.asarray(e, dtype=np.float64))
    m = e.shape[-1]
    w = _clamp_window(window, m)
    out = np.empty((e.shape[0], m - w + 1))
    for n in range(e.shape[0]):
        views = np.lib.stride_tricks.sliding_window_view(e[n], w)
        for s in range(0, views.shape[0], block):
            out[n, s : s + block] = views[s : s + block].var(axis=-1)
    return out


def _clamp_window(window: int, m: int) -> int:
    return int(max(1, min(int(window), m)))


def data_model_residual(y: np.ndarray, u: np.ndarray, phi: np.ndarray, pivot: int) -> np.ndarray:
    """Residual of the data model, ``r(k) = y(k+1) − y(k) − φ̂(k)ᵀ ΔH(k)``, k = 0..K-1.

    This is the quantity the observer's ``d̂(k)`` estimates (docs/equations.md §1, §4).
    ``ΔH(k) = [Δy(k) … Δy(k−Ly+1), Δu(k) … Δu(k−Lu+1)]`` with ``Ly = pivot``, zero signals
    before ``k = 0`` (start-up convention).

    Args:
        y: (N, K+1) outputs; u: (N, K) inputs; phi: (N, K, L) PG estimates; pivot: Ly.

    Returns:
        (N, K).
    """
    y, u, phi = (np.asarray(a, dtype=np.float64) for a in (y, u, phi))
    n, k, n_l = phi.shape
    ly, lu = int(pivot), n_l - int(pivot)
    dy = np.diff(y[:, :k], axis=1, prepend=0.0)  # Δy(k) = y(k) − y(k−1), y(−1) = 0
    du = np.diff(u, axis=1, prepend=0.0)  # Δu(k) = u(k) − u(k−1), u(−1) = 0

    def lagged(x: np.ndarray, lag: int) -> np.ndarray:
        return x if lag == 0 else np.concatenate([np.zeros((n, lag)), x[:, :-lag]], axis=1)[:, :k]

    dh = [lagged(dy, i) for i in range(ly)] + [lagged(du, i) for i in range(lu)]
    model = sum(phi[:, :, i] * dh[i] for i in range(n_l))
    return y[:, 1 : k + 1] - y[:, :k] - model


# --------------------------------------------------------------------------
# input handling and seed selection
# --------------------------------------------------------------------------


def _raw(data: Mapping[str, np.ndarray], key: str) -> np.ndarray:
    try:
        return np.asarray(data[key])
    except KeyError:
        raise KeyError(f"figures: missing array {key!r}; available keys: {sorted(data)}") from None


def _seeded(x: np.ndarray, ndim: int, key: str, length: int | None = None) -> np.ndarray:
    """``x`` with a leading seed axis so that ``x.ndim == ndim``; checks axis 1 (time) length."""
    if x.ndim == ndim - 1:
        x = x[None]
    if x.ndim != ndim:
        raise ValueError(f"figures: {key!r} must have {ndim} dims (seed axis first), got shape {x.shape}")
    if x.shape[0] < 1:
        raise ValueError(f"figures: {key!r} has no seeds (shape {x.shape})")
    if length is not None and x.shape[1] != length:
        raise ValueError(f"figures: {key!r} has {x.shape[1]} time samples, expected {length} (shape {x.shape})")
    return x


@dataclass(frozen=True)
class SeedSelection:
    """Which seeds of one scheme are drawn, and from which step each is no longer valid.

    idx:      indices of the drawn seeds (the first ``MAX_PLOT_SEEDS``), in seed order.
    valid_to: per drawn seed, the first step at which it is no longer valid (int32 max: valid
              throughout; 0: failed at an unknown step): its samples from there on are masked.
    n_total:  number of seeds in the arrays.
    n_failed: number of failed seeds (status ≠ 0 or diverged among all seeds, plus drawn seeds
              whose plotted arrays turn non-finite).
    k_fail:   failure steps of (at most ``MAX_PLOT_SEEDS``) failed seeds, for the ticks; empty
              when unknown.
    """

    idx: np.ndarray
    valid_to: np.ndarray
    n_total: int
    n_failed: int
    k_fail: np.ndarray

    @property
    def n_plotted(self) -> int:
        return int(self.idx.size)

    @property
    def n_valid_drawn(self) -> int:
        """Drawn seeds valid at one step at least."""
        return int(np.sum(self.valid_to > 0))


def select_seeds(
    data: Mapping[str, np.ndarray],
    tag: str,
    n_total: int,
    check: Sequence[str] = (),
    limit: int = MAX_PLOT_SEEDS,
) -> SeedSelection:
    """The first ``limit`` seeds of ``tag`` and the step from which each is masked; ``check``
    keys (seed axis first, time on axis 1) must be finite while a seed is valid. The arrays are
    ``data``'s ``<tag>/status`` (or ``<tag>/diverged``) and ``<tag>/k_fail`` where present
    (:func:`select_arm` for typed arrays)."""
    valid = None
    status_key, diverged_key, k_fail_key = (_key(tag, f) for f in ("status", "diverged", "k_fail"))
    if status_key in data:
        status = np.asarray(data[status_key]).reshape(-1)
        if status.size != n_total:
            raise ValueError(f"figures: {status_key!r} has {status.size} seeds, expected {n_total}")
        valid = status == 0
    elif diverged_key in data:
        div = np.asarray(data[diverged_key], bool).reshape(n_total, -1)
        valid = ~div.any(axis=1)
    k_fail_all = None
    if k_fail_key in data:
        k_fail_all = np.asarray(data[k_fail_key]).reshape(-1)
        if k_fail_all.size != n_total:
            raise ValueError(f"figures: {k_fail_key!r} has {k_fail_all.size} seeds, expected {n_total}")
    return select_arm(n_total, valid, k_fail_all, [data[k] for k in check if k in data], limit)


def select_arm(
    n_total: int,
    valid: np.ndarray | None = None,
    k_fail: np.ndarray | None = None,
    check: Sequence[np.ndarray] = (),
    limit: int = MAX_PLOT_SEEDS,
) -> SeedSelection:
    """The first ``limit`` of ``n_total`` seeds and the step from which each is masked: ``valid``
    (N,) bool whether a seed's run is valid (``None``: every seed), ``k_fail`` (N,) the step it
    failed at (``None``: unknown); the ``check`` arrays (seed axis first, time on axis 1) must be
    finite while a seed is valid."""
    valid = np.ones(n_total, bool) if valid is None else np.asarray(valid, bool)
    k_fail_all = None if k_fail is None else np.asarray(k_fail).reshape(-1).astype(np.int64)
    idx = np.arange(min(int(limit), n_total))
    valid_to = np.full(idx.size, INT32_MAX, np.int64)
    bad = ~valid[idx]
    valid_to[bad] = k_fail_all[idx][bad] if k_fail_all is not None else 0
    extra = np.zeros(idx.size, bool)
    for a in check:
        a = np.asarray(a)
        a = a[None] if n_total == 1 and (a.ndim < 2 or a.shape[0] != 1) else a
        a = np.asarray(a[idx], float).reshape(idx.size, a.shape[1] if a.ndim > 1 else 1, -1)
        fin = np.isfinite(a).all(axis=2)  # (n, T)
        first = np.where(fin.all(axis=1), INT32_MAX, np.argmin(fin, axis=1))
        extra |= (first < INT32_MAX) & ~bad
        valid_to = np.minimum(valid_to, first)
    failed = np.flatnonzero(~valid)
    k_fail_ticks = np.zeros(0, int)
    if k_fail_all is not None and failed.size:
        kf = k_fail_all[failed[:limit]]
        k_fail_ticks = kf[kf < INT32_MAX]
    return SeedSelection(
        idx=idx, valid_to=valid_to, n_total=n_total, n_failed=int(failed.size + extra.sum()), k_fail=k_fail_ticks
    )


def _take(
    data: Mapping[str, np.ndarray], key: str, ndim: int, sel: SeedSelection, length: int | None = None
) -> np.ndarray:
    """The drawn seeds of ``data[key]`` (time on axis 1), masked from each seed's failure on."""
    x = _seeded(_raw(data, key), ndim, key, length)
    return mask_after(np.asarray(x[sel.idx], dtype=float), sel.valid_to)


def _n_seeds(data: Mapping[str, np.ndarray], key: str, ndim: int) -> int:
    return _n_of(_raw(data, key), ndim)


def _n_of(x: np.ndarray, ndim: int) -> int:
    """Seeds of ``x`` (a missing seed axis: one)."""
    return 1 if np.ndim(x) == ndim - 1 else int(np.shape(x)[0])


def _take_arm(x: np.ndarray, name: str, ndim: int, sel: SeedSelection, length: int | None = None) -> np.ndarray:
    """The drawn seeds of array ``x`` (called ``name`` in errors; time on axis 1), masked from each
    seed's failure on."""
    x = _seeded(np.asarray(x), ndim, name, length)
    return mask_after(np.asarray(x[sel.idx], dtype=float), sel.valid_to)


def _label(name: str, labels: Mapping[str, str] | None, default: str | None = None) -> str:
    if labels and name in labels:
        return labels[name]
    return name.upper() if default is None else default


def _labels(labels: Mapping[str, str] | None, styles: Mapping[str, Mapping] | None) -> dict[str, str]:
    """Display names: ``labels`` over the ``"label"`` entries of ``styles``."""
    return {**{k: v["label"] for k, v in (styles or {}).items() if "label" in v}, **(labels or {})}


def _reference(data: Mapping[str, np.ndarray]) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """``(y_ref, K + 1, k = 0…K, k = 0…K−1)`` of a SISO study."""
    y_ref = np.asarray(_raw(data, "y_ref"), dtype=float)
    if y_ref.ndim != 1:
        raise ValueError(f"figures: 'y_ref' must be 1-D (K+1,), got shape {y_ref.shape}")
    kp1 = y_ref.shape[0]
    return y_ref, kp1, np.arange(kp1), np.arange(kp1 - 1)


def _seed_note(sel: SeedSelection) -> str:
    """Legend suffix: how many seeds are drawn and how many failed."""
    parts = []
    if sel.n_failed:
        parts.append(f"failed {sel.n_failed}/{sel.n_total}")
    if sel.n_plotted < sel.n_total:
        parts.append(f"first {sel.n_plotted} of {sel.n_total} drawn")
    return f" ({', '.join(parts)})" if parts else ""


def _mean_band(
    ax: Axes,
    x: np.ndarray,
    ys: np.ndarray,
    *,
    color: str,
    label: str,
    gid: str,
    lw: float = 1.5,
    ls="-",
    marker: str | None = None,
    band_alpha: float = BAND_ALPHA,
    zorder: float = 2,
):
    """Seed mean of ``ys`` (``(n, len(x))``, NaN where masked) with its p05–p95 band; nothing
    if no seed is valid; ``band_alpha = 0``: the mean only."""
    if ys.shape[0] == 0:
        return None
    band = seed_band(ys)
    if band_alpha == 0:
        band = band._replace(n=np.minimum(band.n, 1))
    return _draw_band(ax, x, band, color=color, label=label, gid=gid, lw=lw, ls=ls, marker=marker,
                      alpha=band_alpha or BAND_ALPHA, zorder=zorder)


def _fail_ticks(ax: Axes, sel: SeedSelection, color: str, gid: str, label: str | None = None) -> None:
    """``|`` ticks at the failure steps along the bottom of ``ax`` (axes-fraction y)."""
    if sel.k_fail.size == 0:
        return
    (ln,) = ax.plot(
        sel.k_fail, np.full(sel.k_fail.shape, 0.03), ls="none", marker="|", ms=14, mew=2.0,
        color=color, transform=ax.get_xaxis_transform(), label=label or "_", zorder=5, clip_on=False,
    )
    ln.set_gid(gid)


def _finite(arrays) -> np.ndarray:
    vals = np.concatenate([np.ravel(a) for a in arrays]) if arrays else np.array([])
    return vals[np.isfinite(vals)]


def _maybe_log(ax: Axes, *arrays: np.ndarray) -> None:
    """Log-scale the y-axis if every (finite) value is > 0 and they span >= ``LOG_MIN_SPAN``.

    Over a narrower range a log axis shows no major tick and clutters the labels.
    """
    vals = _finite(arrays)
    if vals.size and np.all(vals > 0):
        if vals.max() / vals.min() >= LOG_MIN_SPAN:
            ax.set_yscale("log")


def _abs_floor(values: list[np.ndarray]) -> float:
    """Floor for |e| on a log axis: 1e-6 of the largest value (exact zeros would be -inf)."""
    fin = _finite(values)
    top = float(fin.max()) if fin.size else 1.0
    return max(top * 1e-6, np.finfo(float).tiny) if top > 0 else 1e-12


def _style(idx: int, name: str, styles) -> tuple[str, object]:
    st = style(name, styles, idx)
    return st["color"], st["ls"]


def _new_figure(figsize: tuple[float, float]) -> Figure:
    return new_figure(figsize)


# --------------------------------------------------------------------------
# benchmark figure
# --------------------------------------------------------------------------


def _pg_label(i: int, pivot: int) -> str:
    if i < pivot:
        return f"φ̂{i + 1} · Δy(k{'' if i == 0 else f'−{i}'})"
    j = i - pivot
    return f"φ̂{i + 1} · Δu(k{'' if j == 0 else f'−{j}'})" + ("  pivot φ̂p" if j == 0 else "")


def plot_benchmark(
    data: Mapping[str, np.ndarray],
    schemes: Sequence[str] = ("cfdl", "pfdl", "ffdl"),
    *,
    title: str = "",
    window: int = 50,
    labels: Mapping[str, str] | None = None,
    zoom: tuple[int, int] | None = SWITCH_ZOOM,
    switch: int | None = PAPER_SWITCH,
    styles: Mapping[str, Mapping] | None = None,
) -> Figure:
    """Paper Figs. 3/4 with Monte Carlo bands (the module's seed convention, at most 64 seeds
    per scheme).

    Axes (each carries a gid; ``fig.axes`` order as listed):

    ``"tracking"``  y*(k) (black) and per scheme the seed mean of y(k), k = 0..K, with its band;
                    failure steps of failed seeds as ticks at the bottom.
    ``"zoom"``      the same over k ∈ ``zoom`` (default the paper's reference switch, 350–430;
                    the first 80 samples when the horizon ends before the window starts); no
                    zoom panel when ``zoom`` is ``None``.
    ``"error"``     |e(k)| = |y*(k) − y(k)|: seed mean of |e| with its band, log y-axis when it
                    spans a decade (values floored at 1e-6 of the maximum so that exact zeros
                    stay drawable).
    ``"input"``     u(k), k = 0..K-1.
    ``"variance"``  variance of e over sliding windows of ``window`` samples, per seed then seed
                    mean with band, plotted at the window's last sample ``k = i + w − 1``.
    ``"pg_<scheme>"`` one panel per scheme: the seed mean of every component of φ̂(k), labelled
                    by the increment it multiplies (φ̂1 · Δy(k) … φ̂p · Δu(k) pivot …); the pivot
                    thick and solid, the other components thinner.

    Legends sit outside the data (to the right). Scheme ``i`` uses ``styles[scheme]`` where
    given, else colour ``C<i>`` and its own line style. The tracking panels' y-range follows
    the reference and the bands (a mean dragged by a seed just before its failure is clipped,
    and the panel says so). Line gids: ``"y_ref"``, ``"y_<s>"``, ``"absE_<s>"``, ``"u_<s>"``,
    ``"var_<s>"``, ``"phi_<s>_<i>"``, ``"kfail_<s>"``; bands ``"<line gid>_band"``.

    Args:
        data: arrays as in the module docstring (``<scheme>/u`` optional).
        schemes: scheme names in drawing order.
        title: figure suptitle (omitted if empty).
        window: sliding-window length ``w``; clamped to [1, K+1].
        labels: display names per scheme (default ``styles[scheme]["label"]``, else
            ``scheme.upper()``).
        zoom: ``(k_start, k_end)`` of the zoom panel, or ``None`` for none.
        switch: step of a reference switch marked (dotted) in the zoom panel; ``None``: none.
        styles: ``{scheme: {"label", "color", "ls"}}`` (any key optional).

    Returns:
        The figure (pyplot-managed; :func:`save` closes it).
    """
    y_ref, kp1, k_y, k_u = _reference(data)
    w = _clamp_window(window, kp1)
    k_var = np.arange(w - 1, kp1)
    labels = _labels(labels, styles)
    fallback = zoom is not None and int(zoom[0]) >= kp1 - 1
    z0, z1 = (0, min(kp1 - 1, 80)) if zoom is None or fallback else (max(0, int(zoom[0])), int(zoom[1]))
    if z1 <= z0:
        raise ValueError(f"zoom must be (k_start, k_end) with k_start < k_end, got {zoom!r}")
    z1 = min(z1, kp1 - 1)
    zsl = slice(z0, z1 + 1)

    n_s = max(1, len(schemes))
    fig = _new_figure((13.0, 15.5))
    gs = fig.add_gridspec(5, n_s * 2, height_ratios=[1.25, 0.9, 0.9, 1.0, 0.9])
    split = n_s * 2 - max(1, n_s * 2 // 3) if zoom is not None else n_s * 2
    ax_t = fig.add_subplot(gs[0, :split])
    # without a zoom the zoom axes still exist (gids and fig.axes order stay), drawn nowhere
    ax_z = fig.add_subplot(gs[0, split:]) if zoom is not None else fig.add_axes((0, 0, 1e-9, 1e-9))
    if zoom is None:
        ax_z.set_visible(False)
    skip = int(zoom is None)  # panel letters run on without the zoom panel
    ax_e = fig.add_subplot(gs[1, :], sharex=ax_t)
    ax_u = fig.add_subplot(gs[2, :], sharex=ax_t)
    ax_pg = [fig.add_subplot(gs[3, 2 * i : 2 * i + 2], sharex=ax_t) for i in range(len(schemes))]
    ax_v = fig.add_subplot(gs[4, :], sharex=ax_t)
    for ax, gid in ((ax_t, "tracking"), (ax_z, "zoom"), (ax_e, "error"), (ax_u, "input"), (ax_v, "variance")):
        ax.set_gid(gid)

    for ax in (ax_t, ax_z):
        (ref,) = ax.plot(k_y if ax is ax_t else k_y[zsl], y_ref if ax is ax_t else y_ref[zsl],
                         color="k", lw=2.6, alpha=0.35, label="y* (reference)", zorder=1)
        ref.set_gid("y_ref")

    abs_plotted: list[np.ndarray] = []
    var_plotted: list[np.ndarray] = []
    abs_lines: list[tuple[str, np.ndarray, np.ndarray, str, object, str]] = []
    zoom_y: list[np.ndarray] = [y_ref[zsl]]
    notes: list[str] = []
    track_bands = []
    for idx, scheme in enumerate(schemes):
        color, ls = _style(idx, scheme, styles)
        name = _label(scheme, labels)
        y_key, u_key, phi_key = _key(scheme, "y"), _key(scheme, "u"), _key(scheme, "phi")
        n = _n_seeds(data, y_key, 2)
        sel = select_seeds(data, scheme, n, check=(y_key,))
        note = _seed_note(sel)
        notes.append(f"{name}: {sel.n_plotted} seeds" + (f", {sel.n_failed} failed" if sel.n_failed else ""))
        y = _take(data, y_key, 2, sel, kp1)

        _mean_band(ax_t, k_y, y, color=color, ls=ls, label=name + note, gid=f"y_{scheme}")
        _mean_band(ax_z, k_y[zsl], y[:, zsl], color=color, ls=ls, label=name, gid=f"y_{scheme}")
        track_bands.append(seed_band(y))
        fail_label = (f"{name}: k of failure" if sel.n_valid_drawn
                      else f"{name}: all {sel.n_plotted} drawn seeds failed, k of failure")
        _fail_ticks(ax_t, sel, color, f"kfail_{scheme}", label=fail_label)
        _fail_ticks(ax_e, sel, color, f"kfail_{scheme}")
        if sel.n_valid_drawn:
            zoom_y.append(seed_band(y[:, zsl])[1:3])

        ae = np.abs(y_ref[None, 1:] - y[:, 1:])  # e(0) = 0 by the start-up convention
        abs_lines.append((scheme, k_y[1:], ae, color, ls, name))
        abs_plotted.append(ae)

        if u_key in data:
            u = _take(data, u_key, 2, sel, kp1 - 1)
            _mean_band(ax_u, k_u, u, color=color, ls=ls, label=name, gid=f"u_{scheme}")

        phi = _take(data, phi_key, 3, sel, kp1 - 1)
        n_l = phi.shape[2]
        pivot = int(np.asarray(data.get(_key(scheme, "pivot"), 0)).item())
        if not 0 <= pivot < n_l:
            raise ValueError(f"figures: {_key(scheme, 'pivot')}={pivot} outside 0..{n_l - 1}")
        ax_p = ax_pg[idx]
        ax_p.set_gid(f"pg_{scheme}")
        if sel.n_valid_drawn:
            phi_mean = np.stack([seed_band(phi[:, :, i]).mean for i in range(n_l)], axis=1)  # (K, L)
            for i in range(n_l):
                is_p = i == pivot
                (ln,) = ax_p.plot(
                    k_u, phi_mean[:, i],
                    color=color if is_p else (_DY_COLORS[i % 4] if i < pivot else _DU_COLORS[(i - pivot - 1) % 4]),
                    lw=2.0 if is_p else 1.0, ls="-" if is_p else "--" if i < pivot else "-.",
                    label=_pg_label(i, pivot), zorder=3 if is_p else 2,
                )
                ln.set_gid(f"phi_{scheme}_{i}")
        ax_p.set_title(f"({chr(ord('e') - skip + idx)}) PG estimate φ̂(k) of {name}, seed mean", loc="left", fontsize=9)
        if sel.n_valid_drawn:
            ax_p.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2 if n_l > 2 else 1, **_LEGEND)
        else:
            ax_p.text(0.5, 0.5, "no valid seed", transform=ax_p.transAxes, ha="center", va="center")
        ax_p.tick_params(labelbottom=True)
        ax_p.grid(True, alpha=0.3)

        if sel.n_valid_drawn:
            var = sliding_variance(y_ref[None, :] - y, w)
            _mean_band(ax_v, k_var, var, color=color, ls=ls, label=name, gid=f"var_{scheme}",
                       marker="o" if len(k_var) <= 20 else None)  # a short series stays visible
            var_plotted.append(var)

    # |e| with a floor so that exact zeros (k = 0, perfect tracking) stay drawable on a log axis
    floor = _abs_floor(abs_plotted)
    for scheme, kk, ae, color, ls, name in abs_lines:
        _mean_band(ax_e, kk, np.maximum(ae, floor), color=color, ls=ls, label=name, gid=f"absE_{scheme}")
    if abs_plotted and any(a.size for a in abs_plotted):
        _maybe_log(ax_e, *[np.maximum(a, floor) for a in abs_plotted if a.size])

    seeds_txt = "; ".join(notes)
    ax_t.set_title(f"(a) tracking y(k) vs y*(k)  ({BAND_RULE})", loc="left", fontsize=10)
    ax_t.set_ylabel("y")
    limit_to_bands(ax_t, k_y, track_bands, extra=[y_ref], note="y-range: reference and p05–p95 bands (mean clipped)")
    _legend_right(ax_t)
    marked = switch is not None and z0 <= switch <= z1 and not fallback
    ax_z.set_title(f"(b) zoom k = {z0}…{z1}" + ("  (reference switch)" if marked else ""), loc="left", fontsize=10)
    ax_z.set_xlim(z0, z1)
    zy = _finite(zoom_y)
    if zy.size:
        pad = 0.08 * max(float(zy.max() - zy.min()), 1e-9)
        ax_z.set_ylim(float(zy.min()) - pad, float(zy.max()) + pad)
    if marked:
        ax_z.axvline(switch, color="0.4", lw=0.8, ls=":", zorder=0)
    ax_z.set_xlabel("k")
    ax_e.set_title(f"({'bc'[1 - skip]}) tracking error |e(k)| = |y*(k) − y(k)|, k ≥ 1", loc="left", fontsize=10)
    ax_e.set_ylabel("|e|")
    _legend_right(ax_e)
    ax_u.set_title(
        f"({'cd'[1 - skip]}) control input u(k)"
        + ("" if any(_key(s, "u") in data for s in schemes) else "  (not recorded)"),
        loc="left",
        fontsize=10,
    )
    ax_u.set_ylabel("u")
    _legend_right(ax_u)
    ax_v.set_title(
        f"({chr(ord('e') - skip + len(schemes))}) variance of e over sliding windows of {w} samples (at window end)",
        loc="left",
        fontsize=10,
    )
    ax_v.set_ylabel("var(e)")
    ax_v.set_xlabel("k")
    if var_plotted:
        _maybe_log(ax_v, *var_plotted)
    _legend_right(ax_v)
    for ax in (ax_t, ax_z, ax_e, ax_u, ax_v):
        ax.grid(True, alpha=0.3)
    if ax_pg:
        ax_pg[0].set_ylabel("φ̂")
    head = title + "\n" if title else ""
    fig.suptitle(f"{head}{seeds_txt}  (at most {MAX_PLOT_SEEDS} seeds drawn per scheme)", fontsize=11)
    return fig


# --------------------------------------------------------------------------
# observer figure
# --------------------------------------------------------------------------


def _trials(data: Mapping[str, np.ndarray], key: str, tag: str, sel: SeedSelection) -> np.ndarray:
    """Per-trial values ``(n, J)`` of the drawn seeds; a failed trial is NaN: per trial from
    ``<tag>/diverged`` (N, J) when given, else every trial of a failed seed."""
    x = np.array(_seeded(_raw(data, key), 2, key)[sel.idx], dtype=float)
    div_key = _key(tag, "diverged")
    div = np.asarray(data[div_key], bool) if div_key in data else None
    if div is not None and div.size == sel.n_total * x.shape[1]:
        x[div.reshape(sel.n_total, x.shape[1])[sel.idx]] = np.nan
    else:
        x[sel.valid_to < INT32_MAX] = np.nan
    return x


def plot_observer(
    data: Mapping[str, np.ndarray],
    scenarios: Sequence[str],
    schemes: Sequence[str],
    *,
    labels: Mapping[str, str] | None = None,
    title: str = "",
    styles: Mapping[str, Mapping] | None = None,
) -> Figure:
    """Observer study: one **column** per disturbance scenario, four rows (last trial).

    Row 0, gid ``"error_<s>"``: |e(k)| = |y*(k) − y(k)| per scheme, seed mean with band,
        log y-axis when it spans a decade; failure ticks at the bottom.
    Row 1, gid ``"dist_<s>"``: the additive disturbance d(k) (black, mean with band).
    Row 2, gid ``"dhat_<s>"``: for every scheme with an observer (``dhat`` not all zero), its
        estimate d̂(k) (dashed) against the data-model residual
        r(k) = y(k+1) − y(k) − φ̂(k)ᵀΔH(k) it estimates (thin solid, same colour): from
        ``<dist>/<scheme>/resid`` when given, else computed by :func:`data_model_residual` from the
        recorded y, u, φ̂. The legend gives the correlation of the two seed means.
    Row 3, gid ``"trials_<s>"``: RMSE per trial j = 1..J per scheme, seed mean with markers and
        a band (error bars when J = 1); log y-axis when the values span a decade.

    Scenario names head the columns; quantities are the row labels; the figure title is a
    ``suptitle``: no two titles share a place. Legends sit outside the data (right of the last
    column). Line gids: ``"y_ref"``-free; ``"absE_<s>_<c>"``, ``"d_<s>"``, ``"dhat_<s>_<c>"``,
    ``"resid_<s>_<c>"``, ``"rmse_<s>_<c>"``, ``"kfail_<s>_<c>"``; bands ``"<gid>_band"``.

    Args:
        data: arrays as in the module docstring.
        scenarios: scenario (disturbance) names, columns left to right.
        schemes: scheme names (colour and line style ``i`` in every column).
        labels: display names for schemes *and* scenarios (default ``NAME`` / the name).
        title: figure suptitle (omitted if empty).
        styles: ``{scheme: {"label", "color", "ls"}}`` (any key optional; ``labels`` wins).

    Returns:
        The figure; ``fig.axes[4 * c + row]`` is row ``row`` of scenario column ``c``.
    """
    if not scenarios:
        raise ValueError("figures: plot_observer needs at least one scenario")
    labels = _labels(labels, styles)
    y_ref, kp1, k_y, k_u = _reference(data)

    n_c = len(scenarios)
    fig = _new_figure((4.6 * n_c + 2.6, 12.5))
    gs = fig.add_gridspec(4, n_c)
    axes = np.empty((4, n_c), dtype=object)
    for c in range(n_c):  # column by column, so that fig.axes is column-major
        for r in range(4):
            share = axes[0, c] if 0 < r < 3 else None
            axes[r, c] = fig.add_subplot(gs[r, c], sharex=share)

    summary: list[str] = []
    for c_idx, s in enumerate(scenarios):
        ax_e, ax_d, ax_h, ax_j = axes[:, c_idx]
        for ax, g in ((ax_e, "error"), (ax_d, "dist"), (ax_h, "dhat"), (ax_j, "trials")):
            ax.set_gid(f"{g}_{s}")
        s_name = _label(s, labels, default=s)

        n_d = _n_seeds(data, _key(s, "d"), 2)
        n_d_drawn = min(n_d, MAX_PLOT_SEEDS)
        d_sel = SeedSelection(idx=np.arange(n_d_drawn), valid_to=np.full(n_d_drawn, INT32_MAX), n_total=n_d, n_failed=0,
                              k_fail=np.zeros(0, int))
        d = _take(data, _key(s, "d"), 2, d_sel, kp1 - 1)
        _mean_band(ax_d, k_u, d, color="k", label="d(k), additive disturbance", gid=f"d_{s}", lw=1.2)

        abs_vals: list[np.ndarray] = []
        abs_lines = []
        rmse_plotted: list[np.ndarray] = []
        n_est = 0
        corrs: list[str] = []
        for idx, c in enumerate(schemes):
            color, ls = _style(idx, c, styles)
            name = _label(c, labels)
            tag, gtag = _key(s, c), f"{s}_{c}"  # the arrays' tree path, the lines' gid suffix
            n = _n_seeds(data, _key(tag, "y"), 2)
            sel = select_seeds(data, tag, n, check=(_key(tag, "y"),))
            if sel.n_failed:
                summary.append(f"{s_name}/{name}: {sel.n_failed}/{sel.n_total} failed")
            y = _take(data, _key(tag, "y"), 2, sel, kp1)
            ae = np.abs(y_ref[None, 1:] - y[:, 1:])  # e(0) = 0 by the start-up convention
            abs_vals.append(ae)
            abs_lines.append((gtag, ae, color, ls, name + _seed_note(sel)))
            _fail_ticks(ax_e, sel, color, f"kfail_{gtag}")

            dhat = _take(data, _key(tag, "dhat"), 2, sel, kp1 - 1)
            if dhat.size and np.any(np.nan_to_num(dhat) != 0):
                n_est += 1
                resid = None
                src = ""
                if _key(tag, "resid") in data:
                    resid = _take(data, _key(tag, "resid"), 2, sel, kp1 - 1)
                elif _key(tag, "u") in data and _key(tag, "phi") in data:
                    phi = _take(data, _key(tag, "phi"), 3, sel, kp1 - 1)
                    pivot = int(np.asarray(data.get(_key(tag, "pivot"), phi.shape[2] // 2)).item())
                    resid = data_model_residual(y, _take(data, _key(tag, "u"), 2, sel, kp1 - 1), phi, pivot)
                    src = " (from y, u, φ̂)"
                corr = ""
                if resid is not None and resid.shape[0]:
                    _mean_band(ax_h, k_u, resid, color=color, ls="-", lw=0.8, band_alpha=0.0,
                               label=f"{name}: residual r(k){src}", gid=f"resid_{gtag}", zorder=2)
                    a, b = seed_band(dhat).mean, seed_band(resid).mean
                    both = np.isfinite(a) & np.isfinite(b)
                    a, b = a[both], b[both]
                    if a.size > 1 and a.std() > 0 and b.std() > 0:
                        corr = f"{np.corrcoef(a, b)[0, 1]:.2f}"
                        corrs.append(f"{name} {corr}")
                _mean_band(ax_h, k_u, dhat, color=color, ls="--", lw=1.6,
                           label=f"{name}: d̂(k)", gid=f"dhat_{gtag}", zorder=3)

            rmse = _trials(data, _key(tag, "metrics", "rmse"), tag, sel)
            trials = np.arange(1, rmse.shape[1] + 1)
            _mean_band(ax_j, trials, rmse, color=color, ls=ls, label=name, gid=f"rmse_{gtag}", marker="o")
            if rmse.size:
                rmse_plotted.append(rmse)

        floor = _abs_floor(abs_vals)
        for tag, ae, color, ls, lab in abs_lines:
            _mean_band(ax_e, k_y[1:], np.maximum(ae, floor), color=color, ls=ls, label=lab, gid=f"absE_{tag}", lw=1.2)
        if abs_vals:
            _maybe_log(ax_e, *[np.maximum(a, floor) for a in abs_vals if a.size])

        ax_e.set_title(s_name, fontsize=11, fontweight="bold")
        if corrs:
            ax_h.set_title("corr(mean d̂, mean r): " + ", ".join(corrs), loc="left", fontsize=8)
        if not n_est:
            ax_h.text(0.5, 0.5, "no scheme has an observer", transform=ax_h.transAxes, ha="center", va="center")
        if rmse_plotted:
            n_j = max(a.shape[1] for a in rmse_plotted)
            _maybe_log(ax_j, *rmse_plotted)
            if n_j <= 12:
                ax_j.set_xticks(np.arange(1, n_j + 1))
            ax_j.set_xlim(0.5, n_j + 0.5)
        ax_j.set_xlabel("trial j")
        ax_h.set_xlabel("k")
        for ax in (ax_e, ax_d, ax_h, ax_j):
            ax.grid(True, alpha=0.3)
        if c_idx == 0:
            ax_e.set_ylabel("|e(k)| = |y* − y|\n(last trial)")
            ax_d.set_ylabel("d(k)")
            ax_h.set_ylabel("d̂(k) vs residual r(k)")
            ax_j.set_ylabel("RMSE of trial j")
        if c_idx == n_c - 1:
            for ax in (ax_e, ax_d, ax_h, ax_j):
                _legend_right(ax)
    band = f"{BAND_RULE}; at most {MAX_PLOT_SEEDS} seeds drawn"
    failed = ("; " + ", ".join(summary)) if summary else ""
    fig.suptitle((title + "\n" if title else "") + band + failed, fontsize=11)
    return fig


# --------------------------------------------------------------------------
# one signal of a batch
# --------------------------------------------------------------------------


def plot_runs(
    signal: np.ndarray,
    status: np.ndarray,
    k_fail: np.ndarray,
    *,
    label: str = "signal",
    max_runs: int = MAX_PLOT_SEEDS,
    ax: Axes | None = None,
    reference: np.ndarray | None = None,
    window: tuple[int, int] | None = None,
    xlabel: str = "k",
) -> Figure:
    """One saved signal of a batch over time (``signal`` (B, K) or (K,)), for at most
    ``max_runs`` runs: valid runs as thin lines, failed runs dashed up to their failure with
    ``k_fail`` marked (``×``). What :meth:`mfacjax.sim.Result.plot` draws.

    Args:
        reference: (K,) curve drawn black and dashed under the runs (e.g. y*(k)), or ``None``.
        window: ``(k_start, k_end)``: the x-range shown (and the y-range fitted to it), or
            ``None`` for the whole horizon.
        xlabel: label of the step axis.
    """
    sig = np.atleast_2d(np.asarray(signal, float))
    st = np.atleast_1d(np.asarray(status)).reshape(-1)
    kf = np.atleast_1d(np.asarray(k_fail)).reshape(-1)
    if ax is None:
        fig = _new_figure((8.0, 3.5))
        ax = fig.add_subplot(1, 1, 1)
    else:
        fig = ax.figure
    n = min(max_runs, sig.shape[0])
    k = np.arange(sig.shape[1])
    masked = mask_after(sig[:n], np.where(st[:n] == 0, INT32_MAX, kf[:n]))
    if reference is not None:
        ref = np.asarray(reference, float).reshape(-1)
        if ref.size != k.size:
            raise ValueError(f"reference has {ref.size} samples, the signal {k.size}")
        ax.plot(k, ref, color="k", lw=1.0, ls="--", label="reference", zorder=3)
    failed = 0
    for i in range(n):
        if st[i] == 0:
            ax.plot(k, masked[i], lw=0.8, color="C0", alpha=0.6)
        else:
            failed += 1
            ax.plot(k, masked[i], lw=0.8, color="C3", ls="--", alpha=0.8)
            end = min(int(kf[i]), sig.shape[1])
            if end > 0:
                ax.plot([end - 1], [sig[i, end - 1]], marker="x", color="C3")
    if window is not None:
        w0, w1 = max(0, int(window[0])), min(k.size - 1, int(window[1]))
        if w1 <= w0:
            raise ValueError(f"window must be (k_start, k_end) with k_start < k_end inside the horizon, got {window!r}")
        ax.set_xlim(w0, w1)
        inside = [masked[:, w0 : w1 + 1]] + ([ref[w0 : w1 + 1]] if reference is not None else [])
        vals = _finite(inside)
        if vals.size:
            pad = 0.08 * max(float(vals.max() - vals.min()), 1e-9)
            ax.set_ylim(float(vals.min()) - pad, float(vals.max()) + pad)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(label)
    ax.set_title(f"{label}: {n} of {sig.shape[0]} runs drawn, {failed} failed (dashed, × at k_fail)")
    ax.grid(True, alpha=0.3)
    if reference is not None:
        _legend_right(ax)
    return fig


# --------------------------------------------------------------------------
# MIMO figure
# --------------------------------------------------------------------------


def plot_mimo(
    data: Any,
    schemes: Sequence[str] | None = None,
    *,
    title: str = "",
    labels: Mapping[str, str] | None = None,
    window: int = 25,
    styles: Mapping[str, Mapping] | None = None,
) -> Figure:
    """The MIMO study (docs/mimo.md): tracking, error and input per output/channel, and the
    pivot block of the pseudo-(partitioned-)Jacobian with its reset bounds.

    ``data``: the study's :class:`~mfacjax.studies.mimo.MimoArrays` (``m`` outputs, ``K`` steps,
    ``N`` seeds; a missing seed axis means ``N = 1``): ``y_ref`` (K+1, m) and per scheme ``s`` of
    ``schemes`` (default: every scheme of ``data``) its :class:`~mfacjax.studies.mimo.SchemeArrays`:
    ``y`` (N, K+1, m), ``u`` (N, K, m; ``None``: not drawn), ``phi`` (N, K, m, mL) = Φ̂(k),
    ``pivot`` first column of the pivot block, the reset bounds ``b1``, ``b2``, ``alpha`` (drawn as
    dotted lines: diagonal in [b2, α b2], |off-diagonal| ≤ b1), ``status``, ``k_fail`` (N,).

    Axes gids, in ``fig.axes`` order: ``"tracking_y<i>"`` (y*_i black, seed mean of y_i per
    scheme with its min–max band), ``"error_y<i>"`` (windowed RMS of e_i = y*_i − y_i over
    the last ``window`` samples, ``sqrt(mean e_i(j)², j = max(1, k−w+1)…k)``, k ≥ 1, log axis when
    it spans a decade; with ``data.decentralized[s].y`` (N, K+1, m) the decentralised SISO baseline
    of the same form is drawn thin and dotted in the scheme's colour), ``"input_u<i>"`` (u_i(k)) for i = 1…m,
    then ``"pjm_diag"`` (φ̂_ii of the
    pivot block) and ``"pjm_offdiag"`` (φ̂_ij, i ≠ j), seed means. Scheme ``s`` keeps one colour
    and line style (``styles[s]`` where given) in every panel except the PJM panels, where the
    line style tells the element. Legends sit right of each row's last panel or below the PJM
    panels, never over the data.
    """
    labels = _labels(labels, styles)
    schemes = tuple(data.schemes) if schemes is None else tuple(schemes)
    y_ref = np.asarray(data.y_ref, dtype=float)
    if y_ref.ndim != 2:
        raise ValueError(f"figures: 'y_ref' must be 2-D (K+1, m), got shape {y_ref.shape}")
    kp1, m = y_ref.shape
    k_y, k_u = np.arange(kp1), np.arange(kp1 - 1)
    w = _clamp_window(window, kp1 - 1)

    def _rms(e: np.ndarray) -> np.ndarray:  # (n, K) → trailing-window RMS (n, K)
        c = np.cumsum(np.concatenate([np.zeros((e.shape[0], 1)), e * e], axis=1), axis=1)
        kk = np.arange(1, e.shape[1] + 1)
        lo = np.maximum(kk - w, 0)
        return np.sqrt((c[:, kk] - c[:, lo]) / (kk - lo))

    fig = _new_figure((14.0, 4.0 + 2.9 * 3 + 0.6))
    gs = fig.add_gridspec(4, m, height_ratios=[1.2, 1.0, 1.0, 1.0])
    ax_t = [fig.add_subplot(gs[0, i]) for i in range(m)]
    ax_e = [fig.add_subplot(gs[1, i], sharex=ax_t[0]) for i in range(m)]
    ax_u = [fig.add_subplot(gs[2, i], sharex=ax_t[0]) for i in range(m)]
    half = max(1, m // 2)
    ax_d = fig.add_subplot(gs[3, :half], sharex=ax_t[0])
    ax_o = fig.add_subplot(gs[3, half:] if m > 1 else gs[3, :], sharex=ax_t[0])
    for i in range(m):
        ax_t[i].set_gid(f"tracking_y{i + 1}")
        ax_e[i].set_gid(f"error_y{i + 1}")
        ax_u[i].set_gid(f"input_u{i + 1}")
    ax_d.set_gid("pjm_diag")
    ax_o.set_gid("pjm_offdiag")
    for i in range(m):
        (ref,) = ax_t[i].plot(k_y, y_ref[:, i], color="k", lw=2.6, alpha=0.35, label="yᵢ* (reference)", zorder=1)
        ref.set_gid(f"y_ref_{i + 1}")

    abs_e: list[list[tuple]] = [[] for _ in range(m)]
    notes: list[str] = []
    elem_ls = ("-", "--", "-.", ":")
    bounds_drawn = set()
    for idx, s in enumerate(schemes):
        color, ls = _style(idx, s, styles)
        name = _label(s, labels)
        a = data.schemes[s]
        if a.y is None or a.phi is None:
            raise ValueError(f"figures: scheme {s!r} has no recorded trajectories (y, phi): record='full' draws them")
        n = _n_of(a.y, 3)
        sel = select_arm(n, np.asarray(a.status).reshape(-1) == 0, a.k_fail, (a.y,))
        notes.append(f"{name}: {sel.n_plotted} seeds" + (f", {sel.n_failed} failed" if sel.n_failed else ""))
        note = _seed_note(sel)
        y = _take_arm(a.y, f"{s}.y", 3, sel, kp1)
        if y.shape[2] != m:
            raise ValueError(f"figures: '{s}.y' has {y.shape[2]} outputs, y_ref has {m}")
        u = None if a.u is None else _take_arm(a.u, f"{s}.u", 3, sel, kp1 - 1)
        twin = data.decentralized.get(s)
        for i in range(m):
            _mean_band(ax_t[i], k_y, y[:, :, i], color=color, ls=ls, label=name + note, gid=f"y_{s}_{i + 1}")
            _fail_ticks(ax_t[i], sel, color, f"kfail_{s}_{i + 1}")
            abs_e[i].append((s, _rms(y_ref[None, 1:, i] - y[:, 1:, i]), color, ls, name, 1.5))
            if twin is not None and twin.y is not None:
                sel_d = select_arm(_n_of(twin.y, 3), np.asarray(twin.status).reshape(-1) == 0, None, (twin.y,))
                yd = _take_arm(twin.y, f"decentralized.{s}.y", 3, sel_d, kp1)
                abs_e[i].append(
                    (
                        f"siso_{s}",
                        _rms(y_ref[None, 1:, i] - yd[:, 1:, i]),
                        color,
                        ":",
                        f"decentralised SISO ({name[5:] if name.startswith('MIMO-') else name})",
                        1.0,
                    )
                )
            if u is not None:
                _mean_band(ax_u[i], k_u, u[:, :, i], color=color, ls=ls, label=name, gid=f"u_{s}_{i + 1}")
        phi = _take_arm(a.phi, f"{s}.phi", 4, sel, kp1 - 1)
        c0 = int(np.asarray(a.pivot).item())
        if not sel.n_valid_drawn:
            continue
        blk = phi[:, :, :, c0 : c0 + m]
        P = seed_band(blk.reshape(blk.shape[0], blk.shape[1], -1)).mean.reshape(blk.shape[1:])  # (K, m, m)
        for i in range(m):
            (ln,) = ax_d.plot(k_u, P[:, i, i], color=color, lw=1.6, ls=elem_ls[i % 4], label=f"{name}: φ̂{i + 1}{i + 1}")
            ln.set_gid(f"phi_{s}_{i + 1}{i + 1}")
        j = 0
        for i in range(m):
            for jj in range(m):
                if i != jj:
                    (ln,) = ax_o.plot(
                        k_u, P[:, i, jj], color=color, lw=1.6, ls=elem_ls[j % 4], label=f"{name}: φ̂{i + 1}{jj + 1}"
                    )
                    ln.set_gid(f"phi_{s}_{i + 1}{jj + 1}")
                    j += 1
        b1, b2, al = (float(np.asarray(g).reshape(-1)[0]) for g in (a.b1, a.b2, a.alpha))
        if (b1, b2, al) not in bounds_drawn:  # each distinct set of reset bounds drawn once
            first = not bounds_drawn
            bounds_drawn.add((b1, b2, al))
            for v in (b2, al * b2):
                ax_d.axhline(
                    v,
                    color="0.35",
                    lw=0.9,
                    ls=":",
                    zorder=0,
                    label="reset bounds b2, α·b2" if first and v == b2 else "_",
                )
            for v in (-b1, b1):
                ax_o.axhline(
                    v, color="0.35", lw=0.9, ls=":", zorder=0, label="reset bounds ±b1" if first and v == b1 else "_"
                )

    for i in range(m):
        floor = _abs_floor([a for _, a, *_ in abs_e[i]])
        for s, ae, color, ls, name, lw in abs_e[i]:
            _mean_band(
                ax_e[i],
                k_y[1:],
                np.maximum(ae, floor),
                color=color,
                ls=ls,
                lw=lw,
                label=name,
                gid=f"rmsE_{s}_{i + 1}",
                band_alpha=BAND_ALPHA if lw > 1 else 0.0,
            )
        if abs_e[i]:
            _maybe_log(ax_e[i], *[np.maximum(a, floor) for _, a, *_ in abs_e[i] if a.size])

    letter = iter("abcdefghijklmnopqrstuvwxyz")
    for i in range(m):
        ax_t[i].set_title(f"({next(letter)}) output y{i + 1}(k) vs y{i + 1}*(k)", loc="left", fontsize=10)
        ax_t[i].set_ylabel(f"y{i + 1}")
    for i in range(m):
        ax_e[i].set_title(
            f"({next(letter)}) tracking error e{i + 1} = y{i + 1}* − y{i + 1}: RMS over the last {w} samples",
            loc="left",
            fontsize=10,
        )
        ax_e[i].set_ylabel(f"RMS e{i + 1}")
    for i in range(m):
        recorded = any(data.schemes[s].u is not None for s in schemes)
        ax_u[i].set_title(
            f"({next(letter)}) control input u{i + 1}(k)" + ("" if recorded else "  (not recorded)"),
            loc="left",
            fontsize=10,
        )
        ax_u[i].set_ylabel(f"u{i + 1}")
    ax_d.set_title(
        f"({next(letter)}) PJM pivot block (coefficient of Δu(k)): diagonal φ̂ii(k), seed mean", loc="left", fontsize=10
    )
    ax_d.set_ylabel("φ̂ii")
    ax_o.set_title(
        f"({next(letter)}) PJM pivot block: off-diagonal φ̂ij(k), i ≠ j (coupling), seed mean", loc="left", fontsize=10
    )
    ax_o.set_ylabel("φ̂ij")
    for ax in (ax_d, ax_o):
        ax.set_xlabel("k")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, **_LEGEND)
    for ax in ax_t + ax_e + ax_u + [ax_d, ax_o]:
        ax.grid(True, alpha=0.3)
    for row in (ax_t, ax_e, ax_u):  # one legend per row, right of its last panel
        _legend_right(row[-1])
    head = title + "\n" if title else ""
    fig.suptitle(
        f"{head}{'; '.join(notes)}  ({BAND_RULE}; at most {MAX_PLOT_SEEDS} seeds drawn per scheme)", fontsize=11
    )
    return fig
