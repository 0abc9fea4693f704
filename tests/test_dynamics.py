"""Tests of swarm_env.dynamics: the zero-order-hold solution of q_dot = u (eq. 2.1)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarm_env.dynamics import guard_step, integrate
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE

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


def _phase(mask: np.ndarray, phase: int) -> np.ndarray:
    """``phase`` in the slots of ``mask``, NONE elsewhere."""
    return np.where(mask, phase, NONE).astype(np.int8)


def test_guard_halves_a_step_that_crosses_psi_s_outer_barrier() -> None:
    """A CONFINED link at 1.065 m, both ends stepping 2 cm outward: 1.105 m and 1.085 m cross
    d1 + eta = 1.08 m; a quarter of the step (1.075 m) does not."""
    positions = _pair(1.065)
    step = np.array([[[-0.02, 0.0], [0.02, 0.0]]])
    ids, mask = _one_link()
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, _phase(mask, CONFINED), d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_allclose(moved, positions + 0.25 * step, atol=1e-12)
    assert guarded.tolist() == [[True, True]]


def test_guard_leaves_safe_steps_and_uninvolved_robots_alone() -> None:
    positions = np.array([[[0.0, 0.0], [1.065, 0.0], [5.0, 5.0]]])
    step = np.array([[[-0.02, 0.0], [0.02, 0.0], [0.3, -0.3]]])
    ids, mask = _one_link(3)
    confined = _phase(mask, CONFINED)
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, confined, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_array_equal(moved[0, 2], positions[0, 2] + step[0, 2])
    assert guarded.tolist() == [[True, True, False]]
    # Inward, the same link is safe and nothing is shortened.
    moved, guarded = guard_step(
        positions, positions - step, ids, mask, confined, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_array_equal(moved, positions - step)
    assert not guarded.any()


def test_guard_holds_protected_links_within_d2_and_ignores_the_rest() -> None:
    positions = _pair(1.09)
    step = np.array([[[-0.01, 0.0], [0.01, 0.0]]])  # 1.11 m > d2
    ids, mask = _one_link()
    new = _phase(mask, NEW)  # a NEW link, held since reset (protected) or not
    moved, _ = guard_step(
        positions, positions + step, ids, mask, new, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_allclose(moved, positions + 0.5 * step, atol=1e-12)  # 1.10 m <= d2
    # An unprotected link (a NEW link not held since reset) may leave.
    unprotected = np.zeros_like(mask)
    moved, guarded = guard_step(
        positions, positions + step, ids, unprotected, new, d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_array_equal(moved, positions + step)
    assert not guarded.any()
    # Per-robot radii: the weaker robot decides (1.095 m), so half the step is still too long.
    radii = np.array([[1.2, 1.095]])
    moved, _ = guard_step(
        positions, positions + step, ids, mask, new, d1=D1, eta=ETA, d2=radii
    )
    np.testing.assert_allclose(moved, positions + 0.25 * step, atol=1e-12)


def test_guard_holds_a_robot_still_when_no_halving_is_enough() -> None:
    """A confined link 1e-9 m inside the barrier: every halving of a 2 cm step still crosses."""
    positions = _pair(D1 + ETA - 1e-9)
    step = np.array([[[-0.01, 0.0], [0.01, 0.0]]])
    ids, mask = _one_link()
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, _phase(mask, CONFINED), d1=D1, eta=ETA, d2=D2,
        max_halvings=3,
    )
    np.testing.assert_array_equal(moved, positions)
    assert guarded.all()


def test_guard_does_not_guard_a_link_already_outside_its_constraint() -> None:
    positions = _pair(1.2)  # a confined link already beyond d2: nothing left to keep
    step = np.array([[[-0.01, 0.0], [0.01, 0.0]]])
    ids, mask = _one_link()
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, _phase(mask, CONFINED), d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_array_equal(moved, positions + step)
    assert not guarded.any()


def test_a_confined_link_outside_the_band_keeps_its_d2_bound() -> None:
    """A CONFINED link at 1.09 m has already left psi's band, but not d2: the guard drops the
    band, not the link (1.11 m > d2 is refused, 1.10 m kept)."""
    positions = _pair(1.09)
    step = np.array([[[-0.01, 0.0], [0.01, 0.0]]])
    ids, mask = _one_link()
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, _phase(mask, CONFINED), d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_allclose(moved, positions + 0.5 * step, atol=1e-12)
    assert guarded.all()


def test_a_dispersing_link_this_step_promotes_lands_inside_the_band() -> None:
    """Issue 22: a DISPERSING link at 0.97 m pulled 12 cm apart (1.09 m, within d2) would be
    promoted to CONFINED outside psi's band; half the step (1.03 m) lands inside it."""
    positions = _pair(0.97)
    step = np.array([[[-0.06, 0.0], [0.06, 0.0]]])
    ids, mask = _one_link()
    moved, guarded = guard_step(
        positions, positions + step, ids, mask, _phase(mask, DISPERSING), d1=D1, eta=ETA, d2=D2
    )
    np.testing.assert_allclose(moved, positions + 0.5 * step, atol=1e-12)
    assert guarded.all()


def test_a_new_link_this_step_promotes_lands_inside_the_band() -> None:
    """A NEW link at 1.09 m pushed 20 cm together (0.89 m) would be promoted below the band,
    held since reset or not; half the step (0.99 m) lands inside it."""
    positions = _pair(1.09)
    step = np.array([[[0.1, 0.0], [-0.1, 0.0]]])
    ids, mask = _one_link()
    for protected in (mask, np.zeros_like(mask)):
        moved, guarded = guard_step(
            positions, positions + step, ids, protected, _phase(mask, NEW), d1=D1, eta=ETA, d2=D2
        )
        np.testing.assert_allclose(moved, positions + 0.5 * step, atol=1e-12)
        assert guarded.all()


def test_a_confined_link_keeps_its_pair_radius_inside_the_band() -> None:
    """Per-robot radii: a pair's reach of 1.03 m lies inside psi's band (outer barrier 1.08 m),
    so the CONFINED link at 1.0 m must keep it too: 1.04 m is refused, 1.02 m kept."""
    positions = _pair(1.0)
    step = np.array([[[-0.02, 0.0], [0.02, 0.0]]])
    ids, mask = _one_link()
    radii = np.array([[1.2, 1.03]])
    moved, _ = guard_step(
        positions, positions + step, ids, mask, _phase(mask, CONFINED), d1=D1, eta=ETA, d2=radii
    )
    np.testing.assert_allclose(moved, positions + 0.5 * step, atol=1e-12)


@given(
    st.integers(2, 9),
    st.integers(0, 2**32 - 1),
    st.floats(0.005, 0.2),
)
@settings(max_examples=60, deadline=None)
def test_guard_never_breaks_a_guarded_link(n: int, seed: int, step_size: float) -> None:
    """Random swarms, random phases, protected links and steps: every bound a link meets before
    (d2 if protected, psi's inner barrier if CONFINED or NEW, its outer one if CONFINED or
    DISPERSING) it still meets after, and every robot moves by a power-of-two fraction of its
    step (1 for robots left alone)."""
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-1.2, 1.2, (2, n, 2))
    step = rng.uniform(-step_size, step_size, (2, n, 2))
    k = 3
    ids = np.stack([[rng.permutation(n)[:k] for _ in range(n)] for _ in range(2)])
    ids = np.where(rng.random(ids.shape) < 0.2, -1, ids)
    ids = np.where(ids == np.arange(n)[None, :, None], -1, ids)
    valid = ids >= 0
    phase = np.where(valid, rng.choice([DISPERSING, CONFINED, NEW], ids.shape), NONE)
    protected = (rng.random(ids.shape) < 0.7) | (phase == CONFINED)
    moved, guarded = guard_step(
        positions, positions + step, ids, protected, phase, d1=D1, eta=ETA, d2=D2
    )

    def squared_lengths(q: np.ndarray) -> np.ndarray:
        j = np.where(valid, ids, 0)
        diff = np.take_along_axis(q[:, None, :, :], j[..., None], axis=2) - q[:, :, None, :]
        return np.einsum("...k,...k->...", diff, diff)

    def bounds_met(beta: np.ndarray) -> np.ndarray:
        """(..., 3) bool: the inner barrier, the outer barrier and d2, met or not applying."""
        inner = (phase == DISPERSING) | (beta > (D1 - ETA) ** 2)
        outer = (phase == NEW) | (beta < (D1 + ETA) ** 2)
        reach = ~protected | (beta <= D2**2)
        return np.stack([inner, outer, reach], axis=-1) | ~valid[..., None]

    assert (bounds_met(squared_lengths(moved)) | ~bounds_met(squared_lengths(positions))).all()
    fraction = np.linalg.norm(moved - positions, axis=-1) / np.linalg.norm(step, axis=-1)
    np.testing.assert_allclose(fraction[~guarded], 1.0, rtol=1e-9)
    shortened = fraction[guarded]
    powers = np.where(shortened > 0, np.log2(np.where(shortened > 0, shortened, 1.0)), -1.0)
    np.testing.assert_allclose(powers, np.round(powers), atol=1e-6)
    assert (shortened < 1.0).all()
