"""The safety campaign (pinbarrier/campaign.py): trial generation, feasibility, aggregation, and a small campaign."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pinbarrier import campaign
from pinbarrier.errors import ConfigError
from pinbarrier.parallel import map_jobs


@pytest.mark.parametrize("robot", campaign.ROBOTS)
def test_trials_are_seeded_per_index(robot: str) -> None:
    a, b = campaign.make_trial(robot, 7, duration=3.0), campaign.make_trial(robot, 7, duration=3.0)
    assert a == b
    assert campaign.make_trial(robot, 8, duration=3.0) != a
    assert campaign.make_trial(robot, 7, duration=3.0, seed=1) != a


@pytest.mark.parametrize("robot", campaign.ROBOTS)
def test_trial_design(robot: str) -> None:
    """Inside the bounds, reaching 90–98 % of each range, at most 90 % of the velocity bound, start at rest off it."""
    r = campaign.load_robot(robot)
    b = campaign.campaign_bounds(robot, r)
    R = b.q_upper - b.q_lower
    vmax = np.minimum(-b.dq_lower, b.dq_upper)
    for i in range(5):
        spec = campaign.make_trial(robot, i, duration=3.0)
        des = spec.desired()
        ts = np.linspace(0.0, spec.duration, 3001)
        q, dq = np.array([des(t)[0] for t in ts]), np.array([des(t)[1] for t in ts])
        assert np.all(q > b.q_lower) and np.all(q < b.q_upper)
        assert np.all(np.abs(dq) <= 0.9 * vmax + 1e-9)
        closest = np.minimum(q - b.q_lower, b.q_upper - q).min(axis=0) / R
        assert np.all(closest >= 0.01 - 1e-6) and np.all(closest <= 0.05 + 1e-4)  # 90–98 % of each range
        peak = np.abs(dq).max(axis=0) / vmax  # the peak speed v_f ~ U(0.6, 0.9) is reached inside the trial
        assert np.all(peak >= 0.6 - 1e-3)
        np.testing.assert_allclose(des(0.0)[1], 0.0, atol=1e-12)
        q0 = np.array(spec.q0)
        assert np.all(q0 > b.q_lower) and np.all(q0 < b.q_upper)
        assert np.all(np.abs(q0 - des(0.0)[0]) <= 0.03 * R + 1e-12) and np.any(q0 != des(0.0)[0])
        assert all(0.7 <= s <= 1.3 for s in spec.link_scale) and 0.0 <= spec.payload <= 3.0


@given(t=st.floats(0.0, 5.0), seed=st.integers(0, 1000))
@settings(max_examples=100, deadline=None)
def test_warped_sine_derivatives(t: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    w = campaign.WarpedSine(rng.normal(size=3), rng.normal(size=3), rng.uniform(0.2, 3, 3), rng.uniform(0, 6, 3), 1.0)
    eps = 1e-6
    _, dq, ddq = w(t)
    lo, hi = w(max(0.0, t - eps)), w(t + eps)
    h = t + eps - max(0.0, t - eps)
    np.testing.assert_allclose((hi[0] - lo[0]) / h, dq, atol=1e-5)
    np.testing.assert_allclose((hi[1] - lo[1]) / h, ddq, atol=1e-4)
    assert np.all(np.abs(dq) <= np.abs(w.amplitude * w.omega) + 1e-12)  # the warp never speeds it up


def test_infeasible_trial_is_detected() -> None:
    spec = campaign.make_trial("panda", 0, duration=3.0)
    heavy = campaign.TrialSpec(**{**spec.__dict__, "payload": 40.0})
    ok, reason, ratio = campaign.check_feasible(heavy)
    assert not ok and "effort limit" in reason and max(ratio) > 0.9
    assert campaign.check_feasible(spec)[0] == spec.feasible


def test_aggregate_counts() -> None:
    def row(i: int, law: str, **kw: object) -> dict[str, object]:
        base = {
            "plant": "pinocchio",
            "robot": "panda",
            "index": i,
            "law": law,
            "feasible": True,
            "draws": 1,
            "violated": False,
            "position_violation": 0.0,
            "velocity_violation": 0.0,
            "finite": True,
            "rms": 0.1 * (i + 1),
            "peak_torque_ratio": 0.5,
            "saturated_fraction": 0.0,
            "step_time": 1e-4,
        }
        return {**base, **kw}

    rows = [
        row(0, "barrier"),
        row(1, "barrier", violated=True, velocity_violation=0.3),
        row(2, "barrier", feasible=False),
    ]
    rows += [
        row(0, "slotine_li", rms=0.2),
        row(1, "slotine_li", rms=0.1),
        row(2, "slotine_li", finite=False, rms=math.nan),
    ]
    (t_b, t_s) = campaign.aggregate(rows)
    assert (t_b["law"], t_b["trials"], t_b["infeasible"], t_b["violations"]) == ("barrier", 3, 1, 1)
    assert t_b["worst_velocity_violation"] == 0.3 and t_b["non_finite"] == 0
    assert t_b["rms_median"] == pytest.approx(0.15)  # feasible trials only
    assert t_s["non_finite"] == 1
    (ratio,) = campaign.rms_ratio(rows)
    assert ratio["trials"] == 2 and ratio["median_ratio"] == pytest.approx(0.15 / 0.15)
    assert "| panda | barrier | 3 | 1 | 1 |" in campaign.format_table([t_b])


def test_same_rows_however_split() -> None:
    jobs = campaign.jobs(["two_link"], ["barrier"], {"barrier": 3}, duration=1.6)
    one = map_jobs(campaign.run_trial, jobs, 1)
    two = map_jobs(campaign.run_trial, jobs[::-1], 2)[::-1]
    for a, b in zip(one, two, strict=True):
        a.pop("step_time"), b.pop("step_time")
        assert a == b


def test_small_campaign_barrier_never_violates() -> None:
    """Tens of trials per robot (2 s each): the recommended law keeps every joint inside, finite, on feasible trials."""
    jobs = campaign.jobs(list(campaign.ROBOTS), ["barrier"], {"barrier": 12}, duration=2.0)
    rows = map_jobs(campaign.run_trial, jobs, 2)
    table = {t["robot"]: t for t in campaign.aggregate(rows)}
    for robot in campaign.ROBOTS:
        t = table[robot]
        assert t["trials"] == 12
        assert t["violations"] == 0, [r for r in rows if r["robot"] == robot and r["violated"]]
        assert t["non_finite"] == 0
        assert t["infeasible"] <= 2  # rare by construction


def test_other_example_arms_get_trials_without_changing_the_three() -> None:
    # the robots keep their seeds (index 0..2 in the seed tuple) when more arms are allowed
    assert [campaign._ROBOT_ID[r] for r in campaign.ROBOTS] == [0, 1, 2]
    spec = campaign.make_trial("ur3", 0, duration=2.0)
    robot = campaign.load_robot("ur3")
    assert len(spec.q0) == robot.nv
    with pytest.raises(ConfigError, match="no finite range"):
        campaign.make_trial("kinova", 0, duration=2.0)
