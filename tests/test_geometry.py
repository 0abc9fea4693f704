"""Tests of swarm_env.geometry: neighbour tables, signed angles, triplets, 2 hops.

The vectorised functions are compared with the loop oracle of ``tests/oracle.py`` on random scenes
(ties and collinear triplets included), then checked on hand-computed cases and for invariance
under translation, rotation, reflection and relabelling of the robots.
"""

from __future__ import annotations

import math

import numpy as np
import oracle
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarm_env.geometry import (
    EMPTY,
    central_triplets,
    cross2,
    gather_rows,
    neighbor_table,
    node_positions,
    rot_cw,
    signed_angle,
    two_hop,
)

D2 = 1.1
"""Sensing radius (m) of the hand cases, the config default."""
ORACLE_SETTINGS = settings(max_examples=150, deadline=None)
PROPERTY_SETTINGS = settings(max_examples=60, deadline=None)
ANGLE_ATOL = 1e-7
"""arccos (oracle) and atan2 (code) agree to ~sqrt(eps) near 0 and pi."""
SQRT3_2 = math.sqrt(3.0) / 2.0


def no_relays(batch: int = 1) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros((batch, 0, 2)), np.zeros(0)


def table_of(positions: list, d2: float = D2, k: int = 8, relays=None, ranges=None):
    pos = np.asarray([positions], float)
    rel_pos = np.zeros((1, 0, 2)) if relays is None else np.asarray([relays], float)
    rng_arr = np.zeros(0) if ranges is None else np.asarray(ranges, float)
    return pos, rel_pos, rng_arr, neighbor_table(pos, rel_pos, rng_arr, d2, k)


def slot_of(ids_row: np.ndarray, node: int) -> int:
    matches = np.flatnonzero(ids_row == node)
    assert matches.size == 1, f"node {node} not once in {ids_row}"
    return int(matches[0])


def wrapped(a: np.ndarray) -> np.ndarray:
    """Angle differences wrapped into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def compute(scene: oracle.Scene, positions=None, relay_positions=None, phase=None):
    pos = scene.positions if positions is None else positions
    rel = scene.relay_positions if relay_positions is None else relay_positions
    table = neighbor_table(pos, rel, scene.relay_ranges, scene.d2, scene.k)
    trip = central_triplets(pos, table, scene.d2)
    if phase is None:
        phase = oracle.random_phases(table.robot, scene.rng())
    _, hop = two_hop(pos, rel, scene.relay_ranges, table, phase, scene.d2)
    return table, trip, hop


# ----------------------------------------------------------------------------------------------
# Small helpers
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("a", "b", "expected"),
    [
        ((1.0, 0.0), (0.0, 1.0), math.pi / 2),
        ((1.0, 0.0), (0.0, -1.0), -math.pi / 2),
        ((0.0, 2.0), (-3.0, 0.0), math.pi / 2),
        ((1.0, 0.0), (0.5, SQRT3_2), math.pi / 3),
        ((1.0, 0.0), (2.0, 0.0), 0.0),
        ((1.0, 0.0), (-1.0, 0.0), math.pi),
        # Negative zeros, as differences of equal coordinates produce: still +pi, never -pi.
        ((-1.0, 0.0), (1.0, 0.0), math.pi),
        ((-1.0, -0.0), (1.0, 0.0), math.pi),
        ((1.0, -0.0), (-1.0, 0.0), math.pi),
        ((0.0, -1.0), (-0.0, 1.0), math.pi),
    ],
)
def test_signed_angle_hand_cases(a: tuple, b: tuple, expected: float) -> None:
    got = signed_angle(np.array(a), np.array(b))
    assert got == pytest.approx(expected, abs=1e-12)
    assert -math.pi < got <= math.pi


def test_cross2_and_rot_cw() -> None:
    assert cross2(np.array([1.0, 0.0]), np.array([0.0, 1.0])) == 1.0
    assert cross2(np.array([2.0, 3.0]), np.array([5.0, 7.0])) == 2.0 * 7.0 - 3.0 * 5.0
    # R_ot is the clockwise quarter turn: +x goes to -y, +y goes to +x.
    np.testing.assert_array_equal(rot_cw(np.array([1.0, 0.0])), [0.0, -1.0])
    np.testing.assert_array_equal(
        rot_cw(np.array([[0.0, 1.0], [3.0, -2.0]])), [[1.0, 0.0], [-2.0, -3.0]]
    )


@given(
    st.floats(0.2, 3.0),
    st.floats(-math.pi, math.pi),
    st.floats(math.pi / 3 + 0.05, math.pi - 0.05),
    st.sampled_from((-1.0, 1.0)),
)
@settings(max_examples=50, deadline=None)
def test_quarter_turn_force_turns_i_towards_k(
    length: float, heading: float, magnitude: float, sign: float
) -> None:
    """-chi R_ot q_ji with chi = theta - sign(theta) pi/3 shrinks |theta| when |theta| > pi/3."""
    theta = sign * magnitude
    q_ji = length * np.array([math.cos(heading), math.sin(heading)])
    q_jk = np.array([math.cos(heading + theta), math.sin(heading + theta)])
    assert signed_angle(q_ji, q_jk) == pytest.approx(theta, abs=1e-9)
    chi = theta - np.sign(theta) * math.pi / 3
    step = 1e-3 * length
    moved = q_ji + step * (-chi * rot_cw(q_ji)) / np.linalg.norm(chi * rot_cw(q_ji))
    assert abs(signed_angle(moved, q_jk)) < abs(theta)


def test_gather_rows_and_node_positions() -> None:
    values = np.arange(2 * 3 * 2).reshape(2, 3, 2)
    ids = np.array([[2, 0], [1, 1]])
    np.testing.assert_array_equal(gather_rows(values, ids), [[[4, 5], [0, 1]], [[8, 9], [8, 9]]])
    robots, relays = np.zeros((2, 3, 2)), np.ones((2, 1, 2))
    nodes = node_positions(robots, relays)
    assert nodes.shape == (2, 4, 2)
    np.testing.assert_array_equal(nodes[:, 3], 1.0)


def test_table_holds_the_nodes_the_link_rule_links() -> None:
    pos, rel, ranges, table = table_of(
        [[0.0, 0.0], [1.1, 0.0], [2.0, 0.0]], relays=[[0.0, 1.5]], ranges=[1.5]
    )
    # Robot 1 sits exactly at d2 from robot 0; robot 2 beyond; relay 3 within its 1.5 m range of
    # robot 0 only.
    held = [set(table.ids[0, i][table.valid[0, i]].tolist()) for i in range(3)]
    assert held == [{1, 3}, {0, 2}, {1}]


# ----------------------------------------------------------------------------------------------
# Against the oracle
# ----------------------------------------------------------------------------------------------

TABLE_KEYS = ("ids", "valid", "is_relay", "robot", "degree", "n_in_range", "overflow")


@given(oracle.scenes())
@ORACLE_SETTINGS
def test_neighbor_table_matches_oracle(scene: oracle.Scene) -> None:
    table, _, _ = compute(scene)
    want = oracle.neighbour_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    for key in TABLE_KEYS:
        np.testing.assert_array_equal(getattr(table, key), want[key], err_msg=key)
    np.testing.assert_allclose(table.rel, want["rel"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(table.beta, want["beta"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(table.nearest, want["nearest"], rtol=1e-12)
    assert table.ids.dtype.kind == "i" and table.valid.dtype == bool


@given(oracle.scenes())
@ORACLE_SETTINGS
def test_central_triplets_match_oracle(scene: oracle.Scene) -> None:
    table, trip, _ = compute(scene)
    want = oracle.triplets(
        scene.positions,
        oracle.neighbour_table(
            scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
        ),
        scene.d2,
    )
    for key in ("pair", "complete", "connected"):
        np.testing.assert_array_equal(getattr(trip, key), want[key], err_msg=key)
    np.testing.assert_allclose(trip.theta, want["theta"], rtol=0, atol=ANGLE_ATOL)
    assert np.all(trip.theta > -math.pi) and np.all(trip.theta <= math.pi)


@given(oracle.scenes())
@ORACLE_SETTINGS
def test_hop_table_matches_oracle(scene: oracle.Scene) -> None:
    table, _, hop = compute(scene)
    want_table = oracle.neighbour_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    phase = oracle.random_phases(table.robot, scene.rng())
    want = oracle.hop_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, want_table, phase, scene.d2
    )
    for key in (
        "ids",
        "valid",
        "is_self",
        "is_relay",
        "is_my_neighbor",
        "phase",
        "my_phase",
        "pair_phase",
    ):
        np.testing.assert_array_equal(getattr(hop, key), want[key], err_msg=key)
    np.testing.assert_allclose(hop.rel, want["rel"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(hop.theta, want["theta"], rtol=0, atol=ANGLE_ATOL)
    assert np.all(hop.theta > -math.pi) and np.all(hop.theta <= math.pi)
    for key in ("phase", "my_phase", "pair_phase"):
        assert getattr(hop, key).dtype == np.int8


# ----------------------------------------------------------------------------------------------
# Hand-computed cases
# ----------------------------------------------------------------------------------------------


def test_equilateral_triangle_is_complete_with_sixty_degree_angles() -> None:
    # Counter-clockwise 0 -> 1 -> 2, unit sides.
    pos, _, _, table = table_of([(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2)])
    trip = central_triplets(pos, table, D2)
    for j, (i, k) in enumerate([(1, 2), (2, 0), (0, 1)]):
        s, t = slot_of(table.ids[0, j], i), slot_of(table.ids[0, j], k)
        # From q_ji to q_jk is counter-clockwise at every vertex of a CCW triangle.
        assert trip.theta[0, j, s, t] == pytest.approx(math.pi / 3, abs=1e-12)
        assert trip.theta[0, j, t, s] == pytest.approx(-math.pi / 3, abs=1e-12)
        assert trip.complete[0, j, s, t] and trip.complete[0, j, t, s]
    assert trip.pair[0].sum() == 3 * 2
    assert not trip.connected.any()
    np.testing.assert_array_equal(table.degree, [[2, 2, 2]])


def test_right_angle_chain_is_connected_with_signed_quarter_turns() -> None:
    # Centre 1 at the origin, 0 on +x, 2 on +y: 0 and 2 are sqrt(2) > d2 apart.
    pos, _, _, table = table_of([(1.0, 0.0), (0.0, 0.0), (0.0, 1.0)])
    trip = central_triplets(pos, table, D2)
    s, t = slot_of(table.ids[0, 1], 0), slot_of(table.ids[0, 1], 2)
    assert trip.theta[0, 1, s, t] == pytest.approx(math.pi / 2, abs=1e-12)  # +x to +y: CCW
    assert trip.theta[0, 1, t, s] == pytest.approx(-math.pi / 2, abs=1e-12)
    assert trip.connected[0, 1, s, t] and not trip.complete[0, 1, s, t]
    # The ends have one neighbour each, so no triplet is centred on them.
    assert not trip.pair[0, 0].any() and not trip.pair[0, 2].any()


def test_paper_case_3_angle_and_hop_view() -> None:
    """Case 3 (Table 2): 1-2 is 0.680 m, 2-3 is 0.825 m and 1-3 is 1.365 m (> d2): Connected."""
    pos, rel, ranges, table = table_of([(0.0, 0.35), (0.4, 0.9), (0.2, 1.7)])
    np.testing.assert_array_equal(table.ids[0, :, :2], [[1, EMPTY], [0, 2], [1, EMPTY]])
    np.testing.assert_allclose(np.sqrt(table.beta[0, 1, :2]), [0.680074, 0.824621], atol=1e-6)
    trip = central_triplets(pos, table, D2)
    # q_10 = (-0.4, -0.55), q_12 = (-0.2, 0.8): cos = -0.36 / (0.6801 * 0.8246) -> 129.94 deg,
    # and cross = -0.43 < 0: clockwise, so negative.
    expected = math.radians(-129.9364)
    assert trip.theta[0, 1, 0, 1] == pytest.approx(expected, abs=1e-5)
    assert trip.theta[0, 1, 1, 0] == pytest.approx(-expected, abs=1e-5)
    assert trip.connected[0, 1, 0, 1]
    phase = np.zeros(table.ids.shape, np.int8)
    _, hop = two_hop(pos, rel, ranges, table, phase, D2)
    # Robot 0 hears, through robot 1 (its slot 0), of itself (slot 0 of 1) and of robot 2.
    np.testing.assert_array_equal(hop.ids[0, 0, 0, :2], [0, 2])
    assert hop.is_self[0, 0, 0, 0] and not hop.is_self[0, 0, 0, 1]
    assert not hop.is_my_neighbor[0, 0, 0].any()
    assert hop.theta[0, 0, 0, 1] == pytest.approx(expected, abs=1e-5)
    np.testing.assert_allclose(hop.rel[0, 0, 0, 1], [-0.2, 0.8], atol=1e-12)


def test_distance_ties_are_broken_by_node_id() -> None:
    # Robot 0 at the origin; robots 3, 1, 2 and the relay (node 4) all exactly 1 m away.
    pos, _, _, table = table_of(
        [(0.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (1.0, 0.0)],
        relays=[(0.0, 1.0)],
        ranges=[2.0],
    )
    np.testing.assert_array_equal(table.ids[0, 0, :4], [1, 2, 3, 4])
    np.testing.assert_array_equal(table.is_relay[0, 0, :4], [False, False, False, True])
    # Truncated to two slots: the two lowest ids survive, the other two count as overflow.
    _, _, _, small = table_of(
        [(0.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (1.0, 0.0)], k=2, relays=[(0.0, 1.0)], ranges=[2.0]
    )
    np.testing.assert_array_equal(small.ids[0, 0], [1, 2])
    assert small.overflow[0, 0] == 2 and small.degree[0, 0] == 3


def test_relay_in_and_out_of_range() -> None:
    robots = [(0.0, 0.0), (3.0, 0.0)]
    # Relay 1.5 m from robot 0 and 1.5 m from robot 1; its own 1.5 m range governs, not d2.
    _, _, _, table = table_of(robots, relays=[(1.5, 0.0)], ranges=[1.5])
    np.testing.assert_array_equal(table.ids[0, :, 0], [2, 2])
    assert table.is_relay[0, :, 0].all() and not table.robot[0].any()
    np.testing.assert_array_equal(table.degree, [[0, 0]])
    np.testing.assert_array_equal(table.n_in_range, [[1, 1]])
    _, _, _, short = table_of(robots, relays=[(1.5, 0.0)], ranges=[1.4])
    assert not short.valid.any()
    # A relay inside d2 but outside its own range is not a neighbour.
    _, _, _, weak = table_of([(0.0, 0.0)], relays=[(0.5, 0.0)], ranges=[0.4])
    assert not weak.valid.any() and weak.n_in_range[0, 0] == 0


def test_neighbor_exactly_at_d2_is_in_range() -> None:
    _, _, _, table = table_of([(0.0, 0.0), (D2, 0.0), (0.0, 1.25)])
    np.testing.assert_array_equal(table.ids[0, 0, :2], [1, EMPTY])
    assert table.beta[0, 0, 0] == D2 * D2


def test_overflow_keeps_the_closest_and_counts_the_rest() -> None:
    # Four robots around 0 at 0.4, 0.5, 0.6, 0.7 m; K = 2 keeps robots 4 and 3.
    positions = [(0.0, 0.0), (0.7, 0.0), (0.0, 0.6), (-0.5, 0.0), (0.0, -0.4)]
    _, _, _, table = table_of(positions, k=2)
    np.testing.assert_array_equal(table.ids[0, 0], [4, 3])
    np.testing.assert_allclose(table.beta[0, 0], [0.16, 0.25])
    assert table.overflow[0, 0] == 2
    assert table.degree[0, 0] == 4 and table.n_in_range[0, 0] == 4
    np.testing.assert_allclose(table.nearest[0, 0], 0.4)


def test_single_robot() -> None:
    pos, rel, ranges, table = table_of([(0.0, 0.0)], k=3)
    assert table.ids.shape == (1, 1, 3)
    np.testing.assert_array_equal(table.ids, EMPTY)
    assert not table.valid.any() and np.isinf(table.nearest).all()
    assert table.overflow[0, 0] == 0
    trip = central_triplets(pos, table, D2)
    assert trip.theta.shape == (1, 1, 3, 3) and not trip.pair.any()
    _, hop = two_hop(pos, rel, ranges, table, np.zeros((1, 1, 3), np.int8), D2)
    assert not hop.valid.any()
    np.testing.assert_array_equal(hop.ids, EMPTY)
    # With a relay in range the only slot is the relay, which reports nothing.
    pos, rel, ranges, table = table_of([(0.0, 0.0)], k=3, relays=[(1.0, 1.0)], ranges=[2.0])
    np.testing.assert_array_equal(table.ids[0, 0], [1, EMPTY, EMPTY])
    _, hop = two_hop(pos, rel, ranges, table, np.zeros((1, 1, 3), np.int8), D2)
    assert not hop.valid.any()


def test_two_robots() -> None:
    pos, rel, ranges, table = table_of([(0.0, 0.0), (0.6, 0.8)], k=2)
    np.testing.assert_array_equal(table.ids[0], [[1, EMPTY], [0, EMPTY]])
    np.testing.assert_allclose(table.rel[0, 0, 0], [0.6, 0.8])
    np.testing.assert_allclose(table.rel[0, 1, 0], [-0.6, -0.8])
    np.testing.assert_allclose(table.nearest[0], [1.0, 1.0])
    assert not central_triplets(pos, table, D2).pair.any()
    phase = np.array([[[2, 0], [3, 0]]], np.int8)
    _, hop = two_hop(pos, rel, ranges, table, phase, D2)
    # Each hears back only of itself; the link's phase is read from the other end's table.
    assert hop.is_self[0, 0, 0, 0] and hop.is_self[0, 1, 0, 0]
    assert hop.valid[0].sum() == 2
    assert hop.phase[0, 0, 0, 0] == 3 and hop.phase[0, 1, 0, 0] == 2
    assert hop.theta[0, 0, 0, 0] == 0.0


def test_batch_rows_are_independent() -> None:
    a = oracle.continuous_scene(7, 6, 1, 4, 1, 0.6)
    b = oracle.continuous_scene(8, 6, 1, 4, 1, 0.6)
    stacked_pos = np.concatenate([a.positions, b.positions])
    stacked_rel = np.concatenate([a.relay_positions, a.relay_positions])
    both = neighbor_table(stacked_pos, stacked_rel, a.relay_ranges, a.d2, 4)
    for row, pos in enumerate((a.positions, b.positions)):
        one = neighbor_table(pos, a.relay_positions, a.relay_ranges, a.d2, 4)
        np.testing.assert_array_equal(both.ids[row], one.ids[0])


# ----------------------------------------------------------------------------------------------
# Invariances
# ----------------------------------------------------------------------------------------------


def assert_same_structure(a, b) -> None:
    """Tables, triplet masks and 2-hop masks identical."""
    table_a, trip_a, hop_a = a
    table_b, trip_b, hop_b = b
    for key in TABLE_KEYS:
        np.testing.assert_array_equal(getattr(table_a, key), getattr(table_b, key), err_msg=key)
    for key in ("pair", "complete"):
        np.testing.assert_array_equal(getattr(trip_a, key), getattr(trip_b, key), err_msg=key)
    for key in ("ids", "valid", "is_self", "is_relay", "is_my_neighbor", "phase", "my_phase"):
        np.testing.assert_array_equal(getattr(hop_a, key), getattr(hop_b, key), err_msg=key)


@given(oracle.scenes(lattice=True), st.integers(-400, 400), st.integers(-400, 400))
@PROPERTY_SETTINGS
def test_translation_is_exact_on_a_dyadic_lattice(scene: oracle.Scene, mx: int, my: int) -> None:
    # Dyadic coordinates and offset: every sum and difference is exact, ties included.
    shift = np.array([mx, my]) * 0.25
    base = compute(scene)
    moved = compute(scene, scene.positions + shift, scene.relay_positions + shift)
    assert_same_structure(base, moved)
    np.testing.assert_array_equal(base[0].rel, moved[0].rel)
    np.testing.assert_array_equal(base[1].theta, moved[1].theta)
    np.testing.assert_array_equal(base[2].theta, moved[2].theta)


@given(oracle.scenes(lattice=False), st.floats(-50.0, 50.0), st.floats(-50.0, 50.0))
@PROPERTY_SETTINGS
def test_translation_invariance(scene: oracle.Scene, dx: float, dy: float) -> None:
    assume(oracle.well_conditioned(scene))
    shift = np.array([dx, dy])
    base = compute(scene)
    moved = compute(scene, scene.positions + shift, scene.relay_positions + shift)
    assert_same_structure(base, moved)
    np.testing.assert_allclose(moved[0].rel, base[0].rel, atol=1e-9)
    np.testing.assert_allclose(wrapped(moved[1].theta - base[1].theta), 0.0, atol=1e-6)
    np.testing.assert_allclose(wrapped(moved[2].theta - base[2].theta), 0.0, atol=1e-6)


@given(oracle.scenes(lattice=False), st.floats(-math.pi, math.pi))
@PROPERTY_SETTINGS
def test_rotation_rotates_vectors_and_keeps_angles(scene: oracle.Scene, phi: float) -> None:
    assume(oracle.well_conditioned(scene))
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    base = compute(scene)
    turned = compute(scene, scene.positions @ rot.T, scene.relay_positions @ rot.T)
    assert_same_structure(base, turned)
    np.testing.assert_allclose(turned[0].rel, base[0].rel @ rot.T, atol=1e-9)
    np.testing.assert_allclose(turned[0].beta, base[0].beta, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(turned[2].rel, base[2].rel @ rot.T, atol=1e-9)
    np.testing.assert_allclose(wrapped(turned[1].theta - base[1].theta), 0.0, atol=1e-6)
    np.testing.assert_allclose(wrapped(turned[2].theta - base[2].theta), 0.0, atol=1e-6)


@given(oracle.scenes(lattice=False))
@PROPERTY_SETTINGS
def test_reflection_flips_the_sign_of_every_angle(scene: oracle.Scene) -> None:
    mirror = np.array([1.0, -1.0])
    base = compute(scene)
    flipped = compute(scene, scene.positions * mirror, scene.relay_positions * mirror)
    assert_same_structure(base, flipped)
    np.testing.assert_allclose(wrapped(flipped[1].theta + base[1].theta), 0.0, atol=1e-9)
    np.testing.assert_allclose(wrapped(flipped[2].theta + base[2].theta), 0.0, atol=1e-9)


@given(oracle.scenes(lattice=False), st.randoms(use_true_random=False))
@PROPERTY_SETTINGS
def test_relabelling_robots_permutes_the_tables(scene: oracle.Scene, random) -> None:
    assume(oracle.well_conditioned(scene))
    n = scene.n
    perm = np.array(random.sample(range(n), n))  # old robot i becomes robot perm[i]
    new_id = np.concatenate([perm, np.arange(n, n + len(scene.relay_ranges)), [EMPTY]])
    positions = np.empty_like(scene.positions)
    positions[:, perm] = scene.positions
    phase = oracle.random_phases(
        neighbor_table(
            scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
        ).robot,
        scene.rng(),
    )
    new_phase = np.empty_like(phase)
    new_phase[:, perm] = phase
    table, trip, hop = compute(scene, phase=phase)
    table_p, trip_p, hop_p = compute(scene, positions=positions, phase=new_phase)
    # new_id[-1] maps EMPTY to itself.
    np.testing.assert_array_equal(table_p.ids[:, perm], new_id[table.ids])
    np.testing.assert_array_equal(table_p.degree[:, perm], table.degree)
    np.testing.assert_array_equal(table_p.overflow[:, perm], table.overflow)
    np.testing.assert_array_equal(table_p.rel[:, perm], table.rel)
    np.testing.assert_array_equal(trip_p.complete[:, perm], trip.complete)
    np.testing.assert_array_equal(trip_p.theta[:, perm], trip.theta)
    np.testing.assert_array_equal(hop_p.ids[:, perm], new_id[hop.ids])
    for key in ("is_self", "is_my_neighbor", "phase", "my_phase", "pair_phase"):
        np.testing.assert_array_equal(getattr(hop_p, key)[:, perm], getattr(hop, key), key)
