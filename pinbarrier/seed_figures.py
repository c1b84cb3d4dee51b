"""The seed's Figures 2–4 (and the velocity figure it does not show) from tracking results.

Each function takes runs keyed by controller name (``"paper"``, ``"barrier"``, ``"slotine_li"``),
draws with matplotlib's object API (no pyplot state, works headless) and returns the figure;
:func:`write_seed_figures` saves the four as PNG. The seed's five parameters are computed from
Pinocchio's 20 by :func:`pinbarrier.seed.seed_parameters`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from . import seed
from .results import TrackingResult

WITH_BARRIER = ("paper", "barrier")
WITHOUT_BARRIER = "slotine_li"
_STYLE = {
    "paper": {"color": "tab:red", "label": 'with BF: "paper" (seed as printed)'},
    "barrier": {"color": "tab:blue", "label": 'with BF: "barrier" (project)'},
    "slotine_li": {"color": "tab:green", "label": 'without BF: "slotine_li"'},
}


def _end_note(r: TrackingResult) -> str:
    return "" if r.completed else f" (stopped at t = {r.t[-1]:.2f} s)"


def _bounds_lines(ax, lo: float, up: float) -> None:  # type: ignore[no-untyped-def]
    for v in (lo, up):
        ax.axhline(v, color="k", lw=1.0, ls="--")


def _states(runs: Mapping[str, TrackingResult], velocity: bool, title: str) -> Figure:
    fig = Figure(figsize=(10, 6.5), constrained_layout=True)
    axes = fig.subplots(2, 1, sharex=True)
    any_run = next(iter(runs.values()))
    b = any_run.bounds
    for j, ax in enumerate(axes):
        for name in (*WITH_BARRIER, WITHOUT_BARRIER):
            if name not in runs:
                continue
            r = runs[name]
            x = r.dq if velocity else r.q
            ax.plot(r.t, x[:, j], lw=1.3, **{**_STYLE[name], "label": _STYLE[name]["label"] + _end_note(r)})
        longest = max(runs.values(), key=lambda r: len(r.t))
        xd = longest.dq_des if velocity else longest.q_des
        ax.plot(longest.t, xd[:, j], color="k", lw=1.0, ls=":", label="desired (eq. 48)")
        lo, up = (b.dq_lower[j], b.dq_upper[j]) if velocity else (b.q_lower[j], b.q_upper[j])
        _bounds_lines(ax, lo, up)
        sym = r"\dot q" if velocity else "q"
        ax.set_ylabel(f"${sym}_{j + 1}$ [rad{'/s' if velocity else ''}]")
        ax.set_title(f"joint {j + 1}: bounds ({lo:g}, {up:g}) dashed")
        pad = 0.08 * (up - lo)
        ax.set_ylim(lo - pad, up + pad)
        if not velocity:
            _zoom_on_worst(ax, runs, j, lo, up)
    axes[0].legend(loc="upper left", fontsize=8, framealpha=0.9)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def _zoom_on_worst(ax, runs: Mapping[str, TrackingResult], j: int, lo: float, up: float) -> None:  # type: ignore[no-untyped-def]
    """Inset around the closest approach to a position bound over all runs (crossings are ~0.05 rad)."""
    best = None
    for r in runs.values():
        if len(r.t) < 2:
            continue
        m = np.minimum(r.q[:, j] - lo, up - r.q[:, j])
        k = int(np.argmin(m))
        if best is None or m[k] < best[0]:
            best = (m[k], r.t[k], lo if r.q[k, j] - lo < up - r.q[k, j] else up)
    if best is None or best[0] > 0.3:
        return
    _, tk, bound = best
    inset = ax.inset_axes((0.38, 0.06 if bound == lo else 0.62, 0.24, 0.32))
    for name, r in runs.items():
        inset.plot(r.t, r.q[:, j], color=_STYLE.get(name, {}).get("color", "k"), lw=1.2)
    longest = max(runs.values(), key=lambda r: len(r.t))
    inset.plot(longest.t, longest.q_des[:, j], color="k", ls=":", lw=1.0)
    inset.axhline(bound, color="k", ls="--", lw=1.0)
    inset.set_xlim(tk - 0.5, tk + 0.5)
    inset.set_ylim(bound - 0.15, bound + 0.15)
    inset.set_title(f"zoom: bound {bound:g}", fontsize=7)
    inset.tick_params(labelsize=7)


def figure2(runs: Mapping[str, TrackingResult], title: str = "Fig. 2: joint angles with and without BF") -> Figure:
    """Joint angles against time with and without the barrier, desired, both bounds."""
    return _states(runs, velocity=False, title=title)


def figure_velocities(
    runs: Mapping[str, TrackingResult], title: str = "Joint velocities against the eq. (49) bounds"
) -> Figure:
    """Joint velocities against their bounds (the seed constrains them but shows no figure)."""
    return _states(runs, velocity=True, title=title)


def figure3(
    runs: Mapping[str, TrackingResult], title: str = "Fig. 3: tracking errors with BF (q - q_d, dq - dq_d)"
) -> Figure:
    """Position and velocity tracking errors of the with-barrier runs (and |q - q_d| on a log scale)."""
    fig = Figure(figsize=(10, 8.5), constrained_layout=True)
    axes = fig.subplots(3, 1, sharex=True)
    for name in WITH_BARRIER:
        if name not in runs:
            continue
        r = runs[name]
        for j, ls in ((0, "-"), (1, "--")):
            lab = f"{name}, joint {j + 1}{_end_note(r)}"
            kw = {"ls": ls, "color": _STYLE[name]["color"], "lw": 1.2, "label": lab}
            e = r.q[:, j] - r.q_des[:, j]
            axes[0].plot(r.t, e, **kw)
            axes[1].plot(r.t, r.dq[:, j] - r.dq_des[:, j], **kw)
            axes[2].semilogy(r.t, np.maximum(np.abs(e), 1e-8), **kw)
    axes[0].set_ylabel("position error [rad]")
    axes[1].set_ylabel("velocity error [rad/s]")
    axes[2].set_ylabel("|position error| [rad]")
    for ax in axes[:2]:
        ax.axhline(0.0, color="k", lw=0.6)
    for ax in axes:
        ax.legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


def figure4(runs: Mapping[str, TrackingResult], title: str = "Fig. 4: parameter errors, seed's five θ") -> Figure:
    """:math:`\\hat\\vartheta - \\vartheta` for the seed's five parameters, one panel per with-barrier run."""
    names = [n for n in WITH_BARRIER if n in runs]
    fig = Figure(figsize=(10, 3.4 * max(1, len(names))), constrained_layout=True)
    axes = np.atleast_1d(fig.subplots(max(1, len(names)), 1, sharex=True))
    for ax, name in zip(axes, names, strict=False):
        r = runs[name]
        err = seed.seed_parameters(r.theta_hat) - seed.seed_parameters(r.theta_true)
        for i in range(len(seed.SEED_PARAMETER_NAMES)):
            ax.plot(r.t, err[:, i], lw=1.2, label=rf"$\tilde\theta_{i + 1}$")
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel("estimate - true")
        ax.set_title(f"{_STYLE[name]['label']}{_end_note(r)}")
        ax.legend(fontsize=8, ncol=5, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return fig


FIGURES = {
    "fig2_joint_angles": figure2,
    "fig3_tracking_errors": figure3,
    "fig4_parameter_errors": figure4,
    "fig_velocities": figure_velocities,
}


def write_seed_figures(
    runs: Mapping[str, TrackingResult], out_dir: str | Path, suffix: str = "", dpi: int = 110
) -> list[Path]:
    """Save the four figures as ``<name><suffix>.png`` in ``out_dir``; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    mode = next(iter(runs.values())).mode
    for name, make in FIGURES.items():
        fig = make(runs)
        fig.suptitle(f"{fig.get_suptitle()}  [{mode}]")
        path = out / f"{name}{suffix}.png"
        fig.savefig(path, dpi=dpi)
        paths.append(path)
    return paths
