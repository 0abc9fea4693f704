"""Tests for swarm_env.graph: edge construction, Laplacian metrics, components, hops, hull area."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.sparse
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarm_env import components as net
from swarm_env import graph

FLOAT_EPS = float(np.finfo(np.float64).eps)

# Paper, Table 1, Case 1 (Section 6.1): four robots, base station (BS) and human operator (HO).
CASE1_ROBOTS = np.array([[1.2, 0.8], [1.3, 1.4], [0.78, 1.91], [1.0, 2.7]])
CASE1_RELAYS = np.array([[-4.0, 1.5], [2.4, -0.4]])  # BS, HO
CASE1_RANGES = np.array([5.0, 1.75])  # m
CASE1_D2 = 1.1  # m
CASE1_BASE_NODE = 4
CASE1_OPERATOR_NODE = 5

NO_RELAYS = np.zeros((0, 2))
NO_RANGES = np.zeros(0)


# ----------------------------------------------------------------------------------------------
# Helpers
# ----------------------------------------------------------------------------------------------


def naive_edges(
    robots: np.ndarray, relays: np.ndarray, ranges: np.ndarray, d2: float
) -> np.ndarray:
    """Double-loop oracle for the linking rules of docs/architecture.md."""
    nodes = [tuple(map(float, p)) for p in robots] + [tuple(map(float, p)) for p in relays]
    n_robots = len(robots)
    node_range = [None] * n_robots + [float(r) for r in ranges]
    found = []
    for a in range(len(nodes)):
        for b in range(a + 1, len(nodes)):
            dx = nodes[b][0] - nodes[a][0]
            dy = nodes[b][1] - nodes[a][1]
            beta = dx * dx + dy * dy
            if a < n_robots and b < n_robots:
                limit = d2
            elif a < n_robots:
                limit = node_range[b]
            else:
                limit = max(node_range[a], node_range[b])
            if beta <= limit * limit:
                found.append((a, b))
    return np.array(found, dtype=np.int64).reshape(-1, 2)


def path_edges(n: int) -> np.ndarray:
    return np.stack([np.arange(n - 1), np.arange(1, n)], axis=1)


def cycle_edges(n: int) -> np.ndarray:
    return np.stack([np.arange(n), (np.arange(n) + 1) % n], axis=1)


def complete_edges(n: int) -> np.ndarray:
    return np.stack(np.triu_indices(n, k=1), axis=1)


def star_edges(n: int) -> np.ndarray:
    """Star with centre 0 and n - 1 leaves (n nodes in all)."""
    return np.stack([np.zeros(n - 1, dtype=np.int64), np.arange(1, n)], axis=1)


def eig_tolerance(n_nodes: int, edges: np.ndarray) -> float:
    """Backward-error bound of a symmetric eigen-solve: n * eps * ||L||_2, ||L||_2 <= 2 max deg.

    A factor 10 covers the unspecified constant of the LAPACK/ARPACK error bounds.
    """
    degree = np.bincount(edges.ravel(), minlength=n_nodes)
    return 10.0 * n_nodes * FLOAT_EPS * 2.0 * max(int(degree.max()), 1)


def random_geometric_graph(
    rng: np.random.Generator, n: int, mean_degree: float
) -> tuple[np.ndarray, np.ndarray]:
    """Uniform points in a square sized for the given mean degree at unit radius; its edges."""
    side = math.sqrt(n * math.pi / mean_degree)
    points = rng.uniform(0.0, side, size=(n, 2))
    return points, graph.node_edges(points, NO_RELAYS, NO_RANGES, 1.0)


def same_partition(labels_a: np.ndarray, labels_b: np.ndarray) -> bool:
    """Whether two labellings group the nodes identically."""
    return np.array_equal(
        labels_a[:, None] == labels_a[None, :], labels_b[:, None] == labels_b[None, :]
    )


# ----------------------------------------------------------------------------------------------
# node_edges
# ----------------------------------------------------------------------------------------------

coordinate = st.floats(-4.0, 4.0, allow_nan=False, allow_infinity=False)


@st.composite
def configurations(draw: st.DrawFn, grid: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Robots, relays, ranges, d2. On a dyadic grid, exact boundary ties are frequent."""
    n_robots = draw(st.integers(0, 40))
    n_relays = draw(st.integers(0, 3))
    if grid:
        # Multiples of 1/4 and their squares are exact in binary, so distances such as 5/4 from
        # (3/4, 1) offsets land exactly on the thresholds.
        cell = st.integers(-12, 12).map(lambda k: k / 4.0)
        robots = draw(hnp.arrays(np.float64, (n_robots, 2), elements=cell))
        relays = draw(hnp.arrays(np.float64, (n_relays, 2), elements=cell))
        ranges = draw(
            hnp.arrays(np.float64, (n_relays,), elements=st.integers(0, 12).map(lambda k: k / 4.0))
        )
        d2 = draw(st.integers(1, 8).map(lambda k: k / 4.0))
    else:
        robots = draw(hnp.arrays(np.float64, (n_robots, 2), elements=coordinate))
        relays = draw(hnp.arrays(np.float64, (n_relays, 2), elements=coordinate))
        ranges = draw(hnp.arrays(np.float64, (n_relays,), elements=st.floats(0.0, 6.0)))
        d2 = draw(st.floats(0.05, 3.0))
    return robots, relays, ranges, d2


@settings(max_examples=150, deadline=None)
@given(configurations(grid=False))
def test_node_edges_matches_naive_oracle(config: tuple) -> None:
    robots, relays, ranges, d2 = config
    expected = naive_edges(robots, relays, ranges, d2)
    for method in ("dense", "kdtree", "auto"):
        got = graph.node_edges(robots, relays, ranges, d2, method=method)
        assert got.dtype == np.int64
        np.testing.assert_array_equal(got, expected)


@settings(max_examples=150, deadline=None)
@given(configurations(grid=True))
def test_node_edges_matches_naive_oracle_with_exact_ties(config: tuple) -> None:
    robots, relays, ranges, d2 = config
    expected = naive_edges(robots, relays, ranges, d2)
    for method in ("dense", "kdtree"):
        np.testing.assert_array_equal(
            graph.node_edges(robots, relays, ranges, d2, method=method), expected
        )


@pytest.mark.parametrize("method", ["dense", "kdtree"])
def test_node_edges_pair_at_exactly_d2_is_linked(method: str) -> None:
    d2 = 1.25
    # (0.75, 1.0) has squared length 0.5625 + 1 = 1.5625 = 1.25**2 exactly in binary.
    robots = np.array([[0.0, 0.0], [0.75, 1.0]])
    np.testing.assert_array_equal(
        graph.node_edges(robots, NO_RELAYS, NO_RANGES, d2, method=method), [[0, 1]]
    )
    beyond = np.array([[0.0, 0.0], [0.75, np.nextafter(1.0, 2.0)]])
    assert graph.node_edges(beyond, NO_RELAYS, NO_RANGES, d2, method=method).shape == (0, 2)


def test_node_edges_paths_agree_on_near_boundary_pairs() -> None:
    # Pairs at distance d2 along random directions: beta lands within a few ulps of d2**2 on
    # either side, where a k-d tree evaluating distances differently could disagree.
    rng = np.random.default_rng(7)
    d2 = 1.1
    n_pairs = 2000
    # Anchors sit on rows 10 m apart, so only the constructed pairs (i, i + n_pairs) can link.
    anchors = np.stack(
        [rng.uniform(-100.0, 100.0, size=n_pairs), 10.0 * np.arange(n_pairs)], axis=1
    )
    angles = rng.uniform(0.0, 2.0 * np.pi, size=n_pairs)
    partners = anchors + d2 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    robots = np.concatenate([anchors, partners])
    dense = graph.node_edges(robots, NO_RELAYS, NO_RANGES, d2, method="dense")
    kd = graph.node_edges(robots, NO_RELAYS, NO_RANGES, d2, method="kdtree")
    np.testing.assert_array_equal(dense, kd)
    diff = partners - anchors
    linked = diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] <= d2 * d2
    expected = np.stack([np.arange(n_pairs), np.arange(n_pairs) + n_pairs], axis=1)[linked]
    np.testing.assert_array_equal(dense, expected)
    assert 0 < linked.sum() < n_pairs  # the ties really fall on both sides


def test_node_edges_auto_uses_kdtree_above_threshold_and_agrees() -> None:
    rng = np.random.default_rng(3)
    n = graph.DENSE_PAIRS_MAX_ROBOTS * 4
    robots, _ = random_geometric_graph(rng, n, mean_degree=6.0)
    relays = rng.uniform(0.0, 5.0, size=(2, 2))
    ranges = np.array([2.0, 3.5])
    expected = naive_edges(robots, relays, ranges, 1.0)
    for method in ("auto", "dense", "kdtree"):
        np.testing.assert_array_equal(
            graph.node_edges(robots, relays, ranges, 1.0, method=method), expected
        )


def test_node_edges_case1_layout_matches_table1() -> None:
    edges = graph.node_edges(CASE1_ROBOTS, CASE1_RELAYS, CASE1_RANGES, CASE1_D2)
    # Agents 1-2, 2-3, 3-4 (robot links), agent 3 - BS, agent 1 - HO (0-based nodes).
    np.testing.assert_array_equal(edges, [[0, 1], [0, 5], [1, 2], [2, 3], [2, 4]])
    degree = np.bincount(edges.ravel(), minlength=6)
    # Table 1, "Number of neighbours (including BS and HO)", Case 1: 1+1, 2, 2+1, 1, 1, 1.
    np.testing.assert_array_equal(degree, [2, 2, 3, 1, 1, 1])


def test_node_edges_relay_relay_uses_larger_range() -> None:
    relays = np.array([[0.0, 0.0], [3.0, 0.0]])
    linked = graph.node_edges(np.zeros((0, 2)), relays, np.array([1.0, 3.0]), 1.0)
    np.testing.assert_array_equal(linked, [[0, 1]])
    apart = graph.node_edges(np.zeros((0, 2)), relays, np.array([1.0, 2.5]), 1.0)
    assert apart.shape == (0, 2)


def test_node_edges_empty_outputs_have_edge_shape() -> None:
    for robots in (np.zeros((0, 2)), np.array([[0.0, 0.0]])):
        out = graph.node_edges(robots, NO_RELAYS, NO_RANGES, 1.0)
        assert out.shape == (0, 2)
        assert out.dtype == np.int64


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"robot_positions": np.zeros((3, 3))}, "robot_positions must have shape"),
        ({"robot_positions": np.array([[0.0, np.nan]])}, "robot_positions must be finite"),
        ({"relay_positions": np.zeros(2)}, "relay_positions must have shape"),
        ({"relay_ranges": np.ones(3)}, "relay_ranges must have shape"),
        ({"relay_ranges": np.array([1.0, -1.0])}, "relay_ranges must be finite and >= 0"),
        ({"d2": 0.0}, "d2 must be a finite radius > 0"),
        ({"d2": math.inf}, "d2 must be a finite radius > 0"),
        ({"method": "octree"}, "method must be"),
    ],
)
def test_node_edges_rejects_bad_input(kwargs: dict, match: str) -> None:
    args = {
        "robot_positions": np.zeros((3, 2)),
        "relay_positions": np.zeros((2, 2)),
        "relay_ranges": np.ones(2),
        "d2": 1.0,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        graph.node_edges(**args)


# ----------------------------------------------------------------------------------------------
# Laplacian and algebraic connectivity
# ----------------------------------------------------------------------------------------------


def test_laplacian_hand_case_merges_duplicates_and_orientation() -> None:
    edges = np.array([[0, 1], [1, 0], [1, 2], [0, 1]])
    lap = graph.laplacian(4, edges)
    assert isinstance(lap, scipy.sparse.csr_matrix)
    expected = np.array(
        [[1, -1, 0, 0], [-1, 2, -1, 0], [0, -1, 1, 0], [0, 0, 0, 0]], dtype=np.float64
    )
    np.testing.assert_array_equal(lap.toarray(), expected)


@pytest.mark.parametrize(
    ("n_nodes", "edges", "error", "match"),
    [
        (3, np.array([[0, 3]]), ValueError, r"edges must index nodes in \[0, 3\)"),
        (3, np.array([[-1, 2]]), ValueError, "edges must index nodes"),
        (3, np.array([[1, 1]]), ValueError, "self-loops"),
        (3, np.array([0, 1]), ValueError, r"edges must have shape \(E, 2\)"),
        (3, np.array([[0.0, 1.0]]), TypeError, "integer node indices"),
        (-1, np.zeros((0, 2), dtype=np.int64), ValueError, "n_nodes must be >= 0"),
        (2.0, np.zeros((0, 2), dtype=np.int64), TypeError, "n_nodes must be an integer"),
    ],
)
def test_graph_functions_reject_bad_edges(
    n_nodes: int, edges: np.ndarray, error: type, match: str
) -> None:
    for func in (
        graph.laplacian,
        graph.algebraic_connectivity,
        graph.connected_components,
        graph.is_connected,
    ):
        with pytest.raises(error, match=match):
            func(n_nodes, edges)
    with pytest.raises(error, match=match):
        graph.hops_from(0, n_nodes, edges)


HAND_GRAPHS = [
    *[(f"P{n}", n, path_edges(n), 2.0 * (1.0 - math.cos(math.pi / n))) for n in (2, 3, 7, 40)],
    *[(f"C{n}", n, cycle_edges(n), 2.0 * (1.0 - math.cos(2.0 * math.pi / n))) for n in (3, 8, 41)],
    *[(f"K{n}", n, complete_edges(n), float(n)) for n in (2, 5, 30)],
    *[(f"S{n}", n, star_edges(n), 1.0) for n in (3, 6, 50)],
]


@pytest.mark.parametrize("method", ["dense", "sparse"])
@pytest.mark.parametrize(
    ("name", "n_nodes", "edges", "expected"), HAND_GRAPHS, ids=[g[0] for g in HAND_GRAPHS]
)
def test_algebraic_connectivity_hand_computed(
    method: str, name: str, n_nodes: int, edges: np.ndarray, expected: float
) -> None:
    value = graph.algebraic_connectivity(n_nodes, edges, method=method)
    assert value == pytest.approx(expected, rel=0.0, abs=eig_tolerance(n_nodes, edges))


def test_algebraic_connectivity_disconnected_is_zero_without_eigensolve(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    def fail(*args: object, **kwargs: object) -> None:
        raise AssertionError("eigen-solver called on a disconnected graph")

    monkeypatch.setattr(np.linalg, "eigvalsh", fail)
    monkeypatch.setattr(scipy.sparse.linalg, "eigsh", fail)
    two_triangles = np.array([[0, 1], [1, 2], [0, 2], [3, 4], [4, 5], [3, 5]])
    for method in ("dense", "sparse", "auto"):
        assert graph.algebraic_connectivity(6, two_triangles, method=method) == 0.0
    # An isolated node disconnects too.
    assert graph.algebraic_connectivity(4, path_edges(3)) == 0.0


def test_algebraic_connectivity_tiny_graphs_are_zero() -> None:
    assert graph.algebraic_connectivity(1, np.zeros((0, 2), dtype=np.int64)) == 0.0
    assert graph.algebraic_connectivity(0, np.zeros((0, 2), dtype=np.int64)) == 0.0


def test_algebraic_connectivity_dense_and_sparse_agree_on_large_geometric_graph() -> None:
    rng = np.random.default_rng(11)
    n = 2000
    _, edges = random_geometric_graph(rng, n, mean_degree=12.0)
    assert graph.is_connected(n, edges)
    dense = graph.algebraic_connectivity(n, edges, method="dense")
    sparse = graph.algebraic_connectivity(n, edges, method="sparse")
    assert graph.algebraic_connectivity(n, edges) == sparse  # auto picks sparse at this size
    assert dense > 0.0
    assert sparse == pytest.approx(dense, rel=0.0, abs=eig_tolerance(n, edges))


def test_algebraic_connectivity_is_deterministic_and_leaves_global_rng_alone() -> None:
    rng = np.random.default_rng(5)
    n = graph.DENSE_EIG_MAX_NODES + 50
    _, edges = random_geometric_graph(rng, n, mean_degree=20.0)
    assert graph.is_connected(n, edges)
    # Reading the legacy global state is the point: the solver must not draw from it.
    state = np.random.get_state()  # noqa: NPY002
    first = graph.algebraic_connectivity(n, edges)
    second = graph.algebraic_connectivity(n, edges)
    after = np.random.get_state()  # noqa: NPY002
    assert first == second
    assert state[0] == after[0] and np.array_equal(state[1], after[1]) and state[2:] == after[2:]


# ----------------------------------------------------------------------------------------------
# Components, connectivity, hops
# ----------------------------------------------------------------------------------------------


def test_connected_components_hand_case_has_canonical_labels() -> None:
    # Components {0, 3}, {1, 2, 5}, {4}: labels follow each component's smallest node.
    edges = np.array([[5, 2], [3, 0], [1, 5]])
    count, labels = graph.connected_components(6, edges)
    assert count == 3
    assert labels.dtype == np.int64
    np.testing.assert_array_equal(labels, [0, 1, 1, 0, 2, 1])
    assert graph.connected_components(0, np.zeros((0, 2), dtype=np.int64))[0] == 0


def test_is_connected_whole_graph_and_induced_subgraph() -> None:
    # Robots 0, 1 talk only through relay 2: connected as a whole, not among robots alone.
    edges = np.array([[0, 2], [1, 2]])
    assert graph.is_connected(3, edges)
    assert not graph.is_connected(3, edges, nodes=np.arange(2))
    assert graph.is_connected(3, edges, nodes=np.array([2, 0]))
    assert graph.is_connected(3, edges, nodes=np.array([1]))
    assert graph.is_connected(3, edges, nodes=np.zeros(0, dtype=np.int64))
    assert not graph.is_connected(3, np.array([[0, 1]]))
    assert graph.is_connected(1, np.zeros((0, 2), dtype=np.int64))


@pytest.mark.parametrize(
    ("nodes", "error", "match"),
    [
        (np.array([0, 3]), ValueError, r"nodes must index nodes in \[0, 3\)"),
        (np.array([0, 0]), ValueError, "nodes must be distinct"),
        (np.array([[0, 1]]), ValueError, "nodes must be a 1-D array"),
        (np.array([0.0, 1.0]), TypeError, "integer node indices"),
    ],
)
def test_is_connected_rejects_bad_nodes(nodes: np.ndarray, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        graph.is_connected(3, np.array([[0, 1]]), nodes=nodes)


def test_hops_on_path_and_unreachable_nodes() -> None:
    hops = graph.hops_from(2, 7, path_edges(5))
    assert hops.dtype == np.int64
    np.testing.assert_array_equal(hops, [2, 1, 0, 1, 2, -1, -1])


def test_hops_case1_from_base_station_match_section_6_1() -> None:
    edges = graph.node_edges(CASE1_ROBOTS, CASE1_RELAYS, CASE1_RANGES, CASE1_D2)
    hops = graph.hops_from(CASE1_BASE_NODE, 6, edges)
    # Section 6.1: agent 3 talks to the BS directly, agents 2 and 4 need two hops, agent 1 three
    # and the operator four.
    np.testing.assert_array_equal(hops, [3, 2, 1, 2, 0, 4])
    assert hops[CASE1_OPERATOR_NODE] == 4


@pytest.mark.parametrize(
    ("source", "error"), [(-1, ValueError), (4, ValueError), (1.0, TypeError), (True, TypeError)]
)
def test_hops_rejects_bad_source(source: object, error: type) -> None:
    with pytest.raises(error, match="source must be"):
        graph.hops_from(source, 4, path_edges(4))  # type: ignore[arg-type]


def test_relabelling_permutes_hops_and_components_and_keeps_lambda2() -> None:
    rng = np.random.default_rng(13)
    n_robots = 60
    robots = rng.uniform(0.0, 4.5, size=(n_robots, 2))
    relays = np.array([[-1.0, 2.0], [5.5, 2.0]])
    edges = graph.node_edges(robots, relays, np.array([2.0, 1.5]), 1.0)
    n = n_robots + relays.shape[0]
    perm = rng.permutation(n)  # old node i becomes new node perm[i]
    new_edges = perm[edges]
    source = n_robots  # a relay

    old_hops = graph.hops_from(source, n, edges)
    new_hops = graph.hops_from(int(perm[source]), n, new_edges)
    np.testing.assert_array_equal(new_hops[perm], old_hops)

    old_count, old_labels = graph.connected_components(n, edges)
    new_count, new_labels = graph.connected_components(n, new_edges)
    assert new_count == old_count
    assert same_partition(new_labels[perm], old_labels)

    # lambda_2 of the largest component, so the test exercises a non-zero value.
    biggest = np.flatnonzero(old_labels == np.argmax(np.bincount(old_labels)))
    assert biggest.shape[0] > n // 2
    keep = np.isin(edges, biggest).all(axis=1)
    index = np.full(n, -1)
    index[biggest] = np.arange(biggest.shape[0])
    sub_edges = index[edges[keep]]
    sub_perm = rng.permutation(biggest.shape[0])
    tol = eig_tolerance(biggest.shape[0], sub_edges)
    for method in ("dense", "sparse"):
        base = graph.algebraic_connectivity(biggest.shape[0], sub_edges, method=method)
        moved = graph.algebraic_connectivity(biggest.shape[0], sub_perm[sub_edges], method=method)
        assert base > 0.0
        assert moved == pytest.approx(base, rel=0.0, abs=tol)


# ----------------------------------------------------------------------------------------------
# Convex hull area (coverage)
# ----------------------------------------------------------------------------------------------


def test_convex_hull_area_hand_cases() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]])
    assert graph.convex_hull_area(square) == pytest.approx(1.0, rel=1e-12)
    triangle = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]])
    assert graph.convex_hull_area(triangle) == pytest.approx(0.5 * 4.0 * 3.0, rel=1e-12)


def test_convex_hull_area_degenerate_cases_are_zero() -> None:
    collinear = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])
    assert graph.convex_hull_area(collinear) == 0.0
    assert graph.convex_hull_area(np.ones((5, 2))) == 0.0
    assert graph.convex_hull_area(np.array([[0.0, 0.0], [1.0, 0.0]])) == 0.0
    assert graph.convex_hull_area(np.zeros((0, 2))) == 0.0


def naive_hull_area(points: np.ndarray) -> float:
    """Andrew's monotone chain hull, then the shoelace formula; plain Python oracle."""
    pts = sorted(set(map(tuple, points.tolist())))
    if len(pts) < 3:
        return 0.0

    def cross(o: tuple, a: tuple, b: tuple) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(sequence: list) -> list:
        chain: list = []
        for p in sequence:
            while len(chain) >= 2 and cross(chain[-2], chain[-1], p) <= 0.0:
                chain.pop()
            chain.append(p)
        return chain[:-1]

    hull = half(pts) + half(pts[::-1])
    twice_area = sum(
        hull[k][0] * hull[(k + 1) % len(hull)][1] - hull[(k + 1) % len(hull)][0] * hull[k][1]
        for k in range(len(hull))
    )
    return abs(twice_area) / 2.0


# Round-off allowance for hull areas of points within [-4, 4]^2: each shoelace term is at most
# 2 * 4 * 4 = 32 m^2 with relative error ~eps, over at most 12 vertices; 1e-12 m^2 leaves a wide
# margin while staying far below any area a real configuration has.
HULL_AREA_ATOL = 1e-12  # m^2


@settings(max_examples=100, deadline=None)
@given(hnp.arrays(np.float64, st.tuples(st.integers(0, 12), st.just(2)), elements=coordinate))
def test_convex_hull_area_matches_naive_oracle(points: np.ndarray) -> None:
    area = graph.convex_hull_area(points)
    assert area == pytest.approx(naive_hull_area(points), rel=1e-12, abs=HULL_AREA_ATOL)


def test_convex_hull_area_rejects_bad_shape() -> None:
    with pytest.raises(ValueError, match="points must have shape"):
        graph.convex_hull_area(np.zeros((4, 3)))


def test_helpers_enumerate_all_pairs() -> None:
    # Guard the oracle helpers themselves.
    assert len(complete_edges(5)) == len(list(itertools.combinations(range(5), 2)))
    np.testing.assert_array_equal(cycle_edges(3), [[0, 1], [1, 2], [2, 0]])


# ----------------------------------------------------------------------------------------------
# Batched connectivity: components, relays reached, pieces cut off (hand-built graphs)
# ----------------------------------------------------------------------------------------------

EMPTY_SLOT = -1


def slot_table(rows: list[list[int]], k: int) -> tuple[np.ndarray, np.ndarray]:
    """(1, N, k) ids and valid flags of a neighbour table given as each robot's neighbour list."""
    ids = np.full((1, len(rows), k), EMPTY_SLOT)
    for i, row in enumerate(rows):
        ids[0, i, : len(row)] = row
    return ids, ids >= 0


def labels_of(
    rows: list[list[int]],
    n_relays: int = 0,
    working: list[bool] | None = None,
    relay_pairs: tuple[tuple[int, int], ...] = (),
) -> np.ndarray:
    """Labels of one copy whose robots list ``rows`` as neighbours (4 slots each)."""
    ids, valid = slot_table(rows, k=4)
    alive = np.ones((1, len(rows)), bool) if working is None else np.array([working])
    linked = np.zeros((1, n_relays, n_relays), bool)
    for a, b in relay_pairs:
        linked[0, a, b] = linked[0, b, a] = True
    return net.batch_component_labels(ids, valid, alive, linked)[0]


def labels_of_k(rows: list[list[int]], k: int) -> np.ndarray:
    """Labels of one copy without relays, every robot working, ``k`` slots per robot."""
    ids, valid = slot_table(rows, k)
    return net.batch_component_labels(
        ids, valid, np.ones((1, len(rows)), bool), np.zeros((1, 0, 0), bool)
    )[0]


def test_relay_links_follow_the_stronger_radio() -> None:
    # Case 1: base (5 m) and operator (1.75 m) 6.68 m apart are not linked; 4.9 m apart they are.
    np.testing.assert_array_equal(
        net.relay_links(CASE1_RELAYS[None], CASE1_RANGES)[0], np.zeros((2, 2), bool)
    )
    near = np.array([[[0.0, 0.0], [4.9, 0.0]]])
    np.testing.assert_array_equal(
        net.relay_links(near, CASE1_RANGES)[0], [[False, True], [True, False]]
    )


def test_labels_are_the_smallest_node_of_each_component() -> None:
    # Path 0-1-2, robot 3 alone, relay 4 heard by robot 2: two components {0, 1, 2, 4}, {3}.
    labels = labels_of([[1], [0, 2], [1, 4], []], n_relays=1)
    np.testing.assert_array_equal(labels, [0, 0, 0, 3, 0])
    assert net.component_count(labels[None])[0] == 2
    assert net.relays_reachable(labels[None], 4)[0] == 1.0


def test_a_failed_robot_relays_nothing() -> None:
    # The same path with robot 1 failed: {0}, {2, relay 4}, {3}; robot 1 is in no component.
    labels = labels_of([[1], [0, 2], [1, 4], []], n_relays=1, working=[True, False, True, True])
    np.testing.assert_array_equal(labels, [0, net.NOT_IN_NETWORK, 2, 3, 2])
    assert net.component_count(labels[None])[0] == 3


def test_a_link_listed_by_one_end_only_still_joins() -> None:
    np.testing.assert_array_equal(labels_of([[2], [], []]), [0, 1, 0])


def test_relays_linked_only_to_each_other_are_not_reachable() -> None:
    # Robots 0-1; relays 2 and 3 hear each other but no robot: 2 components, no relay reached.
    labels = labels_of([[1], [0]], n_relays=2, relay_pairs=((0, 1),))
    np.testing.assert_array_equal(labels, [0, 0, 2, 2])
    assert net.component_count(labels[None])[0] == 2
    assert net.relays_reachable(labels[None], 2)[0] == 0.0
    # One of the two relays heard by robot 1: both are reached (through each other).
    labels = labels_of([[1], [0, 2]], n_relays=2, relay_pairs=((0, 1),))
    assert net.relays_reachable(labels[None], 2)[0] == 1.0


def test_relays_reachable_is_a_share_and_vacuous_without_relays() -> None:
    labels = labels_of([[1, 2], [0]], n_relays=2)  # relay 2 heard, relay 3 not
    assert net.relays_reachable(labels[None], 2)[0] == 0.5
    assert net.relays_reachable(labels_of([[1], [0]])[None], 2)[0] == 1.0


def test_labels_of_a_long_chain_in_any_numbering() -> None:
    # A chain of 40 whose ids are shuffled: one component, labelled 0.
    order = np.random.default_rng(3).permutation(40)
    rows: list[list[int]] = [[] for _ in range(40)]
    for a, b in zip(order[:-1], order[1:], strict=True):
        rows[a].append(int(b))
        rows[b].append(int(a))
    np.testing.assert_array_equal(labels_of_k(rows, 2), np.zeros(40, np.int64))


def test_copies_are_solved_independently_and_extra_edges_join() -> None:
    ids = np.full((2, 3, 2), EMPTY_SLOT)
    ids[0, 0, 0], ids[0, 1, 0] = 1, 0  # copy 0: 0-1, 2 alone
    ids[1, 1, 0], ids[1, 2, 0] = 2, 1  # copy 1: 1-2, 0 alone
    alive = np.ones((2, 3), bool)
    no_relays = np.zeros((2, 0, 0), bool)
    labels = net.batch_component_labels(ids, ids >= 0, alive, no_relays)
    np.testing.assert_array_equal(labels, [[0, 0, 2], [0, 1, 1]])
    joined = net.batch_component_labels(
        ids, ids >= 0, alive, no_relays, extra_edges=np.array([[1, 0, 2]])
    )
    np.testing.assert_array_equal(joined, [[0, 0, 2], [0, 0, 0]])


@given(
    robots=hnp.arrays(np.float64, st.tuples(st.integers(1, 12), st.just(2)),
                      elements=st.floats(0.0, 3.0)),
    relays=hnp.arrays(np.float64, st.tuples(st.integers(0, 2), st.just(2)),
                      elements=st.floats(-2.0, 5.0)),
    dead=st.integers(0, 2 ** 12 - 1),
)
@settings(max_examples=60, deadline=None)
def test_labels_match_the_components_of_node_edges(
    robots: np.ndarray, relays: np.ndarray, dead: int
) -> None:
    n, r = robots.shape[0], relays.shape[0]
    ranges = np.linspace(1.5, 4.0, r)
    working = np.array([(dead >> i) & 1 == 0 for i in range(n)])
    edges = graph.node_edges(robots, relays, ranges, CASE1_D2)
    # Each robot's full neighbour list as its table (every slot it needs).
    rows: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges.tolist():
        if a < n:
            rows[a].append(b)
        if b < n:
            rows[b].append(a)
    ids, valid = slot_table(rows, k=max(1, n + r))
    labels = net.batch_component_labels(
        ids, valid, working[None], net.relay_links(relays[None], ranges)
    )[0]
    keep = np.concatenate([working, np.ones(r, bool)])
    kept = edges[keep[edges[:, 0]] & keep[edges[:, 1]]]
    _, oracle = graph.connected_components(n + r, kept)
    smallest = {}
    for node, label in enumerate(oracle.tolist()):
        smallest.setdefault(label, node)
    want = [smallest[label] if keep[i] else net.NOT_IN_NETWORK for i, label in enumerate(oracle)]
    np.testing.assert_array_equal(labels, want)


def test_cut_events_count_the_pieces_cut_off() -> None:
    one = np.array([[0, 0, 0, 0]])
    # Nothing changes, or two components merge: no event.
    assert net.cut_events(one, one, 4)[0] == 0
    assert net.cut_events(np.array([[0, 0, 2, 2]]), one, 4)[0] == 0
    # Robot 3 cut off: one event; split in three: two events.
    assert net.cut_events(one, np.array([[0, 0, 0, 3]]), 4)[0] == 1
    assert net.cut_events(one, np.array([[0, 0, 2, 3]]), 4)[0] == 2
    # Two components each split once in the same step: two events.
    assert net.cut_events(np.array([[0, 0, 2, 2]]), np.array([[0, 1, 2, 3]]), 4)[0] == 2


def test_cut_events_follow_reachable_relays_only() -> None:
    # Robots 0-2, relays 3 and 4 (nodes >= 3). Relay 4 reached, then lost: one event.
    assert net.cut_events(np.array([[0, 0, 0, 3, 0]]), np.array([[0, 0, 0, 3, 4]]), 3)[0] == 1
    # A relay that was never reached is not followed, whatever becomes of it.
    assert net.cut_events(np.array([[0, 0, 0, 3, 3]]), np.array([[0, 0, 0, 3, 4]]), 3)[0] == 0


def test_cut_events_leave_out_failed_robots_but_count_the_split_they_cause() -> None:
    failed = net.NOT_IN_NETWORK
    # Robot 1 of the path 0-1-2 fails: 0 and 2 are cut apart (one event), 1 itself counts none.
    assert net.cut_events(np.array([[0, 0, 0]]), np.array([[0, failed, 2]]), 3)[0] == 1
    # A leaf fails: the rest stays together, no event.
    assert net.cut_events(np.array([[0, 0, 0]]), np.array([[0, 0, failed]]), 3)[0] == 0


def test_batched_connectivity_errors_name_the_argument() -> None:
    ids, valid = slot_table([[1], [0]], k=2)
    with pytest.raises(ValueError, match="working must have shape"):
        net.batch_component_labels(ids, valid, np.ones((1, 3), bool), np.zeros((1, 0, 0)))
    with pytest.raises(ValueError, match="ids must index nodes"):
        net.batch_component_labels(ids + 5, valid, np.ones((1, 2), bool), np.zeros((1, 0, 0)))
    with pytest.raises(ValueError, match="previous and labels"):
        net.cut_events(np.zeros((1, 3)), np.zeros((1, 4)), 3)
