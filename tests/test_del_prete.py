"""The Del Prete baseline ("del_prete"): its intervals against tsid's own numbers, their properties, the law.

``tests/data/tsid_del_prete_cases.npz`` is golden data computed by tsid's
``TaskJointPosVelAccBounds`` (the anchor's implementation) with ``benchmarks/tsid_reference.py``
(its docstring has the command and the venv that regenerates it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import load_robot
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_laws import del_prete_limits

import pinbarrier as pb
from pinbarrier.controllers import make_controller
from pinbarrier.controllers.del_prete import BIG, acc_limits, nominal_acceleration_box

GOLDEN = Path(__file__).parent / "data" / "tsid_del_prete_cases.npz"
TOL = 1e-9
"""Relative to max(1, |bound|); measured: 0 (bit-equal) on every number of the file."""


def _golden() -> dict[str, np.ndarray]:
    with np.load(GOLDEN) as d:
        return {k: d[k] for k in d.files}


def _ours(d: dict[str, np.ndarray], k: int, j: int) -> tuple[float, float]:
    pos, vel, acc = (bool(f) for f in d["impose"][k])
    return acc_limits(
        d["q"][k, j],
        d["dq"][k, j],
        d["q_min"][k, j],
        d["q_max"][k, j],
        -d["dq_max"][k, j],
        d["dq_max"][k, j],
        d["ddq_max"][k, j],
        2.0 * d["dt"][k],
        pos,
        vel,
        acc,
    )  # fmt: skip  (tsid's constructor stores m_dt = 2*dt)


def test_golden_file_is_tsids_output() -> None:
    d = _golden()
    assert str(d["tsid_version"]) == "1.9.0" and "tsid_reference.py" in str(d["command"])
    assert d["lb"].shape == d["q"].shape and d["q"].shape[0] >= 500


def test_intervals_match_tsid() -> None:
    d = _golden()
    n_cases, n = d["q"].shape
    worst = 0.0
    for k in range(n_cases):
        for j in range(n):
            lb, ub = _ours(d, k, j)
            for ours, theirs in ((lb, d["lb"][k, j]), (ub, d["ub"][k, j])):
                worst = max(worst, abs(ours - theirs) / max(1.0, abs(theirs)))
    assert worst <= TOL, f"largest relative difference to tsid: {worst:.3g}"


def test_numpy_restatement_matches_tsid() -> None:
    """The restatement of tests/reference_laws.py (which checks the law) against tsid too."""
    d = _golden()
    flags = d["impose"][:, :, None] * np.ones(d["q"].shape[1], dtype=bool)
    lb, ub = del_prete_limits(
        d["q"], d["dq"], d["q_min"], d["q_max"], -d["dq_max"], d["dq_max"], d["ddq_max"], 2.0 * d["dt"][:, None],
        flags[:, 0], flags[:, 1], flags[:, 2],
    )  # fmt: skip
    np.testing.assert_allclose(lb, d["lb"], rtol=TOL, atol=TOL)
    np.testing.assert_allclose(ub, d["ub"], rtol=TOL, atol=TOL)


def test_golden_cases_reach_every_branch() -> None:
    """The comparison means something only if tsid's branches are all exercised by the file."""
    d = _golden()
    h = 2.0 * d["dt"][:, None]
    q, dq, lo, up, am = d["q"], d["dq"], d["q_min"], d["q_max"], d["ddq_max"]
    pos = d["impose"][:, :1]
    minus = -dq / h
    q3_lo = 2.0 / h**2 * (lo - q - h * dq)
    q3_up = 2.0 / h**2 * (up - q - h * dq)
    a, qp = 2.0 * h**2, q + h * dq
    d1 = (2 * h * dq + am * h**2) ** 2 - 2 * a * (dq**2 - 2 * am * (up - qp))
    branches = {
        "extremum inside the step (lower)": pos & (dq <= 0) & (q3_lo >= minus) & (q != lo),
        "extremum inside the step (upper)": pos & (dq > 0) & (q3_up <= minus) & (q != up),
        "on the lower bound": pos & (dq <= 0) & (q3_lo >= minus) & (q == lo),
        "viability delta < 0": pos & (d1 < 0),
        "a conflict resolved (lb == ub)": d["lb"] == d["ub"],
        "no position bound": ~pos & np.ones_like(q, dtype=bool),
        "no acceleration box": ~d["impose"][:, 2:3] & np.ones_like(q, dtype=bool),
    }
    counts = {k: int(v.sum()) for k, v in branches.items()}
    assert min(counts.values()) >= 5, counts


@settings(max_examples=300, deadline=None)
@given(
    x=st.floats(-1.0, 1.0),
    v=st.floats(-1.0, 1.0),
    dq_max=st.floats(0.1, 5.0),
    log_a=st.floats(-0.5, 3.5),
    log_h=st.floats(-4.0, -1.5),
    pick=st.floats(0.0, 1.0),
)
def test_viable_state_stays_inside_over_the_horizon(
    x: float, v: float, dq_max: float, log_a: float, log_h: float, pick: float
) -> None:
    """Del Prete's claim, as tsid computes it: from a viable state (inside, |dq| within its bound and
    braking at ddq_max stops before the bound), every acceleration of the interval keeps the position
    inside over the whole horizon (the extremum within the step included) and |a| <= ddq_max; the velocity
    bound holds too unless a conflict was resolved in favour of the position (lb == ub)."""
    a_max, h = 10.0**log_a, 10.0**log_h
    dq = v * dq_max
    q = x
    if not (dq <= np.sqrt(2 * a_max * (1.0 - q)) and dq >= -np.sqrt(2 * a_max * (q + 1.0))):
        return  # not viable: nothing is claimed
    lb, ub = acc_limits(q, dq, -1.0, 1.0, -dq_max, dq_max, a_max, h, True, True, True)
    assert lb <= ub
    a = lb + pick * (ub - lb)
    t = np.linspace(0.0, h, 257)
    path = q + t * dq + 0.5 * t * t * a
    assert path.max() <= 1.0 + 1e-12 and path.min() >= -1.0 - 1e-12
    assert abs(a) <= a_max * (1 + 1e-12)
    if lb < ub:
        assert -dq_max - 1e-9 <= dq + h * a <= dq_max + 1e-9


@pytest.mark.parametrize("name", ["two_link", "ur5", "panda"])
def test_acceleration_box_fits_the_effort_limits_at_the_middle(name: str) -> None:
    """Every corner of the box needs at most the effort limits on the nominal model at rest, at the
    middle of the range (one of the configurations the box is sized on)."""
    robot = load_robot(name)
    bounds = pb.JointBounds.from_robot(robot, margin=0.05)
    a_max = nominal_acceleration_box(robot, bounds)
    assert np.isfinite(a_max).all() and (a_max > 0).all() and (a_max < BIG).all()
    q = 0.5 * (bounds.q_lower + bounds.q_upper)
    M, g = robot.mass_matrix(q), robot.gravity(q)
    worst = np.abs(g) + np.abs(M) @ a_max  # the largest |M a + g| over the box's corners
    assert (worst <= robot.effort_limit * (1 + 1e-12)).all()


def test_law_is_computed_torque_on_the_nominal_model() -> None:
    robot = load_robot("ur5")
    bounds = pb.JointBounds.from_robot(robot, margin=0.05)
    ctrl = make_controller("del_prete", robot, bounds)
    q = 0.5 * (bounds.q_lower + bounds.q_upper)
    dq = 0.1 * bounds.dq_upper
    q_d, dq_d, ddq_d = q + 0.01, dq.copy(), np.full(robot.nv, 0.3)
    tau = ctrl.step(q, dq, q_d, dq_d, ddq_d, 1e-3)
    a = ddq_d + ctrl.kv * (dq_d - dq) + ctrl.kp * (q_d - q)  # well inside every interval here
    np.testing.assert_allclose(tau, robot.inverse_dynamics(q, dq, a), rtol=1e-10, atol=1e-10)
    np.testing.assert_array_equal(ctrl.theta_hat, robot.theta)  # never adapted


def test_nominal_run_inside_tracks() -> None:
    """Integration on a real URDF: on the nominal plant, a sinusoid inside the bounds is tracked."""
    robot = load_robot("ur5")
    bounds = pb.JointBounds.from_robot(robot, margin=0.05)
    run = pb.simulate(
        make_controller("del_prete", robot, bounds), robot, pb.SumOfSines.within(bounds, 0.8), duration=1.0
    )
    s = run.summary()
    assert s["inside"] and s["finite"]
    assert max(s["rms_error"]) < 1e-3


@pytest.mark.parametrize(
    ("gains", "match"),
    [({"kp": -1.0}, "kp"), ({"kv": np.nan}, "kv"), ({"control_period": 0.0}, "control_period"),
     ({"acceleration_limit": [1.0]}, "acceleration_limit"), ({"adapt": True}, "never adapts")],
)  # fmt: skip
def test_bad_options_are_refused(gains: dict, match: str, two_link: pb.Robot) -> None:
    with pytest.raises(pb.ConfigError, match=match):
        make_controller("del_prete", two_link, **gains)
