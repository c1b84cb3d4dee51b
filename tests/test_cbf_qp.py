"""The CBF-QP baseline (pinbarrier/controllers/cbf_qp.py): the filter solves the QP it states."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_robot

import pinbarrier as pb
from pinbarrier import seed
from pinbarrier.controllers.cbf_qp import CbfQpSlotineLi


@pytest.fixture(scope="module")
def law() -> CbfQpSlotineLi:
    robot = load_robot("two_link")
    return CbfQpSlotineLi(robot, seed.bounds(robot.joint_names))


def _accel(law: CbfQpSlotineLi, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
    return law.robot.forward_dynamics(q, dq, tau)


def test_registered() -> None:
    assert pb.CONTROLLERS["cbf_qp"] is CbfQpSlotineLi


def test_safe_nominal_passes_unchanged(law: CbfQpSlotineLi) -> None:
    q, dq = np.array([0.1, -1.0]), np.array([0.2, -0.1])
    tau0 = law.robot.inverse_dynamics(q, dq, np.zeros(2))  # zero acceleration: safe in the middle
    np.testing.assert_allclose(law.filter(q, dq, tau0), tau0, atol=1e-3)


def test_unsafe_nominal_is_corrected_on_the_nominal_model(law: CbfQpSlotineLi) -> None:
    b = law.bounds
    q = b.q_upper - np.array([0.05, 0.05])
    dq = np.array([2.0, 2.0])  # heading into the upper bounds
    tau0 = law.robot.inverse_dynamics(q, dq, np.array([30.0, 30.0]))  # and accelerating into them
    tau = law.filter(q, dq, tau0)
    lo, up = law.acceleration_box(q, dq)
    a = _accel(law, q, dq, tau)
    assert np.all(a <= up + 1e-3 * (1 + np.abs(up))) and np.all(a >= lo - 1e-3 * (1 + np.abs(lo)))
    assert np.all(np.abs(tau) <= law.effort + 1e-9)
    assert not np.allclose(tau, tau0)


def test_acceleration_box_formulas(law: CbfQpSlotineLi) -> None:
    b, a1, av = law.bounds, law.alpha_position, law.alpha_velocity
    q, dq = np.array([1.0, -2.0]), np.array([0.5, -0.5])
    lo, up = law.acceleration_box(q, dq)
    up_expect = np.minimum(-2 * a1 * dq + a1 * a1 * (b.q_upper - q), av * (b.dq_upper - dq))
    lo_expect = np.maximum(-2 * a1 * dq - a1 * a1 * (q - b.q_lower), -av * (dq - b.dq_lower))
    np.testing.assert_allclose(up, up_expect)
    np.testing.assert_allclose(lo, lo_expect)


def test_conflicting_constraints_use_the_slack_and_stay_within_effort(law: CbfQpSlotineLi) -> None:
    b = law.bounds
    q = b.q_upper - 1e-3
    dq = 0.95 * b.dq_upper  # cannot stop in 1 mm with 200 N·m: the QP needs its slack
    tau = law.filter(q, dq, np.zeros(2))
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= law.effort + 1e-9)
    assert np.all(tau < 0)  # brakes as hard as it may, on both joints


def test_step_filters_the_slotine_li_torque() -> None:
    robot = load_robot("panda")
    law, plain = CbfQpSlotineLi(robot), pb.make_controller("slotine_li", robot)
    q = 0.5 * (robot.lower + robot.upper)
    args = (q, np.zeros(robot.nv), q + 0.01, np.zeros(robot.nv), np.zeros(robot.nv))
    tau0 = plain.step(*args, 1e-3)
    tau = law.step(*args, 1e-3)
    np.testing.assert_allclose(tau, law.filter(q, np.zeros(robot.nv), tau0), atol=1e-6)
    np.testing.assert_allclose(law.theta_hat, plain.theta_hat)  # the nominal law adapts as usual


def test_bad_gain_raises() -> None:
    with pytest.raises(pb.ConfigError, match="alpha_position"):
        CbfQpSlotineLi(load_robot("two_link"), alpha_position=-1.0)
