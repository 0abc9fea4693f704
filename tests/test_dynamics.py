"""Tests of swarm_env.dynamics: the zero-order-hold solution of q_dot = u (eq. 2.1)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarm_env.dynamics import guard_step, integrate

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


# -- the barrier guard (EnvConfig.barrier_guard) -------------------------------------------------
D1, ETA, D2 = 1.0, 0.08, 1.1


def _pair(length: float) -> np.ndarray:
    return np.array([[[0.0, 0.0], [length, 0.0]]])


def _one_link(n: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Robot 0 holds robot 1 in its first slot; every other slot is empty."""
    ids = np.full((1, n, 2), -1)
    ids[0, 0, 0] = 1
    mask = ids >= 0
    return ids, mask


def test_guard_halves_a_step_that_crosses_psi_s_outer_barrier() -> None:
    """A CONFINED link at 1.065 m, both ends stepping 2 cm outward: 1.105 m and 1.085 m cross
    d1 + eta = 1.08 m; a quarter of the step (1.075 m) does not."""
    positions = _pair(1.065)
    step = np.array([[[-0.02, 0.0], [0.02, 0.0]]])
    ids, mask = _one_link()
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, mask, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_allclose(moved, positions + 0.25 * step, atol=1e-12)
    assert guarded.tolist() == [[True, True]]


def test_guard_leaves_safe_steps_and_uninvolved_robots_alone() -> None:
    positions = np.array([[[0.0, 0.0], [1.065, 0.0], [5.0, 5.0]]])
    step = np.array([[[-0.02, 0.0], [0.02, 0.0], [0.3, -0.3]]])
    ids, mask = _one_link(3)
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, mask, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_array_equal(moved[0, 2], positions[0, 2] + step[0, 2])
    assert guarded.tolist() == [[True, True, False]]
    # Inward, the same link is safe and nothing is shortened.
    moved, guarded = guard_step(
        positions, positions - step, ids, mask, mask, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_array_equal(moved, positions - step)
    assert not guarded.any()


def test_guard_holds_protected_links_within_d2_and_ignores_the_rest() -> None:
    positions = _pair(1.09)
    step = np.array([[[-0.01, 0.0], [0.01, 0.0]]])  # 1.11 m > d2
    ids, mask = _one_link()
    not_confined = np.zeros_like(mask)
    moved, _ = guard_step(
        positions, positions + step, ids, mask, not_confined, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_allclose(moved, positions + 0.5 * step, atol=1e-12)  # 1.10 m <= d2
    # An unprotected link (a NEW link not held since reset) may leave.
    moved, guarded = guard_step(
        positions, positions + step, ids, not_confined, not_confined, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_array_equal(moved, positions + step)
    assert not guarded.any()
    # Per-robot radii: the weaker robot decides (1.095 m), so half the step is still too long.
    radii = np.array([[1.2, 1.095]])
    moved, _ = guard_step(
        positions, positions + step, ids, mask, not_confined, d1=D1, eta=ETA, d2=radii
    )
    np.testing.assert_allclose(moved, positions + 0.25 * step, atol=1e-12)


def test_guard_holds_a_robot_still_when_no_halving_is_enough() -> None:
    """A confined link 1e-9 m inside the barrier: every halving of a 2 cm step still crosses."""
    positions = _pair(D1 + ETA - 1e-9)
    step = np.array([[[-0.01, 0.0], [0.01, 0.0]]])
    ids, mask = _one_link()
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, mask, d1=D1, eta=ETA, d2=D2, max_halvings=3
    )
    np.testing.assert_array_equal(moved, positions)
    assert guarded.all()


def test_guard_does_not_guard_a_link_already_outside_its_constraint() -> None:
    positions = _pair(1.2)  # a confined link already beyond d1 + eta: nothing left to keep
    step = np.array([[[-0.01, 0.0], [0.01, 0.0]]])
    ids, mask = _one_link()
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, mask, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_array_equal(moved, positions + step)
    assert not guarded.any()


@given(
    st.integers(2, 9),
    st.integers(0, 2**32 - 1),
    st.floats(0.005, 0.2),
)
@settings(max_examples=60, deadline=None)
def test_guard_never_breaks_a_guarded_link(n: int, seed: int, step_size: float) -> None:
    """Random swarms, random protected links and steps: every link that holds its constraint
    before still holds it after, and every robot moves by a power-of-two fraction of its step
    (1 for robots left alone)."""
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-1.2, 1.2, (2, n, 2))
    step = rng.uniform(-step_size, step_size, (2, n, 2))
    k = 3
    ids = np.stack([[rng.permutation(n)[:k] for _ in range(n)] for _ in range(2)])
    ids = np.where(rng.random(ids.shape) < 0.2, -1, ids)
    ids = np.where(ids == np.arange(n)[None, :, None], -1, ids)
    protected = rng.random(ids.shape) < 0.7
    confined = protected & (rng.random(ids.shape) < 0.5)
    moved, guarded = guard_step(
        positions, positions + step, ids, protected, confined, d1=D1, eta=ETA, d2=D2
    )

    def lengths(q: np.ndarray) -> np.ndarray:
        j = np.where(ids >= 0, ids, 0)
        other = np.take_along_axis(q[:, None, :, :], j[..., None], axis=2)
        return np.linalg.norm(other - q[:, :, None, :], axis=-1)

    before, after = lengths(positions), lengths(moved)
    valid = ids >= 0

    def holds(r: np.ndarray) -> np.ndarray:
        band = (r > D1 - ETA) & (r < D1 + ETA)
        return np.where(confined, band, r <= D2 + 1e-12)

    kept = valid & protected & holds(before)
    assert (holds(after) | ~kept).all()
    fraction = np.linalg.norm(moved - positions, axis=-1) / np.linalg.norm(step, axis=-1)
    np.testing.assert_allclose(fraction[~guarded], 1.0, rtol=1e-9)
    shortened = fraction[guarded]
    powers = np.where(shortened > 0, np.log2(np.where(shortened > 0, shortened, 1.0)), -1.0)
    np.testing.assert_allclose(powers, np.round(powers), atol=1e-6)
    assert (shortened < 1.0).all()
