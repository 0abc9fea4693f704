"""Tests of swarm_env.metrics: the per-step team metrics, lost links and (lightly) graph metrics.

Step metrics are compared with the loop oracle; triangle counts also with a triple loop over the
robots' positions whenever no table overflows. ``graph_metrics`` has only a smoke-level hand case
here (swarm_env.graph has its own tests).
"""

from __future__ import annotations

import math

import numpy as np
import oracle
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarm_env.geometry import EMPTY, central_triplets, neighbor_table
from swarm_env.metrics import (
    GRAPH_METRICS,
    STEP_METRICS,
    angle_error,
    graph_metrics,
    lost_links,
    step_metrics,
    triangles_per_robot,
)

D2 = 1.1
SQRT3_2 = math.sqrt(3.0) / 2.0
ORACLE_SETTINGS = settings(max_examples=150, deadline=None)
ANGLE_DEG_ATOL = 1e-5
"""Degrees; arccos (oracle) vs atan2 (code)."""


def metrics_of(positions, relays=None, ranges=None, d2=D2, k=8, lost=0):
    pos = np.asarray([positions], float)
    rel = np.zeros((1, 0, 2)) if relays is None else np.asarray([relays], float)
    rng_arr = np.zeros(0) if ranges is None else np.asarray(ranges, float)
    table = neighbor_table(pos, rel, rng_arr, d2, k)
    trip = central_triplets(pos, table, d2)
    return step_metrics(table, trip, np.array([lost])), table, trip


def scene_metrics(scene: oracle.Scene, positions=None, lost=None):
    pos = scene.positions if positions is None else positions
    table = neighbor_table(pos, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k)
    trip = central_triplets(pos, table, scene.d2)
    lost = np.zeros(scene.batch, np.int64) if lost is None else lost
    return step_metrics(table, trip, lost), table, trip


# ----------------------------------------------------------------------------------------------
# Hand cases
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("theta", "expected"),
    [
        (math.pi / 3, 0.0),
        (-math.pi / 3, 0.0),
        (math.pi / 2, math.pi / 6),
        (-math.pi / 2, math.pi / 6),
        (math.pi, 2 * math.pi / 3),
        (0.0, math.pi / 3),
    ],
)
def test_angle_error(theta: float, expected: float) -> None:
    assert angle_error(np.array(theta)) == pytest.approx(expected, abs=1e-15)


def test_equilateral_triangle_metrics() -> None:
    m, table, trip = metrics_of([(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2)], lost=4)
    assert set(m) == set(STEP_METRICS)
    assert m["links"][0] == 3
    assert m["mean_degree"][0] == 2.0
    assert m["complete_triplets"][0] == 1
    assert m["fraction_in_triangle"][0] == 1.0
    assert m["max_angle_error_deg"][0] == 0.0  # no Connected Triplet
    assert m["links_lost"][0] == 4
    assert m["min_distance"][0] == pytest.approx(1.0)
    assert m["overflow"][0] == 0
    np.testing.assert_array_equal(triangles_per_robot(trip), [[1, 1, 1]])


def test_rhombus_of_two_triangles() -> None:
    # Two equilateral triangles sharing the edge 0-1; 2 and 3 are sqrt(3) apart (no link).
    m, _, trip = metrics_of([(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2), (0.5, -SQRT3_2)])
    assert m["links"][0] == 5
    assert m["mean_degree"][0] == 2.5
    assert m["complete_triplets"][0] == 2
    np.testing.assert_array_equal(triangles_per_robot(trip), [[2, 2, 1, 1]])
    # Connected Triplets (2, 0, 3) and (2, 1, 3) have theta = 120 deg: error 60 deg.
    assert m["max_angle_error_deg"][0] == pytest.approx(60.0, abs=1e-9)


def test_right_angle_chain_metrics() -> None:
    m, _, _ = metrics_of([(1.0, 0.0), (0.0, 0.0), (0.0, 1.0)])
    assert m["links"][0] == 2 and m["complete_triplets"][0] == 0
    assert m["fraction_in_triangle"][0] == 0.0
    assert m["mean_degree"][0] == pytest.approx(4 / 3)
    assert m["max_angle_error_deg"][0] == pytest.approx(30.0, abs=1e-9)


def test_paper_case_3_angle_error() -> None:
    m, _, _ = metrics_of([(0.0, 0.35), (0.4, 0.9), (0.2, 1.7)])
    # theta_{1,2,3} = -129.936 deg (see test_geometry): error 69.936 deg.
    assert m["max_angle_error_deg"][0] == pytest.approx(69.9364, abs=1e-4)
    assert m["min_distance"][0] == pytest.approx(math.sqrt(0.4625))


def test_one_and_two_robots() -> None:
    m, _, _ = metrics_of([(0.0, 0.0)], relays=[(0.5, 0.0)], ranges=[1.0])
    assert m["links"][0] == 0 and m["mean_degree"][0] == 0.0
    assert m["complete_triplets"][0] == 0 and m["fraction_in_triangle"][0] == 0.0
    assert m["max_angle_error_deg"][0] == 0.0
    assert math.isinf(m["min_distance"][0])
    m, _, _ = metrics_of([(0.0, 0.0), (0.3, 0.4)])
    assert m["links"][0] == 1 and m["mean_degree"][0] == 1.0
    assert m["min_distance"][0] == pytest.approx(0.5)


def test_relays_do_not_count_as_links_or_triangle_vertices() -> None:
    # Two robots 1 m apart and a relay within range of both: one robot link, no triangle.
    m, _, _ = metrics_of([(0.0, 0.0), (1.0, 0.0)], relays=[(0.5, 0.5)], ranges=[1.0])
    assert m["links"][0] == 1 and m["complete_triplets"][0] == 0


def test_overflow_is_summed_over_robots() -> None:
    # Five robots within 0.2 m of each other, K = 2: each has 4 in range, 2 left out.
    ring = [(0.1 * math.cos(a), 0.1 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 5, False)]
    m, _, _ = metrics_of(ring, k=2)
    assert m["overflow"][0] == 5 * 2
    assert m["links"][0] == 10  # degree is counted before truncation


# ----------------------------------------------------------------------------------------------
# Against the oracle
# ----------------------------------------------------------------------------------------------


@given(oracle.scenes(), st.integers(0, 50))
@ORACLE_SETTINGS
def test_step_metrics_match_oracle(scene: oracle.Scene, lost: int) -> None:
    lost_total = np.full(scene.batch, lost, np.int64)
    got, _, trip = scene_metrics(scene, lost=lost_total)
    table = oracle.neighbour_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    otrip = oracle.triplets(scene.positions, table, scene.d2)
    want = oracle.step_metrics(scene.positions, table, otrip, scene.d2, lost_total)
    assert set(got) == set(want) == set(STEP_METRICS)
    for name in ("links", "complete_triplets", "overflow", "links_lost"):
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    for name in ("mean_degree", "fraction_in_triangle", "min_distance"):
        np.testing.assert_allclose(got[name], want[name], rtol=1e-12, err_msg=name)
    np.testing.assert_allclose(
        got["max_angle_error_deg"], want["max_angle_error_deg"], rtol=0, atol=ANGLE_DEG_ATOL
    )
    np.testing.assert_array_equal(
        triangles_per_robot(trip), oracle.triangles_per_robot(table, otrip)
    )
    for name, value in got.items():
        assert value.shape == (scene.batch,), name


@given(oracle.scenes(max_n=8))
@ORACLE_SETTINGS
def test_triangles_match_positions_without_overflow(scene: oracle.Scene) -> None:
    got, table, _ = scene_metrics(scene)
    want = oracle.geometric_triangles(scene.positions, scene.d2)
    full = table.overflow.sum(axis=-1) == 0
    np.testing.assert_array_equal(got["complete_triplets"][full], want[full])


@given(oracle.scenes(lattice=False), st.randoms(use_true_random=False))
@settings(max_examples=60, deadline=None)
def test_metrics_are_unchanged_by_relabelling(scene: oracle.Scene, random) -> None:
    assume(oracle.well_conditioned(scene))
    perm = np.array(random.sample(range(scene.n), scene.n))
    positions = np.empty_like(scene.positions)
    positions[:, perm] = scene.positions
    base, _, _ = scene_metrics(scene)
    relabelled, _, _ = scene_metrics(scene, positions=positions)
    for name in STEP_METRICS:
        np.testing.assert_allclose(relabelled[name], base[name], rtol=1e-12, err_msg=name)


@given(oracle.scenes(lattice=False), st.floats(-math.pi, math.pi), st.floats(-20.0, 20.0))
@settings(max_examples=60, deadline=None)
def test_metrics_are_unchanged_by_rigid_motion(scene: oracle.Scene, phi: float, dx: float) -> None:
    assume(oracle.well_conditioned(scene))
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    shift = np.array([dx, -dx])
    moved_pos = scene.positions @ rot.T + shift
    moved_relays = scene.relay_positions @ rot.T + shift
    moved_scene = oracle.Scene(
        moved_pos,
        moved_relays,
        scene.relay_ranges,
        scene.d1,
        scene.d2,
        scene.switch_tol,
        scene.k,
        scene.seed,
    )
    base, _, _ = scene_metrics(scene)
    moved, _, _ = scene_metrics(moved_scene)
    for name in STEP_METRICS:
        np.testing.assert_allclose(moved[name], base[name], rtol=1e-9, atol=1e-6, err_msg=name)


# ----------------------------------------------------------------------------------------------
# Lost links
# ----------------------------------------------------------------------------------------------


def test_lost_link_known_to_both_ends_counts_once() -> None:
    ids = np.array([[[1], [0]]])
    positions = np.array([[[0.0, 0.0], [1.2, 0.0]]])  # now beyond d2
    per_robot, total = lost_links(positions, ids, ids >= 0, D2)
    np.testing.assert_array_equal(per_robot, [[1, 1]])
    np.testing.assert_array_equal(total, [1])


def test_lost_link_known_to_one_end_counts_once() -> None:
    # With K = 1, robot 1's only slot holds robot 2 (closer), so only 0 knew of the link 0-1.
    before = np.array([[[0.0, 0.0], [1.0, 0.0], [1.5, 0.0]]])
    table = neighbor_table(before, np.zeros((1, 0, 2)), np.zeros(0), D2, 1)
    np.testing.assert_array_equal(table.ids[0, :, 0], [1, 2, 1])
    after = np.array([[[-0.2, 0.0], [1.0, 0.0], [1.5, 0.0]]])
    per_robot, total = lost_links(after, table.ids, table.robot, D2)
    np.testing.assert_array_equal(per_robot, [[1, 0, 0]])
    np.testing.assert_array_equal(total, [1])
    # The same link, lost from the lower or the higher id's side only, counts once either way.
    flipped = np.array([[[1.5, 0.0], [1.0, 0.0], [-0.2, 0.0]]])
    ids = np.array([[[1], [0], [1]]])
    per_robot, total = lost_links(flipped, ids, ids >= 0, D2)
    np.testing.assert_array_equal(per_robot, [[0, 0, 1]])
    np.testing.assert_array_equal(total, [1])


def test_relay_and_empty_slots_are_never_lost() -> None:
    ids = np.array([[[2, EMPTY], [EMPTY, EMPTY]]])  # node 2 is a relay
    robot = (ids >= 0) & (ids < 2)
    positions = np.array([[[0.0, 0.0], [50.0, 0.0]]])
    per_robot, total = lost_links(positions, ids, robot, D2)
    np.testing.assert_array_equal(per_robot, [[0, 0]])
    np.testing.assert_array_equal(total, [0])


@given(oracle.scenes(), st.floats(0.0, 0.6))
@ORACLE_SETTINGS
def test_lost_links_match_oracle(scene: oracle.Scene, jump: float) -> None:
    table = neighbor_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    moved = scene.positions + scene.rng().uniform(-jump, jump, size=scene.positions.shape)
    per_robot, total = lost_links(moved, table.ids, table.robot, scene.d2)
    want_per_robot, want_total = oracle.lost_links(moved, table.ids, table.robot, scene.d2)
    np.testing.assert_array_equal(per_robot, want_per_robot)
    np.testing.assert_array_equal(total, want_total)


# ----------------------------------------------------------------------------------------------
# Graph metrics (light)
# ----------------------------------------------------------------------------------------------


def test_graph_metrics_of_a_triangle_with_a_base() -> None:
    positions = np.array([(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2)])
    base = np.array([(-1.0, 0.0)])  # within its 1.05 m range of robot 0 only
    got = graph_metrics(positions, base, np.array([1.05]), ("base",), D2)
    assert set(got) == set(GRAPH_METRICS)
    assert got["connected"] and got["robots_connected"]
    assert got["hops_from_base"] == [1, 2, 2, 0]
    assert got["coverage"] == pytest.approx(math.sqrt(3.0) / 4.0)
    want = oracle.fiedler_value(positions, base, np.array([1.05]), D2)
    assert got["algebraic_connectivity"] == pytest.approx(want, abs=1e-9)
    # Without a relay named "base" there is no hop source; a far relay disconnects the graph.
    far = graph_metrics(positions, np.array([(9.0, 9.0)]), np.array([1.0]), ("operator",), D2)
    assert far["hops_from_base"] is None
    assert not far["connected"] and far["robots_connected"]
    assert far["algebraic_connectivity"] == 0.0
