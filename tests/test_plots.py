"""Plots of a run: the margin scale shared with the gauges, and every figure drawn headless."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from matplotlib.figure import Figure

import pinbarrier as pb
from pinbarrier import plots, seed


@pytest.fixture(scope="module")
def run(two_link: pb.Robot) -> pb.TrackingResult:
    return pb.track(
        two_link,
        pb.SeedTrajectory(),
        duration=0.4,
        bounds=seed.bounds(two_link.joint_names),
        gains=seed.GAINS,
        theta0=0.7 * two_link.theta,
    )


finite = st.floats(-1e3, 1e3, allow_nan=False)


@given(lo=finite, width=st.floats(1e-3, 1e3), s=st.floats(-0.5, 1.5))
def test_normalized_margin_is_one_in_the_middle_zero_on_bounds_negative_outside(lo: float, width: float, s: float):
    up = lo + width
    x = lo + s * width
    m = float(plots.normalized_margin(x, lo, up))
    assert m == pytest.approx(1.0 - abs(2.0 * s - 1.0), abs=1e-9 * (1 + abs(lo) / width))
    assert (m > 0) == (0 < s < 1) or abs(m) < 1e-9 * (1 + abs(lo) / width)
    assert float(plots.normalized_margin(lo, lo, up)) == pytest.approx(0.0, abs=1e-12 * (1 + abs(lo)))
    assert float(plots.normalized_margin(up, lo, up)) == pytest.approx(0.0, abs=1e-9 * (1 + abs(lo)))


def test_normalized_margin_is_nan_without_a_bound():
    m = plots.normalized_margin(np.array([[0.0, 0.0]]), np.array([-np.inf, -1.0]), np.array([np.inf, 1.0]))
    assert np.isnan(m[0, 0]) and m[0, 1] == 1.0


def test_margin_color_red_near_a_bound_green_far_grey_without():
    c = plots.margin_color(
        [-0.2, 0.0, plots.DANGER_MARGIN, 0.5 * (plots.DANGER_MARGIN + plots.SAFE_MARGIN), 0.9, np.nan]
    )
    assert c.shape == (6, 3)
    red, green = c[0], c[4]
    assert red[0] > 0.8 and red[1] < 0.2 and red[2] < 0.2
    assert np.allclose(c[1], red) and np.allclose(c[2], red)
    assert green[1] > 0.6 and green[0] < 0.3
    assert c[3][0] > 0.8 and c[3][1] > 0.7  # yellow half-way
    assert np.allclose(c[5], 0.6)


@given(st.lists(st.floats(-2, 2, allow_nan=False), min_size=2, max_size=20))
def test_margin_color_greenness_grows_with_margin(ms: list[float]):
    m = np.sort(np.array(ms))
    c = plots.margin_color(m)
    # green minus red is non-decreasing along the ramp
    g = c[:, 1] - c[:, 0]
    assert np.all(np.diff(g) >= -1e-12)


def test_positions_plot_draws_the_bounds_of_every_joint(run: pb.TrackingResult):
    fig = plots.plot_positions(run)
    assert isinstance(fig, Figure)
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == run.nv
    for i, ax in enumerate(axes):
        levels = {round(float(line.get_ydata()[0]), 9) for line in ax.get_lines() if len(set(line.get_ydata())) == 1}
        assert {round(run.bounds.q_lower[i], 9), round(run.bounds.q_upper[i], 9)} <= levels
        actual = next(line for line in ax.get_lines() if line.get_label() == "actual")
        np.testing.assert_allclose(actual.get_ydata(), run.q[:, i])


def test_torque_plot_draws_effort_limits(run: pb.TrackingResult):
    fig = plots.plot_torques(run)
    ax = fig.axes[0]
    levels = {float(line.get_ydata()[0]) for line in ax.get_lines() if len(set(line.get_ydata())) == 1}
    assert {-run.effort_limit[0], run.effort_limit[0]} <= levels


def test_write_plots_writes_every_figure_as_png(run: pb.TrackingResult, tmp_path):
    paths = plots.write_plots(run, tmp_path / "plots")
    assert [p.stem for p in paths] == list(plots.PLOTS)
    for p in paths:
        head = p.read_bytes()[:8]
        assert head == b"\x89PNG\r\n\x1a\n", p
        assert p.stat().st_size > 5000, p


def test_plots_handle_a_joint_without_position_bounds(run: pb.TrackingResult, tmp_path):
    b = run.bounds
    open_bounds = pb.JointBounds(
        [-np.inf, b.q_lower[1]], [np.inf, b.q_upper[1]], b.dq_lower, b.dq_upper, run.joint_names
    )
    run2 = pb.TrackingResult(**{**run.__dict__, "bounds": open_bounds})
    mq, _ = plots.result_margins(run2)
    assert np.isnan(mq[:, 0]).all() and np.isfinite(mq[:, 1]).all()
    assert len(plots.write_plots(run2, tmp_path)) == len(plots.PLOTS)
