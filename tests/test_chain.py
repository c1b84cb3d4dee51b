"""The compiled kinematic chain (pinbarrier/chain.py) against Pinocchio: placements, every body's Jacobian, the
forward pass, the bias regressor and the Slotine–Li regressor, at random states of real URDFs (example-robot-data,
the pybullet wheel's arms when fetched), of generated arms (revolute, prismatic and continuous joints on random
axes) and of Pinocchio models built here (helical joints, a branching tree); and the certified law and its layer,
which take their terms from it, against the same law on Pinocchio's calls."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import load_robot
from hypothesis import given, settings
from hypothesis import strategies as st
from test_all_arms import PYBULLET_ARMS, load_quietly, shipped_arm

import pinbarrier as pb
from pinbarrier.campaign.arms import random_arm_urdf
from pinbarrier.chain import _configuration, chain_of
from pinbarrier.safety import Uncertainty, moving_mass

REAL_ARMS = ["two_link", "ur5", "panda", "kinova", "so100", "z1", "xarm7", "double_pendulum_continuous"]


def generated(seed: int, dof: int) -> pb.Robot:
    """A random arm of ``dof`` joints (revolute, prismatic, continuous on random axes) from its URDF text."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "arm.urdf"
        path.write_text(random_arm_urdf(np.random.default_rng(seed), dof))
        return load_quietly(path, ())


def helical_tree() -> pin.Model:
    """A Pinocchio model no URDF gives: a helical joint, an unaligned prismatic one, and a second branch from the
    first body (so a body's parent is not the body before it)."""
    model = pin.Model()
    rng = np.random.default_rng(3)

    def add(parent: int, joint: object, name: str) -> int:
        placement = pin.SE3(pin.exp3(rng.uniform(-1, 1, 3)), rng.uniform(-0.3, 0.3, 3))
        j = model.addJoint(parent, joint, placement, name)
        inertia = pin.Inertia(rng.uniform(0.5, 2), rng.uniform(-0.1, 0.1, 3), np.diag(rng.uniform(0.01, 0.1, 3)))
        model.appendBodyToJoint(j, inertia, pin.SE3.Identity())
        return j

    axis = rng.standard_normal(3)
    j1 = add(0, pin.JointModelRZ(), "a")
    j2 = add(j1, pin.JointModelHelicalUnaligned(axis / np.linalg.norm(axis), 0.05), "helix")
    add(j2, pin.JointModelPrismaticUnaligned(np.array([0.0, 0.6, 0.8])), "slide")
    add(j1, pin.JointModelRUBY(), "branch")  # continuous: (cos, sin) in the configuration
    add(j1, pin.JointModelRY(), "branch2")
    return model


def assert_agrees(model: pin.Model, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> None:
    chain = chain_of(model)
    assert chain is not None
    data, n = model.createData(), model.nv
    qc = _configuration(model, q)
    ref = np.asarray(pin.computeJointTorqueRegressor(model, data, qc, dq, np.zeros(n))).reshape(n, -1)
    pin.computeJointJacobians(model, data, qc)
    for b in range(model.njoints - 1):
        Y0, Js, R, a, v = chain.bias_terms(q, dq, b)
        np.testing.assert_allclose(Y0, ref, rtol=1e-10, atol=1e-10)
        J_ref = np.asarray(pin.getJointJacobian(model, data, b + 1, pin.LOCAL)).reshape(6, n)
        np.testing.assert_allclose(Js[b], J_ref, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(R, data.oMi[b + 1].rotation, atol=1e-12)
        np.testing.assert_allclose(a, data.a_gf[b + 1].vector, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(v, data.v[b + 1].vector, rtol=1e-10, atol=1e-10)
    nog = model.copy()
    nog.gravity.linear[:] = 0.0
    vp, vm = 0.5 * (dq + ddq), 0.5 * (dq - ddq)
    Y_ref = np.asarray(pin.computeJointTorqueRegressor(model, model.createData(), qc, vp, ddq)).reshape(n, -1)
    Y_ref = Y_ref - np.asarray(pin.computeJointTorqueRegressor(nog, nog.createData(), qc, vm, np.zeros(n))).reshape(
        n, -1
    )
    np.testing.assert_allclose(chain.split_regressor(q, vp, vm, ddq), Y_ref, rtol=1e-10, atol=1e-10)
    out = chain.workspace()
    Y = chain.law_terms(q, vp, vm, ddq, dq, model.njoints - 2, out)
    np.testing.assert_allclose(Y, Y_ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(out.Y0, ref, rtol=1e-10, atol=1e-10)


states = st.integers(0, 2**32 - 1)


@pytest.mark.parametrize("name", REAL_ARMS)
@settings(max_examples=8, deadline=None)
@given(seed=states)
def test_chain_is_pinocchio_on_real_arms(name: str, seed: int) -> None:
    r = load_robot(name)
    rng = np.random.default_rng(seed)
    assert_agrees(r.model, *rng.uniform(-np.pi, np.pi, (1, r.nv)), *(3 * rng.standard_normal((2, r.nv))))


@pytest.mark.parametrize("arm", sorted(PYBULLET_ARMS))
def test_chain_is_pinocchio_on_pybullet_arms(arm: str) -> None:
    r = load_quietly(*shipped_arm(f"pybullet:{arm}"))
    rng = np.random.default_rng(0)
    for _ in range(10):
        assert_agrees(r.model, *rng.uniform(-np.pi, np.pi, (3, r.nv)))


@settings(max_examples=25, deadline=None)
@given(seed=states, dof=st.integers(1, 7))
def test_chain_is_pinocchio_on_generated_arms(seed: int, dof: int) -> None:
    r = generated(seed, dof)
    rng = np.random.default_rng(seed + 1)
    assert_agrees(r.model, *rng.uniform(-3, 3, (3, r.nv)))


def test_chain_is_pinocchio_on_helical_joints_and_a_tree() -> None:
    model = helical_tree()
    assert list(model.parents)[1:] == [0, 1, 2, 1, 1]
    rng = np.random.default_rng(1)
    for _ in range(20):
        assert_agrees(model, *rng.uniform(-3, 3, (3, model.nv)))


def test_chain_refuses_what_it_does_not_reproduce() -> None:
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    assert chain_of(model) is None  # three degrees of freedom in one joint: Pinocchio's calls stay
    model = helical_tree()
    chain = chain_of(model)
    assert chain is not None
    model.jointPlacements[2] = pin.SE3.Identity()  # a model the chain was not built from: the check sees it
    from pinbarrier.chain import _agrees

    assert not _agrees(chain, model, 2, 0)


def test_layer_and_law_give_pinocchios_torques_through_the_chain() -> None:
    """Along a certified loop on the Panda and a generated arm: the filter's terms from the chain (shared with the
    law's regressor at the same state) equal Pinocchio's, and the certified law's torques equal those of the same
    law whose robot has no chain (Pinocchio's calls) to rounding."""
    for r_on, name in ((pb.Robot.from_example("panda"), "panda"), (generated(7, 4), "generated")):
        r_off = r_on.copy()
        r_off._chain = None
        assert r_on.chain is not None and r_off.chain is None, name
        b = pb.JointBounds.from_robot(r_on, margin=0.05)
        half = pb.JointBounds(b.q_lower, b.q_upper, 0.5 * b.dq_lower, 0.5 * b.dq_upper, r_on.joint_names)
        u = Uncertainty.for_robot(r_on, scale=(0.98, 1.02), payload_mass=0.01 * moving_mass(r_on),
                                  com_lower=(-0.02,) * 3, com_upper=(0.02,) * 3)  # fmt: skip
        desired = pb.SumOfSines.within(half, 0.8, 0.5)
        run = pb.track(r_on, desired, duration=0.3, controller="certified", bounds=half, uncertainty=u,
                       plant=r_on.with_payload(u.payload_mass))  # fmt: skip
        assert run.meta["certified"], name
        laws = [pb.make_controller("certified", r, half, uncertainty=u) for r in (r_on, r_off)]
        ps_on, ps_off = (law.safety.plant_set for law in laws)
        for k in range(len(run.t)):  # the run's states, replayed through both
            x = (run.q[k], run.dq[k], run.q_des[k], run.dq_des[k], run.ddq_des[k])
            taus = [law.step(*x, 1e-3) for law in laws]
            np.testing.assert_allclose(taus[0], taus[1], rtol=1e-9, atol=1e-9, err_msg=f"{name}, sample {k}")
            if k % 50 == 0:
                for a, b in zip(ps_on.raw_terms(x[0], x[1]), ps_off.raw_terms(x[0], x[1]), strict=True):
                    np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)
        counts = [law.uncertified_samples for law in laws]
        assert counts == [0, 0], (name, counts)


def test_step_terms_are_not_stale() -> None:
    """The filter takes the law's terms only at the state they were computed at: another state is computed anew."""
    from pinbarrier.safety.plant_set import PlantSet

    r = load_robot("ur5")
    ps = PlantSet(r, Uncertainty.for_robot(r, payload_mass=0.01 * moving_mass(r)))
    rng = np.random.default_rng(2)
    q, dq, q2, dq2 = rng.uniform(-1, 1, (4, r.nv))
    ps.law_terms(q, dq, dq, dq, dq)
    for x, y in zip(ps.step_terms(q2, dq2), ps.raw_terms(q2, dq2), strict=True):
        np.testing.assert_array_equal(x, y)
    ps.law_terms(q, dq, dq, dq, dq)
    for x, y in zip(ps.step_terms(q, dq), ps.raw_terms(q, dq), strict=True):
        np.testing.assert_array_equal(x, y)
