r"""Slotine–Li behind a control-barrier-function QP safety filter on the nominal model (baseline "cbf_qp").

Nominal torque :math:`\tau_0` = the adaptive Slotine–Li law (its estimate updated as usual). The
filter predicts :math:`\ddot q = \hat M^{-1}(\tau - \hat h)` with the controller's *nominal* model
(:math:`\hat h = \hat C\dot q + \hat g`, URDF parameters) and solves, every sample, with OSQP,

.. math::
   \min_{\tau,\ \xi}\ \|\tau - \tau_0\|^2 + p_\xi\|\xi\|^2\quad\text{s.t.}\quad
   |\tau| \le \tau_{\max},\quad \underline a \le \hat M^{-1}(\tau - \hat h) + \xi \le \bar a,

where, per joint, :math:`[\underline a, \bar a]` (:meth:`CbfQpSlotineLi.acceleration_box`) is the
intersection of the exponential-CBF conditions
:math:`\ddot\psi + 2\alpha_p\dot\psi + \alpha_p^2\psi \ge 0` for the position margins
:math:`\psi = A - q` and :math:`\psi = q - a` (relative degree 2) and
:math:`\dot\psi + \alpha_v\psi \ge 0` for the velocity margins :math:`\psi = \Delta_2 - \dot q`,
:math:`\dot q - \delta_2` (relative degree 1): every condition is on one joint's acceleration. The
slack :math:`\xi` (penalty :math:`p_\xi`) keeps the QP feasible when the effort limits and the
barrier constraints conflict; a solve that fails returns the saturated nominal torque. Model error
(the true plant is not the nominal one) is not accounted for: the campaign measures its effect.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ConfigError
from .base import FloatArray
from .slotine_li import SlotineLi


class CbfQpSlotineLi(SlotineLi):
    """Slotine–Li with a CBF-QP safety filter (``alpha_position`` :math:`\\alpha_1 = \\alpha_2`, ``alpha_velocity``)."""

    name = "cbf_qp"

    def __init__(
        self,
        *args: Any,
        alpha_position: float = 10.0,
        alpha_velocity: float = 20.0,
        slack_penalty: float = 1e6,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        for what, v in (
            ("alpha_position", alpha_position),
            ("alpha_velocity", alpha_velocity),
            ("slack_penalty", slack_penalty),
        ):
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"{what} must be finite and > 0, got {v}")
        self.alpha_position, self.alpha_velocity = float(alpha_position), float(alpha_velocity)
        self.slack_penalty = float(slack_penalty)
        self.effort = self.robot.effort_limit.copy()
        self._solver: Any = None
        self.last_status = ""

    # ------------------------------------------------------------------ the QP
    def acceleration_box(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per joint, the interval of :math:`\\ddot q` every barrier constraint allows."""
        b = self.bounds
        a1 = a2 = self.alpha_position
        av = self.alpha_velocity
        with np.errstate(invalid="ignore"):
            up_pos = -(a1 + a2) * dq + a1 * a2 * (b.q_upper - q)
            lo_pos = -(a1 + a2) * dq - a1 * a2 * (q - b.q_lower)
        up = np.minimum(np.where(np.isnan(up_pos), np.inf, up_pos), av * (b.dq_upper - dq))
        lo = np.maximum(np.where(np.isnan(lo_pos), -np.inf, lo_pos), -av * (dq - b.dq_lower))
        return lo, up

    def filter(self, q: FloatArray, dq: FloatArray, tau0: FloatArray) -> FloatArray:
        """The safe torque closest to ``tau0`` (the QP of the module docstring)."""
        import osqp
        from scipy import sparse

        n = self.robot.nv
        Minv = self.robot.inverse_mass_matrix(q)
        a0 = -Minv @ self.robot.inverse_dynamics(q, dq, np.zeros(n))  # acceleration with tau = 0
        a_lo, a_up = self.acceleration_box(q, dq)
        # Conflicting conditions on one joint (lower above upper): ask, softly, for their midpoint.
        clash = a_lo > a_up
        if clash.any():
            mid = 0.5 * (a_lo + a_up)
            a_lo, a_up = np.where(clash, mid, a_lo), np.where(clash, mid, a_up)
        lim = np.where(np.isfinite(self.effort), self.effort, 1e20)
        big = 1e20
        # x = [tau (n), xi (n)]: a_lo <= a0 + Minv tau + xi <= a_up (xi penalised), -lim <= tau <= lim
        lower = np.concatenate([np.clip(a_lo - a0, -big, big), -lim])
        upper = np.concatenate([np.clip(a_up - a0, -big, big), lim])
        qvec = np.concatenate([-tau0, np.zeros(n)])
        data = _csc_data(Minv, n)
        if not (np.all(lower <= upper) and np.isfinite(data).all() and np.isfinite(qvec).all()):
            # OSQP would reject the update and silently solve the previous sample's problem
            self.last_status = "invalid data"
            return np.clip(tau0, -lim, lim)
        if self._solver is None:
            P = sparse.diags(np.concatenate([np.ones(n), np.full(n, self.slack_penalty)])).tocsc()
            pattern = np.block([[np.ones((n, n)), np.eye(n)], [np.eye(n), np.zeros((n, n))]])
            A = sparse.csc_matrix(pattern)
            A.data[:] = data
            self._solver = osqp.OSQP()
            self._solver.setup(
                P, qvec, A, lower, upper, verbose=False, eps_abs=1e-5, eps_rel=1e-5, polish=False, max_iter=2000
            )
        else:
            self._solver.update(q=qvec, l=lower, u=upper, Ax=data)
        res = self._solver.solve(raise_error=False)
        self.last_status = str(res.info.status)
        x = res.x
        if x is None or not np.all(np.isfinite(x[:n])) or "solved" not in self.last_status:
            return np.clip(tau0, -lim, lim)
        return np.clip(np.asarray(x[:n], dtype=float), -lim, lim)

    # ------------------------------------------------------------------ per-sample API
    def _command(self, Y: FloatArray, theta: FloatArray, aux: float, qc: FloatArray) -> tuple[FloatArray, bool]:
        """The Slotine–Li torque, filtered (the estimate moves as Slotine–Li's)."""
        tau0, finite = super()._command(Y, theta, aux, qc)
        if not finite:
            return tau0, False  # the caller raises, naming the joint
        tau = self.filter(self._x[0], self._x[1], tau0)
        return tau, bool(np.isfinite(tau).all())


def _csc_data(Minv: FloatArray, n: int) -> FloatArray:
    """Values of ``[[Minv, I], [I, 0]]`` in CSC order (column by column, rows ascending)."""
    cols = [np.concatenate([Minv[:, j], [1.0]]) for j in range(n)]  # column j: Minv[:, j], then I row n+j
    cols += [np.ones(1) for _ in range(n)]  # slack column j: the identity entry in row j
    return np.concatenate(cols)
