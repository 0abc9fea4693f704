"""Tests of swarm_env.metrics: the measures of G(d1, d2), the per-step metrics and lost links.

Every measure is first checked on formations whose answer is known by hand (a rhombus, a square, a
hexagon with its centre, the same hexagon squeezed), then against the loop oracle on random
scenes: the band measures against triples of robots read from the positions alone, wherever no
table overflows. Lost links are checked by hand, against the oracle, and in the env, where a NEW
link that flaps must count once and never as a protected loss. ``graph_metrics`` has only a
smoke-level hand case here (swarm_env.graph has its own tests).
"""

from __future__ import annotations

import math

import numpy as np
import oracle
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env import formations
from swarm_env.geometry import EMPTY, central_triplets, neighbor_table
from swarm_env.metrics import (
    GRAPH_METRICS,
    STEP_METRICS,
    angle_error,
    band_of,
    graph_metrics,
    in_band,
    lost_links,
    max_unit_pairs,
    step_metrics,
    triangles_per_robot,
)

D1 = 1.0
D2 = 1.1
ETA = 0.08
"""The env's default radii (m): the band is (0.92, 1.08) m."""
SQRT3_2 = math.sqrt(3.0) / 2.0
ORACLE_SETTINGS = settings(max_examples=150, deadline=None)
ANGLE_DEG_ATOL = 1e-5
"""Degrees; arccos (oracle) vs atan2 (code)."""
EXACT_DEG = 1e-9
"""Degrees: hand-built angles are exact up to rounding."""
BAND_MEASURES = (
    "band_links",
    "compactness",
    "in_G",
    "fraction_in_band_triangle",
    "band_triangles",
    "triangle_angle_error_deg",
)
"""Measures the oracle counts from positions: equal to the tables' while nothing overflows."""

A047932 = (0, 1, 3, 5, 7, 9, 12, 14, 16, 19, 21, 24, 26, 29, 31, 34, 36, 39, 42, 44)
"""a(1) .. a(20) (OEIS A047932), each floor(3N - sqrt(12N - 3)) worked by hand: N = 7 and 19
make 12N - 3 a perfect square (81, 225), so a(7) = 21 - 9 = 12 and a(19) = 57 - 15 = 42, the
hexagons with their centres of side 1 and 2 (9s^2 + 3s unit pairs); a(20) = floor(60 - 15.39)
= 44 (Harborth 1974)."""


def metrics_of(
    positions, relays=None, ranges=None, d1=D1, d2=D2, eta=ETA, k=8, lost=0, dropped=0
) -> dict[str, float]:
    """The step metrics of one hand-built formation, as scalars."""
    pos = np.asarray([positions], float)
    rel = np.zeros((1, 0, 2)) if relays is None else np.asarray([relays], float)
    rng_arr = np.zeros(0) if ranges is None else np.asarray(ranges, float)
    table = neighbor_table(pos, rel, rng_arr, d2, k)
    trip = central_triplets(pos, table, d2)
    got = step_metrics(table, trip, band_of(table, d1, eta), np.array([lost]), np.array([dropped]))
    assert set(got) == set(STEP_METRICS)
    return {name: value[0].item() for name, value in got.items()}


def eta_of(scene: oracle.Scene) -> float:
    """A band half-width for a random scene: d1 + eta stays below d2, as the config demands."""
    return 0.5 * (scene.d2 - scene.d1)


def scene_metrics(scene: oracle.Scene, positions=None, k=None, lost=None, dropped=None):
    pos = scene.positions if positions is None else positions
    k = scene.k if k is None else k
    table = neighbor_table(pos, scene.relay_positions, scene.relay_ranges, scene.d2, k)
    trip = central_triplets(pos, table, scene.d2)
    band = band_of(table, scene.d1, eta_of(scene))
    zeros = np.zeros(scene.batch, np.int64)
    lost = zeros if lost is None else lost
    dropped = zeros if dropped is None else dropped
    return step_metrics(table, trip, band, lost, dropped), table, band


def isosceles(apex_deg: float, leg: float = D1) -> list[tuple[float, float]]:
    """A triangle with two sides ``leg`` meeting at ``apex_deg`` (robot 0 is the apex)."""
    half = math.radians(apex_deg) / 2.0
    return [(0.0, 0.0), (leg * math.sin(half), -leg * math.cos(half)),
            (-leg * math.sin(half), -leg * math.cos(half))]  # fmt: skip


# ----------------------------------------------------------------------------------------------
# a(N) and the band
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("n", "expected"), list(enumerate(A047932, start=1)))
def test_max_unit_pairs_is_a047932(n: int, expected: int) -> None:
    assert max_unit_pairs(n) == expected == oracle.max_unit_pairs(n)


def test_max_unit_pairs_matches_the_float_formula_far_out() -> None:
    # Integer arithmetic in the code, floats here: they agree while sqrt(12N - 3) is exact enough.
    for n in range(1, 3001):
        assert max_unit_pairs(n) == oracle.max_unit_pairs(n), n
    assert isinstance(max_unit_pairs(np.int64(7)), int)


@pytest.mark.parametrize("n", [0, -3])
def test_max_unit_pairs_rejects_no_robots(n: int) -> None:
    with pytest.raises(ValueError, match="n_agents must be >= 1"):
        max_unit_pairs(n)


@pytest.mark.parametrize("n", range(1, 21))
def test_lattice_reaches_the_bound(n: int) -> None:
    m = metrics_of(formations.lattice(n))
    assert m["band_links"] == max_unit_pairs(n)
    assert m["compactness"] == 1.0


def test_band_is_open_at_both_ends() -> None:
    # d1 = 1, eta = 1/4: the squared edges 0.5625 and 1.5625 are exact in float64.
    edges = np.array([0.5625, 1.5625])
    inside = np.array([np.nextafter(0.5625, 1.0), np.nextafter(1.5625, 0.0), 1.0])
    robot = np.ones(3, bool)
    assert not in_band(edges, robot[:2], 1.0, 0.25).any()
    assert in_band(inside, robot, 1.0, 0.25).all()
    assert not in_band(inside, ~robot, 1.0, 0.25).any()  # relays and empty slots never are


# ----------------------------------------------------------------------------------------------
# Hand-built formations
# ----------------------------------------------------------------------------------------------


def test_equilateral_triangle_at_d1() -> None:
    m = metrics_of([(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2)], lost=4, dropped=2)
    # 3 band links of a(3) = 3: compactness 1; each robot is a vertex of the one band triangle.
    assert m["links"] == m["band_links"] == 3
    assert m["compactness"] == 1.0
    assert m["in_G"] == 1.0 and m["fraction_in_band_triangle"] == 1.0
    assert m["band_triangles"] == m["complete_triplets"] == 1
    assert m["triangle_angle_error_deg"] == pytest.approx(0.0, abs=EXACT_DEG)
    assert m["open_triplet_angle_error_deg"] == 0.0  # no Connected Triplet
    assert m["mean_degree"] == 2.0
    assert m["min_distance"] == pytest.approx(1.0)
    assert m["links_lost"] == 4 and m["new_links_dropped"] == 2
    assert m["overflow"] == 0


def test_rhombus_of_two_triangles() -> None:
    # Two equilateral triangles on the edge 0-1; 2 and 3 are sqrt(3) apart (no link):
    # 5 band links of a(4) = 5, compactness 1, every robot in a band triangle.
    m = metrics_of([(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2), (0.5, -SQRT3_2)])
    assert m["links"] == m["band_links"] == 5
    assert m["compactness"] == 1.0
    assert m["in_G"] == 1.0 and m["fraction_in_band_triangle"] == 1.0
    assert m["band_triangles"] == m["complete_triplets"] == 2
    assert m["triangle_angle_error_deg"] == pytest.approx(0.0, abs=EXACT_DEG)
    # Connected Triplets (2, 0, 3) and (2, 1, 3) have theta = 120 deg: error 60 deg.
    assert m["open_triplet_angle_error_deg"] == pytest.approx(60.0, abs=EXACT_DEG)
    assert m["mean_degree"] == 2.5
    assert metrics_of(formations.lattice(4)) == pytest.approx(m)


def test_square_at_d1() -> None:
    # Sides 1 m, diagonals 1.414 m > d2: 4 band links of a(4) = 5 (0.8), no triangle at all.
    m = metrics_of(formations.square(4))
    assert m["links"] == m["band_links"] == 4
    assert m["compactness"] == pytest.approx(0.8, abs=1e-15)
    assert m["in_G"] == 0.0 and m["fraction_in_band_triangle"] == 0.0
    assert m["band_triangles"] == m["complete_triplets"] == 0
    assert m["triangle_angle_error_deg"] == 0.0  # no band triangle
    assert m["open_triplet_angle_error_deg"] == pytest.approx(30.0, abs=EXACT_DEG)  # 90 deg


def test_hexagon_with_centre_at_d1() -> None:
    # 6 spokes + 6 rim links = 12 = a(7); 6 band triangles around the centre.
    m = metrics_of(formations.lattice(7))
    assert m["links"] == m["band_links"] == 12
    assert m["compactness"] == 1.0
    assert m["in_G"] == 1.0 and m["fraction_in_band_triangle"] == 1.0
    assert m["band_triangles"] == m["complete_triplets"] == 6
    assert m["triangle_angle_error_deg"] == pytest.approx(0.0, abs=EXACT_DEG)
    # A rim robot's two spokes-across (rim, centre, opposite rim) are straight: 180 - 60 deg.
    assert m["open_triplet_angle_error_deg"] == pytest.approx(120.0, abs=EXACT_DEG)
    assert m["mean_degree"] == pytest.approx(24 / 7)


def test_squeezed_hexagon_is_in_no_band_triangle() -> None:
    # Side 0.12 m: every pair is within 0.24 m < d2 (C(7, 2) = 21 links, C(7, 3) = 35 triangles
    # of the d2-graph), but none is in the band.
    m = metrics_of(formations.lattice(7, 0.12))
    assert m["links"] == 21 and m["complete_triplets"] == 35
    assert m["band_links"] == 0 and m["compactness"] == 0.0
    assert m["in_G"] == 0.0 and m["fraction_in_band_triangle"] == 0.0
    assert m["band_triangles"] == 0
    assert m["triangle_angle_error_deg"] == 0.0
    assert m["min_distance"] == pytest.approx(0.12)


@pytest.mark.parametrize("side", [D1 + ETA + 0.01, D1 - ETA - 0.01])
def test_triangle_with_one_side_out_of_the_band(side: float) -> None:
    # Sides 1, 1 and 1.09 (within d2, beyond the band) or 0.91: a Complete Triplet of the
    # d2-graph, not of G(d1, d2). 2 band links of a(3) = 3.
    apex = 2.0 * math.degrees(math.asin(side / 2.0))
    m = metrics_of(isosceles(apex))
    assert m["links"] == 3 and m["complete_triplets"] == 1
    assert m["band_links"] == 2
    assert m["compactness"] == pytest.approx(2 / 3, abs=1e-15)
    assert m["band_triangles"] == 0
    assert m["in_G"] == 0.0 and m["fraction_in_band_triangle"] == 0.0
    assert m["triangle_angle_error_deg"] == 0.0


def test_distorted_band_triangle_angle_error() -> None:
    # Legs 1 m at 64 deg: base 2 sin(32 deg) = 1.0598 m, in the band. Angles 64, 58, 58 deg:
    # the largest error is the apex's 4 deg.
    m = metrics_of(isosceles(64.0))
    assert m["band_links"] == 3 and m["in_G"] == 1.0
    assert m["triangle_angle_error_deg"] == pytest.approx(4.0, abs=EXACT_DEG)
    # Next to an ideal triangle (sharing no robot), the distorted one still sets the maximum.
    far = [(x + 10.0, y) for x, y in [(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2)]]
    m = metrics_of(isosceles(64.0) + far)
    assert m["band_triangles"] == 2 and m["in_G"] == 1.0
    assert m["compactness"] == pytest.approx(6 / max_unit_pairs(6), abs=1e-15)  # 6 / 9
    assert m["triangle_angle_error_deg"] == pytest.approx(4.0, abs=EXACT_DEG)


def test_one_robot() -> None:
    # a(1) = 0: one robot is as compact as it can be (compactness 1), but in no triangle.
    m = metrics_of([(0.0, 0.0)], relays=[(0.5, 0.0)], ranges=[1.0])
    assert m["links"] == 0 and m["band_links"] == 0
    assert m["compactness"] == 1.0
    assert m["in_G"] == 0.0 and m["fraction_in_band_triangle"] == 0.0
    assert m["complete_triplets"] == 0 and m["band_triangles"] == 0
    assert m["triangle_angle_error_deg"] == 0.0 and m["open_triplet_angle_error_deg"] == 0.0
    assert m["mean_degree"] == 0.0
    assert math.isinf(m["min_distance"])


@pytest.mark.parametrize(("gap", "band_links"), [(1.0, 1), (0.5, 0), (1.09, 0)])
def test_two_robots(gap: float, band_links: int) -> None:
    # a(2) = 1: one link in the band is all two robots can have; never in a triangle.
    m = metrics_of([(0.0, 0.0), (gap, 0.0)])
    assert m["links"] == 1 and m["mean_degree"] == 1.0
    assert m["band_links"] == band_links and m["compactness"] == band_links
    assert m["in_G"] == 0.0 and m["band_triangles"] == 0
    assert m["min_distance"] == pytest.approx(gap)


def test_relays_are_never_counted() -> None:
    # Two robots 1 m apart and a relay 1 m from both (an equilateral triangle with a relay at
    # one corner): one robot link in the band, no band triangle, and a(2) = 1.
    relay = [(0.5, SQRT3_2)]
    m = metrics_of([(0.0, 0.0), (1.0, 0.0)], relays=relay, ranges=[1.5])
    assert m["links"] == m["band_links"] == 1 and m["compactness"] == 1.0
    assert m["band_triangles"] == m["complete_triplets"] == 0 and m["in_G"] == 0.0
    # A relay inside a robot triangle changes none of its measures.
    triangle = [(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2)]
    with_relay = metrics_of(triangle, relays=[(0.5, 0.3)], ranges=[2.0])
    assert with_relay == metrics_of(triangle)


def test_compactness_is_clipped_to_one() -> None:
    # A band as wide as (0.55, 1.45) takes a unit square's diagonals too: 6 band links > a(4).
    m = metrics_of(formations.square(4), d1=1.0, d2=1.5, eta=0.45)
    assert m["band_links"] == 6
    assert m["compactness"] == 1.0
    assert m["band_triangles"] == 4 and m["in_G"] == 1.0


@pytest.mark.parametrize(
    ("name", "band_links", "in_g", "band_triangles"),
    [
        ("lattice", 12, 1.0, 6),
        ("strip", 11, 1.0, 5),
        ("square", 8, 0.0, 0),
        ("zigzag", 6, 0.0, 0),
        ("chain", 6, 0.0, 0),
        ("star", 6, 0.0, 0),
    ],
)
def test_canonical_formations_of_seven(
    name: str, band_links: int, in_g: float, band_triangles: int
) -> None:
    # Strip: 2N - 3 = 11 links; 3x3 square grid less two: 8; the chains and the star are trees.
    m = metrics_of(formations.FORMATIONS[name](7))
    assert m["band_links"] == band_links
    assert m["compactness"] == pytest.approx(band_links / 12, abs=1e-15)
    assert m["in_G"] == in_g and m["band_triangles"] == band_triangles
    squeezed = metrics_of(formations.FORMATIONS[name](7, 0.12))
    assert squeezed["band_links"] == 0 and squeezed["in_G"] == 0.0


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


def test_right_angle_chain_open_triplet_error() -> None:
    m = metrics_of([(1.0, 0.0), (0.0, 0.0), (0.0, 1.0)])
    assert m["links"] == 2 and m["complete_triplets"] == 0
    assert m["mean_degree"] == pytest.approx(4 / 3)
    assert m["open_triplet_angle_error_deg"] == pytest.approx(30.0, abs=EXACT_DEG)


def test_paper_case_3_open_triplet_error() -> None:
    m = metrics_of([(0.0, 0.35), (0.4, 0.9), (0.2, 1.7)])
    # theta_{1,2,3} = -129.936 deg (see test_geometry): error 69.936 deg.
    assert m["open_triplet_angle_error_deg"] == pytest.approx(69.9364, abs=1e-4)
    assert m["min_distance"] == pytest.approx(math.sqrt(0.4625))


def test_overflow_is_summed_over_robots() -> None:
    # Five robots within 0.2 m of each other, K = 2: each has 4 in range, 2 left out.
    ring = [(0.1 * math.cos(a), 0.1 * math.sin(a)) for a in np.linspace(0, 2 * math.pi, 5, False)]
    m = metrics_of(ring, k=2)
    assert m["overflow"] == 5 * 2
    assert m["links"] == 10  # degree is counted before truncation


# ----------------------------------------------------------------------------------------------
# Against the oracle
# ----------------------------------------------------------------------------------------------


def check_against_oracle(scene: oracle.Scene, k: int, lost: np.ndarray, dropped: np.ndarray):
    got, table, band = scene_metrics(scene, k=k, lost=lost, dropped=dropped)
    otable = oracle.neighbour_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, k
    )
    otrip = oracle.triplets(scene.positions, otable, scene.d2)
    want = oracle.step_metrics(
        scene.positions, otable, otrip, scene.d1, eta_of(scene), scene.d2, lost, dropped
    )
    assert set(got) == set(want) == set(STEP_METRICS)
    for name, value in got.items():
        assert value.shape == (scene.batch,), name
    for name in ("links", "complete_triplets", "overflow", "links_lost", "new_links_dropped"):
        np.testing.assert_array_equal(got[name], want[name], err_msg=name)
    for name in ("mean_degree", "min_distance"):
        np.testing.assert_allclose(got[name], want[name], rtol=1e-12, err_msg=name)
    np.testing.assert_allclose(
        got["open_triplet_angle_error_deg"],
        want["open_triplet_angle_error_deg"],
        rtol=0,
        atol=ANGLE_DEG_ATOL,
    )
    full = table.overflow.sum(axis=-1) == 0
    for name in BAND_MEASURES:
        np.testing.assert_allclose(
            got[name][full], want[name][full], rtol=1e-12, atol=ANGLE_DEG_ATOL, err_msg=name
        )
    np.testing.assert_array_equal(
        band.triangles_per_robot[full],
        oracle.band_triangles_per_robot(scene.positions, scene.d1, eta_of(scene))[full],
    )
    return full


@given(oracle.scenes(), st.integers(0, 50), st.integers(0, 50))
@ORACLE_SETTINGS
def test_step_metrics_match_oracle(scene: oracle.Scene, lost: int, dropped: int) -> None:
    lost_total = np.full(scene.batch, lost, np.int64)
    dropped_total = np.full(scene.batch, dropped, np.int64)
    check_against_oracle(scene, scene.k, lost_total, dropped_total)
    # With a slot for every node nothing overflows: the band measures are exact in every copy.
    k_all = scene.n + scene.relay_positions.shape[1]
    assert check_against_oracle(scene, k_all, lost_total, dropped_total).all()


@given(oracle.scenes(max_n=8))
@ORACLE_SETTINGS
def test_triangles_match_positions_without_overflow(scene: oracle.Scene) -> None:
    got, table, _ = scene_metrics(scene)
    want = oracle.geometric_triangles(scene.positions, scene.d2)
    full = table.overflow.sum(axis=-1) == 0
    np.testing.assert_array_equal(got["complete_triplets"][full], want[full])
    otable = oracle.neighbour_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    otrip = oracle.triplets(scene.positions, otable, scene.d2)
    trip = central_triplets(
        scene.positions,
        neighbor_table(
            scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
        ),
        scene.d2,
    )
    np.testing.assert_array_equal(
        triangles_per_robot(trip), oracle.triangles_per_robot(otable, otrip)
    )


def band_conditioned(scene: oracle.Scene) -> bool:
    """Away from every table threshold and from both edges of the band."""
    eta = eta_of(scene)
    return oracle.well_conditioned(scene, radii=(scene.d1 - eta, scene.d1 + eta))


@given(oracle.scenes(lattice=False), st.randoms(use_true_random=False))
@settings(max_examples=60, deadline=None)
def test_metrics_are_unchanged_by_relabelling(scene: oracle.Scene, random) -> None:
    assume(band_conditioned(scene))
    perm = np.array(random.sample(range(scene.n), scene.n))
    positions = np.empty_like(scene.positions)
    positions[:, perm] = scene.positions
    base, table, _ = scene_metrics(scene)
    relabelled, _, _ = scene_metrics(scene, positions=positions)
    # band_links reads each link from its lower id's table, so with overflow it depends on the
    # labels (test_band_links_with_overflow_depend_on_labels); exact, hence invariant, without.
    full = table.overflow.sum(axis=-1) == 0
    for name in STEP_METRICS:
        rows = full if name in ("band_links", "compactness") else slice(None)
        np.testing.assert_allclose(
            relabelled[name][rows], base[name][rows], rtol=1e-12, atol=1e-9, err_msg=name
        )


def test_band_links_with_overflow_depend_on_labels() -> None:
    # K = 1 on a line 0 - 1 m - 1.5 m: the middle robot keeps only its 0.5 m neighbour, so the
    # band link (end, middle) is in the end robot's table alone. It is counted when the end robot
    # has the lower id, and missed otherwise: documented as exact only while overflow is 0.
    line = [(0.0, 0.0), (1.0, 0.0), (1.5, 0.0)]
    assert metrics_of(line, k=1)["band_links"] == 1
    relabelled = [line[1], line[2], line[0]]
    assert metrics_of(relabelled, k=1)["band_links"] == 0
    assert metrics_of(relabelled, k=1)["overflow"] == 1


@given(oracle.scenes(lattice=False), st.floats(-math.pi, math.pi), st.floats(-20.0, 20.0))
@settings(max_examples=60, deadline=None)
def test_metrics_are_unchanged_by_rigid_motion(scene: oracle.Scene, phi: float, dx: float) -> None:
    assume(band_conditioned(scene))
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    shift = np.array([dx, -dx])
    moved_scene = oracle.Scene(
        scene.positions @ rot.T + shift,
        scene.relay_positions @ rot.T + shift,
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


def lost_of(positions, ids, protected, n_robots=None):
    positions = np.asarray(positions, float)
    ids = np.asarray(ids)
    n = positions.shape[1] if n_robots is None else n_robots
    robot = (ids >= 0) & (ids < n)
    return lost_links(positions, ids, robot, np.asarray(protected, bool), D2)


def dropped_set(dropped: np.ndarray) -> set[tuple[int, int, int]]:
    return {tuple(int(v) for v in row) for row in dropped}


def test_protected_link_known_to_both_ends_counts_once() -> None:
    ids = [[[1], [0]]]
    got = lost_of([[[0.0, 0.0], [1.2, 0.0]]], ids, [[[True], [True]]])  # now beyond d2
    np.testing.assert_array_equal(got.protected_per_robot, [[1, 1]])
    np.testing.assert_array_equal(got.protected, [1])
    assert got.dropped.shape == (0, 3)


def test_unprotected_link_is_dropped_not_lost() -> None:
    got = lost_of([[[0.0, 0.0], [1.2, 0.0]]], [[[1], [0]]], [[[False], [False]]])
    np.testing.assert_array_equal(got.protected_per_robot, [[0, 0]])
    np.testing.assert_array_equal(got.protected, [0])
    assert dropped_set(got.dropped) == {(0, 0, 1)}
    assert got.dropped.dtype == np.int64


@pytest.mark.parametrize("flags", [[[[True], [False]]], [[[False], [True]]]])
def test_either_end_protects_the_link(flags) -> None:
    got = lost_of([[[0.0, 0.0], [1.2, 0.0]]], [[[1], [0]]], flags)
    np.testing.assert_array_equal(got.protected, [1])
    assert got.dropped.shape == (0, 3)


def test_lost_link_known_to_one_end_counts_once() -> None:
    # With K = 1, robot 1's only slot holds robot 2 (closer), so only 0 knew of the link 0-1.
    before = np.array([[[0.0, 0.0], [1.0, 0.0], [1.5, 0.0]]])
    table = neighbor_table(before, np.zeros((1, 0, 2)), np.zeros(0), D2, 1)
    np.testing.assert_array_equal(table.ids[0, :, 0], [1, 2, 1])
    after = [[[-0.2, 0.0], [1.0, 0.0], [1.5, 0.0]]]
    got = lost_of(after, table.ids, np.ones((1, 3, 1), bool))
    np.testing.assert_array_equal(got.protected, [1])
    got = lost_of(after, table.ids, np.zeros((1, 3, 1), bool))
    np.testing.assert_array_equal(got.protected, [0])
    assert dropped_set(got.dropped) == {(0, 0, 1)}
    # The same link, lost from the higher id's side only, counts once either way.
    flipped = [[[1.5, 0.0], [1.0, 0.0], [-0.2, 0.0]]]
    ids = [[[1], [0], [1]]]
    np.testing.assert_array_equal(lost_of(flipped, ids, np.ones((1, 3, 1), bool)).protected, [1])
    got = lost_of(flipped, ids, np.zeros((1, 3, 1), bool))
    assert dropped_set(got.dropped) == {(0, 1, 2)}


def test_a_protected_loss_is_paid_to_both_ends() -> None:
    # rewards: "minus links_lost per protected link lost (half to each end)". Robot 1 no longer
    # held 0 in its single slot, yet it is an end of the protected link 0-1 that broke.
    ids = [[[1], [2], [1]]]
    got = lost_of([[[-0.2, 0.0], [1.0, 0.0], [1.5, 0.0]]], ids, np.ones((1, 3, 1), bool))
    np.testing.assert_array_equal(got.protected, [1])
    np.testing.assert_array_equal(got.protected_per_robot.sum(axis=-1), 2 * got.protected)


def test_relay_and_empty_slots_are_never_lost() -> None:
    ids = [[[2, EMPTY], [EMPTY, EMPTY]]]  # node 2 is a relay
    got = lost_of([[[0.0, 0.0], [50.0, 0.0]]], ids, np.ones((1, 2, 2), bool))
    np.testing.assert_array_equal(got.protected_per_robot, [[0, 0]])
    np.testing.assert_array_equal(got.protected, [0])
    assert got.dropped.shape == (0, 3)


def test_links_still_in_range_are_not_lost() -> None:
    got = lost_of([[[0.0, 0.0], [1.1, 0.0]]], [[[1], [0]]], [[[True], [True]]])  # exactly d2
    np.testing.assert_array_equal(got.protected, [0])
    assert got.dropped.shape == (0, 3)


@st.composite
def lost_link_cases(draw: st.DrawFn):
    """A scene, its tables, a move, and protected flags: per slot, or per undirected link."""
    scene = draw(oracle.scenes())
    jump = draw(st.floats(0.0, 0.6))
    table = neighbor_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    rng = scene.rng()
    moved = scene.positions + rng.uniform(-jump, jump, size=scene.positions.shape)
    if draw(st.booleans()):
        protected = table.robot & (rng.random(table.robot.shape) < 0.5)
    else:
        # The same flag at both ends, as the env's memory keeps it while nothing overflows.
        coin = rng.random((scene.batch, scene.n, scene.n)) < 0.5
        coin = coin | coin.transpose(0, 2, 1)
        b, i = np.indices(table.ids.shape[:2])
        j = np.where(table.robot, table.ids, 0)
        protected = table.robot & coin[b[..., None], i[..., None], j]
    return scene, table, moved, protected


@given(lost_link_cases())
@ORACLE_SETTINGS
def test_lost_links_match_oracle(case) -> None:
    scene, table, moved, protected = case
    got = lost_links(moved, table.ids, table.robot, protected, scene.d2)
    want = oracle.lost_links(moved, table.ids, table.robot, protected, scene.d2)
    np.testing.assert_array_equal(got.protected, want.protected)
    assert dropped_set(got.dropped) == want.dropped
    assert len(got.dropped) == len(want.dropped)  # each link once
    assert got.protected_per_robot.shape == (scene.batch, scene.n)
    # Both ends pay each protected loss, even an end whose table had dropped the link.
    np.testing.assert_array_equal(got.protected_per_robot, want.per_robot)


# ----------------------------------------------------------------------------------------------
# Lost links in the env
# ----------------------------------------------------------------------------------------------

STEP = 0.01
"""Metres a robot moves in one step at full action (max_speed 0.2 m/s times dt 0.05 s)."""


def run_moves(positions, moves, **config):
    """Reset at ``positions``, then apply each move (one (dx, dy) action per robot); the infos."""
    env = swarm_env.parallel_env(positions=positions, **config)
    _, infos = env.reset(seed=0)
    history = [infos]
    for move in moves:
        actions = {
            agent: np.asarray(a, np.float32) for agent, a in zip(env.agents, move, strict=True)
        }
        history.append(env.step(actions)[4])
    return env, history


def team(infos, key: str) -> float:
    return sum(info[key] for info in infos.values())


def test_a_new_link_that_flaps_is_dropped_once() -> None:
    # 1.105 m apart at reset: no link. Robot 1 steps 1 cm in (1.095 m: a NEW link, beyond
    # d1 + switch_tol) and out again (lost), five times over.
    closer, apart = [(0.0, 0.0), (-1.0, 0.0)], [(0.0, 0.0), (1.0, 0.0)]
    env, history = run_moves([(0.0, 0.0), (1.105, 0.0)], [closer, apart] * 5)
    assert history[0]["robot_0"]["metric/links"] == 0
    assert history[1]["robot_0"]["metric/links"] == 1
    for infos in history[2::2]:
        assert infos["robot_0"]["metric/links"] == 0
    for infos in history[2:]:
        assert infos["robot_0"]["metric/new_links_dropped"] == 1
        assert infos["robot_0"]["metric/links_lost"] == 0
        assert team(infos, "reward/links_lost") == 0.0
    assert env.metrics()["new_links_dropped"] == 1


def test_each_dropped_pair_counts_once() -> None:
    # Two pairs far apart flap out of step: 2 distinct dropped pairs, however often they flap.
    start = [(0.0, 0.0), (1.105, 0.0), (10.0, 0.0), (11.105, 0.0)]
    still = (0.0, 0.0)
    a_in, a_out = [still, (-1.0, 0.0), still, still], [still, (1.0, 0.0), still, still]
    b_in, b_out = [still, still, still, (-1.0, 0.0)], [still, still, still, (1.0, 0.0)]
    _, history = run_moves(start, [a_in, a_out, b_in, b_out, a_in, a_out, b_in, b_out])
    counts = [infos["robot_0"]["metric/new_links_dropped"] for infos in history]
    assert counts == [0, 0, 1, 1, 2, 2, 2, 2, 2]
    assert history[-1]["robot_0"]["metric/links_lost"] == 0


def test_an_initial_new_link_is_protected() -> None:
    # 1.06 m at reset: beyond d1 + switch_tol (1.02 m), so NEW, but held since reset. Robot 1
    # backs off 1 cm a step: the link breaks past 1.1 m and is a protected loss.
    away = [(0.0, 0.0), (1.0, 0.0)]
    env, history = run_moves([(0.0, 0.0), (1.06, 0.0)], [away] * 6)
    last = history[-1]
    assert last["robot_0"]["metric/links"] == 0
    assert last["robot_0"]["metric/links_lost"] == 1
    assert last["robot_0"]["metric/new_links_dropped"] == 0
    weight = env.config.reward.links_lost
    broke = next(t for t, infos in enumerate(history) if infos["robot_0"]["metric/links"] == 0)
    assert team(history[broke], "reward/links_lost") == pytest.approx(-weight)
    for infos in history[:broke] + history[broke + 1 :]:
        assert team(infos, "reward/links_lost") == 0.0


def test_a_new_link_that_reached_confined_is_protected() -> None:
    # 1.105 m apart at reset (no link); both robots close in (2 cm a step) to 1.005 m, within
    # d1 + switch_tol, where the NEW link is handed over to psi (CONFINED); then they part.
    closer = [(1.0, 0.0), (-1.0, 0.0)]
    apart = [(-1.0, 0.0), (1.0, 0.0)]
    _, history = run_moves([(0.0, 0.0), (1.105, 0.0)], [closer] * 5 + [apart] * 5)
    assert history[5]["robot_0"]["metric/band_links"] == 1
    assert history[-1]["robot_0"]["metric/links"] == 0
    assert history[-1]["robot_0"]["metric/links_lost"] == 1
    assert history[-1]["robot_0"]["metric/new_links_dropped"] == 0


def test_metrics_reach_the_infos() -> None:
    _, history = run_moves(formations.lattice(7).tolist(), [])
    info = history[0]["robot_3"]
    for name in STEP_METRICS:
        assert f"metric/{name}" in info
    assert info["metric/band_links"] == 12 and info["metric/in_G"] == 1.0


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


# -- connectivity (every step) -------------------------------------------------------------------
def _network(positions: np.ndarray, relays: np.ndarray, ranges: np.ndarray, k: int = 8,
             alive: np.ndarray | None = None, **previous: np.ndarray):
    from swarm_env.metrics import connectivity

    pos, rel = positions[None], relays.reshape(1, -1, 2)
    table = neighbor_table(pos, rel, ranges, D2, k)
    working = np.ones((1, positions.shape[0]), bool) if alive is None else alive[None]
    return table, connectivity(table, pos, rel, ranges, D2, working, **previous)


# Case 1 (Table 1): four robots with the base station (5 m) and the operator (1.75 m).
CASE1_ROBOTS = np.array([[1.2, 0.8], [1.3, 1.4], [0.78, 1.91], [1.0, 2.7]])
CASE1_RELAYS = np.array([[-4.0, 1.5], [2.4, -0.4]])
CASE1_RANGES = np.array([5.0, 1.75])


def test_case_1_start_is_one_network_reaching_both_relays() -> None:
    _, net = _network(CASE1_ROBOTS, CASE1_RELAYS, CASE1_RANGES)
    np.testing.assert_array_equal(net.labels[0], np.zeros(6, np.int64))
    assert net.components[0] == 1
    assert net.relays_reachable[0] == 1.0
    assert net.cut[0] == 0


def test_the_operator_cut_off_is_one_event() -> None:
    _, start = _network(CASE1_ROBOTS, CASE1_RELAYS, CASE1_RANGES)
    # Robot 0 drifts 0.3 m away from the operator, past its 1.75 m range (still linked to 1).
    moved = CASE1_ROBOTS + np.array([[-0.3, 0.3], [0, 0], [0, 0], [0, 0]])
    _, after = _network(moved, CASE1_RELAYS, CASE1_RANGES, previous=start.labels)
    assert after.components[0] == 2
    assert after.relays_reachable[0] == 0.5
    assert after.cut[0] == 1


def test_a_robot_pulled_away_is_one_event_and_a_rejoin_is_none() -> None:
    pair = np.array([[0.0, 0.0], [1.0, 0.0]])
    _, linked = _network(pair, np.zeros((0, 2)), np.zeros(0))
    _, apart = _network(pair + [[0, 0], [0.2, 0]], np.zeros((0, 2)), np.zeros(0),
                        previous=linked.labels)
    assert (apart.components[0], apart.cut[0]) == (2, 1)
    _, back = _network(pair, np.zeros((0, 2)), np.zeros(0), previous=apart.labels)
    assert (back.components[0], back.cut[0]) == (1, 0)


def test_an_overflowing_table_still_gives_the_exact_network() -> None:
    # Two tight triples joined by the 1.05 m link 2-3 alone; with two slots each, robots 2 and 3
    # fill theirs with their own triple, so the tables miss the link: the positions decide.
    blobs = np.array(
        [[-1.3, 0.0], [-1.3, 0.1], [-1.2, 0.05], [-0.15, 0.05], [-0.05, 0.0], [-0.05, 0.1]]
    )
    table, net = _network(blobs, np.zeros((0, 2)), np.zeros(0), k=2)
    assert table.overflow.sum() > 0
    assert not (table.ids[0, 2] == 3).any() and not (table.ids[0, 3] == 2).any()
    assert net.components[0] == 1
    _, full = _network(blobs, np.zeros((0, 2)), np.zeros(0))
    np.testing.assert_array_equal(net.labels, full.labels)


def test_an_unchanged_network_is_read_from_the_previous_step() -> None:
    pair = np.array([[0.0, 0.0], [1.0, 0.0]])
    table, first = _network(pair, np.zeros((0, 2)), np.zeros(0))
    _, again = _network(pair + 0.01, np.zeros((0, 2)), np.zeros(0), previous=first.labels,
                        previous_ids=table.ids, previous_alive=np.ones((1, 2), bool))
    assert again.labels is first.labels
    assert (again.components[0], again.relays_reachable[0], again.cut[0]) == (1, 1.0, 0)


def test_connectivity_metrics_report_the_episode_total() -> None:
    from swarm_env.metrics import CONNECTIVITY_METRICS, connectivity_metrics

    _, net = _network(CASE1_ROBOTS, CASE1_RELAYS, CASE1_RANGES)
    got = connectivity_metrics(net, np.array([3]))
    assert tuple(got) == CONNECTIVITY_METRICS
    assert (got["components"][0], got["relays_reachable"][0], got["connectivity_lost"][0]) == (
        1, 1.0, 3
    )


def test_a_reordered_table_is_the_same_network_and_a_new_link_is_not() -> None:
    pair = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.8]])
    table, first = _network(pair, np.zeros((0, 2)), np.zeros(0))
    swapped = table.ids.copy()
    swapped[0, 0, :2] = swapped[0, 0, 1::-1]  # robot 0 lists its two neighbours the other way
    _, again = _network(pair, np.zeros((0, 2)), np.zeros(0), previous=first.labels,
                        previous_ids=swapped, previous_alive=np.ones((1, 3), bool))
    assert again.labels is first.labels
    # The previous step had robot 2 alone: the tables differ, so the network is solved again.
    lonely = np.full_like(table.ids, -1)
    lonely[0, 0, 0], lonely[0, 1, 0] = 1, 0
    _, joined = _network(pair, np.zeros((0, 2)), np.zeros(0), previous=np.array([[0, 0, 2]]),
                         previous_ids=lonely, previous_alive=np.ones((1, 3), bool))
    np.testing.assert_array_equal(joined.labels, [[0, 0, 0]])
    assert (joined.components[0], joined.cut[0]) == (1, 0)


def test_only_the_copies_that_changed_are_solved_and_the_rest_keep_their_labels() -> None:
    from swarm_env.metrics import connectivity

    # Copy 0 keeps its network; copy 1's robot 2 walks off (a cut); copy 2 reorders its slots
    # only. The partial solve must give exactly what solving every copy does.
    before = np.array([
        [[0.0, 0.0], [1.0, 0.0], [0.5, 0.8]],
        [[0.0, 0.0], [1.0, 0.0], [0.5, 0.8]],
        [[0.0, 0.0], [1.0, 0.0], [0.5, 0.8]],
    ])
    after = before.copy()
    after[0] += 0.01
    after[1, 2] = [0.5, 3.0]
    after[2, 2] = [0.45, 0.75]
    relays, ranges = np.zeros((3, 0, 2)), np.zeros(0)
    working = np.ones((3, 3), bool)
    old_table = neighbor_table(before, relays, ranges, D2, 8)
    old = connectivity(old_table, before, relays, ranges, D2, working)
    table = neighbor_table(after, relays, ranges, D2, 8)
    partial = connectivity(table, after, relays, ranges, D2, working, previous=old.labels,
                           previous_ids=old_table.ids, previous_alive=working)
    full = connectivity(table, after, relays, ranges, D2, working)
    np.testing.assert_array_equal(partial.labels, full.labels)
    np.testing.assert_array_equal(partial.components, [1, 2, 1])
    np.testing.assert_array_equal(partial.cut, [0, 1, 0])
