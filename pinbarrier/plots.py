r"""Plots of a run, headless: joints against their bounds, errors, torques, margins.

Every function takes a :class:`~pinbarrier.results.TrackingResult` and returns a Matplotlib
``Figure`` built on the Agg canvas directly (no ``pyplot``, no GUI backend, no global state), so
plots work on a server and inside tests. :func:`write_plots` writes all of them into a folder.

Normalised margin. The margin plots and the limit gauges of :mod:`pinbarrier.viz` share one
scale: for a joint coordinate :math:`x` with bounds :math:`\delta < x < \Delta`,

.. math::  \mu(x) = \frac{\min(x - \delta,\ \Delta - x)}{(\Delta - \delta)/2},

which is 1 in the middle of the interval, 0 on a bound and negative outside it. It is applied to
positions (:math:`\delta_1, \Delta_1`) and velocities (:math:`\delta_2, \Delta_2`); a joint with an
infinite bound has no margin (NaN). :func:`margin_color` maps :math:`\mu` to green (:math:`\mu \ge
0.3`), through yellow, to red (:math:`\mu \le 0.05`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from .results import TrackingResult

FloatArray = NDArray[np.float64]

SAFE_MARGIN = 0.3
"""Normalised margin at and above which a gauge is fully green."""
DANGER_MARGIN = 0.05
"""Normalised margin at and below which a gauge is fully red (a bound is approached)."""

_RED, _YELLOW, _GREEN = np.array([0.85, 0.1, 0.1]), np.array([0.95, 0.8, 0.1]), np.array([0.15, 0.7, 0.25])


def normalized_margin(x: ArrayLike, lower: ArrayLike, upper: ArrayLike) -> FloatArray:
    r""":math:`\mu(x)` of the module docstring, broadcast over ``x`` (time first); NaN where a bound is infinite."""
    x, lo, up = (np.asarray(a, dtype=float) for a in (x, lower, upper))
    finite = np.isfinite(lo) & np.isfinite(up)
    half = np.where(finite, 0.5 * (up - lo), 1.0)
    with np.errstate(invalid="ignore"):
        m = np.minimum(x - lo, up - x) / half
    return np.where(finite, m, np.nan)


def result_margins(result: TrackingResult) -> tuple[FloatArray, FloatArray]:
    """Normalised position and velocity margins of a run, each of shape (samples, nv)."""
    b = result.bounds
    return (
        normalized_margin(result.q, b.q_lower, b.q_upper),
        normalized_margin(result.dq, b.dq_lower, b.dq_upper),
    )


def margin_color(m: ArrayLike) -> FloatArray:
    """RGB in [0, 1] (shape ``(..., 3)``) for normalised margins: red ≤ 0.05 < yellow < 0.3 ≤ green; NaN is grey."""
    m = np.asarray(m, dtype=float)
    s = np.clip((np.nan_to_num(m, nan=1.0) - DANGER_MARGIN) / (SAFE_MARGIN - DANGER_MARGIN), 0.0, 1.0)[..., None]
    # red → yellow on the first half of the ramp, yellow → green on the second
    low = _RED + (_YELLOW - _RED) * np.clip(2 * s, 0, 1)
    rgb = np.where(s < 0.5, low, _YELLOW + (_GREEN - _YELLOW) * np.clip(2 * s - 1, 0, 1))
    return np.where(np.isnan(m)[..., None], 0.6, rgb)


# ---------------------------------------------------------------------------------------------- helpers
def _figure(n: int, title: str, ncols: int | None = None) -> tuple[Figure, list[Axes]]:
    """A figure with one axes per joint on a grid, sharing the time axis."""
    ncols = ncols or (1 if n <= 3 else 2)
    nrows = int(np.ceil(n / ncols))
    fig = Figure(figsize=(6.0 * ncols, 1.9 * nrows + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False).ravel().tolist()
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(title)
    for ax in axes[max(0, n - ncols) : n]:
        ax.set_xlabel("t [s]")
    return fig, axes[:n]


def _title(result: TrackingResult, what: str) -> str:
    return f"{result.robot_name} / {result.controller}: {what}"


def _bound_lines(ax: Axes, t: FloatArray, lo: float, up: float) -> None:
    for b in (lo, up):
        if np.isfinite(b):
            ax.axhline(b, color="tab:red", lw=1.0, ls="--")


# ---------------------------------------------------------------------------------------------- figures
def _plot_against_bounds(
    result: TrackingResult,
    actual: FloatArray,
    desired: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    what: str,
    unit: str,
) -> Figure:
    """Each joint's ``actual`` against ``desired`` and its bounds (red dashes)."""
    fig, axes = _figure(result.nv, _title(result, f"joint {what} and bounds"))
    for i, ax in enumerate(axes):
        ax.plot(result.t, desired[:, i], color="0.55", ls=":", lw=1.2, label="desired")
        ax.plot(result.t, actual[:, i], color="tab:blue", lw=1.2, label="actual")
        _bound_lines(ax, result.t, lower[i], upper[i])
        ax.set_ylabel(f"{result.joint_names[i]}\n[{unit}]", fontsize=8)
    axes[0].legend(loc="upper right", fontsize=7)
    return fig


def plot_positions(result: TrackingResult) -> Figure:
    """Each joint's position against the desired one and its position bounds δ₁, Δ₁ (red dashes)."""
    b = result.bounds
    return _plot_against_bounds(result, result.q, result.q_des, b.q_lower, b.q_upper, "positions", "rad")


def plot_velocities(result: TrackingResult) -> Figure:
    """Each joint's velocity against the desired one and its velocity bounds δ₂, Δ₂ (red dashes)."""
    b = result.bounds
    return _plot_against_bounds(result, result.dq, result.dq_des, b.dq_lower, b.dq_upper, "velocities", "rad/s")


def plot_tracking_errors(result: TrackingResult) -> Figure:
    """Position error :math:`q - q_d` and velocity error :math:`\\dot q - \\dot q_d` of every joint."""
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax_q, ax_v = fig.subplots(2, 1, sharex=True)
    for i, name in enumerate(result.joint_names):
        ax_q.plot(result.t, result.q[:, i] - result.q_des[:, i], lw=1.0, label=name)
        ax_v.plot(result.t, result.dq[:, i] - result.dq_des[:, i], lw=1.0)
    ax_q.set_ylabel("q - q_d [rad]")
    ax_v.set_ylabel("dq - dq_d [rad/s]")
    ax_v.set_xlabel("t [s]")
    ax_q.legend(fontsize=7, ncol=min(4, result.nv))
    fig.suptitle(_title(result, "tracking errors"))
    return fig


def plot_parameter_errors(result: TrackingResult) -> Figure:
    """:math:`\\|\\hat\\theta - \\theta\\|` over time and each parameter's error (thin lines)."""
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax_n, ax_p = fig.subplots(2, 1, sharex=True)
    err = result.theta_hat - result.theta_true[None, :]
    ax_n.plot(result.t, np.linalg.norm(err, axis=1), color="k", lw=1.4)
    ax_n.set_ylabel("|theta_hat - theta|")
    moving = np.flatnonzero(np.ptp(err, axis=0) > 0) if len(result.t) else np.array([], int)
    shown = moving if moving.size else np.arange(err.shape[1])
    for j in shown:
        ax_p.plot(result.t, err[:, j], lw=0.7)
    ax_p.set_ylabel("theta_hat - theta (each)")
    ax_p.set_xlabel("t [s]")
    ax_p.set_title(f"{moving.size} of {err.shape[1]} parameters adapted", fontsize=8)
    fig.suptitle(_title(result, "parameter errors"))
    return fig


def plot_torques(result: TrackingResult) -> Figure:
    """Commanded and applied torque of every joint against its effort limit (red dashes)."""
    fig, axes = _figure(result.nv, _title(result, "torques and effort limits"))
    for i, ax in enumerate(axes):
        ax.plot(result.t, result.tau_cmd[:, i], color="0.6", lw=1.0, label="commanded")
        ax.plot(result.t, result.tau[:, i], color="tab:purple", lw=1.0, label="applied")
        lim = result.effort_limit[i]
        _bound_lines(ax, result.t, -lim, lim)
        ax.set_ylabel(f"{result.joint_names[i]}\n[N m]", fontsize=8)
    axes[0].legend(loc="upper right", fontsize=7)
    return fig


def plot_margins(result: TrackingResult) -> Figure:
    """Normalised position and velocity margins :math:`\\mu` over time, with the gauges' colour zones."""
    mq, mv = result_margins(result)
    fig = Figure(figsize=(8.0, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 1, sharex=True)
    for ax, m, what in ((axes[0], mq, "position"), (axes[1], mv, "velocity")):
        ax.axhspan(-1.0, DANGER_MARGIN, color=_RED, alpha=0.12, lw=0)
        ax.axhspan(DANGER_MARGIN, SAFE_MARGIN, color=_YELLOW, alpha=0.12, lw=0)
        for i, name in enumerate(result.joint_names):
            if np.isfinite(m[:, i]).any():
                ax.plot(result.t, m[:, i], lw=1.0, label=name)
        ax.axhline(0.0, color="tab:red", lw=1.0)
        lowest = np.nanmin(m) if np.isfinite(m).any() else 0.0
        ax.set_ylim(min(-0.05, lowest - 0.05), 1.02)
        ax.set_ylabel(f"{what} margin mu")
    axes[0].legend(fontsize=7, ncol=min(4, result.nv))
    axes[1].set_xlabel("t [s]")
    fig.suptitle(_title(result, "normalised margins (1 = middle of the range, 0 = on a bound)"))
    return fig


PLOTS: dict[str, Callable[[TrackingResult], Figure]] = {
    "positions": plot_positions,
    "velocities": plot_velocities,
    "tracking_errors": plot_tracking_errors,
    "parameter_errors": plot_parameter_errors,
    "torques": plot_torques,
    "margins": plot_margins,
}
"""Every plot by the file stem :func:`write_plots` gives it."""


def _savefig(fig: Figure, path: Path, *, dpi: int, fmt: str) -> None:
    fig.savefig(path, dpi=dpi, format=fmt)


def write_plots(result: TrackingResult, folder: str | Path, fmt: str = "png", dpi: int = 110) -> list[Path]:
    """Write every plot of :data:`PLOTS` as ``folder/<name>.<fmt>``; returns the paths written."""
    from .validation import atomic_write

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, make in PLOTS.items():
        fig = make(result)
        path = folder / f"{name}.{fmt}"
        atomic_write(path, functools.partial(_savefig, fig, dpi=dpi, fmt=fmt))  # nothing half-written
        paths.append(path)
    return paths
