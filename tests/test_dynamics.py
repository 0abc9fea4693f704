"""Tests of swarm_env.dynamics: the zero-order-hold solution of q_dot = u (eq. 2.1)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarm_env.dynamics import integrate

COORDS = st.floats(-100.0, 100.0, allow_nan=False)
SHAPES = st.tuples(st.integers(1, 3), st.integers(1, 12), st.just(2))


def test_hand_step() -> None:
    positions = np.array([[[0.0, 0.0], [1.0, -2.0]]])
    velocities = np.array([[[0.2, 0.0], [-0.1, 0.3]]])
    got = integrate(positions, velocities, 0.5)
    np.testing.assert_allclose(got, [[[0.1, 0.0], [0.95, -1.85]]])
    assert got.shape == positions.shape


def test_inputs_are_not_modified() -> None:
    positions = np.ones((2, 3, 2))
    velocities = np.full((2, 3, 2), 0.5)
    integrate(positions, velocities, 0.1)
    np.testing.assert_array_equal(positions, 1.0)
    np.testing.assert_array_equal(velocities, 0.5)


@given(
    SHAPES.flatmap(
        lambda s: st.tuples(
            hnp.arrays(float, s, elements=COORDS), hnp.arrays(float, s, elements=COORDS)
        )
    ),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
)
@settings(max_examples=50, deadline=None)
def test_constant_velocity_steps_compose(arrays, dt_a: float, dt_b: float) -> None:
    """Under a held velocity two steps equal one of the summed length, and each robot is alone."""
    positions, velocities = arrays
    two = integrate(integrate(positions, velocities, dt_a), velocities, dt_b)
    np.testing.assert_allclose(two, integrate(positions, velocities, dt_a + dt_b), atol=1e-9)
    np.testing.assert_array_equal(integrate(positions, velocities, 0.0), positions)
    # Robots do not interact: moving one robot's velocity changes only that robot.
    bumped = velocities.copy()
    bumped[:, 0] += 1.0
    diff = integrate(positions, bumped, dt_a) - integrate(positions, velocities, dt_a)
    np.testing.assert_allclose(diff[:, 1:], 0.0, atol=0)
    np.testing.assert_allclose(diff[:, 0], dt_a, rtol=1e-9, atol=1e-9)
