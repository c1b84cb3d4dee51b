r"""Physical consistency of the parameter estimate: every body's pseudo-inertia stays positive semidefinite
(docs/theory.md §5.1, "A physically consistent estimate").

A body's 10 parameters :math:`\theta_b = (m, mc, \bar I)` (Pinocchio's order, :math:`\bar I` about the body's
origin) are those of a rigid body, some mass distribution, iff its pseudo-inertia

.. math::
   J(\theta_b) = \begin{pmatrix} \Sigma & mc \\ mc^T & m \end{pmatrix},\qquad
   \Sigma = \tfrac12\mathrm{tr}(\bar I)\,\mathbb 1 - \bar I,

is positive semidefinite (Wensing, Kim, Slotine 2017). :math:`J` is linear and one to one in :math:`\theta_b`, and
the body's spatial inertia is a linear, order-keeping function of it, so a floor on every :math:`J(\hat\theta_b)`
makes :math:`\hat M(q)` a mass matrix at every :math:`q` (docs/theory.md §5.1, Proposition C).

The box projection of the adaptation (:class:`~pinbarrier.controllers.projection.ParameterBox`) does not keep
:math:`J \succeq 0`: with an unknown payload the estimate leaves the set within tens of milliseconds on every arm
measured (``benchmarks/consistency.py``). With ``Controller(consistent=True)`` (opt-in), after each clipped Euler
step :func:`keep_consistent` takes every body whose :math:`J(\hat\theta_b) - \epsilon_bI` is not positive
semidefinite and

1. up to :data:`CUTS` times, projects it in the adaptation's own metric :math:`\Gamma^{-1}` (:math:`\Gamma`
   diagonal) onto the box intersected with the half-space :math:`v^TJ(\theta_b)v \ge \epsilon_b + \mathrm{tol}_b`,
   :math:`v` the least eigenvector of :math:`J`: :math:`\theta(\mu) = \mathrm{clip}(x + \mu\Gamma a)`, :math:`a`
   the gradient of :math:`v^TJv` (linear in :math:`\theta_b`), with the least :math:`\mu \ge 0` that reaches the
   plane (the KKT conditions). Each such set contains every consistent point of the box, so these steps bring the
   estimate no farther, in that metric, from a true :math:`\theta` that is consistent with margin and in the box
   (docs/theory.md §5.1, Proposition C);
2. if the body is still below its floor, moves it along the segment to its initial estimate :math:`\theta_{0,b}` by
   the least fraction :math:`t \in (0, 1]` that lifts it: :math:`J` is linear, so
   :math:`(1-t)(J(\theta_b) - \epsilon_bI) + t(J(\theta_{0,b}) - \epsilon_bI)` has a least eigenvalue concave in
   :math:`t` and nonnegative at :math:`t = 1` (closed form by a Cholesky factor, or a bisection). Both ends are in
   the box, which is convex.

:math:`\epsilon_b` = :data:`FLOOR` :math:`\lambda_{\min}(J(\theta_{0,b}))`: a body whose initial estimate is a
proper rigid body keeps a positive definite :math:`J`; a massless body (:math:`J = 0`) or a point mass (rank 1)
keeps a semidefinite one, to the rounding tolerance. A body whose initial estimate is not a rigid body (pybullet's
xArm6 URDF has one whose inertia breaks the triangle inequality by 7 %) has :math:`\epsilon_b =
\lambda_{\min}(J(\theta_{0,b})) < 0`: it is kept no less consistent than it started.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError, PinbarrierWarning
from .kernels import jit

FloatArray = NDArray[np.float64]

FLOOR = 1e-3
r""":math:`\epsilon_b / \lambda_{\min}(J(\theta_{0,b}))`: how far inside the cone a body with a positive definite
initial pseudo-inertia is kept."""
CUTS = 8
"""Half-space projections per body and sample before the bisection toward :math:`\theta_0` (the last resort)."""
TOLERANCE = 1e-12
"""Rounding allowance on the least eigenvalue, relative to the body's scale :math:`1 + \\mathrm{tr}\\,J(\\theta_0)`."""


class Consistency(NamedTuple):
    """What :func:`keep_consistent` needs: the anchor :math:`\\theta_0` and each body's floor and tolerance."""

    theta0: FloatArray
    """(10 nb,) the initial estimate, each body's pseudo-inertia positive semidefinite."""
    eps: FloatArray
    r"""(nb,) :math:`\epsilon_b`, the least eigenvalue each body's :math:`J` is kept at or above."""
    tol: FloatArray
    """(nb,) rounding allowance below :math:`\\epsilon_b`."""


def pseudo_inertia(theta_b: ArrayLike) -> FloatArray:
    """The 4×4 pseudo-inertia :math:`J` of one body's 10 parameters (Pinocchio's order)."""
    p = np.ascontiguousarray(theta_b, dtype=np.float64)
    if p.shape != (10,):
        raise ConfigError(f"a body has 10 parameters, got shape {p.shape}")
    out = np.empty((4, 4))
    pseudo_into(p, 0, out)
    return out


def least_eigenvalues(theta: ArrayLike) -> FloatArray:
    """Each body's least pseudo-inertia eigenvalue, :math:`\\lambda_{\\min}(J(\\theta_b))` (nb,)."""
    th = np.ascontiguousarray(theta, dtype=np.float64)
    return np.array([np.linalg.eigvalsh(pseudo_inertia(th[10 * b : 10 * b + 10]))[0] for b in range(th.size // 10)])


def consistency_of(theta0: ArrayLike, body_names: list[str] | None = None, warn: bool = True) -> Consistency:
    """The anchor and floors for an estimate that starts at ``theta0``. A body of ``theta0`` that is not a rigid body
    itself (a URDF inertia that breaks the triangle inequality, a negative mass) gets its own least eigenvalue as
    its floor: the estimate is kept no less consistent than it started (with a warning naming the body, if
    ``warn``)."""
    th = np.array(theta0, dtype=np.float64)
    if th.ndim != 1 or th.size % 10:
        raise ConfigError(f"theta0 must hold 10 parameters per body, got shape {th.shape}")
    nb = th.size // 10
    names = body_names if body_names is not None else [f"body {b}" for b in range(nb)]
    eps, tol = np.empty(nb), np.empty(nb)
    for b in range(nb):
        J = pseudo_inertia(th[10 * b : 10 * b + 10])
        lam = float(np.linalg.eigvalsh(J)[0])
        tol[b] = TOLERANCE * (1.0 + abs(float(np.trace(J))))
        eps[b] = FLOOR * lam if lam >= 0 else lam
        if lam < -tol[b] and warn:
            warnings.warn(
                f"theta0 of {names[b]!r} is not a rigid body: its pseudo-inertia has the eigenvalue {lam:.3g} < 0 "
                f"(mass {th[10 * b]:.4g} kg); the estimate is kept no less consistent than that. Give a physically "
                "consistent theta0 (e.g. the URDF's, robot.theta) for a positive definite estimate",
                PinbarrierWarning,
                stacklevel=3,
            )
    return Consistency(th, eps, tol)


def keep_consistent(
    theta: FloatArray, lower: FloatArray, upper: FloatArray, gamma: FloatArray, consistency: Consistency
) -> int:
    """In place: every body of ``theta`` (inside the box ``lower``, ``upper``) whose pseudo-inertia is below its
    floor moved back into the consistent set and the box, in the metric of the diagonal adaptation gain ``gamma``
    (:func:`retract`, the module docstring); the number of bodies moved."""
    return int(retract(theta, lower, upper, gamma, *consistency)[0])


# ---------------------------------------------------------------------- compiled
@jit
def pseudo_into(p, k, out):  # type: ignore[no-untyped-def]
    """The pseudo-inertia of the parameters ``p[k:k+10]`` into ``out`` (4×4)."""
    m, hx, hy, hz = p[k], p[k + 1], p[k + 2], p[k + 3]
    ixx, ixy, iyy, ixz, iyz, izz = p[k + 4], p[k + 5], p[k + 6], p[k + 7], p[k + 8], p[k + 9]
    half = 0.5 * (ixx + iyy + izz)
    out[0, 0], out[0, 1], out[0, 2], out[0, 3] = half - ixx, -ixy, -ixz, hx
    out[1, 0], out[1, 1], out[1, 2], out[1, 3] = -ixy, half - iyy, -iyz, hy
    out[2, 0], out[2, 1], out[2, 2], out[2, 3] = -ixz, -iyz, half - izz, hz
    out[3, 0], out[3, 1], out[3, 2], out[3, 3] = hx, hy, hz, m


@jit
def _cholesky_into(A, L):  # type: ignore[no-untyped-def]
    """Whether the symmetric 4×4 ``A`` is positive definite (Cholesky's pivots all > 0; a sufficient test), its
    factor into ``L`` where it is."""
    L[:] = 0.0
    for j in range(4):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, 4):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return True


@jit
def _least(J, J0, t, eps):  # type: ignore[no-untyped-def]
    r""":math:`\lambda_{\min}((1-t)J + tJ_0) - \epsilon`."""
    return np.linalg.eigvalsh((1.0 - t) * J + t * J0)[0] - eps


@jit
def cut_direction(v, a):  # type: ignore[no-untyped-def]
    r"""Into ``a``: the gradient of :math:`v^TJ(\theta_b)v` in the 10 parameters (it is linear in them)."""
    v0, v1, v2, v3 = v[0], v[1], v[2], v[3]
    a[0], a[1], a[2], a[3] = v3 * v3, 2.0 * v0 * v3, 2.0 * v1 * v3, 2.0 * v2 * v3
    a[4] = 0.5 * (-v0 * v0 + v1 * v1 + v2 * v2)  # Ixx: J00 = (-Ixx + Iyy + Izz)/2, J11, J22 = (Ixx - Iyy + Izz)/2, ...
    a[5] = -2.0 * v0 * v1  # Ixy: J01 = -Ixy
    a[6] = 0.5 * (v0 * v0 - v1 * v1 + v2 * v2)  # Iyy
    a[7] = -2.0 * v0 * v2  # Ixz
    a[8] = -2.0 * v1 * v2  # Iyz
    a[9] = 0.5 * (v0 * v0 + v1 * v1 - v2 * v2)  # Izz


@jit
def cut(theta, k0, a, c, gamma, lower, upper):  # type: ignore[no-untyped-def]
    r"""In place on ``theta[k0:k0+10]`` = :math:`x`: its projection, in the metric :math:`\Gamma^{-1}` (``gamma``
    diagonal), onto :math:`\{a^T\theta \ge c\} \cap` the box: :math:`\theta(\mu) = \mathrm{clip}(x + \mu\Gamma a)`
    with the least :math:`\mu \ge 0` such that :math:`a^T\theta(\mu) \ge c` (KKT; :math:`a^T\theta(\mu)` is
    nondecreasing in :math:`\mu`), found by doubling and bisection. False if no :math:`\mu` reaches :math:`c` (the
    box and the half-space do not meet along it); then ``theta`` is unchanged."""
    x = theta[k0 : k0 + 10].copy()

    def value(mu):  # type: ignore[no-untyped-def]
        f = 0.0
        for k in range(10):
            i = k0 + k
            f += a[k] * min(max(x[k] + mu * gamma[i] * a[k], lower[i]), upper[i])
        return f

    norm = 0.0
    for k in range(10):
        norm += gamma[k0 + k] * a[k] * a[k]
    if not norm > 0.0:
        return False
    hi = max((c - value(0.0)) / norm, 0.0)  # the step without the box
    for _ in range(60):
        if value(hi) >= c:
            break
        hi = 2.0 * hi + 1e-300
    else:
        return False
    lo = 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if value(mid) >= c:
            hi = mid
        else:
            lo = mid
    for k in range(10):
        i = k0 + k
        theta[i] = min(max(x[k] + hi * gamma[i] * a[k], lower[i]), upper[i])
    return True


@jit
def _toward(J, J0, eps, tol):  # type: ignore[no-untyped-def]
    r"""The least :math:`t \in [0, 1]` with :math:`\lambda_{\min}((1-t)J + tJ_0) \ge e = \epsilon - \mathrm{tol}`.
    Where :math:`B = J_0 - eI \succ 0` (Cholesky :math:`B = LL^T`) it is :math:`t = -\mu/(1 - \mu)`,
    :math:`\mu = \lambda_{\min}(L^{-1}(J - eI)L^{-T}) < 0`, since :math:`(1-t)A + tB \succeq 0 \iff
    (1-t)\mu + t \ge 0`; checked, and else (a singular :math:`B`: a massless body, a point mass; or rounding) a
    bisection, to the last bit of :math:`t` (53 halvings), on the concave least eigenvalue."""
    A = J.copy()
    B = J0.copy()
    for r in range(4):  # the floor with its tolerance, as the check below and the bisection take it
        A[r, r] -= eps - tol
        B[r, r] -= eps - tol
    L = np.empty((4, 4))
    if _cholesky_into(B, L):  # the test; LAPACK's factor below, whose rounding run v22's rows carry
        Li = np.linalg.inv(np.linalg.cholesky(B))
        mu = np.linalg.eigvalsh(Li @ A @ Li.T)[0]
        if mu < 0.0:
            t0 = min(1.0, -mu / (1.0 - mu))
            for k in range(8):  # rounding: nudge up, by 1e-14 of the way to 1 and then 10 times more each try
                t = t0 if k == 0 else min(1.0, t0 + (1.0 - t0) * 10.0 ** (k - 15))
                if _least(J, J0, t, eps) >= -tol:
                    return t
    lo, hi = 0.0, 1.0  # the least eigenvalue is below the floor at lo and not at hi (concave in t)
    for _ in range(53):  # to the last bit of t, so that equal inputs to 1e-16 give equal outputs
        mid = 0.5 * (lo + hi)
        if _least(J, J0, mid, eps) >= -tol:
            hi = mid
        else:
            lo = mid
    return hi


@jit
def retract(theta, lower, upper, gamma, theta0, eps, tol):  # type: ignore[no-untyped-def]
    r""":func:`keep_consistent`, compiled. Per body whose pseudo-inertia is below its floor, up to :data:`CUTS` times:
    the projection, in the adaptation's metric :math:`\Gamma^{-1}` (``gamma`` diagonal), onto the box intersected
    with the half-space :math:`v^TJ(\theta_b)v \ge \epsilon_b + \mathrm{tol}_b` of the least eigenvector :math:`v`
    (:func:`cut`); if the body is still below its floor, the bisection toward :math:`\theta_0`. Returns the number
    of bodies moved and of those the bisection moved."""
    nb = theta.shape[0] // 10
    J, J0, A, L = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    a = np.empty(10)
    moved, bisected = 0, 0
    for b in range(nb):
        pseudo_into(theta, 10 * b, J)
        for r in range(4):
            for c in range(4):
                A[r, c] = J[r, c]
            A[r, r] -= eps[b]
        if _cholesky_into(A, L):  # J - eps I positive definite: the common case, a few dozen operations
            continue
        inside = False
        for i in range(CUTS + 1):
            # one eigendecomposition: the check after the last cut and the next cut's direction
            w, V = np.linalg.eigh(J)
            if w[0] - eps[b] >= -tol[b]:
                inside = True
                break
            if i == 0:
                moved += 1
            if i == CUTS:
                break
            cut_direction(V[:, 0], a)
            if not cut(theta, 10 * b, a, eps[b] + tol[b], gamma, lower, upper):
                break
            pseudo_into(theta, 10 * b, J)
        if inside:
            continue
        bisected += 1
        pseudo_into(theta0, 10 * b, J0)
        hi = _toward(J, J0, eps[b], tol[b])
        for k in range(10 * b, 10 * b + 10):
            theta[k] = (1.0 - hi) * theta[k] + hi * theta0[k]
    return moved, bisected


__all__ = [
    "FLOOR",
    "TOLERANCE",
    "Consistency",
    "consistency_of",
    "keep_consistent",
    "least_eigenvalues",
    "pseudo_inertia",
]
