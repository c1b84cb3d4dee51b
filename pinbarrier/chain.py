r"""The kinematic chain in one compiled pass: the quantities of Pinocchio's recursive algorithms that the
per-sample path needs (docs/theory.md §3), without a Python call per body.

At each sample the laws take the Slotine–Li regressor (two ``computeJointTorqueRegressor`` calls) and the mass
matrix (``crba``), and the safety layer the bias regressor, every body's Jacobian in its own frame and the payload
body's motion (one regressor call, ``computeJointJacobians`` and one ``getJointJacobian`` per body). From Python
those are 10–20 calls of 0.6–5 µs each, most of it the bindings' overhead. A :class:`Chain` holds the model's
constants (each joint's parent, placement and motion subspace) and computes the same quantities in compiled
loops over the bodies, sharing one forward kinematics:

- joint placements :math:`{}^{\lambda(i)}M_i = M^0_i\,\exp(S_i q_i)` and :math:`{}^0M_i`, for joints of one degree
  of freedom with a constant motion subspace :math:`S_i` in their own frame (revolute, continuous, prismatic,
  helical, axis-aligned or not), which is every joint a :class:`~pinbarrier.robot.Robot` accepts;
- every body's Jacobian in its own frame, :math:`J_i = {}^iX_{\lambda(i)}J_{\lambda(i)}` plus the column
  :math:`S_i` (Pinocchio's ``getJointJacobian(..., LOCAL)``);
- Featherstone's forward pass :math:`v_i = {}^iX_{\lambda(i)}v_{\lambda(i)} + S_i\dot q_i`,
  :math:`a_i = {}^iX_{\lambda(i)}a_{\lambda(i)} + S_i\ddot q_i + v_i\times S_i\dot q_i` from :math:`a_0 = -g`
  (Pinocchio's ``data.v`` and ``data.a_gf``);
- the joint torque regressor :math:`R(v, a)`, whose block of body :math:`i` is :math:`J_i^T\,Y_b(v_i, a_i)` with
  :math:`Y_b` the body regressor of :math:`I_ia_i + v_i\times^*I_iv_i`, linear in the body's 10 parameters
  (Pinocchio's ``computeJointTorqueRegressor``: :math:`\tau_j = S_j^T\sum_{i\succeq j}{}^jX_i^*f_i` and
  :math:`S_j^T\,{}^jX_i^* = ({}^iX_jS_j)^T = J_i[:, j]^T`).

:func:`chain_of` builds the chain and checks it against Pinocchio on random states; where it does not agree (a
joint type this module does not know) it returns None and the callers keep Pinocchio's calls.
``tests/test_chain.py`` compares every quantity with Pinocchio's on real and generated arms.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from .kernels import jit

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

CHECK_TOLERANCE = 1e-9
"""Largest difference from Pinocchio's quantities (relative to their scale) at which :func:`chain_of` accepts the
chain; rounding alone stays below 1e-13 on the arms of the tests."""


class Chain(NamedTuple):
    """A Pinocchio model of 1-DoF joints as compiled constants (body ``i`` is Pinocchio's joint ``i + 1``)."""

    parent: IntArray
    """(nb,) each body's parent body, -1 for the base."""
    R0: FloatArray
    """(nb, 3, 3) rotation of each joint's placement in its parent's frame (``model.jointPlacements``)."""
    p0: FloatArray
    """(nb, 3) translation of that placement."""
    S: FloatArray
    """(nb, 6) each joint's motion subspace in its own frame, (linear, angular)."""
    idx_v: IntArray
    """(nb,) each joint's velocity index."""
    a0: FloatArray
    """(6,) the base's acceleration :math:`-g` (linear, angular), with which the forward pass starts."""

    def constants(self) -> tuple[IntArray, FloatArray, FloatArray, FloatArray, IntArray]:
        """The arguments of :func:`chain_kinematics` after ``q``."""
        return self.parent, self.R0, self.p0, self.S, self.idx_v

    def workspace(self) -> BiasTerms:
        """Arrays for :meth:`bias_terms` to fill (reused from sample to sample by a caller that copies nothing out)."""
        nb, n = len(self.parent), int(self.idx_v.max()) + 1
        return BiasTerms(np.empty((n, 10 * nb)), np.empty((nb, 6, n)), np.empty((3, 3)), np.empty(6), np.empty(6))

    def bias_terms(self, q: FloatArray, dq: FloatArray, body: int = 0, out: BiasTerms | None = None) -> BiasTerms:
        """The safety layer's state terms at joint coordinates ``q`` and velocity ``dq`` (float64 vectors), into
        ``out`` (new arrays if None): :class:`BiasTerms`."""
        out = self.workspace() if out is None else out
        chain_bias_terms(q, dq, *self.constants(), self.a0, body, *out)
        return out

    def split_regressor(self, q: FloatArray, v_plus: FloatArray, v_minus: FloatArray, ddq_r: FloatArray) -> FloatArray:
        r"""The Slotine–Li regressor :math:`Y = R(v_+, \ddot q_r) - R_0(v_-, 0)` (theory §3), a new array."""
        Js = np.empty((len(self.parent), 6, q.shape[0]))
        return chain_split_regressor(q, v_plus, v_minus, ddq_r, *self.constants(), self.a0, Js)  # type: ignore[no-any-return]

    def law_terms(
        self,
        q: FloatArray,
        v_plus: FloatArray,
        v_minus: FloatArray,
        ddq_r: FloatArray,
        dq: FloatArray,
        body: int,
        out: BiasTerms,
    ) -> FloatArray:
        """:meth:`split_regressor` (returned) and :meth:`bias_terms` at ``(q, dq)`` (into ``out``) from one
        kinematics: a law and its safety layer at the same sample."""
        return chain_law_terms(q, v_plus, v_minus, ddq_r, dq, *self.constants(), self.a0, body, *out)  # type: ignore[no-any-return]


class BiasTerms(NamedTuple):
    """What the safety layer takes from the chain at a state ``(q, dq)``."""

    Y0: FloatArray
    r"""(n, 10 nb) the bias regressor :math:`R(\dot q, 0)`, gravity on."""
    Js: FloatArray
    """(nb, 6, n) every body's Jacobian in its own frame (Pinocchio's ``LOCAL``)."""
    R: FloatArray
    """(3, 3) the chosen body's rotation in the world (``data.oMi``)."""
    a: FloatArray
    r"""(6,) its spatial acceleration in its own frame at :math:`\ddot q = 0`, gravity included (``data.a_gf``)."""
    v: FloatArray
    """(6,) its spatial velocity in its own frame (``data.v``)."""


def chain_of(model: pin.Model, samples: int = 4, seed: int = 0) -> Chain | None:
    """The compiled chain of ``model`` (1-DoF joints), or None where it does not reproduce Pinocchio's placements,
    Jacobians, velocities, accelerations and regressor within :data:`CHECK_TOLERANCE` at ``samples`` random states."""
    nb = model.njoints - 1
    if nb < 1 or any(model.joints[j].nv != 1 for j in range(1, model.njoints)):
        return None
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    parent = np.array([model.parents[j] - 1 for j in range(1, model.njoints)], dtype=np.int64)
    R0 = np.array([model.jointPlacements[j].rotation for j in range(1, model.njoints)], dtype=float)
    p0 = np.array([model.jointPlacements[j].translation for j in range(1, model.njoints)], dtype=float)
    S = np.array([np.asarray(data.joints[j].S).reshape(6) for j in range(1, model.njoints)], dtype=float)
    idx_v = np.array([model.joints[j].idx_v for j in range(1, model.njoints)], dtype=np.int64)
    a0 = -np.asarray(model.gravity.vector, dtype=float)
    chain = Chain(parent, R0, p0, S, idx_v, a0)
    return chain if _agrees(chain, model, samples, seed) else None


def _agrees(chain: Chain, model: pin.Model, samples: int, seed: int) -> bool:
    """The chain's quantities equal Pinocchio's at ``samples`` random states (joint coordinates in ±π)."""
    rng = np.random.default_rng(seed)
    data, n = model.createData(), model.nv
    nog = model.copy()
    nog.gravity.linear[:] = 0.0
    data_nog = nog.createData()
    for _ in range(samples):
        q, dq, ddq = rng.uniform(-np.pi, np.pi, (3, n))
        qc = _configuration(model, q)
        ref = np.asarray(pin.computeJointTorqueRegressor(model, data, qc, dq, np.zeros(n))).reshape(n, -1)
        pin.computeJointJacobians(model, data, qc)
        checks = []
        for b in range(len(chain.parent)):
            Y0, Js, R, a, v = chain.bias_terms(q, dq, b)
            checks.append((Js[b], np.asarray(pin.getJointJacobian(model, data, b + 1, pin.LOCAL)).reshape(6, n)))
            # copies: the regressor calls below overwrite data
            checks.append((R, data.oMi[b + 1].rotation.copy()))
            checks.append((a, data.a_gf[b + 1].vector.copy()))
            checks.append((v, data.v[b + 1].vector.copy()))
        checks.append((Y0, ref))
        Y = chain.split_regressor(q, dq, ddq, ddq)
        ref = np.asarray(pin.computeJointTorqueRegressor(model, data, qc, dq, ddq)).reshape(n, -1)
        ref = ref - np.asarray(pin.computeJointTorqueRegressor(nog, data_nog, qc, ddq, np.zeros(n))).reshape(n, -1)
        checks.append((Y, ref))
        for mine, theirs in checks:
            theirs = np.asarray(theirs, dtype=float)
            scale = 1.0 + float(np.abs(theirs).max(initial=0.0))
            if mine.shape != theirs.shape or not np.all(np.abs(mine - theirs) <= CHECK_TOLERANCE * scale):
                return False
    return True


def to_configuration(q: FloatArray, idx_q: IntArray, continuous: NDArray[np.bool_], nq: int) -> FloatArray:
    """Pinocchio's configuration (nq,) of joint coordinates ``q`` (nv,) of 1-DoF joints, joint ``k`` at
    configuration index ``idx_q[k]``: a continuous joint as its cosine and sine (:meth:`Robot.configuration`)."""
    qc = np.empty(nq)
    for k, (i, cont) in enumerate(zip(idx_q, continuous, strict=True)):
        if cont:
            qc[i], qc[i + 1] = np.cos(q[k]), np.sin(q[k])
        else:
            qc[i] = q[k]
    return qc


def _configuration(model: pin.Model, q: FloatArray) -> FloatArray:
    """:func:`to_configuration` with the layout of ``model``'s joints (in velocity order)."""
    joints = sorted((model.joints[j] for j in range(1, model.njoints)), key=lambda joint: joint.idx_v)
    idx_q = np.array([joint.idx_q for joint in joints], dtype=np.int64)
    return to_configuration(q, idx_q, np.array([joint.nq == 2 for joint in joints]), model.nq)


# ---------------------------------------------------------------------- compiled pieces
# Scalar code without temporaries: the arrays are a few entries long, and numpy's small products and allocations
# would cost more than the arithmetic.
@jit
def exp6(S, x, R, p):  # type: ignore[no-untyped-def]
    r""":math:`\exp(S x)` of a twist ``S`` = (linear :math:`v`, angular :math:`\omega`) into ``R``, ``p``: rotation by
    Rodrigues about :math:`\hat\omega` by :math:`\theta = |\omega|x`, translation
    :math:`(I - R)(\hat\omega\times\hat v) + \hat\omega\hat\omega^T\hat v\,\theta` with :math:`\hat v = v/|\omega|`;
    :math:`(I, v x)` where :math:`\omega = 0`."""
    wn = np.sqrt(S[3] * S[3] + S[4] * S[4] + S[5] * S[5])
    if wn == 0.0:
        for r in range(3):
            for k in range(3):
                R[r, k] = 1.0 if r == k else 0.0
            p[r] = S[r] * x
        return
    ux, uy, uz = S[3] / wn, S[4] / wn, S[5] / wn
    th = wn * x
    c, s = np.cos(th), np.sin(th)
    C = 1.0 - c
    R[0, 0], R[0, 1], R[0, 2] = c + ux * ux * C, ux * uy * C - uz * s, ux * uz * C + uy * s
    R[1, 0], R[1, 1], R[1, 2] = uy * ux * C + uz * s, c + uy * uy * C, uy * uz * C - ux * s
    R[2, 0], R[2, 1], R[2, 2] = uz * ux * C - uy * s, uz * uy * C + ux * s, c + uz * uz * C
    vx, vy, vz = S[0] / wn, S[1] / wn, S[2] / wn
    cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx  # û × v̂
    along = (ux * vx + uy * vy + uz * vz) * th
    p[0] = cx - (R[0, 0] * cx + R[0, 1] * cy + R[0, 2] * cz) + ux * along
    p[1] = cy - (R[1, 0] * cx + R[1, 1] * cy + R[1, 2] * cz) + uy * along
    p[2] = cz - (R[2, 0] * cx + R[2, 1] * cy + R[2, 2] * cz) + uz * along


@jit
def act_inv(R, p, m, out):  # type: ignore[no-untyped-def]
    r"""A motion ``m`` (linear, angular) of the parent's frame in the child's, :math:`M^{-1}` of :math:`M = (R, p)`:
    :math:`(R^T(m_v - p\times m_\omega),\ R^Tm_\omega)`, into ``out``."""
    lx = m[0] - (p[1] * m[5] - p[2] * m[4])
    ly = m[1] - (p[2] * m[3] - p[0] * m[5])
    lz = m[2] - (p[0] * m[4] - p[1] * m[3])
    wx, wy, wz = m[3], m[4], m[5]
    for k in range(3):
        out[k] = R[0, k] * lx + R[1, k] * ly + R[2, k] * lz
        out[3 + k] = R[0, k] * wx + R[1, k] * wy + R[2, k] * wz


@jit
def chain_kinematics(q, parent, R0, p0, S, idx_v, Js):  # type: ignore[no-untyped-def]
    """Each joint's placement in its parent's frame and in the world's (returned), and every body's Jacobian in
    its own frame (into ``Js``); parents come before their children, as in every Pinocchio model. Indexed loops,
    not slices: a slice is a reference-counted view, which costs more here than the arithmetic."""
    nb, n = parent.shape[0], q.shape[0]
    Rr, pr = np.empty((nb, 3, 3)), np.empty((nb, 3))
    Rw, pw = np.empty((nb, 3, 3)), np.empty((nb, 3))
    Js[:] = 0.0
    Rj, pj = np.empty((3, 3)), np.empty(3)
    for i in range(nb):
        exp6(S[i], q[idx_v[i]], Rj, pj)
        for r in range(3):  # (Rr, pr) = (R0, p0) (Rj, pj)
            for k in range(3):
                Rr[i, r, k] = R0[i, r, 0] * Rj[0, k] + R0[i, r, 1] * Rj[1, k] + R0[i, r, 2] * Rj[2, k]
            pr[i, r] = R0[i, r, 0] * pj[0] + R0[i, r, 1] * pj[1] + R0[i, r, 2] * pj[2] + p0[i, r]
        j = parent[i]
        if j < 0:
            for r in range(3):
                for k in range(3):
                    Rw[i, r, k] = Rr[i, r, k]
                pw[i, r] = pr[i, r]
        else:
            for r in range(3):  # (Rw, pw)_i = (Rw, pw)_j (Rr, pr)_i
                for k in range(3):
                    Rw[i, r, k] = Rw[j, r, 0] * Rr[i, 0, k] + Rw[j, r, 1] * Rr[i, 1, k] + Rw[j, r, 2] * Rr[i, 2, k]
                pw[i, r] = Rw[j, r, 0] * pr[i, 0] + Rw[j, r, 1] * pr[i, 1] + Rw[j, r, 2] * pr[i, 2] + pw[j, r]
            px, py, pz = pr[i, 0], pr[i, 1], pr[i, 2]
            for k in range(n):  # J_i = iX_j J_j, column by column (act_inv written out)
                m0, m1, m2, m3, m4, m5 = Js[j, 0, k], Js[j, 1, k], Js[j, 2, k], Js[j, 3, k], Js[j, 4, k], Js[j, 5, k]
                if m0 == 0.0 and m1 == 0.0 and m2 == 0.0 and m3 == 0.0 and m4 == 0.0 and m5 == 0.0:
                    continue  # joint k does not move the parent
                lx = m0 - (py * m5 - pz * m4)
                ly = m1 - (pz * m3 - px * m5)
                lz = m2 - (px * m4 - py * m3)
                for c in range(3):
                    Js[i, c, k] = Rr[i, 0, c] * lx + Rr[i, 1, c] * ly + Rr[i, 2, c] * lz
                    Js[i, 3 + c, k] = Rr[i, 0, c] * m3 + Rr[i, 1, c] * m4 + Rr[i, 2, c] * m5
        for c in range(6):
            Js[i, c, idx_v[i]] = S[i, c]
    return Rr, pr, Rw


@jit
def forward_pass(Rr, pr, parent, S, idx_v, dq, ddq, a0):  # type: ignore[no-untyped-def]
    """Every body's spatial velocity and acceleration in its own frame (Featherstone's forward pass from
    :math:`a_0`; :math:`v \times S\\dot q` adds the joint's motion seen from the moving body): Pinocchio's
    ``data.v`` and, with :math:`a_0 = -g`, ``data.a_gf``."""
    nb = parent.shape[0]
    v, a = np.empty((nb, 6)), np.empty((nb, 6))
    for i in range(nb):
        j = parent[i]
        if j < 0:
            v[i, :] = 0.0
            act_inv(Rr[i], pr[i], a0, a[i])
        else:
            act_inv(Rr[i], pr[i], v[j], v[i])
            act_inv(Rr[i], pr[i], a[j], a[i])
        x, y = dq[idx_v[i]], ddq[idx_v[i]]
        s0, s1, s2, s3, s4, s5 = S[i, 0] * x, S[i, 1] * x, S[i, 2] * x, S[i, 3] * x, S[i, 4] * x, S[i, 5] * x
        # v × (S dq) with v the parent's part: the joint's own part crosses itself to zero
        v0, v1, v2, v3, v4, v5 = v[i, 0], v[i, 1], v[i, 2], v[i, 3], v[i, 4], v[i, 5]
        a[i, 0] += v4 * s2 - v5 * s1 + v1 * s5 - v2 * s4 + S[i, 0] * y
        a[i, 1] += v5 * s0 - v3 * s2 + v2 * s3 - v0 * s5 + S[i, 1] * y
        a[i, 2] += v3 * s1 - v4 * s0 + v0 * s4 - v1 * s3 + S[i, 2] * y
        a[i, 3] += v4 * s5 - v5 * s4 + S[i, 3] * y
        a[i, 4] += v5 * s3 - v3 * s5 + S[i, 4] * y
        a[i, 5] += v3 * s4 - v4 * s3 + S[i, 5] * y
        v[i, 0] += s0
        v[i, 1] += s1
        v[i, 2] += s2
        v[i, 3] += s3
        v[i, 4] += s4
        v[i, 5] += s5
    return v, a


@jit
def inertia_times(p, vx, vy, vz, wx, wy, wz):  # type: ignore[no-untyped-def]
    r"""The spatial force :math:`I v` (a 6-tuple) of a body with Pinocchio's 10 dynamic parameters ``p`` (inertia
    about its origin) and a motion :math:`v = (v_v, \omega)`: linear :math:`m v_v - mc\times\omega`, angular
    :math:`\bar I\omega + mc\times v_v`."""
    m, cx, cy, cz = p[0], p[1], p[2], p[3]
    ixx, ixy, iyy, ixz, iyz, izz = p[4], p[5], p[6], p[7], p[8], p[9]
    return (
        m * vx - (cy * wz - cz * wy),
        m * vy - (cz * wx - cx * wz),
        m * vz - (cx * wy - cy * wx),
        ixx * wx + ixy * wy + ixz * wz + (cy * vz - cz * vy),
        ixy * wx + iyy * wy + iyz * wz + (cz * vx - cx * vz),
        ixz * wx + iyz * wy + izz * wz + (cx * vy - cy * vx),
    )


@jit
def body_force_regressor(v, a, sign, out):  # type: ignore[no-untyped-def]
    r"""Adds ``sign`` times the body regressor :math:`Y_b` (6×10) of :math:`F = I a + v\times^*(I v)` to ``out``, in
    closed form. With :math:`v = (u, \omega)`, :math:`a = (\alpha_v, \alpha_\omega)` and unit parameters:
    :math:`m`: :math:`(\alpha_v + \omega\times u,\ 0)`; :math:`mc = e_k`:
    :math:`(-e_k\times\alpha_\omega - |\omega|^2e_k + \omega_k\omega,\ e_k\times\alpha_v + u_k\omega - \omega_ku)`;
    an inertia entry :math:`E`: :math:`(0,\ E\alpha_\omega + \omega\times E\omega)`."""
    ux, uy, uz, wx, wy, wz = v[0], v[1], v[2], v[3], v[4], v[5]
    lx, ly, lz, rx, ry, rz = a[0], a[1], a[2], a[3], a[4], a[5]
    ww = wx * wx + wy * wy + wz * wz
    out[0, 0] += sign * (lx + wy * uz - wz * uy)
    out[1, 0] += sign * (ly + wz * ux - wx * uz)
    out[2, 0] += sign * (lz + wx * uy - wy * ux)
    # mc_x, mc_y, mc_z: e_k × α_ω and e_k × α_v written out
    out[0, 1] += sign * (-ww + wx * wx)
    out[1, 1] += sign * (rz + wx * wy)
    out[2, 1] += sign * (-ry + wx * wz)
    out[3, 1] += sign * (ux * wx - wx * ux)
    out[4, 1] += sign * (-lz + ux * wy - wx * uy)
    out[5, 1] += sign * (ly + ux * wz - wx * uz)
    out[0, 2] += sign * (-rz + wy * wx)
    out[1, 2] += sign * (-ww + wy * wy)
    out[2, 2] += sign * (rx + wy * wz)
    out[3, 2] += sign * (lz + uy * wx - wy * ux)
    out[4, 2] += sign * (uy * wy - wy * uy)
    out[5, 2] += sign * (-lx + uy * wz - wy * uz)
    out[0, 3] += sign * (ry + wz * wx)
    out[1, 3] += sign * (-rx + wz * wy)
    out[2, 3] += sign * (-ww + wz * wz)
    out[3, 3] += sign * (-ly + uz * wx - wz * ux)
    out[4, 3] += sign * (lx + uz * wy - wz * uy)
    out[5, 3] += sign * (uz * wz - wz * uz)
    # I_xx, I_xy, I_yy, I_xz, I_yz, I_zz: E α_ω + ω × (E ω)
    out[3, 4] += sign * rx
    out[4, 4] += sign * (wz * wx)
    out[5, 4] += sign * (-wy * wx)
    out[3, 5] += sign * (ry - wz * wx)
    out[4, 5] += sign * (rx + wz * wy)
    out[5, 5] += sign * (wx * wx - wy * wy)
    out[3, 6] += sign * (-wz * wy)
    out[4, 6] += sign * ry
    out[5, 6] += sign * (wx * wy)
    out[3, 7] += sign * (rz + wy * wx)
    out[4, 7] += sign * (wz * wz - wx * wx)
    out[5, 7] += sign * (rx - wy * wz)
    out[3, 8] += sign * (wy * wy - wz * wz)
    out[4, 8] += sign * (rz - wx * wy)
    out[5, 8] += sign * (ry + wx * wz)
    out[3, 9] += sign * (wy * wz)
    out[4, 9] += sign * (-wx * wz)
    out[5, 9] += sign * rz


@jit
def torque_regressor(Js, Yb, Y):  # type: ignore[no-untyped-def]
    """The joint torque regressor (n, 10 nb) into ``Y`` from every body's Jacobian and body regressor: block ``i``
    is ``Js[i].T @ Yb[i]``, zero in the rows of joints that do not move body ``i`` (the mass's column has no
    angular part and the inertia's no linear one)."""
    nb, n = Js.shape[0], Js.shape[2]
    Y[:] = 0.0
    for i in range(nb):
        B = Yb[i]
        for r in range(n):
            j0, j1, j2, j3, j4, j5 = Js[i, 0, r], Js[i, 1, r], Js[i, 2, r], Js[i, 3, r], Js[i, 4, r], Js[i, 5, r]
            if j0 == 0.0 and j1 == 0.0 and j2 == 0.0 and j3 == 0.0 and j4 == 0.0 and j5 == 0.0:
                continue
            c = 10 * i
            Y[r, c] = j0 * B[0, 0] + j1 * B[1, 0] + j2 * B[2, 0]
            for k in range(1, 4):
                Y[r, c + k] = (j0 * B[0, k] + j1 * B[1, k] + j2 * B[2, k] + j3 * B[3, k] + j4 * B[4, k]
                               + j5 * B[5, k])  # fmt: skip
            for k in range(4, 10):
                Y[r, c + k] = j3 * B[3, k] + j4 * B[4, k] + j5 * B[5, k]


@jit
def bias_pass(Rr, pr, Rw, Js, parent, S, idx_v, dq, a0, body, Y0, R, a, v):  # type: ignore[no-untyped-def]
    """After :func:`chain_kinematics`: the bias regressor ``Y0 = R(dq, 0)`` (gravity on), and the rotation,
    acceleration (``a_gf``) and velocity of ``body``, into the last four arguments."""
    nb = parent.shape[0]
    vb, ab = forward_pass(Rr, pr, parent, S, idx_v, dq, np.zeros(dq.shape[0]), a0)
    Yb = np.zeros((nb, 6, 10))
    for i in range(nb):
        body_force_regressor(vb[i], ab[i], 1.0, Yb[i])
    torque_regressor(Js, Yb, Y0)
    for r in range(3):
        for k in range(3):
            R[r, k] = Rw[body, r, k]
    for k in range(6):
        a[k] = ab[body, k]
        v[k] = vb[body, k]


@jit
def split_pass(Rr, pr, Js, parent, S, idx_v, v_plus, v_minus, ddq_r, a0):  # type: ignore[no-untyped-def]
    r"""After :func:`chain_kinematics`: the Slotine–Li regressor :math:`R(v_+, \ddot q_r) - R_0(v_-, 0)`, both
    passes summed before the one product with each body's Jacobian."""
    nb = parent.shape[0]
    vp, ap = forward_pass(Rr, pr, parent, S, idx_v, v_plus, ddq_r, a0)
    vm, am = forward_pass(Rr, pr, parent, S, idx_v, v_minus, np.zeros(ddq_r.shape[0]), np.zeros(6))
    Yb = np.zeros((nb, 6, 10))
    for i in range(nb):
        body_force_regressor(vp[i], ap[i], 1.0, Yb[i])
        body_force_regressor(vm[i], am[i], -1.0, Yb[i])
    Y = np.empty((ddq_r.shape[0], 10 * nb))
    torque_regressor(Js, Yb, Y)
    return Y


@jit
def chain_bias_terms(q, dq, parent, R0, p0, S, idx_v, a0, body, Y0, Js, R, a, v):  # type: ignore[no-untyped-def]
    """:meth:`Chain.bias_terms` in one compiled call, into the last five arguments."""
    Rr, pr, Rw = chain_kinematics(q, parent, R0, p0, S, idx_v, Js)
    bias_pass(Rr, pr, Rw, Js, parent, S, idx_v, dq, a0, body, Y0, R, a, v)


@jit
def chain_split_regressor(q, v_plus, v_minus, ddq_r, parent, R0, p0, S, idx_v, a0, Js):  # type: ignore[no-untyped-def]
    """:meth:`Chain.split_regressor` in one compiled call (the bodies' Jacobians into ``Js``)."""
    Rr, pr, _Rw = chain_kinematics(q, parent, R0, p0, S, idx_v, Js)
    return split_pass(Rr, pr, Js, parent, S, idx_v, v_plus, v_minus, ddq_r, a0)


@jit
def chain_law_terms(q, v_plus, v_minus, ddq_r, dq, parent, R0, p0, S, idx_v, a0, body, Y0, Js, R, a, v):  # type: ignore[no-untyped-def]
    """:meth:`Chain.law_terms` in one compiled call: one kinematics for the law's regressor (returned) and the
    safety layer's terms at ``(q, dq)`` (into the last five arguments)."""
    Rr, pr, Rw = chain_kinematics(q, parent, R0, p0, S, idx_v, Js)
    bias_pass(Rr, pr, Rw, Js, parent, S, idx_v, dq, a0, body, Y0, R, a, v)
    return split_pass(Rr, pr, Js, parent, S, idx_v, v_plus, v_minus, ddq_r, a0)
