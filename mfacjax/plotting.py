"""Figures for the benchmark study (paper Figs. 3/4) and the observer study.

Pure matplotlib + numpy: every function takes plain arrays (for instance the
contents of an ``.npz`` written by a study) and returns a
:class:`matplotlib.figure.Figure`.  Nothing here calls ``plt.show`` or touches
pyplot's global state; figures are built with the object-oriented API
(``matplotlib.figure.Figure``), so they work under any backend, headless
included.  Save them with :func:`save` (or ``fig.savefig``).

Monte Carlo convention used throughout: a solid line is the **mean over
seeds**; the shaded band spans the **minimum to the maximum over seeds**
(the whole Monte Carlo envelope, not ±std).  With one seed there is no band.
Every axes title states ``N`` and the band convention.

Array schemas (``K`` steps, ``N`` seeds, ``J`` trials, ``L`` PG length):

Benchmark (:func:`plot_benchmark`)
    ``y_ref``            (K+1,)      y*(k), k = 0..K
    ``y_<scheme>``       (N, K+1)    y(k), k = 0..K
    ``u_<scheme>``       (N, K)      u(k), k = 0..K-1 (not plotted)
    ``phi_<scheme>``     (N, K, L)   φ̂(k), k = 0..K-1
    ``pivot_<scheme>``   scalar      optional, 0-based index of φ̂_p (default 0)

Observer (:func:`plot_observer`)
    ``y_ref``                   (K+1,)
    ``y_<s>_<c>``               (N, K+1)
    ``dhat_<s>_<c>``            (N, K)   d̂(k); all zeros for schemes without observer
    ``rmse_trials_<s>_<c>``     (N, J)   RMSE of trial j = 1..J
    ``d_<s>``                   (N, K)   true disturbance d(k)

A seed axis may be omitted (``(K+1,)`` instead of ``(1, K+1)``, etc.); it is
then treated as ``N = 1``.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

__all__ = [
    "BAND_DESCRIPTION",
    "LOG_MIN_SPAN",
    "plot_benchmark",
    "plot_observer",
    "save",
    "seed_band",
    "sliding_variance",
]

#: What the shaded bands show (used in axes titles).
BAND_DESCRIPTION = "shaded: min–max over seeds"

# Scheme colours: the tab10 cycle without grey/black so the truth stays black.
_COLORS = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C8", "C9")


# --------------------------------------------------------------------------
# numeric helpers (public so that tests and callers can reuse the numbers)
# --------------------------------------------------------------------------


def seed_band(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and min–max envelope over the seed axis.

    Args:
        x: shape ``(N, ...)``; axis 0 is the seed axis.

    Returns:
        ``(mean, lo, hi)``, each of shape ``x.shape[1:]``.
    """
    x = np.asarray(x, dtype=float)
    return x.mean(axis=0), x.min(axis=0), x.max(axis=0)


def sliding_variance(e: np.ndarray, window: int) -> np.ndarray:
    """Variance of ``e`` over sliding windows ``[i, i + window)``.

    Population variance (``ddof=0``), computed independently per seed.

    Args:
        e: shape ``(N, M)`` (or ``(M,)``, treated as ``N = 1``).
        window: window length; clamped to ``1 <= window <= M``.

    Returns:
        shape ``(N, M - w + 1)`` where ``w`` is the clamped window; entry
        ``[n, i]`` is ``var(e[n, i:i + w])``.
    """
    e = np.atleast_2d(np.asarray(e, dtype=float))
    w = _clamp_window(window, e.shape[-1])
    # One implementation of the windowed variance: mfacjax.metrics (two-pass, per window).
    from mfacjax.metrics import sliding_variance as windowed_variance

    return np.asarray(windowed_variance(e, w), dtype=float)


def _clamp_window(window: int, m: int) -> int:
    return int(max(1, min(int(window), m)))


# --------------------------------------------------------------------------
# input handling
# --------------------------------------------------------------------------


def _get(data: Mapping[str, np.ndarray], key: str) -> np.ndarray:
    try:
        return np.asarray(data[key], dtype=float)
    except KeyError:
        raise KeyError(
            f"plotting: missing array {key!r}; available keys: {sorted(data)}"
        ) from None


def _seeded(x: np.ndarray, ndim: int, key: str, length: int | None = None) -> np.ndarray:
    """Return ``x`` with a leading seed axis so that ``x.ndim == ndim``.

    ``length`` (if given) is the required size of axis 1 (the time axis).
    """
    if x.ndim == ndim - 1:
        x = x[None]
    if x.ndim != ndim:
        raise ValueError(f"plotting: {key!r} must have {ndim} dims (seed axis first), got shape {x.shape}")
    if x.shape[0] < 1:
        raise ValueError(f"plotting: {key!r} has no seeds (shape {x.shape})")
    if length is not None and x.shape[1] != length:
        raise ValueError(f"plotting: {key!r} has {x.shape[1]} time samples, expected {length} (shape {x.shape})")
    return x


def _label(scheme: str, labels: Mapping[str, str] | None) -> str:
    if labels and scheme in labels:
        return labels[scheme]
    return scheme.upper()


def _mean_band(
    ax: Axes,
    x: np.ndarray,
    ys: np.ndarray,
    *,
    color: str,
    label: str,
    gid: str,
    lw: float = 1.6,
    ls: str = "-",
    marker: str | None = None,
    band_alpha: float = 0.2,
) -> None:
    """Plot the seed mean of ``ys`` (shape ``(N, len(x))``) with a min–max band."""
    mean, lo, hi = seed_band(ys)
    (line,) = ax.plot(x, mean, color=color, lw=lw, ls=ls, marker=marker, label=label)
    line.set_gid(gid)
    if ys.shape[0] > 1:
        if len(x) > 1:
            band = ax.fill_between(x, lo, hi, color=color, alpha=band_alpha, lw=0)
        else:  # a single abscissa: draw the envelope as an error bar
            band = ax.vlines(x, lo, hi, color=color, alpha=0.6, lw=4)
        band.set_gid(gid + "_band")


#: A log y-axis is used only when the plotted values span at least this ratio.
LOG_MIN_SPAN = 10.0


def _maybe_log(ax: Axes, *arrays: np.ndarray) -> None:
    """Log-scale the y-axis if every value is > 0 and they span >= a decade.

    Over a narrower range a log axis shows no major tick and clutters the
    labels, so it stays linear.
    """
    vals = np.concatenate([np.ravel(a) for a in arrays]) if arrays else np.array([])
    if vals.size and np.all(np.isfinite(vals)) and np.all(vals > 0):
        if vals.max() / vals.min() >= LOG_MIN_SPAN:
            ax.set_yscale("log")


def _n_title(text: str, n: int | str) -> str:
    if n == 1:
        return f"{text}  (N=1 seed)"
    return f"{text}  (mean over N={n} seeds; {BAND_DESCRIPTION})"


# --------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------


def plot_benchmark(
    data: Mapping[str, np.ndarray],
    schemes: Sequence[str] = ("cfdl", "pfdl", "ffdl"),
    *,
    title: str = "",
    window: int = 50,
    labels: Mapping[str, str] | None = None,
) -> Figure:
    """Paper Figs. 3/4 with Monte Carlo bands: three stacked panels.

    (a) Tracking: ``y*(k)`` (black dashed, the first line of the axes) and,
        per scheme, the seed mean of ``y(k)``, k = 0..K, with a min–max band.
    (b) PG estimates: per scheme the seed mean of every component of
        ``φ̂(k)``, k = 0..K-1; the pivot ``φ̂_p`` solid and thick (in the
        legend), the other components thin and dashed in the same colour.
        No band (it would clutter the panel).
    (c) Dispersion of the tracking error ``e(k) = y*(k) − y(k)``, k = 0..K:
        per seed the variance over each window ``[i, i+w)``
        (:func:`sliding_variance`), then the seed mean with a min–max band.
        It is plotted at the window's last sample ``k = i + w − 1``.
        Log y-axis when all plotted values are positive and span at least a
        decade (``LOG_MIN_SPAN``), else linear.

    Args:
        data: mapping with ``y_ref`` (K+1,), ``y_<scheme>`` (N, K+1),
            ``phi_<scheme>`` (N, K, L) and optionally ``pivot_<scheme>``
            (scalar, 0-based pivot index, default 0). ``u_<scheme>`` is
            accepted but not plotted. N and L may differ between schemes.
        schemes: scheme names, in plotting order (colour C0, C1, ...).
        title: figure suptitle (omitted if empty).
        window: sliding-window length ``w`` for (c); clamped to [1, K+1].
        labels: optional display names per scheme (default ``scheme.upper()``).

    Returns:
        A figure with exactly 3 axes, ``fig.axes == [ax_a, ax_b, ax_c]``.
        Lines carry gids: ``"y_ref"``, ``"y_<scheme>"``, ``"phi_<scheme>_<i>"``,
        ``"var_<scheme>"``; bands ``"<line gid>_band"``.
    """
    y_ref = _get(data, "y_ref")
    if y_ref.ndim != 1:
        raise ValueError(f"plotting: 'y_ref' must be 1-D (K+1,), got shape {y_ref.shape}")
    kp1 = y_ref.shape[0]
    k_y = np.arange(kp1)
    k_u = np.arange(kp1 - 1)
    w = _clamp_window(window, kp1)
    k_var = np.arange(w - 1, kp1)

    fig = Figure(figsize=(10.0, 10.0), layout="constrained")
    ax_a, ax_b, ax_c = fig.subplots(3, 1, sharex=True)

    (ref_line,) = ax_a.plot(k_y, y_ref, color="k", ls="--", lw=1.3, label="y*")
    ref_line.set_gid("y_ref")

    n_seen: list[int] = []
    var_plotted: list[np.ndarray] = []
    for idx, scheme in enumerate(schemes):
        color = _COLORS[idx % len(_COLORS)]
        name = _label(scheme, labels)

        y = _seeded(_get(data, f"y_{scheme}"), 2, f"y_{scheme}", kp1)
        n_seen.append(y.shape[0])
        _mean_band(ax_a, k_y, y, color=color, label=name, gid=f"y_{scheme}")

        phi = _seeded(_get(data, f"phi_{scheme}"), 3, f"phi_{scheme}", kp1 - 1)
        n_l = phi.shape[2]
        pivot = int(np.asarray(data.get(f"pivot_{scheme}", 0)).item())
        if not 0 <= pivot < n_l:
            raise ValueError(f"plotting: pivot_{scheme}={pivot} outside 0..{n_l - 1}")
        phi_mean = phi.mean(axis=0)  # (K, L)
        for i in range(n_l):
            is_p = i == pivot
            (ln,) = ax_b.plot(
                k_u,
                phi_mean[:, i],
                color=color,
                lw=1.8 if is_p else 0.8,
                ls="-" if is_p else "--",
                alpha=1.0 if is_p else 0.7,
                label=f"{name}: φ̂_p (φ̂_{i + 1})" if is_p else f"_{name}: φ̂_{i + 1}",
                zorder=3 if is_p else 2,
            )
            ln.set_gid(f"phi_{scheme}_{i}")

        e = y_ref[None, :] - y
        var = sliding_variance(e, w)
        _mean_band(
            ax_c, k_var, var, color=color, label=name, gid=f"var_{scheme}",
            marker="o" if len(k_var) <= 20 else None,  # a short series stays visible
        )
        var_plotted.append(var)

    n_txt = _n_common(n_seen)
    ax_a.set_title(_n_title("(a) tracking", n_txt) if n_txt else "(a) tracking", loc="left", fontsize=10)
    ax_a.set_ylabel("y")
    ax_a.legend(loc="best", fontsize=8, ncol=min(4, len(schemes) + 1))

    ax_b.set_title(
        "(b) PG estimates, seed mean  (thick: pivot φ̂_p; thin dashed: other components)",
        loc="left",
        fontsize=10,
    )
    ax_b.set_ylabel("φ̂")
    if schemes:
        ax_b.legend(loc="best", fontsize=8)

    ax_c.set_title(
        _n_title(f"(c) variance of e = y* − y over sliding windows of {w} samples", n_txt)
        if n_txt
        else f"(c) variance of e = y* − y over sliding windows of {w} samples",
        loc="left",
        fontsize=10,
    )
    ax_c.set_ylabel("var(e)")
    ax_c.set_xlabel("k")
    if var_plotted:
        _maybe_log(ax_c, *var_plotted)
        ax_c.legend(loc="best", fontsize=8)

    for ax in (ax_a, ax_b, ax_c):
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def _n_common(ns: Sequence[int]) -> int | str | None:
    """One N for the titles if all schemes share it, else a range string."""
    if not ns:
        return None
    lo, hi = min(ns), max(ns)
    return lo if lo == hi else f"{lo}–{hi}"


def plot_observer(
    data: Mapping[str, np.ndarray],
    scenarios: Sequence[str],
    schemes: Sequence[str],
    *,
    labels: Mapping[str, str] | None = None,
    title: str = "",
) -> Figure:
    """Observer study: one row per scenario, three columns.

    (1) Tracking: ``y*(k)`` (black dashed, first line) and per scheme the seed
        mean of ``y(k)``, k = 0..K, with a min–max band.
    (2) Disturbance: the true ``d(k)``, k = 0..K-1 (black; seed mean with a grey
        min–max band) and, for every scheme whose ``dhat`` is not all zero, the
        seed mean of ``d̂(k)`` with a min–max band. Schemes without an
        observer are left out of this column.
    (3) RMSE vs trial j = 1..J per scheme: seed mean with markers and a
        min–max band (error bars if J = 1); log y-axis when all values are
        positive and span at least a decade, else linear.

    Args:
        data: mapping with ``y_ref`` (K+1,), and for each scenario ``s`` and
            scheme ``c``: ``y_<s>_<c>`` (N, K+1), ``dhat_<s>_<c>`` (N, K),
            ``rmse_trials_<s>_<c>`` (N, J), and ``d_<s>`` (N, K).
        scenarios: scenario names (rows, top to bottom).
        schemes: scheme names (colours C0, C1, ... in every row).
        labels: optional display names for schemes *and* scenarios
            (default ``name.upper()`` for schemes, the name for scenarios).
        title: figure suptitle (omitted if empty).

    Returns:
        A figure with ``3 * len(scenarios)`` axes in row-major order
        (``fig.axes[3*r + col]``). Line gids: ``"y_ref"``, ``"y_<s>_<c>"``,
        ``"d_<s>"``, ``"dhat_<s>_<c>"``, ``"rmse_<s>_<c>"``; bands
        ``"<line gid>_band"``.
    """
    if not scenarios:
        raise ValueError("plotting: plot_observer needs at least one scenario")
    y_ref = _get(data, "y_ref")
    if y_ref.ndim != 1:
        raise ValueError(f"plotting: 'y_ref' must be 1-D (K+1,), got shape {y_ref.shape}")
    kp1 = y_ref.shape[0]
    k_y = np.arange(kp1)
    k_u = np.arange(kp1 - 1)

    n_rows = len(scenarios)
    fig = Figure(figsize=(15.0, 3.6 * n_rows + 0.6), layout="constrained")
    axes = fig.subplots(n_rows, 3, squeeze=False)

    for r, s in enumerate(scenarios):
        ax_y, ax_d, ax_j = axes[r]
        s_name = labels[s] if labels and s in labels else s

        (ref_line,) = ax_y.plot(k_y, y_ref, color="k", ls="--", lw=1.3, label="y*")
        ref_line.set_gid("y_ref")

        d = _seeded(_get(data, f"d_{s}"), 2, f"d_{s}", kp1 - 1)
        _mean_band(ax_d, k_u, d, color="k", label="true d", gid=f"d_{s}", lw=1.0, band_alpha=0.15)
        ax_d.get_lines()[-1].set_zorder(4)  # the truth stays visible above the estimates

        ns: list[int] = []
        rmse_plotted: list[np.ndarray] = []
        n_est = 0
        for idx, c in enumerate(schemes):
            color = _COLORS[idx % len(_COLORS)]
            name = _label(c, labels)

            y = _seeded(_get(data, f"y_{s}_{c}"), 2, f"y_{s}_{c}", kp1)
            ns.append(y.shape[0])
            _mean_band(ax_y, k_y, y, color=color, label=name, gid=f"y_{s}_{c}")

            dhat = _seeded(_get(data, f"dhat_{s}_{c}"), 2, f"dhat_{s}_{c}", kp1 - 1)
            if np.any(dhat != 0):
                _mean_band(ax_d, k_u, dhat, color=color, label=f"{name}: d̂", gid=f"dhat_{s}_{c}", lw=1.2)
                n_est += 1

            rmse = _seeded(_get(data, f"rmse_trials_{s}_{c}"), 2, f"rmse_trials_{s}_{c}")
            trials = np.arange(1, rmse.shape[1] + 1)
            _mean_band(ax_j, trials, rmse, color=color, label=name, gid=f"rmse_{s}_{c}", marker="o")
            rmse_plotted.append(rmse)

        n_txt = _n_common(ns)
        head = f"{s_name}: "
        ax_y.set_title(_n_title(head + "tracking", n_txt) if n_txt else head + "tracking", loc="left", fontsize=9)
        ax_y.set_ylabel("y")
        ax_y.legend(loc="best", fontsize=7)

        ax_d.set_title(
            head + "disturbance: true d (black) vs estimate d̂"
            + ("" if n_est else "  (no scheme has an observer)"),
            loc="left",
            fontsize=9,
        )
        ax_d.set_ylabel("d, d̂")
        ax_d.legend(loc="best", fontsize=7)

        ax_j.set_title(head + "RMSE per trial" + (f"  ({BAND_DESCRIPTION})" if n_txt and n_txt != 1 else ""),
                       loc="left", fontsize=9)
        ax_j.set_ylabel("RMSE")
        if rmse_plotted:
            n_j = max(a.shape[1] for a in rmse_plotted)
            _maybe_log(ax_j, *rmse_plotted)
            if n_j <= 12:
                ax_j.set_xticks(np.arange(1, n_j + 1))
            ax_j.set_xlim(0.5, n_j + 0.5)
            ax_j.legend(loc="best", fontsize=7)

        if r == n_rows - 1:
            ax_y.set_xlabel("k")
            ax_d.set_xlabel("k")
            ax_j.set_xlabel("trial j")
        for ax in (ax_y, ax_d, ax_j):
            ax.grid(True, alpha=0.3)

    if title:
        fig.suptitle(title)
    return fig


def save(fig: Figure, path: str | Path) -> Path:
    """Save ``fig`` to ``path`` at dpi=120 (creating parent dirs) and close it.

    Returns the path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:  # only pyplot-managed figures need closing
        plt.close(fig)
    fig.clear()
    return path
