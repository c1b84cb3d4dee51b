r"""An adaptive integrator that tells a trial point from the solution.

An explicit Runge–Kutta step evaluates the right-hand side :math:`f(t, x)` at *trial points*: the
stages of Dormand–Prince 5(4), the end point of a step that the error control may still reject,
the probe of an initial step size. None of them is on the solution. A closed loop whose law is
defined only inside the bounds (the printed law's barrier transform, :math:`B(z)` undefined for
:math:`z` outside :math:`(a, A)`) raises :class:`~pinbarrier.errors.NonFiniteError` at such a point
while the solution itself may pass well inside. Ending the run there reports a failure that the
solution does not have.

:func:`integrate` drives scipy's ``RK45`` stepper by hand (the same Dormand–Prince pair and error
control as ``solve_ivp(method="RK45")``) and separates the two:

* **A trial point outside the domain rejects the step**: ``RK45.step()`` raises before it commits
  anything (scipy 1.17 ``rk.py``: ``self.t``, ``self.y``, ``self.f`` and ``self.h_abs`` are assigned
  only after a step is accepted; only the stage buffer ``K`` is scratch), so the step is retried
  from the same state with half the step size. A right-hand side that returns a non-finite value is
  treated the same way.
* **Only the solution ends the run.** If the step has to shrink below ``h_min`` to stay in the
  domain, the solution itself is at the domain's edge (its stages lie within
  :math:`O(h\,|f|)` of it): the run ends there with status ``"domain"`` at the last accepted time.
* **Events are located on the dense output.** ``events(t, x)`` returns a vector :math:`g`,
  positive inside; after every accepted step its sign is checked at the step's end and at the
  output times inside the step, and a change of sign is located by a root-find (Brent) on the
  step's interpolant. A terminal event ends the run at the root; a non-terminal one is recorded.

Output is on the requested grid, taken from the dense output of the step that contains each time,
in one pass over the whole run (no restarts, each of which would probe a new first step); a run
that ends early keeps every sample before its end.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import RK45
from scipy.optimize import brentq

from .errors import ConfigError, NonFiniteError

FloatArray = NDArray[np.float64]
Status = Literal["completed", "event", "domain", "failed", "budget"]


@dataclass
class Crossing:
    """A located change of sign of one event component, from positive to non-positive."""

    t: float
    index: int
    x: FloatArray


@dataclass
class Solution:
    """What :func:`integrate` returns."""

    status: Status
    """``"completed"`` (reached the end), ``"event"`` (a terminal event), ``"domain"`` (the
    solution reached the edge of the right-hand side's domain), ``"failed"`` (error control) or
    ``"budget"`` (``max_steps`` used up)."""
    t: FloatArray
    """The output times reached, a prefix of ``t_eval``."""
    x: FloatArray
    """The solution at ``t``, shape ``(len(t), n)``."""
    t_end: float
    """Last time of the solution: the end, the terminal event's root or the last accepted step."""
    x_end: FloatArray
    crossings: list[Crossing] = field(default_factory=list)
    """Every located event, in time order (the terminal one last)."""
    error: Exception | None = None
    """For ``"domain"``: the exception raised at the last rejected trial point."""
    reach: FloatArray | None = None
    r"""For ``"domain"``: per component, how far the last rejected step's trial points can lie from
    ``x_end`` (:math:`h\,\max_i\sum_j|a_{ij}|\,|f(t_{end}, x_{end})|`): the domain's edge is
    about that close to the solution."""
    message: str = ""
    n_accepted: int = 0
    n_domain_rejected: int = 0
    """Steps rejected because a trial point was outside the domain."""


DomainErrors = tuple[type[Exception], ...]
# A stage of a step of size h from x is x + h sum_j a_ij k_j (the end point x + h sum_j b_j k_j):
# at most h * max_i sum_j |a_ij| * |f| from x, with |f| near the solution's derivative.
_STAGE_REACH = float(max(np.abs(RK45.A).sum(axis=1).max(), np.abs(RK45.B).sum()))


def integrate(
    rhs: Callable[[float, FloatArray], ArrayLike],
    t_span: tuple[float, float],
    x0: ArrayLike,
    t_eval: ArrayLike,
    *,
    rtol: float = 1e-7,
    atol: float = 1e-9,
    max_step: float = np.inf,
    first_step: float | None = None,
    events: Callable[[float, FloatArray], ArrayLike] | None = None,
    terminal: bool | Sequence[bool] = True,
    h_min: float = 1e-11,
    domain_errors: DomainErrors = (NonFiniteError,),
    progress: Callable[[float], None] | None = None,
    max_steps: int | None = None,
    stall: tuple[int, float] | None = None,
) -> Solution:
    """Integrate :math:`\\dot x = f(t, x)` over ``t_span``; see the module docstring.

    Args:
        rhs: :math:`f(t, x)`; may raise one of ``domain_errors`` where it is undefined.
        t_span: ``(t0, t1)`` with ``t1 > t0``.
        x0: the start state; ``rhs(t0, x0)`` must be defined (it is on the solution).
        t_eval: increasing output times inside ``t_span``.
        rtol, atol, max_step: error control and largest step, as in ``solve_ivp``.
        first_step: the first trial step; default ``min(max_step, (t1 - t0) / 100)`` (no probe
            evaluation, which would be another trial point).
        events: :math:`g(t, x)`, a vector positive inside.
        terminal: whether an event ends the run (one flag, or one per component).
        h_min: a step that must shrink below this to keep its trial points in the domain ends the
            run with status ``"domain"``.
        domain_errors: the exceptions that mean "outside the domain" (others propagate).
        progress: called with the fraction of ``t_span`` done after each accepted step.
        max_steps: stop with status ``"budget"`` after this many step attempts (accepted or rejected
            on the domain): a stiff stretch that an explicit method crosses only in tiny steps ends
            the run there instead of running for hours.
        stall: ``(n, span)``: stop with status ``"budget"`` too when the last ``n`` step attempts
            advanced less than ``span`` in time (a stiff stretch, found sooner than by ``max_steps``).
    """
    t0, t1 = float(t_span[0]), float(t_span[1])
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise ConfigError(f"t_span must be finite and increasing, got {t_span}")
    grid = np.asarray(t_eval, dtype=float)
    if grid.ndim != 1 or (np.diff(grid) <= 0).any() or (len(grid) and (grid[0] < t0 or grid[-1] > t1)):
        raise ConfigError("t_eval must be increasing and inside t_span")
    if not (h_min > 0 and max_step > 0):
        raise ConfigError(f"h_min and max_step must be > 0, got {h_min} and {max_step}")
    x0 = np.asarray(x0, dtype=float)

    def f(t: float, x: FloatArray) -> FloatArray:
        dx = np.asarray(rhs(t, x), dtype=float)
        if not np.isfinite(dx).all():  # a non-finite derivative is outside the domain too
            raise NonFiniteError(f"right-hand side is not finite at t = {t:.6g}")
        return dx

    catch: tuple[type[Exception], ...] = (*domain_errors, NonFiniteError)
    h0 = min(max_step, (t1 - t0) / 100) if first_step is None else float(first_step)
    solver = RK45(f, t0, x0, t1, rtol=rtol, atol=atol, max_step=max_step, first_step=h0)
    out_x = np.empty((len(grid), x0.size))
    k = 0  # next output time
    while k < len(grid) and grid[k] == t0:
        out_x[k] = x0
        k += 1
    flags = None if events is None else _flags(terminal, np.asarray(events(t0, x0)).size)
    g_prev = None if events is None else np.asarray(events(t0, x0), dtype=float)
    crossings: list[Crossing] = []
    history: deque[float] = deque(maxlen=stall[0] if stall is not None else 1)
    n_acc = n_dom = 0
    last_error: Exception | None = None

    def result(
        status: Status, t_end: float, x_end: FloatArray, message: str, reach: FloatArray | None = None
    ) -> Solution:
        return Solution(
            status, grid[:k].copy(), out_x[:k].copy(), t_end, x_end, crossings, last_error, reach, message, n_acc, n_dom
        )

    while solver.status == "running":
        t_old, x_old = solver.t, solver.y.copy()
        attempts = n_acc + n_dom
        history.append(t_old)  # the times of the last stall[0] attempts
        stalled = stall is not None and len(history) == stall[0] and t_old - history[0] < stall[1]
        if (max_steps is not None and attempts >= max_steps) or stalled:
            h = solver.step_size if solver.step_size is not None else solver.h_abs
            why = f"the last {stall[0]} advanced less than {stall[1]:.2g}" if stalled and stall else "step budget"
            msg = f"{attempts} steps used by t = {t_old:.6g} ({why}; last step {h:.2g}: stiff there)"
            return result("budget", t_old, x_old, msg)
        try:
            msg = solver.step()
        except catch as exc:
            # A trial point left the domain; nothing was committed (module docstring): retry shorter.
            n_dom += 1
            last_error = exc
            tried = min(solver.h_abs, solver.max_step, t1 - solver.t)
            if tried <= h_min:
                reach = tried * _STAGE_REACH * np.abs(solver.f)
                msg = f"the solution reached the edge of the domain at t = {t_old:.6g}: {exc}"
                return result("domain", t_old, x_old, msg, reach)
            solver.h_abs = 0.5 * tried
            continue
        if solver.status == "failed":
            return result("failed", t_old, x_old, f"integration failed at t = {t_old:.6g}: {msg}")
        n_acc += 1
        dense = solver.dense_output()
        t_new = solver.t
        j = int(np.searchsorted(grid, t_new, side="right"))  # output times in (t_old, t_new]
        inner = grid[k:j]
        xs = dense(inner).T if len(inner) else np.empty((0, x0.size))
        if len(inner) and inner[-1] == t_new:
            xs[-1] = solver.y  # the step's own end point, not its interpolant
        if events is not None:
            assert g_prev is not None and flags is not None
            ts = np.append(inner, t_new) if not len(inner) or inner[-1] != t_new else inner
            pts = np.vstack([xs, solver.y]) if len(ts) > len(inner) else xs
            hit, g_prev = _first_crossing(events, dense, t_old, g_prev, ts, pts, flags, crossings)
            if hit is not None:  # terminal: keep the output strictly before the root
                n_before = int(np.searchsorted(inner, hit.t, side="left"))
                out_x[k : k + n_before] = xs[:n_before]
                k += n_before
                return result("event", hit.t, hit.x, f"event {hit.index} at t = {hit.t:.6g}")
        out_x[k:j] = xs
        k = j
        if progress is not None:
            progress((t_new - t0) / (t1 - t0))
    return result("completed", solver.t, solver.y.copy(), "completed")


def _flags(terminal: bool | Sequence[bool], m: int) -> NDArray[np.bool_]:
    flags = np.broadcast_to(np.asarray(terminal, dtype=bool), (m,)) if np.ndim(terminal) == 0 else None
    if flags is None:
        flags = np.asarray(terminal, dtype=bool)
        if flags.shape != (m,):
            raise ConfigError(f"terminal must be one flag or {m} flags, got shape {flags.shape}")
    return flags


def _first_crossing(
    events: Callable[[float, FloatArray], ArrayLike],
    dense: Callable[[float], FloatArray],
    t_old: float,
    g_old: FloatArray,
    ts: FloatArray,
    xs: FloatArray,
    flags: NDArray[np.bool_],
    crossings: list[Crossing],
) -> tuple[Crossing | None, FloatArray]:
    """Locate the sign changes of ``g`` between the check points ``ts`` of one accepted step.

    Records every crossing in ``crossings``; returns the first terminal one (or None) and ``g`` at
    the step's end (so that a component that stays crossed is not reported again).
    """
    ta, ga = t_old, g_old
    for tb, xb in zip(ts, xs, strict=True):
        gb = np.asarray(events(float(tb), xb), dtype=float)
        down = np.flatnonzero((ga > 0) & (gb <= 0))
        if len(down):
            found = []
            for i in down:

                def gi(t: float, i: int = int(i)) -> float:
                    return float(np.asarray(events(t, dense(t)), dtype=float)[i])

                root = brentq(gi, ta, tb, xtol=1e-14, rtol=4 * np.finfo(float).eps) if gi(tb) <= 0 < gi(ta) else tb
                found.append(Crossing(float(root), int(i), np.asarray(dense(root), dtype=float)))
            found.sort(key=lambda c: c.t)
            for c in found:
                crossings.append(c)
                if flags[c.index]:
                    return c, gb
        ta, ga = float(tb), gb
    return None, ga
