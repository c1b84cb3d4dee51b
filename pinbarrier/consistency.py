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
measured (``benchmarks/consistency.py``). So by default (``Controller(consistent=True)``), after each clipped Euler
step :func:`keep_consistent` takes every body whose :math:`J(\hat\theta_b) - \epsilon_bI` is not positive
semidefinite and

1. up to :data:`CUTS` times, projects it in the adaptation's own metric :math:`\Gamma^{-1}` (:math:`\Gamma`
   diagonal) onto the box intersected with the half-space :math:`v^TJ(\theta_b)v \ge c_b`, :math:`v` the least
   eigenvector of :math:`J` and :math:`c_b = \epsilon_b + \mathrm{tol}_b + \min(d_b, \delta_b)` (as far above the
   floor as the body is below it, :math:`d_b`, at most :math:`\delta_b`: :data:`AIM`):
   :math:`\theta(\mu) = \mathrm{clip}(x + \mu\Gamma a)`, :math:`a` the gradient of :math:`v^TJv` (linear in
   :math:`\theta_b`), with the least :math:`\mu \ge 0` that reaches the plane (the KKT conditions, solved exactly by
   walking the clip's breakpoints). Each such set contains every point of the box whose bodies are at least
   :math:`c_b` inside the cone, so these steps bring the estimate no farther, in that metric, from a true
   :math:`\theta` that is consistent with that margin and in the box (docs/theory.md §5.1, Proposition C);
2. if the body is still below its floor, moves it along the segment to its initial estimate :math:`\theta_{0,b}` by
   the least fraction :math:`t \in (0, 1]` that lifts it: :math:`J` is linear, so
   :math:`(1-t)(J(\theta_b) - \epsilon_bI) + t(J(\theta_{0,b}) - \epsilon_bI)` has a least eigenvalue concave in
   :math:`t` and nonnegative at :math:`t = 1` (closed form by a Cholesky factor, or a bisection). Both ends are in
   the box, which is convex.

:math:`\epsilon_b` = :data:`FLOOR` :math:`\lambda_{\min}(J(\theta_{0,b}))`: a body whose initial estimate is a
proper rigid body keeps a positive definite :math:`J`; a massless body (:math:`J = 0`) or a point mass (rank 1)
keeps a semidefinite one, to the rounding tolerance. A body whose initial estimate is not a rigid body (pybullet's
xArm6 URDF has two, whose inertias break the triangle inequality by 0.37 % and 7.2 %) has :math:`\epsilon_b =
\lambda_{\min}(J(\theta_{0,b})) < 0`: it is kept no less consistent than it started.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError, PinbarrierWarning
from .kernels import adapt, jit

FloatArray = NDArray[np.float64]

FLOOR = 1e-3
r""":math:`\epsilon_b / \lambda_{\min}(J(\theta_{0,b}))`: how far inside the cone a body with a positive definite
initial pseudo-inertia is kept."""
AIM = 0.05
r""":math:`\delta_b / |\lambda_{\min}(J(\theta_{0,b}))|`: how far above its floor a cut aims at most. A cut aims at
:math:`\epsilon_b + \mathrm{tol}_b + \min(d, \delta_b)`, :math:`d` the body's deficit below its floor: the least
eigenvector turns as the body moves, so a cut that aims at the floor itself lands below it again and the cuts converge
only linearly (about 0.65 of the deficit left per cut on the Panda's adaptive runs); aiming as far above as the body
was below, a body is lifted by one cut in most samples. Proposition C (iii) then holds for a truth with
:math:`\lambda_{\min}(J(\theta^*_b)) \ge \epsilon_b + \mathrm{tol}_b + \delta_b`: every body of every plant of a
declared set whose scales are at least :data:`FLOOR` + :data:`AIM` (plus rounding) with ``theta0`` the URDF's."""
CUTS = 8
"""Half-space projections per body and sample before the bisection toward :math:`\theta_0` (the last resort)."""
TOLERANCE = 1e-12
"""Rounding allowance on the least eigenvalue, relative to the body's scale :math:`1 + \\mathrm{tr}\\,J(\\theta_0)`."""


class Consistency(NamedTuple):
    """What :func:`keep_consistent` needs: the anchor :math:`\\theta_0` and each body's floor, tolerance and aim."""

    theta0: FloatArray
    """(10 nb,) the initial estimate, each body's pseudo-inertia positive semidefinite."""
    eps: FloatArray
    r"""(nb,) :math:`\epsilon_b`, the least eigenvalue each body's :math:`J` is kept at or above."""
    tol: FloatArray
    """(nb,) rounding allowance below :math:`\\epsilon_b`."""
    aim: FloatArray
    r"""(nb,) :math:`\delta_b`, the most a cut aims above :math:`\epsilon_b + \mathrm{tol}_b` (:data:`AIM`)."""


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
    eps, tol, aim = np.empty(nb), np.empty(nb), np.empty(nb)
    for b in range(nb):
        J = pseudo_inertia(th[10 * b : 10 * b + 10])
        lam = float(np.linalg.eigvalsh(J)[0])
        tol[b] = TOLERANCE * (1.0 + abs(float(np.trace(J))))
        eps[b] = FLOOR * lam if lam >= 0 else lam
        aim[b] = AIM * abs(lam)
        if lam < -tol[b] and warn:
            warnings.warn(
                f"theta0 of {names[b]!r} is not a rigid body: its pseudo-inertia has the eigenvalue {lam:.3g} < 0 "
                f"(mass {th[10 * b]:.4g} kg); the estimate is kept no less consistent than that. Give a physically "
                "consistent theta0 (e.g. the URDF's, robot.theta) for a positive definite estimate",
                PinbarrierWarning,
                stacklevel=3,
            )
    return Consistency(th, eps, tol, aim)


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
def _above(J, e, A, L):  # type: ignore[no-untyped-def]
    """Whether :math:`J - eI` is positive definite (:func:`_cholesky_into` on it; ``A``, ``L`` work arrays)."""
    for r in range(4):
        for c in range(4):
            A[r, c] = J[r, c]
        A[r, r] -= e
    return _cholesky_into(A, L)


@jit
def eigh4(A, w, V, warm=False):  # type: ignore[no-untyped-def]
    r"""Into ``w`` (ascending) and the columns of ``V``: the eigenvalues and eigenvectors of the symmetric 4×4 ``A``,
    by cyclic Jacobi rotations (no LAPACK call: a few hundred operations, where ``np.linalg.eigh`` costs
    microseconds of overhead on a 4×4). Each rotation is orthogonal, so the eigenvalues are those of ``A`` to rounding
    of :math:`\|A\|`, as LAPACK's are. ``warm``: ``V`` holds an orthogonal basis to start from (the eigenvectors of
    a nearby matrix: then :math:`V^TAV` is nearly diagonal and one or two sweeps finish it)."""
    S = np.empty((4, 4))
    if warm:
        T = np.empty((4, 4))
        for r in range(4):
            for c in range(4):
                v = 0.0
                for k in range(4):
                    v += A[r, k] * V[k, c]
                T[r, c] = v
        for r in range(4):
            for c in range(r, 4):
                v = 0.0
                for k in range(4):
                    v += V[k, r] * T[k, c]
                S[r, c] = S[c, r] = v
    else:
        for r in range(4):
            for c in range(4):
                S[r, c] = A[r, c]
                V[r, c] = 1.0 if r == c else 0.0
    scale = 0.0
    for r in range(4):
        for c in range(4):
            scale += S[r, c] * S[r, c]
    for _ in range(50):  # quadratic convergence: 3-4 sweeps in practice
        off = 0.0
        for p in range(3):
            for q in range(p + 1, 4):
                off += S[p, q] * S[p, q]
        # the off-diagonal E below 1e-15 of the matrix: by Weyl's inequality the diagonal is A's eigenvalues to
        # |E| <= 1e-15 |A|, LAPACK's rounding
        if not off > 1e-30 * scale:
            break
        for p in range(3):
            for q in range(p + 1, 4):
                apq = S[p, q]
                if apq * apq <= 1e-34 * scale:  # nothing this rotation would change at that accuracy
                    continue
                h = (S[q, q] - S[p, p]) / (2.0 * apq)  # the rotation that zeroes S[p, q] (Rutishauser's form)
                t = 1.0 / (abs(h) + np.sqrt(h * h + 1.0)) if abs(h) < 1e150 else 0.5 / abs(h)
                if h < 0.0:
                    t = -t
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                for k in range(4):
                    if k != p and k != q:
                        skp, skq = S[k, p], S[k, q]
                        S[k, p] = S[p, k] = c * skp - s * skq
                        S[k, q] = S[q, k] = s * skp + c * skq
                S[p, p] -= t * apq
                S[q, q] += t * apq
                S[p, q] = S[q, p] = 0.0
                for k in range(4):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    for r in range(4):
        w[r] = S[r, r]
    for i in range(1, 4):  # insertion sort, ascending, the columns with them
        j = i
        while j > 0 and w[j - 1] > w[j]:
            w[j - 1], w[j] = w[j], w[j - 1]
            for k in range(4):
                V[k, j - 1], V[k, j] = V[k, j], V[k, j - 1]
            j -= 1


@jit
def least_eigenvalue(A):  # type: ignore[no-untyped-def]
    r""":math:`\lambda_{\min}` of the symmetric 4×4 ``A`` (:func:`eigh4`)."""
    w, V = np.empty(4), np.empty((4, 4))
    eigh4(A, w, V)
    return w[0]


@jit
def _least(J, J0, t, eps):  # type: ignore[no-untyped-def]
    r""":math:`\lambda_{\min}((1-t)J + tJ_0) - \epsilon`."""
    return least_eigenvalue((1.0 - t) * J + t * J0) - eps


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
    r"""In place on ``theta[k0:k0+10]`` = :math:`x` (in the box): its projection, in the metric :math:`\Gamma^{-1}`
    (``gamma`` diagonal), onto :math:`\{a^T\theta \ge c\} \cap` the box: :math:`\theta(\mu) =
    \mathrm{clip}(x + \mu\Gamma a)` with the least :math:`\mu \ge 0` such that :math:`a^T\theta(\mu) \ge c` (the
    KKT conditions). Exactly: coordinate :math:`k` moves at the rate :math:`\gamma_ka_k` until it reaches its face at
    :math:`\mu_k`, so :math:`a^T\theta(\mu) = a^Tx + \sum_k\gamma_ka_k^2\min(\mu, \mu_k)`, concave, piecewise
    linear and nondecreasing; its breakpoints are walked in order. False if no :math:`\mu` reaches :math:`c` (the box
    and the half-space do not meet); then ``theta`` is unchanged."""
    f = 0.0  # a^T theta(mu), at mu = 0: a^T x
    slope = 0.0  # its rate: the sum of gamma_k a_k^2 over the coordinates still free
    free = 0  # bit k: coordinate k still moves (no arrays: this runs for every body that leaves the set)
    for k in range(10):
        i = k0 + k
        f += a[k] * theta[i]
        if gamma[i] * a[k] != 0.0:
            slope += gamma[i] * a[k] * a[k]
            free |= 1 << k
    if f >= c:
        return True
    mu = 0.0
    reached = False
    for _ in range(11):
        nxt, kn = np.inf, -1  # the next coordinate to reach its face
        for k in range(10):
            if free >> k & 1:
                i = k0 + k
                d = gamma[i] * a[k]
                sk = max(((upper[i] if d > 0.0 else lower[i]) - theta[i]) / d, mu)
                if sk < nxt:
                    nxt, kn = sk, k
        if slope > 0.0 and f + slope * (nxt - mu) >= c:
            mu += (c - f) / slope
            reached = True
            break
        if kn < 0:
            break
        f += slope * (nxt - mu)
        mu = nxt
        free &= ~(1 << kn)
        # no coordinate left to move: exactly no slope (the running difference could leave a rounding residue, and
        # a residue times an infinite step would "reach" a plane the box does not meet)
        slope = slope - gamma[k0 + kn] * a[kn] * a[kn] if free else 0.0
    if not reached:
        return False
    for k in range(10):
        i = k0 + k
        theta[i] = min(max(theta[i] + mu * gamma[i] * a[k], lower[i]), upper[i])
    return True


@jit
def _forward(L, X):  # type: ignore[no-untyped-def]
    """:math:`L^{-1}X` for the lower-triangular 4×4 ``L``, by forward substitution on each column of ``X``."""
    out = np.empty((4, 4))
    for c in range(4):
        for r in range(4):
            v = X[r, c]
            for k in range(r):
                v -= L[r, k] * out[k, c]
            out[r, c] = v / L[r, r]
    return out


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
    if _cholesky_into(B, L):
        C = _forward(L, _forward(L, A).T)  # L^-1 (L^-1 A)^T = L^-1 A L^-T, A symmetric
        for r in range(4):  # symmetric to rounding: make it exactly so for the rotations
            for c in range(r):
                C[r, c] = C[c, r] = 0.5 * (C[r, c] + C[c, r])
        mu = least_eigenvalue(C)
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
def retract(theta, lower, upper, gamma, theta0, eps, tol, aim):  # type: ignore[no-untyped-def]
    r""":func:`keep_consistent`, compiled. Per body whose pseudo-inertia is below its floor, up to :data:`CUTS` times:
    the projection, in the adaptation's metric :math:`\Gamma^{-1}` (``gamma`` diagonal), onto the box intersected
    with the half-space :math:`v^TJ(\theta_b)v \ge \epsilon_b + \mathrm{tol}_b + \min(d_b, \delta_b)` of the least
    eigenvector :math:`v` (:func:`cut`, :data:`AIM`; eigenvectors by :func:`eigh4`, the floor after a cut by
    Cholesky's pivots of :math:`J - (\epsilon_b - \mathrm{tol}_b)I`); if the body is still below its floor, the
    move toward :math:`\theta_0` (:func:`_toward`). Returns the number of bodies moved and of those moved toward
    :math:`\theta_0`."""
    nb = theta.shape[0] // 10
    J, J0, A, L, V = np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4)), np.empty((4, 4))
    a, w = np.empty(10), np.empty(4)
    moved, bisected = 0, 0
    for b in range(nb):
        pseudo_into(theta, 10 * b, J)
        if _above(J, eps[b], A, L):  # the common case, a few dozen operations
            continue
        eigh4(J, w, V)
        if w[0] - eps[b] >= -tol[b]:  # at the floor to rounding: left as it is
            continue
        moved += 1
        inside = False
        for i in range(CUTS):
            # aim as far above the floor as the body is below it (at most aim[b]): the least eigenvector turns as the
            # body moves, and a cut aimed at the floor itself lands below it again (AIM)
            cut_direction(V[:, 0], a)
            if not cut(theta, 10 * b, a, eps[b] + tol[b] + min(eps[b] - w[0], aim[b]), gamma, lower, upper):
                break
            pseudo_into(theta, 10 * b, J)
            if _above(J, eps[b] - tol[b], A, L):  # at the floor
                inside = True
                break
            if i < CUTS - 1:
                eigh4(J, w, V, True)  # the last cut's eigenvectors are nearly this J's
        if inside:
            continue
        bisected += 1
        pseudo_into(theta0, 10 * b, J0)
        hi = _toward(J, J0, eps[b], tol[b])
        for k in range(10 * b, 10 * b + 10):
            theta[k] = (1.0 - hi) * theta[k] + hi * theta0[k]
    return moved, bisected


@jit
def adapt_consistent(theta, Y, w, dt_gamma, lower, upper, gamma, theta0, floors):  # type: ignore[no-untyped-def]
    r"""The sampled update with the step, one compiled call: the clipped Euler step
    (:func:`~pinbarrier.kernels.adapt`) and then :func:`retract`, ``floors`` the rows :math:`\epsilon`,
    :math:`\mathrm{tol}` and :math:`\delta` of :func:`floors_of` (the Python call's arguments cost as much as the
    step where no body left the set). Returns :func:`retract`'s counts."""
    adapt(theta, Y, w, dt_gamma, lower, upper)
    return retract(theta, lower, upper, gamma, theta0, floors[0], floors[1], floors[2])


def floors_of(consistency: Consistency) -> FloatArray:
    r"""The (3, nb) rows :math:`\epsilon`, :math:`\mathrm{tol}`, :math:`\delta` for :func:`adapt_consistent`."""
    return np.ascontiguousarray(np.stack([consistency.eps, consistency.tol, consistency.aim]))


__all__ = [
    "FLOOR",
    "TOLERANCE",
    "Consistency",
    "consistency_of",
    "keep_consistent",
    "least_eigenvalues",
    "pseudo_inertia",
]
