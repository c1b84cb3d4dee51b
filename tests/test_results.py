"""Results (pinbarrier/results.py): lossless save/load, summary keys, signs and values."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import pinbarrier as pb

SUMMARY_KEYS = {
    "robot",
    "controller",
    "mode",
    "duration",
    "completed",
    "finite",
    "status",
    "message",
    "joints",
    "position_margin_lower",
    "position_margin_upper",
    "velocity_margin_lower",
    "velocity_margin_upper",
    "worst_position_margin",
    "worst_velocity_margin",
    "samples_outside",
    "inside",
    "rms_error",
    "rms_velocity_error",
    "settle_time",
    "rms_error_settled",
    "peak_torque_ratio",
    "saturated_fraction",
    "parameter_error_norm",
    "parameter_error_max",
}


def synthetic(n_steps: int = 100, cross: bool = False) -> pb.TrackingResult:
    """A hand-made 2-joint result whose metrics are known in closed form."""
    T = 0.01
    t = np.arange(n_steps) * T
    bounds = pb.JointBounds([-1.0, -2.0], [1.0, 2.0], [-3.0, -4.0], [3.0, 4.0], ("a", "b"))
    q_des = np.zeros((n_steps, 2))
    q = np.zeros((n_steps, 2))
    q[:, 0] = 0.1  # constant error 0.1 on joint a
    q[:, 1] = np.where(t >= 0.5, 0.0, 0.2)  # error 0.2 until 0.5 s, then 0
    dq = np.zeros((n_steps, 2))
    if cross:
        q[10, 0] = 1.25  # 0.25 past the upper position bound of joint a
        dq[20:23, 1] = -4.5  # 0.5 past the lower velocity bound of joint b, 3 samples
    tau_cmd = np.zeros((n_steps, 2))
    tau_cmd[5, 1] = 30.0  # 1.5 x the effort limit 20, one sample saturated
    tau_cmd[6, 0] = -5.0  # half of 10
    effort = np.array([10.0, 20.0])
    theta_true = np.arange(20.0)
    theta_hat = np.tile(theta_true, (n_steps, 1))
    theta_hat[-1, 3] += 0.3
    theta_hat[-1, 7] -= 0.4
    return pb.TrackingResult(
        t=t,
        q=q,
        dq=dq,
        q_des=q_des,
        dq_des=np.zeros_like(q),
        ddq_des=np.zeros_like(q),
        tau=np.clip(tau_cmd, -effort, effort),
        tau_cmd=tau_cmd,
        theta_hat=theta_hat,
        theta_true=theta_true,
        fine_margins=np.full((4, 2), np.inf),
        bounds=bounds,
        effort_limit=effort,
        controller="barrier",
        joint_names=("a", "b"),
        robot_name="synthetic",
        control_period=T,
    )


def test_summary_keys_and_values_inside() -> None:
    s = synthetic().summary(settle_time=0.5)
    assert set(s) == SUMMARY_KEYS
    json.dumps(s)  # JSON-ready
    assert s["inside"] is True and s["completed"] is True
    assert s["samples_outside"] == [0, 0]
    np.testing.assert_allclose(s["position_margin_lower"], [1.1, 2.0])
    np.testing.assert_allclose(s["position_margin_upper"], [0.9, 1.8])
    np.testing.assert_allclose(s["velocity_margin_lower"], [3.0, 4.0])
    assert s["worst_position_margin"] == pytest.approx(0.9)
    assert s["worst_velocity_margin"] == pytest.approx(3.0)
    np.testing.assert_allclose(s["rms_error"], [0.1, 0.2 / np.sqrt(2)])
    np.testing.assert_allclose(s["rms_error_settled"], [0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(s["peak_torque_ratio"], [0.5, 1.5])
    assert s["saturated_fraction"] == pytest.approx(0.01)
    assert s["parameter_error_norm"] == pytest.approx(0.5)
    assert s["parameter_error_max"] == pytest.approx(0.4)
    assert s["duration"] == pytest.approx(1.0)


def test_summary_negative_margin_when_crossed() -> None:
    s = synthetic(cross=True).summary()
    assert s["inside"] is False
    assert s["position_margin_upper"][0] == pytest.approx(-0.25)
    assert s["velocity_margin_lower"][1] == pytest.approx(-0.5)
    assert s["worst_position_margin"] == pytest.approx(-0.25)
    assert s["worst_velocity_margin"] == pytest.approx(-0.5)
    assert s["samples_outside"] == [1, 3]


def test_fine_margins_catch_a_crossing_between_samples() -> None:
    r = synthetic()
    r.fine_margins = np.array([[1.0, 1.0], [-0.01, 1.0], [1.0, 1.0], [1.0, 1.0]])  # seen on a substep
    s = r.summary()
    assert s["position_margin_upper"][0] == pytest.approx(-0.01)
    assert s["inside"] is False
    assert s["samples_outside"] == [0, 0]  # no logged sample is outside, the substep margin still counts


def test_default_settle_time() -> None:
    assert synthetic(n_steps=100).summary()["settle_time"] == pytest.approx(0.495)  # half of the run
    assert synthetic(n_steps=2000).summary()["settle_time"] == pytest.approx(5.0)


def test_format_summary_has_every_joint_and_the_verdict() -> None:
    text = synthetic(cross=True).format_summary()
    lines = text.splitlines()
    assert lines[0].startswith("synthetic / barrier (sampled")
    assert any(line.strip().startswith("a |") for line in lines) and any(
        line.strip().startswith("b |") for line in lines
    )
    assert "inside: False" in lines[-1]
    assert "-0.25" in text


def test_format_summary_keeps_long_joint_names_whole() -> None:
    import dataclasses

    names = ("lbr_iiwa_joint_1", "a_rather_long_wrist_joint_name")
    text = dataclasses.replace(synthetic(), joint_names=names).format_summary()
    rows = text.splitlines()[1:-1]
    assert [r.split(" | ")[0].strip() for r in rows[1:]] == list(names)
    assert len({r.index(" | ") for r in rows}) == 1  # the columns still line up


def assert_same(a: pb.TrackingResult, b: pb.TrackingResult) -> None:
    for k in ("t", "q", "dq", "q_des", "dq_des", "ddq_des", "tau", "tau_cmd", "theta_hat", "theta_true"):
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)  # bit for bit
    np.testing.assert_array_equal(a.fine_margins, b.fine_margins)
    np.testing.assert_array_equal(a.effort_limit, b.effort_limit)
    for k in ("q_lower", "q_upper", "dq_lower", "dq_upper"):
        np.testing.assert_array_equal(getattr(a.bounds, k), getattr(b.bounds, k))
    assert a.bounds.joint_names == b.bounds.joint_names
    for k in (
        "controller",
        "joint_names",
        "robot_name",
        "urdf_path",
        "mode",
        "control_period",
        "status",
        "finite",
        "message",
    ):
        assert getattr(a, k) == getattr(b, k), k
    assert a.meta == b.meta
    assert a.summary() == b.summary()


def test_save_load_round_trip_synthetic(tmp_path: Path) -> None:
    r = synthetic(cross=True)
    r.meta = {"note": "x", "n": 3}
    r.message = "stopped at t = 0.99 s (sample 99): non-finite plant state"
    r.status = pb.RunStatus.PLANT_NONFINITE
    path = r.save(tmp_path / "sub" / "r.npz")
    assert path.is_file()
    back = pb.TrackingResult.load(path)
    assert_same(r, back)
    assert back.status is pb.RunStatus.PLANT_NONFINITE and not back.finite and not back.completed


def test_load_infers_the_status_of_a_file_written_before_it(tmp_path: Path) -> None:
    import json

    r = synthetic(cross=True)
    r.message = "stopped at t = 0.99 s (sample 99): non-finite plant state"
    path = r.save(tmp_path / "r.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")))
    del meta["status"]
    meta["finite"] = False  # what older files stored instead
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)
    assert pb.TrackingResult.load(path).status is pb.RunStatus.CONTROLLER_NONFINITE


def test_save_load_round_trip_of_a_real_run(tmp_path: Path, panda: pb.Robot) -> None:
    r = pb.track(panda, duration=0.05, plant=panda.with_payload(1.0), theta0=0.9 * panda.theta)
    back = pb.TrackingResult.load(r.save(tmp_path / "panda.npz"))
    assert_same(r, back)
    assert back.q.shape == (50, 7) and back.theta_hat.shape == (50, 70)


def test_load_refuses_pickles(tmp_path: Path) -> None:
    p = tmp_path / "evil.npz"
    np.savez(p, meta=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError, match="pickle"):
        pb.TrackingResult.load(p)
