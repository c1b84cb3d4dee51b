"""Lemma 9 (docs/theory.md §8.2): one torque's accelerations over the payload's mass, by Woodbury."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pinbarrier.errors import ShapeError
from pinbarrier.safety.payload_mass import payload_mass_interval


def _case(seed: int, n: int):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    M = A @ A.T + 0.05 * np.eye(n)  # a mass matrix, from well- to badly-conditioned
    J = rng.standard_normal((3, n)) * rng.uniform(0.01, 1.0)
    return M, J, rng.standard_normal(n) * 10, rng.standard_normal(3) * 10, float(rng.uniform(0.0, 20.0))


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 7))
def test_every_mass_is_inside_and_the_ends_are_exact(seed: int, n: int) -> None:
    """For random mass matrices, point Jacobians (rank 1 to 3), torques and masses: the acceleration at every mass of
    a grid, the ends included, lies in the interval (solved directly, not by Woodbury), and at m = 0 it is a_s."""
    M, J, b, c, m_max = _case(seed, n)
    iv = payload_mass_interval(M, J, b, c, m_max)
    assert np.allclose(iv.without, np.linalg.solve(M, b))
    scale = 1.0 + np.abs(iv.lower) + np.abs(iv.upper)
    for m in np.linspace(0.0, m_max, 41):
        a = np.linalg.solve(M + m * J.T @ J, b - m * J.T @ c)
        assert (a >= iv.lower - 1e-9 * scale).all() and (a <= iv.upper + 1e-9 * scale).all(), (m, a, iv)


@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 7))
@settings(max_examples=100, deadline=None)
def test_one_direction_makes_it_exact(seed: int, n: int) -> None:
    """With a rank-1 point Jacobian there is one direction, one phi: the interval's ends are the accelerations at
    m = 0 and m = m_max (each joint moves monotonically with the mass)."""
    M, J, b, c, m_max = _case(seed, n)
    J = np.outer(J[:, 0], np.random.default_rng(seed).standard_normal(n))  # rank 1
    iv = payload_mass_interval(M, J, b, c, m_max)
    ends = np.array([np.linalg.solve(M + m * J.T @ J, b - m * J.T @ c) for m in (0.0, m_max)])
    tol = 1e-8 * (1.0 + np.abs(ends).max())
    assert np.allclose(iv.lower, ends.min(axis=0), atol=tol) and np.allclose(iv.upper, ends.max(axis=0), atol=tol)


def test_no_payload_no_width_and_shapes_are_checked() -> None:
    M, J, b, c, _ = _case(0, 4)
    iv = payload_mass_interval(M, J, b, c, 0.0)
    assert np.array_equal(iv.lower, iv.upper)
    with pytest.raises(ShapeError, match="one n"):
        payload_mass_interval(M, J[:, :3], b, c, 1.0)
    with pytest.raises(ShapeError, match="m_max"):
        payload_mass_interval(M, J, b, c, float("nan"))
