r"""Lemma 9 (``docs/theory.md`` §8.2): one torque's accelerations over the payload's mass, by Woodbury.

For a fixed torque, arm (its scales) and payload point, a point mass :math:`m` changes the acceleration to

.. math:: a(m) = (M_s + mJ^TJ)^{-1}(b - mJ^Tc) = a_s - GV\mathrm{diag}(\varphi_i(m))V^Tu,

with :math:`b = \tau - h_s`, :math:`a_s = M_s^{-1}b`, :math:`G = M_s^{-1}J^T`,
:math:`JG = V\mathrm{diag}(\lambda)V^T`, :math:`u = Ja_s + c` and :math:`\varphi_i(m) = m/(1 + m\lambda_i)`, each
increasing from 0. :func:`payload_mass_interval` bounds every joint over :math:`m \in [0, \bar m]` from it. It fixes
the links' scales and the payload's point; Lemma 10 (:mod:`.one_torque`) builds on :func:`mass_directions` to add
them, and the layer's second route uses that.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ShapeError

FloatArray = NDArray[np.float64]


class MassInterval(NamedTuple):
    """:func:`payload_mass_interval`: per joint, the acceleration's range over the payload's mass."""

    lower: FloatArray
    upper: FloatArray
    without: FloatArray  # a_s, the acceleration without the payload (m = 0)


def payload_mass_interval(M_s: ArrayLike, J: ArrayLike, b: ArrayLike, c: ArrayLike, m_max: float) -> MassInterval:
    r"""Bounds on :math:`a(m) = (M_s + mJ^TJ)^{-1}(b - mJ^Tc)` for every :math:`m \in [0, \bar m]` (Lemma 9).

    Args:
        M_s: the arm's mass matrix without the payload (symmetric positive definite, n × n).
        J: the payload point's translational Jacobian (3 × n, world-aligned).
        b: :math:`\tau - h_s`, the torque less the arm's bias without the payload.
        c: the point's acceleration at :math:`\ddot q = 0` less gravity, :math:`\alpha - g` (3).
        m_max: :math:`\bar m \ge 0`.
    """
    M = np.asarray(M_s, dtype=float)
    Jp, bb, cc = (np.asarray(x, dtype=float) for x in (J, b, c))
    n = M.shape[0]
    if M.shape != (n, n) or Jp.shape != (3, n) or bb.shape != (n,) or cc.shape != (3,):
        raise ShapeError(
            f"M_s (n, n), J (3, n), b (n,), c (3,) with one n; got {M.shape}, {Jp.shape}, {bb.shape}, {cc.shape}"
        )
    if not (np.isfinite(m_max) and m_max >= 0):
        raise ShapeError(f"m_max must be a finite mass >= 0, got {m_max}")
    a_s = np.linalg.solve(M, bb)
    GV, V, lam = mass_directions(M, Jp)
    phi_max = m_max / (1.0 + m_max * lam)
    w = GV * (V.T @ (Jp @ a_s + cc) * phi_max)[None, :]  # joint j, direction i, at phi_i's top
    return MassInterval(a_s - np.maximum(w, 0.0).sum(axis=1), a_s - np.minimum(w, 0.0).sum(axis=1), a_s)


def mass_directions(M_s: FloatArray, J: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Lemma 9's directions: :math:`GV` (n × 3), :math:`V` (3 × 3) and :math:`\lambda \ge 0`, with
    :math:`G = M_s^{-1}J^T` and :math:`JG = V\mathrm{diag}(\lambda)V^T`; for a stack of points' ``J`` (k, 3, n), a
    stack of each."""
    G = np.linalg.solve(M_s, np.swapaxes(J, -1, -2))  # n × 3
    JG = J @ G
    lam, V = np.linalg.eigh(0.5 * (JG + np.swapaxes(JG, -1, -2)))  # JM_s^{-1}J^T >= 0
    lam = np.maximum(lam, 0.0)  # the true lambda is >= 0, and 0 gives phi its widest range (m_max)
    return G @ V, V, lam
