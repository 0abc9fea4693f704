"""Communication graph construction and the graph metrics whose cost is superlinear.

Pure functions on explicit arrays for one environment copy (no batch dimension): the batched
pipeline calls them per batch element, on demand, because their cost grows faster than the
number of nodes (pair search, eigen-solves, BFS, convex hull).

Node indexing follows ``docs/architecture.md``: robots are nodes ``0 .. N-1`` and relays (static
base station, human operator; Section 6.1) are nodes ``N .. N+R-1``. Links:

* robot-robot iff ``beta_ij <= d2**2`` (the ``d2``-proximity graph, Eq. 2.2 and Section 2.2);
* relay ``r`` - robot iff their distance is ``<= range_r``;
* relay ``a`` - relay ``b`` iff their distance is ``<= max(range_a, range_b)``.

Every distance test compares the squared distance ``dx * dx + dy * dy`` (one formula, computed
the same way on every path) against the squared threshold ``d * d``, so that ties at the boundary
are decided identically whichever code path runs. The threshold is squared by multiplication, not
with Python's ``d ** 2``: CPython's float power goes through C ``pow``, which is not always
correctly rounded (about 1 value in 1000 differs from ``d * d`` by one ulp), whereas ``d * d``
and numpy's array ``** 2`` are.

Edge arrays are ``(E, 2)`` integer arrays of undirected edges. The functions that consume them
(`laplacian`, `algebraic_connectivity`, `connected_components`, `is_connected`, `hops_from`)
treat them as a set: either orientation is accepted and duplicates are merged, so the graph is
always simple and unweighted; self-loops are rejected.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import scipy.sparse.linalg
from scipy.spatial import ConvexHull, QhullError, cKDTree

DENSE_PAIRS_MAX_ROBOTS: int = 24
"""Largest N whose robot-robot pairs :func:`node_edges` finds by testing all pairs (``"auto"``);
larger swarms use a k-d tree. The cross-over of the two paths at mean degree ~6, measured by hand
(no benchmark derives it yet): ``benchmarks/results/graph_thresholds.md``."""

DENSE_EIG_MAX_NODES: int = 200
"""Largest node count whose Fiedler value :func:`algebraic_connectivity` takes from a dense
``numpy.linalg.eigvalsh`` (``"auto"``); larger graphs use the sparse shift-invert ``eigsh``. The
cross-over on connected random geometric graphs at mean degree ~8, measured by hand (no benchmark
derives it yet): ``benchmarks/results/graph_thresholds.md``."""

KD_RADIUS_RELATIVE_SLACK: float = 1e-9
"""Relative inflation of the k-d tree's query radius. Its candidates are re-tested with the exact
``beta <= d2 * d2`` formula, so float rounding inside the tree (which need not evaluate the
distance in the same order) can never change a boundary decision; 1e-9 is many orders of
magnitude above double-precision rounding (~1e-16 relative)."""

SPARSE_EIG_SHIFT: float = 1e-6
"""Shift-invert pole of the sparse eigen-solve, in Laplacian eigenvalue units (the pole is at
``-SPARSE_EIG_SHIFT``). Any negative pole makes ``L - sigma I`` positive definite (L is positive
semi-definite), hence factorisable; a pole close to 0 separates the two wanted eigenvalues (0 and
lambda_2) from lambda_3 in the inverted spectrum, so ARPACK converges fast even on long paths,
where lambda_2 ~ pi^2 / n^2 is tiny. Chosen by hand on paths P_n:
``benchmarks/results/graph_thresholds.md``."""

# Number of Laplacian eigenpairs requested from ARPACK: the null pair (0, ones) and the Fiedler
# pair.
_SPARSE_EIG_COUNT: int = 2

# ARPACK needs strictly more nodes than requested eigenpairs; smaller graphs go to the dense path.
_SPARSE_EIG_MIN_NODES: int = _SPARSE_EIG_COUNT + 1

# Fixed seed of the ARPACK start vector so results are reproducible (ARPACK's own default start
# vector comes from hidden global state). A random start is (almost surely) not orthogonal to the
# Fiedler vector, unlike structured choices such as the all-ones vector.
_ARPACK_START_SEED: int = 20_150_601

_SPATIAL_DIMS: int = 2
_MIN_HULL_POINTS: int = 3

EdgeMethod = Literal["auto", "dense", "kdtree"]
EigMethod = Literal["auto", "dense", "sparse"]


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def _as_points(name: str, value: np.ndarray) -> np.ndarray:
    """Returns ``value`` as a finite float64 ``(M, 2)`` array or raises naming ``name``."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != _SPATIAL_DIMS:
        raise ValueError(
            f"{name} must have shape (M, {_SPATIAL_DIMS}) (one planar position per row), "
            f"got shape {arr.shape}."
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(
            f"{name} must be finite, got non-finite values at rows "
            f"{np.flatnonzero(~np.all(np.isfinite(arr), axis=1)).tolist()}."
        )
    return arr


def _as_node_count(n_nodes: int) -> int:
    """Returns ``n_nodes`` as a Python int >= 0 or raises."""
    if isinstance(n_nodes, bool) or not isinstance(n_nodes, (int, np.integer)):
        raise TypeError(f"n_nodes must be an integer, got {n_nodes!r} ({type(n_nodes).__name__}).")
    if n_nodes < 0:
        raise ValueError(f"n_nodes must be >= 0, got {n_nodes}.")
    return int(n_nodes)


def _as_edges(n_nodes: int, edges: np.ndarray) -> np.ndarray:
    """Returns ``edges`` as an int64 ``(E, 2)`` array of in-range, loop-free edges or raises."""
    arr = np.asarray(edges)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"edges must have shape (E, 2), got shape {arr.shape}.")
    if arr.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if not np.issubdtype(arr.dtype, np.integer):
        raise TypeError(f"edges must hold integer node indices, got dtype {arr.dtype}.")
    arr = arr.astype(np.int64, copy=False)
    bad = (arr < 0) | (arr >= n_nodes)
    if np.any(bad):
        row = int(np.flatnonzero(np.any(bad, axis=1))[0])
        raise ValueError(
            f"edges must index nodes in [0, {n_nodes}) (n_nodes={n_nodes}), got edge {row} = "
            f"{arr[row].tolist()}."
        )
    loops = arr[:, 0] == arr[:, 1]
    if np.any(loops):
        row = int(np.flatnonzero(loops)[0])
        raise ValueError(
            f"edges must not contain self-loops, got edge {row} = {arr[row].tolist()}."
        )
    return arr


def squared_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared distances between rows of ``a`` and ``b`` (broadcast), Eq. 2.2.

    The single formula every boundary test uses: ``dx * dx + dy * dy`` with ``d = b - a``.
    Negating ``d`` is exact, so the result is symmetric in ``a`` and ``b`` bit for bit.
    """
    diff = b - a
    return diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1]


# --------------------------------------------------------------------------------------------
# Graph construction
# --------------------------------------------------------------------------------------------


def _robot_pairs_dense(positions: np.ndarray, d2: float) -> np.ndarray:
    """All-pairs robot-robot edges ``(i < j)``, lexicographically sorted."""
    i, j = np.triu_indices(positions.shape[0], k=1)
    beta = squared_distances(positions[i], positions[j])
    keep = beta <= d2 * d2
    return np.stack([i[keep], j[keep]], axis=1).astype(np.int64, copy=False)


def _robot_pairs_kdtree(positions: np.ndarray, d2: float) -> np.ndarray:
    """k-d tree robot-robot edges ``(i < j)``, lexicographically sorted, exact ``beta`` test."""
    tree = cKDTree(positions)
    candidates = tree.query_pairs(d2 * (1.0 + KD_RADIUS_RELATIVE_SLACK), output_type="ndarray")
    candidates = candidates.astype(np.int64, copy=False).reshape(-1, 2)
    # query_pairs already returns i < j; sorting each row anyway keeps us independent of that.
    candidates = np.sort(candidates, axis=1)
    i, j = candidates[:, 0], candidates[:, 1]
    keep = squared_distances(positions[i], positions[j]) <= d2 * d2
    pairs = candidates[keep]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


def node_edges(
    robot_positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    d2: float | np.ndarray,
    *,
    method: EdgeMethod = "auto",
) -> np.ndarray:
    """Undirected edges of the communication graph over robots and relays.

    Nodes are robots ``0 .. N-1`` then relays ``N .. N+R-1``. Robot-robot links follow the
    ``d2``-proximity graph (``beta_ij <= d2**2``, Eq. 2.2); a relay links to any robot within its
    range and to another relay within the larger of the two ranges (Section 6.1: base station and
    human operator).

    Args:
        robot_positions: ``(N, 2)`` robot positions (m).
        relay_positions: ``(R, 2)`` relay positions (m) (``R`` may be 0).
        relay_ranges: ``(R,)`` relay communication ranges (m), ``>= 0``.
        d2: sensing radius (m), ``> 0``, or ``(N,)`` per-robot radii: robots i and j are then
            linked when ``beta_ij <= min(r_i, r_j)**2``.
        method: robot-robot pair search: ``"dense"`` (all pairs), ``"kdtree"``
            (``scipy.spatial.cKDTree``) or ``"auto"`` (dense up to `DENSE_PAIRS_MAX_ROBOTS`
            robots). All methods return identical arrays.

    Returns:
        ``(E, 2)`` int64 edges with ``i < j`` in every row, rows sorted lexicographically.

    Raises:
        ValueError: on badly shaped or non-finite positions, negative or non-finite ranges,
            non-positive ``d2`` or an unknown ``method``.
    """
    robots = _as_points("robot_positions", robot_positions)
    relays = _as_points("relay_positions", relay_positions)
    ranges = np.asarray(relay_ranges, dtype=np.float64)
    if ranges.shape != (relays.shape[0],):
        raise ValueError(
            f"relay_ranges must have shape ({relays.shape[0]},) (one range per relay), got "
            f"shape {ranges.shape}."
        )
    if not np.all(np.isfinite(ranges)) or np.any(ranges < 0.0):
        raise ValueError(f"relay_ranges must be finite and >= 0 m, got {ranges.tolist()}.")
    radii = np.asarray(d2, dtype=np.float64)
    if radii.ndim not in (0, 1) or (radii.ndim == 1 and radii.shape != (robots.shape[0],)):
        raise ValueError(
            f"d2 must be a radius or one radius per robot, shape ({robots.shape[0]},), got "
            f"shape {radii.shape}."
        )
    if not np.all(np.isfinite(radii)) or np.any(radii <= 0.0):
        raise ValueError(f"d2 must be a finite radius > 0 m, got {d2!r}.")
    if method not in ("auto", "dense", "kdtree"):
        raise ValueError(f"method must be 'auto', 'dense' or 'kdtree', got {method!r}.")

    n_robots = robots.shape[0]
    use_dense = method == "dense" or (method == "auto" and n_robots <= DENSE_PAIRS_MAX_ROBOTS)
    pair_search = _robot_pairs_dense if use_dense else _robot_pairs_kdtree
    if radii.ndim == 0:
        robot_pairs = pair_search(robots, float(radii))
    else:
        # Candidates within the largest radius, kept where the weaker robot reaches.
        robot_pairs = pair_search(robots, float(radii.max(initial=1.0)))
        i, j = robot_pairs[:, 0], robot_pairs[:, 1]
        reach = np.minimum(radii[i], radii[j])
        robot_pairs = robot_pairs[squared_distances(robots[i], robots[j]) <= reach * reach]
    if relays.shape[0] == 0:
        return robot_pairs

    # Relays are few (R ~ 2), so a dense (R, N + R) test is cheapest. Row r is relay node N + r;
    # relay columns keep only s > r so that each relay-relay pair appears once.
    nodes = np.concatenate([robots, relays], axis=0)
    beta = squared_distances(relays[:, None, :], nodes[None, :, :])
    n_relays = relays.shape[0]
    threshold = np.empty_like(beta)
    threshold[:, :n_robots] = ranges[:, None] * ranges[:, None]
    relay_relay_range = np.maximum(ranges[:, None], ranges[None, :])
    threshold[:, n_robots:] = relay_relay_range * relay_relay_range
    upper = np.zeros((n_relays, n_robots + n_relays), dtype=bool)
    upper[:, :n_robots] = True
    upper[:, n_robots:] = np.triu(np.ones((n_relays, n_relays), dtype=bool), k=1)
    rows, cols = np.nonzero((beta <= threshold) & upper)
    relay_nodes = rows.astype(np.int64) + n_robots
    cols = cols.astype(np.int64)
    relay_pairs = np.stack([np.minimum(cols, relay_nodes), np.maximum(cols, relay_nodes)], axis=1)

    edges = np.concatenate([robot_pairs, relay_pairs], axis=0)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    return edges[order]


# --------------------------------------------------------------------------------------------
# Graph matrices and metrics
# --------------------------------------------------------------------------------------------


def _adjacency(n_nodes: int, edges: np.ndarray) -> scipy.sparse.csr_matrix:
    """Symmetric 0/1 adjacency of validated edges (duplicates and orientation merged)."""
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    adjacency = scipy.sparse.csr_matrix(
        (np.ones(rows.shape[0], dtype=np.float64), (rows, cols)), shape=(n_nodes, n_nodes)
    )
    adjacency.sum_duplicates()
    # Duplicated input edges were summed above; the graph is unweighted, so every link weighs 1.
    adjacency.data[:] = 1.0
    return adjacency


def _laplacian_of(adjacency: scipy.sparse.csr_matrix) -> scipy.sparse.csr_matrix:
    """``L = D - A`` for a 0/1 adjacency."""
    degree = np.asarray(adjacency.sum(axis=1)).ravel()
    laplacian_matrix = scipy.sparse.csr_matrix(scipy.sparse.diags(degree) - adjacency)
    laplacian_matrix.sort_indices()
    return laplacian_matrix


def laplacian(n_nodes: int, edges: np.ndarray) -> scipy.sparse.csr_matrix:
    """Unweighted graph Laplacian ``L = D - A``.

    Args:
        n_nodes: number of nodes ``n``.
        edges: ``(E, 2)`` integer undirected edges (either orientation; duplicates merged).

    Returns:
        ``(n, n)`` float64 CSR Laplacian with sorted indices.

    Raises:
        ValueError, TypeError: on a bad node count or edges out of range / self-loops.
    """
    n = _as_node_count(n_nodes)
    return _laplacian_of(_adjacency(n, _as_edges(n, edges)))


def _fiedler_dense(laplacian_matrix: scipy.sparse.csr_matrix) -> float:
    """Second-smallest Laplacian eigenvalue via a full dense symmetric eigen-solve."""
    return float(np.linalg.eigvalsh(laplacian_matrix.toarray())[1])


def _fiedler_sparse(laplacian_matrix: scipy.sparse.csr_matrix) -> float:
    """Second-smallest Laplacian eigenvalue via ARPACK shift-invert about ``-SPARSE_EIG_SHIFT``.

    With the pole below the (non-negative) spectrum, the eigenvalues nearest to it are the
    smallest ones: 0 and lambda_2.
    """
    n = laplacian_matrix.shape[0]
    start = np.random.default_rng(_ARPACK_START_SEED).standard_normal(n)
    values = scipy.sparse.linalg.eigsh(
        laplacian_matrix.tocsc(),
        k=_SPARSE_EIG_COUNT,
        sigma=-SPARSE_EIG_SHIFT,
        which="LM",
        v0=start,
        return_eigenvectors=False,
    )
    return float(np.max(values))


def algebraic_connectivity(n_nodes: int, edges: np.ndarray, *, method: EigMethod = "auto") -> float:
    """Algebraic connectivity: the Fiedler value lambda_2 of the unweighted graph Laplacian.

    Conventions: 0.0 exactly for a disconnected graph (checked with connected components first,
    without eigen-solving) and for ``n_nodes < 2``, where lambda_2 does not exist.

    Accuracy: both paths are backward stable, so the absolute error is a small multiple of
    ``n * eps * 2 * max_degree`` (about 1e-10 for n = 2000 at degree 100). Round-off below zero is
    clipped to 0.0.

    Args:
        n_nodes: number of nodes ``n``.
        edges: ``(E, 2)`` integer undirected edges.
        method: ``"dense"`` (``numpy.linalg.eigvalsh``), ``"sparse"`` (ARPACK shift-invert; graphs
            with fewer than 3 nodes use the dense path) or ``"auto"`` (dense up to
            `DENSE_EIG_MAX_NODES` nodes).

    Returns:
        lambda_2 >= 0.

    Raises:
        ValueError, TypeError: on a bad node count, bad edges or an unknown ``method``.
    """
    n = _as_node_count(n_nodes)
    edge_array = _as_edges(n, edges)
    if method not in ("auto", "dense", "sparse"):
        raise ValueError(f"method must be 'auto', 'dense' or 'sparse', got {method!r}.")
    if n < 2:
        return 0.0
    adjacency = _adjacency(n, edge_array)
    n_components = scipy.sparse.csgraph.connected_components(
        adjacency, directed=False, return_labels=False
    )
    if n_components > 1:
        return 0.0
    laplacian_matrix = _laplacian_of(adjacency)
    use_dense = (
        method == "dense"
        or n < _SPARSE_EIG_MIN_NODES
        or (method == "auto" and n <= DENSE_EIG_MAX_NODES)
    )
    value = (_fiedler_dense if use_dense else _fiedler_sparse)(laplacian_matrix)
    return max(value, 0.0)


def connected_components(n_nodes: int, edges: np.ndarray) -> tuple[int, np.ndarray]:
    """Connected components of the undirected graph.

    Args:
        n_nodes: number of nodes ``n``.
        edges: ``(E, 2)`` integer undirected edges.

    Returns:
        ``(count, labels)``: the number of components and ``(n,)`` int64 component labels in
        ``0 .. count-1``, numbered in increasing order of each component's smallest node, so the
        labelling is canonical (independent of the solver's traversal order).

    Raises:
        ValueError, TypeError: on a bad node count or bad edges.
    """
    n = _as_node_count(n_nodes)
    edge_array = _as_edges(n, edges)
    if n == 0:
        return 0, np.zeros(0, dtype=np.int64)
    count, raw = scipy.sparse.csgraph.connected_components(
        _adjacency(n, edge_array), directed=False
    )
    # np.unique's first-occurrence indices give each raw label's smallest node; ranking those
    # renumbers components canonically.
    _, first_node, inverse = np.unique(raw, return_index=True, return_inverse=True)
    rank = np.empty(first_node.shape[0], dtype=np.int64)
    rank[np.argsort(first_node)] = np.arange(first_node.shape[0], dtype=np.int64)
    return int(count), rank[inverse.ravel()]


def is_connected(n_nodes: int, edges: np.ndarray, nodes: np.ndarray | None = None) -> bool:
    """Whether the graph, or the subgraph induced by ``nodes``, is connected.

    A graph with 0 or 1 nodes counts as connected (vacuously).

    Args:
        n_nodes: number of nodes ``n``.
        edges: ``(E, 2)`` integer undirected edges.
        nodes: optional 1-D array of distinct node indices (e.g. ``np.arange(N)`` for the robots
            only); edges with an endpoint outside it are ignored.

    Returns:
        True when every pair of (selected) nodes is joined by a path.

    Raises:
        ValueError, TypeError: on a bad node count, bad edges or bad ``nodes``.
    """
    n = _as_node_count(n_nodes)
    edge_array = _as_edges(n, edges)
    if nodes is None:
        return connected_components(n, edge_array)[0] <= 1
    selected = np.asarray(nodes)
    if selected.ndim != 1:
        raise ValueError(f"nodes must be a 1-D array of node indices, got shape {selected.shape}.")
    if selected.size == 0:
        return True
    if not np.issubdtype(selected.dtype, np.integer):
        raise TypeError(f"nodes must hold integer node indices, got dtype {selected.dtype}.")
    selected = selected.astype(np.int64, copy=False)
    if np.any((selected < 0) | (selected >= n)):
        raise ValueError(f"nodes must index nodes in [0, {n}), got {selected.tolist()}.")
    if np.unique(selected).shape[0] != selected.shape[0]:
        raise ValueError(f"nodes must be distinct, got {selected.tolist()}.")
    # Relabel the selection to 0 .. m-1; -1 marks nodes outside the induced subgraph.
    new_index = np.full(n, -1, dtype=np.int64)
    new_index[selected] = np.arange(selected.shape[0], dtype=np.int64)
    mapped = new_index[edge_array]
    inside = np.all(mapped >= 0, axis=1)
    return connected_components(selected.shape[0], mapped[inside])[0] <= 1


def hops_from(source: int, n_nodes: int, edges: np.ndarray) -> np.ndarray:
    """Breadth-first hop counts from ``source`` (Section 6.1: hops from the base station).

    Args:
        source: the source node index.
        n_nodes: number of nodes ``n``.
        edges: ``(E, 2)`` integer undirected edges.

    Returns:
        ``(n,)`` int64 hop counts: 0 at ``source``, -1 where unreachable.

    Raises:
        ValueError, TypeError: on a bad node count, bad edges or ``source`` out of range.
    """
    n = _as_node_count(n_nodes)
    edge_array = _as_edges(n, edges)
    if isinstance(source, bool) or not isinstance(source, (int, np.integer)):
        raise TypeError(f"source must be an integer node index, got {source!r}.")
    if not 0 <= source < n:
        raise ValueError(f"source must be a node index in [0, {n}), got {source}.")
    distances = scipy.sparse.csgraph.shortest_path(
        _adjacency(n, edge_array), directed=False, unweighted=True, indices=int(source)
    )
    reachable = np.isfinite(distances)
    hops = np.full(n, -1, dtype=np.int64)
    hops[reachable] = distances[reachable].astype(np.int64)
    return hops


def convex_hull_area(points: np.ndarray) -> float:
    """Area of the convex hull of ``points``: the ``coverage`` metric (m^2).

    The paper's objective is "a configuration maximizing the coverage of the environment"
    (abstract) and dispersion is credited with "increased area coverage" (Section 6.1); the hull of
    the robot positions measures the area the swarm spans, independently of sensor models.

    Args:
        points: ``(M, 2)`` positions (m).

    Returns:
        The hull area; 0.0 for fewer than 3 points or collinear / coincident points (where Qhull
        cannot build a 2-D hull).

    Raises:
        ValueError: on badly shaped or non-finite points.
    """
    arr = _as_points("points", points)
    if arr.shape[0] < _MIN_HULL_POINTS:
        return 0.0
    try:
        hull = ConvexHull(arr)
    except QhullError:
        return 0.0
    # In 2-D Qhull's "volume" is the enclosed area.
    return float(hull.volume)
