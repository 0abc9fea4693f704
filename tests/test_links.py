"""Tests of swarm_env.links: the per-link hybrid memory (t*_ij and t**_ij, Sections 3.2 and 5.1).

Thresholds are checked exactly at their boundaries with dyadic radii (so ``(d1 +- tol)^2`` is
exact in float64); ``carry_phase`` and ``carry_links`` are compared with the loop oracle on random
tables. The ``initial`` flag (the link was in the table at reset) and :func:`protected`, which
decides which lost links count against Theorem 3.2, are checked by hand and in the env.
"""

from __future__ import annotations

import numpy as np
import oracle
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env.links import (
    CONFINED,
    DISPERSING,
    N_PHASES,
    NEW,
    NONE,
    advance_phase,
    carry_links,
    carry_phase,
    initial_phase,
    protected,
)

D1 = 1.0
TOL = 0.25
"""Dyadic radius and tolerance (m): the squared switching radii 0.5625 and 1.5625 are exact."""
INNER_SQ = (D1 - TOL) ** 2
OUTER_SQ = (D1 + TOL) ** 2
EMPTY = -1


def below(x: float) -> float:
    return float(np.nextafter(x, -np.inf))


def above(x: float) -> float:
    return float(np.nextafter(x, np.inf))


def test_phase_constants_are_distinct_and_counted() -> None:
    assert len({NONE, DISPERSING, CONFINED, NEW}) == 4
    assert NONE == 0
    assert len({DISPERSING, CONFINED, NEW}) == N_PHASES


@pytest.mark.parametrize(
    ("beta", "expected"),
    [
        (0.01, DISPERSING),
        (below(INNER_SQ), DISPERSING),
        (INNER_SQ, CONFINED),
        (D1 * D1, CONFINED),
        (OUTER_SQ, CONFINED),
        (above(OUTER_SQ), NEW),
        (4.0, NEW),
    ],
)
def test_initial_phase_thresholds(beta: float, expected: int) -> None:
    got = initial_phase(np.array([beta]), np.array([True]), D1, TOL)
    assert got.dtype == np.int8
    assert got[0] == expected
    assert initial_phase(np.array([beta]), np.array([False]), D1, TOL)[0] == NONE


def test_initial_phase_keeps_the_shape() -> None:
    beta = np.full((2, 3, 4), 0.25)
    robot = np.zeros((2, 3, 4), bool)
    robot[1, 2, 3] = True
    got = initial_phase(beta, robot, D1, TOL)
    assert got.shape == (2, 3, 4)
    assert got.sum() == DISPERSING and got[1, 2, 3] == DISPERSING


@pytest.mark.parametrize(
    ("phase", "beta", "expected"),
    [
        # t*_ij: a dispersing pair switches once it reaches d1 - tol, not before.
        (DISPERSING, below(INNER_SQ), DISPERSING),
        (DISPERSING, INNER_SQ, CONFINED),
        (DISPERSING, 1.0, CONFINED),
        # t**_ij: a new edge switches once it comes within d1 + tol, not before.
        (NEW, above(OUTER_SQ), NEW),
        (NEW, OUTER_SQ, CONFINED),
        (NEW, 0.01, CONFINED),
        # Confined links never go back, whatever the distance.
        (CONFINED, 0.01, CONFINED),
        (CONFINED, 1.0, CONFINED),
        (CONFINED, 9.0, CONFINED),
        (NONE, 1.0, NONE),
    ],
)
def test_advance_phase_transitions(phase: int, beta: float, expected: int) -> None:
    got = advance_phase(np.array([phase], np.int8), np.array([beta]), D1, TOL)
    assert got.dtype == np.int8
    assert got[0] == expected


@given(
    st.sampled_from((DISPERSING, CONFINED, NEW)),
    st.lists(st.floats(0.0, 4.0), min_size=1, max_size=30),
)
@settings(max_examples=80, deadline=None)
def test_phase_sequence_is_monotone(start: int, betas: list[float]) -> None:
    """Along any trajectory a link only ever switches into CONFINED, and then stays there."""
    phase = np.array([start], np.int8)
    for beta in betas:
        nxt = advance_phase(phase, np.array([beta]), D1, TOL)
        assert nxt[0] in (phase[0], CONFINED)
        if phase[0] == CONFINED:
            assert nxt[0] == CONFINED
        phase = nxt


def carry(prev_ids, prev_phase, ids, beta, n_robots=10):
    ids = np.array([[ids]])
    robot = (ids >= 0) & (ids < n_robots)
    return carry_phase(
        np.array([[prev_ids]]),
        np.array([[prev_phase]], np.int8),
        ids,
        robot,
        np.array([[beta]], float),
        D1,
        TOL,
    )[0, 0]


def test_carry_phase_follows_the_neighbour_not_the_slot() -> None:
    # Before: 3 dispersing in slot 0, 5 new in slot 1. Now 5 moved to slot 0, 3 to slot 2, and
    # a fresh robot 7 (at d1) sits in slot 1. Nobody crossed a switching radius.
    got = carry([3, 5, EMPTY], [DISPERSING, NEW, NONE], [5, 7, 3], [1.69, 1.0, 0.25])
    np.testing.assert_array_equal(got, [NEW, CONFINED, DISPERSING])
    assert got.dtype == np.int8


def test_carry_phase_advances_carried_links() -> None:
    got = carry([3, 5], [DISPERSING, NEW], [3, 5], [INNER_SQ, OUTER_SQ])
    np.testing.assert_array_equal(got, [CONFINED, CONFINED])


def test_fresh_links_take_the_initial_phase() -> None:
    # 3 was never seen: its first phase follows its length even when a carried link would differ.
    got = carry([EMPTY, EMPTY, EMPTY], [NONE, NONE, NONE], [3, 4, 6], [0.25, 1.0, 2.25])
    np.testing.assert_array_equal(got, [DISPERSING, CONFINED, NEW])


def test_a_link_that_left_loses_its_memory() -> None:
    confined = carry([EMPTY], [NONE], [3], [1.0])
    np.testing.assert_array_equal(confined, [CONFINED])
    gone = carry([3], confined, [EMPTY], [0.0])
    np.testing.assert_array_equal(gone, [NONE])
    # Back inside d1 - tol: it starts over as dispersing rather than staying confined.
    back = carry([EMPTY], gone, [3], [0.25])
    np.testing.assert_array_equal(back, [DISPERSING])


def test_relay_and_empty_slots_are_none() -> None:
    # Node 10 is a relay (ids >= n_robots); its slot never carries a phase.
    got = carry([10, 3], [NONE, CONFINED], [10, 3, EMPTY], [0.25, 0.25, 0.0])
    np.testing.assert_array_equal(got, [NONE, CONFINED, NONE])


def test_memory_is_per_robot_row() -> None:
    # Robot 0 remembers 2 as NEW; robot 1's fresh link to 2 does not inherit it.
    prev_ids = np.array([[[2], [EMPTY]]])
    prev_phase = np.array([[[NEW], [NONE]]], np.int8)
    ids = np.array([[[2], [2]]])
    got = carry_phase(prev_ids, prev_phase, ids, ids >= 0, np.full((1, 2, 1), 2.25), D1, TOL)
    np.testing.assert_array_equal(got[0, :, 0], [NEW, NEW])
    got = carry_phase(prev_ids, prev_phase, ids, ids >= 0, np.full((1, 2, 1), 0.25), D1, TOL)
    np.testing.assert_array_equal(got[0, :, 0], [CONFINED, DISPERSING])


@st.composite
def link_tables(draw: st.DrawFn) -> tuple:
    """Random previous/current rows: distinct ids per row, some shared, betas around the radii."""
    # Sizes from the seed: hypothesis integers pile up at their lower bound.
    rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
    batch, n, n_relays, k = (
        int(rng.integers(lo, hi + 1)) for lo, hi in ((1, 3), (1, 8), (0, 2), (1, 6))
    )
    nodes = n + n_relays

    def rows() -> np.ndarray:
        ids = np.full((batch, n, k), EMPTY, np.int64)
        for idx in np.ndindex(batch, n):
            count = int(rng.integers(0, min(k, nodes) + 1))
            ids[idx][:count] = rng.choice(nodes, size=count, replace=False)
        return ids

    prev_ids, ids = rows(), rows()
    prev_robot = (prev_ids >= 0) & (prev_ids < n)
    prev_phase = oracle.random_phases(prev_robot, rng)
    robot = (ids >= 0) & (ids < n)
    special = np.array([INNER_SQ, OUTER_SQ, below(INNER_SQ), above(OUTER_SQ)])
    beta = np.where(
        rng.random(ids.shape) < 0.2,
        rng.choice(special, size=ids.shape),
        rng.uniform(0.0, 2.5, size=ids.shape),
    )
    return prev_ids, prev_phase, ids, robot, beta


@given(link_tables())
@settings(max_examples=80, deadline=None)
def test_carry_phase_matches_oracle(tables: tuple) -> None:
    prev_ids, prev_phase, ids, robot, beta = tables
    got = carry_phase(prev_ids, prev_phase, ids, robot, beta, D1, TOL)
    want = oracle.carried_phases(prev_ids, prev_phase, ids, robot, beta, D1, TOL)
    np.testing.assert_array_equal(got, want)
    assert got.dtype == np.int8 and got.shape == ids.shape


@given(link_tables())
@settings(max_examples=40, deadline=None)
def test_initial_phase_matches_oracle(tables: tuple) -> None:
    _, _, ids, robot, beta = tables
    want = np.zeros(ids.shape, np.int8)
    for idx in zip(*np.nonzero(robot), strict=True):
        want[idx] = oracle.first_phase(beta[idx], D1, TOL)
    np.testing.assert_array_equal(initial_phase(beta, robot, D1, TOL), want)


@given(link_tables(), st.integers(0, 2**31 - 1))
@settings(max_examples=80, deadline=None)
def test_carry_links_matches_oracle(tables: tuple, seed: int) -> None:
    prev_ids, prev_phase, ids, robot, beta = tables
    prev_robot = prev_phase != NONE
    prev_initial = prev_robot & (np.random.default_rng(seed).random(prev_ids.shape) < 0.5)
    phase, initial = carry_links(prev_ids, prev_phase, prev_initial, ids, robot, beta, D1, TOL)
    np.testing.assert_array_equal(
        phase, carry_phase(prev_ids, prev_phase, ids, robot, beta, D1, TOL)
    )
    np.testing.assert_array_equal(
        initial, oracle.carried_initial(prev_ids, prev_initial, ids, robot)
    )
    assert initial.dtype == np.bool_ and initial.shape == ids.shape
    assert not (initial & ~robot).any()


def links(prev_ids, prev_phase, prev_initial, ids, beta, n_robots=10):
    """carry_links on one row: (phase, initial)."""
    ids = np.array([[ids]])
    robot = (ids >= 0) & (ids < n_robots)
    phase, initial = carry_links(
        np.array([[prev_ids]]),
        np.array([[prev_phase]], np.int8),
        np.array([[prev_initial]], bool),
        ids,
        robot,
        np.array([[beta]], float),
        D1,
        TOL,
    )
    return phase[0, 0], initial[0, 0]


def test_initial_flag_follows_the_neighbour_not_the_slot() -> None:
    # At reset 3 (slot 0) and 5 (slot 1) were held; now 5 is in slot 0, a fresh 7 in slot 1 and
    # 3 in slot 2.
    phase, initial = links(
        [3, 5, EMPTY], [DISPERSING, NEW, NONE], [True, True, False], [5, 7, 3], [1.69, 1.0, 0.25]
    )
    np.testing.assert_array_equal(phase, [NEW, CONFINED, DISPERSING])
    np.testing.assert_array_equal(initial, [True, False, True])


def test_fresh_links_are_never_initial() -> None:
    _, initial = links([EMPTY, EMPTY], [NONE, NONE], [False, False], [3, 4], [1.0, 2.25])
    np.testing.assert_array_equal(initial, [False, False])
    # A link carried from a non-initial slot stays non-initial, even once it is CONFINED.
    phase, initial = links([3], [NEW], [False], [3], [1.0])
    np.testing.assert_array_equal(phase, [CONFINED])
    np.testing.assert_array_equal(initial, [False])


def test_a_link_that_leaves_the_table_loses_the_flag() -> None:
    _, held = links([3], [NEW], [True], [3], [2.25])
    np.testing.assert_array_equal(held, [True])
    gone_phase, gone = links([3], [NEW], held, [EMPTY], [0.0])
    np.testing.assert_array_equal(gone, [False])
    # Back in range: a fresh link, not an initial one.
    _, back = links([EMPTY], gone_phase, gone, [3], [2.25])
    np.testing.assert_array_equal(back, [False])


def test_relay_slots_are_never_initial() -> None:
    # Node 10 is a relay: even a set flag on its previous slot is not carried.
    _, initial = links([10, 3], [NONE, CONFINED], [True, True], [10, 3], [0.25, 0.25])
    np.testing.assert_array_equal(initial, [False, True])


@pytest.mark.parametrize(
    ("phase", "initial", "expected"),
    [
        (NONE, False, False),
        (DISPERSING, False, False),
        (NEW, False, False),
        (CONFINED, False, True),
        (DISPERSING, True, True),
        (NEW, True, True),
        (CONFINED, True, True),
    ],
)
def test_protected_is_initial_or_confined(phase: int, initial: bool, expected: bool) -> None:
    got = protected(np.array([phase], np.int8), np.array([initial]))
    assert got.dtype == np.bool_
    assert got[0] == expected


def test_protected_keeps_the_shape() -> None:
    phase = np.full((2, 3, 4), NEW, np.int8)
    phase[0, 1, 2] = CONFINED
    initial = np.zeros((2, 3, 4), bool)
    initial[1, 2, 3] = True
    got = protected(phase, initial)
    assert got.shape == (2, 3, 4)
    assert got.sum() == 2 and got[0, 1, 2] and got[1, 2, 3]


def test_env_memory_at_reset_and_after_a_new_link() -> None:
    # At reset every robot link is initial, whatever its phase: a NEW one at 1.06 m included.
    env = swarm_env.parallel_env(positions=[(0.0, 0.0), (1.06, 0.0), (5.0, 0.0), (6.095, 0.0)])
    env.reset(seed=0)
    state = env.swarm_state
    robot = (state.link_ids >= 0) & (state.link_ids < 4)
    np.testing.assert_array_equal(state.link_initial, robot)
    assert state.link_phase[0, 0, 0] == NEW
    assert protected(state.link_phase, state.link_initial)[robot].all()
    # Robots 2 and 3, 1.095 m apart, were linked at reset too; 2 steps away and back: the link
    # comes back fresh, NEW and unprotected.
    still = np.zeros(2, np.float32)
    env.step({"robot_2": np.array([-1.0, 0.0], np.float32), "robot_0": still})
    env.step({"robot_2": np.array([1.0, 0.0], np.float32), "robot_0": still})
    state = env.swarm_state
    assert state.link_ids[0, 2, 0] == 3
    assert state.link_phase[0, 2, 0] == NEW
    assert not state.link_initial[0, 2, 0]
    assert not protected(state.link_phase, state.link_initial)[0, 2, 0]
