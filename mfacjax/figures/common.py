"""What every figure shares: the seed-band rule, the masking after a failure, controller styles,
legend placement and the atomic save.

Seed-band rule (every figure of the package)
    A seed is **valid at sample k** while ``k < k_fail`` (``k_fail``: the first invalid step of
    the run, ``int32`` max if it never failed) and its value there is finite. At each sample the
    line is the **mean** and the band spans the **p05–p95** quantiles (linear interpolation,
    exactly ``np.nanquantile(..., method="linear")``) over the seeds valid at that sample
    (:func:`seed_band`). Samples of a run from its failure on are set to NaN once
    (:func:`mask_after`) and then drawn nowhere. :data:`BAND_RULE` is the sentence a figure
    writes into its title or legend.

Styles
    Figures never know controller names: a caller passes ``styles``, a mapping
    ``{name: {"label": str, "color": str, "ls": linestyle}}`` (any key may be missing;
    :func:`style` fills it from the default cycle by drawing order).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from mfacjax._io import atomic_write

__all__ = [
    "BAND_Q",
    "BAND_RULE",
    "INT32_MAX",
    "Band",
    "Progress",
    "Styles",
    "draw_band",
    "legend_below",
    "legend_right",
    "limit_to_bands",
    "mask_after",
    "nanquantile",
    "new_figure",
    "notify",
    "save",
    "seed_band",
    "style",
]

#: Quantiles of the seed band.
BAND_Q = (0.05, 0.95)
#: The band rule in words (titles and legends say it).
BAND_RULE = "mean and p05–p95 over the seeds still valid at each sample"
INT32_MAX = int(np.iinfo(np.int32).max)
#: Band fill opacity: low, so that two overlapping bands of different colours stay readable
#: (their thin edge lines carry the colour).
BAND_ALPHA = 0.07

#: ``{name: {"label": …, "color": …, "ls": …}}``
Styles = Mapping[str, Mapping[str, Any]]
#: Called with a figure's name before it is drawn (the CLI prints a line).
Progress = Callable[[str], None] | None

_COLORS = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C8", "C9")
_LINESTYLES = ("-", "--", "-.", (0, (1, 1.2)), (0, (5, 1, 1, 1, 1, 1)))
_LEGEND = {"fontsize": 8, "frameon": False}


# ----------------------------------------------------------------------------- numbers
def nanquantile(x: np.ndarray, q: float | Sequence[float], axis: int = 0) -> np.ndarray:
    """``np.nanquantile(x, q, axis)`` (linear method) in one vectorised pass.

    NumPy answers a NaN-holding array one 1-D slice at a time (a Python call per column:
    seconds for a (32, 4200) band). Here the slices are sorted together (NaNs sort last), the
    valid count ``n`` per slice gives the virtual index ``v = (n − 1)·q``, and the two
    neighbours ``s[⌊v⌋]``, ``s[⌊v⌋ + 1]`` are interpolated with NumPy's own formula
    (``a + (b − a)·γ``, or ``b − (b − a)·(1 − γ)`` when ``γ ≥ 0.5``, ``γ = v − ⌊v⌋``), so the
    numbers are equal bit for bit. A slice without a valid value gives NaN (no warning).

    Args:
        x: any shape; NaN marks a missing value.
        q: a quantile in [0, 1] or a sequence of them.
        axis: the axis reduced.

    Returns:
        shape ``np.shape(q) + x.shape`` without ``axis``, float64.
    """
    qa = np.asarray(q, dtype=np.float64)
    if qa.size and (np.any(~np.isfinite(qa)) or qa.min() < 0 or qa.max() > 1):
        raise ValueError(f"q must lie in [0, 1], got {q!r}")
    s = np.sort(np.moveaxis(np.asarray(x, dtype=np.float64), axis, 0), axis=0)
    n = np.sum(~np.isnan(s), axis=0)
    v = (n - 1) * qa.reshape(qa.shape + (1,) * n.ndim)  # (Q…, rest)
    lo = np.floor(v)
    gamma = v - lo
    last = np.maximum(n - 1, 0)
    i0 = np.clip(lo, 0, last).astype(np.intp)
    i1 = np.clip(lo + 1, 0, last).astype(np.intp)
    flat = s.reshape(s.shape[0], -1)

    def take(i: np.ndarray) -> np.ndarray:
        return np.take_along_axis(flat, i.reshape(-1, flat.shape[1]), axis=0).reshape(i.shape)

    a, b = take(i0), take(i1)
    d = b - a
    out = np.where(gamma >= 0.5, b - d * (1 - gamma), a + d * gamma)
    return np.where(n > 0, out, np.nan)


class Band(NamedTuple):
    """Per sample: ``mean``, ``lo`` (p05), ``hi`` (p95) over the valid seeds, and their count
    ``n``; NaN where ``n == 0``."""

    mean: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n: np.ndarray


def mask_after(x: np.ndarray, k_fail: np.ndarray | None, *, axis: int = 1) -> np.ndarray:
    """Copy of ``x`` (float64) with every sample at index ``k ≥ k_fail[i]`` of seed ``i`` set to
    NaN. ``x``: seeds on axis 0, samples on ``axis``; ``k_fail``: (N,) or ``None`` (no mask).
    A sample index ``k`` is the step index: ``x[:, k]`` is the value at step ``k``."""
    out = np.array(x, dtype=np.float64)
    if k_fail is None:
        return out
    kf = np.asarray(k_fail).reshape(-1).astype(np.int64)
    if kf.size != out.shape[0]:
        raise ValueError(f"k_fail has {kf.size} seeds, the signal {out.shape[0]} (shape {out.shape})")
    k = np.arange(out.shape[axis])
    shape = [1] * out.ndim
    shape[0], shape[axis] = kf.size, k.size
    bad = (k[None, :] >= kf[:, None]).reshape(shape)
    out[np.broadcast_to(bad, out.shape)] = np.nan
    return out


def seed_band(x: np.ndarray, k_fail: np.ndarray | None = None, *, q: tuple[float, float] = BAND_Q) -> Band:
    """The seed band of ``x`` (seeds on axis 0, samples on axis 1): samples from ``k_fail`` on
    and non-finite values are left out (:func:`mask_after`), then the mean and the ``q``
    quantiles over the remaining seeds at each sample (:data:`BAND_RULE`)."""
    m = mask_after(x, k_fail)
    m[~np.isfinite(m)] = np.nan
    ok = ~np.isnan(m)
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(n > 0, np.where(ok, m, 0.0).sum(axis=0) / n, np.nan)
    lo, hi = nanquantile(m, q, axis=0)
    return Band(mean, lo, hi, n)


# ----------------------------------------------------------------------------- drawing
def style(name: str, styles: Styles | None, index: int) -> dict[str, Any]:
    """``{"label", "color", "ls"}`` of ``name``: from ``styles`` where given, else the
    ``index``-th default colour and line style (colour *and* style differ, for print and for
    colour-blind readers) and the name as label."""
    given = dict((styles or {}).get(name, {}))
    return {"label": given.get("label", name), "color": given.get("color", _COLORS[index % len(_COLORS)]),
            "ls": given.get("ls", _LINESTYLES[index % len(_LINESTYLES)])}


def draw_band(
    ax: Axes,
    t: np.ndarray,
    band: Band,
    *,
    color: Any,
    label: str | None,
    ls: Any = "-",
    lw: float = 1.4,
    gid: str | None = None,
    marker: str | None = None,
    alpha: float = BAND_ALPHA,
    edges: bool = True,
    bars: bool = False,
    zorder: float = 2,
):
    """Draw ``band``: the mean as a line, the p05–p95 band as a light fill with a thin outline
    in the same colour (where several bands overlap, the edges keep each one identifiable; the
    fills alone would blend to grey). No band where fewer than two seeds are valid. With one
    abscissa, or ``bars`` (a short discrete axis such as trials), the band is drawn as error
    bars. Returns the mean line (or ``None`` if nothing is
    valid). Gids: ``gid`` for the line, ``gid + "_band"`` for the fill."""
    if not np.any(band.n > 0):
        return None
    (line,) = ax.plot(t, band.mean, color=color, lw=lw, ls=ls, marker=marker, ms=4, label=label, zorder=zorder)
    if gid:
        line.set_gid(gid)
    two = band.n >= 2
    if np.any(two):
        lo, hi = np.where(two, band.lo, np.nan), np.where(two, band.hi, np.nan)
        if len(t) > 1 and not bars:
            fill = ax.fill_between(t, lo, hi, facecolor=to_rgba(color, alpha), zorder=zorder - 0.5,
                                   edgecolor=to_rgba(color, 0.8) if edges else "none", lw=0.6 if edges else 0)
        else:
            fill = ax.vlines(t, lo, hi, color=color, alpha=0.6, lw=4)
        if gid:
            fill.set_gid(gid + "_band")
    return line


def limit_to_bands(ax: Axes, t: np.ndarray, bands: Iterable[Band], *, after: float | None = None,
                   extra: Iterable[np.ndarray] = (), note: str | None = None) -> None:
    """Set the y-range of ``ax`` from the bands' p05–p95 (and ``extra`` curves, e.g. the
    reference) at ``t ≥ after``, padded by 8 %, when the full data reach beyond it by more than the
    pad: a launch transient or a seed just before its failure then does not flatten the rest of
    the run. ``note`` is written in the lower left corner when something is clipped."""
    t = np.asarray(t)
    keep = np.ones(t.shape, bool) if after is None else t >= after
    parts_in, parts_all = [], []
    for b in bands:
        parts_in += [b.lo[keep], b.hi[keep]]
        parts_all += [b.lo, b.hi, b.mean]
    for e in extra:
        e = np.asarray(e, float)
        parts_in.append(e[keep] if e.shape == t.shape else e)
        parts_all.append(e)
    inner = np.concatenate([np.ravel(p) for p in parts_in]) if parts_in else np.zeros(0)
    inner = inner[np.isfinite(inner)]
    full = np.concatenate([np.ravel(p) for p in parts_all]) if parts_all else np.zeros(0)
    full = full[np.isfinite(full)]
    if not inner.size:
        return
    a, b = float(inner.min()), float(inner.max())
    pad = 0.08 * max(b - a, 1e-9)
    if full.min() < a - pad or full.max() > b + pad:
        ax.set_ylim(a - pad, b + pad)
        if note:
            ax.text(0.01, 0.02, note, transform=ax.transAxes, fontsize=6, color="0.4")



def path_lines(path: Any, step_m: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """``(flown, vertices)``: the reference path as the vehicle is asked to fly it — the arcs of a
    :class:`mfacjax.guidance.Path` sampled every ``step_m`` [m] — and its waypoints, each (N, 3)
    north, east, down [m]. A plain (M, 3) waypoint array is its own flown path (sharp corners)."""
    vertices = np.asarray(path, float)
    flown = np.asarray(path.polyline(step_m), float) if hasattr(path, "polyline") else vertices
    return flown, vertices


def draw_path(ax: Axes, path: Any, *, dims: Sequence[int] = (1, 0), label: str = "reference path", **kw: Any) -> None:
    """The reference path on ``ax``: the flown path (arcs included, :func:`path_lines`) dashed black,
    the waypoints as markers; ``dims`` the columns plotted (``(1, 0)``: east, north; ``(1, 0, 2)``
    for a 3-D axis)."""
    flown, vertices = path_lines(path)
    style = dict(color="k", ls="--", lw=1.5, zorder=5)
    style.update(kw)
    ax.plot(*(flown[:, d] for d in dims), label=label, **style)
    ax.plot(*(vertices[:, d] for d in dims), ls="none", marker="o", ms=4, color=style["color"], zorder=5,
            label="waypoints" if flown is not vertices else None)


def legend_right(ax: Axes, **kw: Any) -> None:
    """The legend of ``ax`` outside its right edge (never over the data)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **{**_LEGEND, **kw})


def legend_below(ax: Axes, *, ncol: int = 3, offset: float = 0.14, **kw: Any) -> None:
    """The legend of ``ax`` under its x-axis label (never over the data)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -offset), ncol=ncol, **{**_LEGEND, **kw})


def new_figure(figsize: tuple[float, float]) -> Figure:
    """A pyplot-managed figure with constrained layout (Jupyter shows it inline; :func:`save`
    closes it). No ``matplotlib.use()``: without a display matplotlib picks Agg by itself."""
    import matplotlib.pyplot as plt

    return plt.figure(figsize=figsize, layout="constrained")


def notify(progress: Progress, name: str) -> None:
    """``progress(name)`` before a figure is drawn, when a callback is given."""
    if progress is not None:
        progress(name)


def save(fig: Figure, path: str | Path, *, dpi: int = 120, close: bool = True) -> Path:
    """Write ``fig`` to ``path`` atomically and close it (unless ``close=False``, for a figure
    that is also returned to the caller); returns the path.

    The figure is rendered to a temporary file in the same directory and moved over ``path``
    with :func:`os.replace`, so an interrupted save leaves the previous file intact and never a
    half-written one. Parent directories are created. The format follows the suffix (default
    png).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix[1:].lower() or "png"
    try:
        atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi))
    finally:
        if close:
            _close(fig)
    return path


def _close(fig: Figure) -> None:
    import sys

    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close(fig)
    fig.clear()
