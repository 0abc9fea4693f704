"""Neighbour tables by a spatial index for large swarms, and the dispatcher that picks a path.

:func:`neighbor_table_kdtree` returns exactly the table of the dense
:func:`swarm_env.geometry.neighbor_table` (same ids in the same closest-first order, ties by node
id, bit-identical floats) in O(N log N + N deg) time and O(N deg) memory per copy instead of
O(N^2): robot pairs within ``d2`` come from ``scipy.spatial.cKDTree.query_pairs`` and every
value is then recomputed from the positions with the dense path's formulas, so the tree only
proposes candidates and never decides a boundary case. Relays are few (R ~ 2) and are handled
densely. :func:`neighbor_table_auto` switches between the two paths at the cross-over that
``benchmarks/run.py`` measures (its ``bench_crossover``; the timings are in
``benchmarks/results/results.md``, "Neighbour tables: dense vs k-d tree").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from swarm_env.geometry import (
    EMPTY,
    NeighborTable,
    Radius,
    neighbor_table,
    node_positions,
    pair_radius_sq,
)

KDTREE_MIN_ROBOTS_BY_BATCH: tuple[tuple[int, int], ...] = (
    (1, 72),
    (2, 56),
    (4, 48),
    (8, 40),
    (16, 32),
    (32, 28),
)
"""(copies B from, robots N from) at which :func:`neighbor_table_auto` takes the k-d tree path.

Each row is the smallest N at which the tree path is faster at that many copies (medians per
copy on ``random_cluster`` starts at K = 8). ``benchmarks/run.py``'s ``bench_crossover`` derives
the B = 1 row (its timings are in ``benchmarks/results/results.md``); it does not sweep B, so the
rows for B > 1 come from the same measurement at that many copies, run by hand. The tree's fixed
cost per call is shared by the copies, while the dense (B, N, N + R) arrays fall out of cache as
B grows, so the cross-over falls with B and then settles."""

KD_RADIUS_RELATIVE_SLACK: float = 1e-9
"""Relative inflation of every radius handed to the tree. Its candidates are re-tested with the
dense path's exact ``beta <= d2 * d2``, so a tree that rounds its own distances differently
(about 1e-16 relative) can only propose extra candidates, never lose one."""

_NEAREST_QUERY_K: int = 2
"""k of the nearest-robot query: the point itself and its nearest other robot."""


def _robot_pairs(tree: cKDTree, d2: float) -> np.ndarray:
    """(E, 2) int64 unordered candidate robot pairs ``i < j`` with distance about ``<= d2``."""
    pairs = tree.query_pairs(d2 * (1.0 + KD_RADIUS_RELATIVE_SLACK), output_type="ndarray")
    return pairs.astype(np.int64, copy=False).reshape(-1, 2)


def _isolated_nearest_beta(tree: cKDTree, points: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Exact squared distance from each robot in ``rows`` to its nearest other robot.

    Used only for robots with no robot within ``d2`` (rare in a connected swarm). The tree's own
    nearest distance fixes a search radius; every robot within it (inflated by the slack) is
    re-measured with the exact formula, so a near-tie the tree resolves by its own rounding
    cannot change the result.
    """
    query = points[rows]
    dist, _ = tree.query(query, k=_NEAREST_QUERY_K)
    radius = dist[:, _NEAREST_QUERY_K - 1] * (1.0 + KD_RADIUS_RELATIVE_SLACK)
    found = tree.query_ball_point(query, radius)
    counts = tree.query_ball_point(query, radius, return_length=True)
    others = np.concatenate(found).astype(np.int64)
    owner = np.repeat(rows, counts)
    diff = points[others] - points[owner]
    beta = np.einsum("...k,...k->...", diff, diff)
    beta = np.where(others == owner, np.inf, beta)
    out = np.full(rows.shape[0], np.inf)
    np.minimum.at(out, np.repeat(np.arange(rows.shape[0]), counts), beta)
    return out


@dataclass(frozen=True)
class _Entries:
    """Every (robot row, node) pair in range, in (row, node id) order: the dense path's columns.

    Rows are flat, ``b * N + i``; node ids are the copy's own, robots then relays.
    """

    rows: np.ndarray  # (M,) int64 flat robot row
    cols: np.ndarray  # (M,) int64 node id
    q: np.ndarray  # (M, 2) q_node - q_robot (m)
    beta: np.ndarray  # (M,) squared distance (m^2)
    is_robot: np.ndarray  # (M,) bool, the node is a robot


def _entries_in_range(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    d2: Radius,
    trees: list[cKDTree],
) -> _Entries:
    """The tree's candidates plus every relay in range, re-tested by the dense path's formulas."""
    batch, n, _ = positions.shape
    nodes = node_positions(positions, relay_positions)  # (B, N + R, 2)
    n_nodes = nodes.shape[1]
    # Candidates as sorted keys row * (N + R) + node id: one integer sort puts them in
    # (row, node id) order.
    keys = []
    shared = np.ndim(d2) == 0
    for b, tree in enumerate(trees):
        pairs = _robot_pairs(tree, d2 if shared else float(d2[b].max())) + b * n
        keys.append(pairs[:, 0] * n_nodes + (pairs[:, 1] - b * n))
        keys.append(pairs[:, 1] * n_nodes + (pairs[:, 0] - b * n))
    # Relays: a dense (B, N, R) test, R being small; the same formulas as the dense path.
    relay_q = relay_positions[:, None, :, :] - positions[:, :, None, :]
    relay_beta = np.einsum("...k,...k->...", relay_q, relay_q)
    rb, ri, rr = np.nonzero(relay_beta <= np.asarray(relay_ranges, float) ** 2)
    keys.append((rb * n + ri) * n_nodes + n + rr)
    key = np.sort(np.concatenate(keys))
    rows, cols = key // n_nodes, key % n_nodes

    q = nodes[rows // n, cols] - positions.reshape(-1, 2)[rows]
    beta = np.einsum("...k,...k->...", q, q)
    is_robot = cols < n
    # Relay columns are clamped to a robot id: their entries are kept whatever the radius.
    radius_sq = pair_radius_sq(d2, rows // n, rows % n, np.minimum(cols, n - 1))
    keep = ~is_robot | (beta <= radius_sq)
    return _Entries(rows[keep], cols[keep], q[keep], beta[keep], is_robot[keep])


def _padded(entries: _Entries, n_in_range: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each row's entries in node-id order, padded to the widest row.

    Returns:
        (B * N, W) squared distances, inf in the padding; (B * N, W) int64 entry indices; and
        (M,) int64 column of each entry.
    """
    n_rows = n_in_range.shape[0]
    width = max(int(n_in_range.max(initial=0)), 1)
    start = np.cumsum(n_in_range) - n_in_range
    column = np.arange(entries.rows.shape[0]) - start[entries.rows]
    padded_beta = np.full((n_rows, width), np.inf)
    padded_beta[entries.rows, column] = entries.beta
    padded_index = np.zeros((n_rows, width), dtype=np.int64)
    padded_index[entries.rows, column] = np.arange(entries.rows.shape[0])
    return padded_beta, padded_index, column


def _closest_first(
    entries: _Entries, padded_beta: np.ndarray, padded_index: np.ndarray, k_slots: int
) -> dict[str, np.ndarray]:
    """The (B * N, K) slot fields of the table: a stable sort by beta of the node-id-ordered rows
    gives closest first with ties by node id, as in the dense path."""
    n_rows, width = padded_beta.shape
    k = min(k_slots, width) if entries.rows.size else 0  # no candidate anywhere: every slot empty
    order = np.argsort(padded_beta, axis=-1, kind="stable")[:, :k]
    valid_k = np.take_along_axis(padded_beta, order, axis=-1) < np.inf
    pick = np.take_along_axis(padded_index, order, axis=-1)

    valid = np.zeros((n_rows, k_slots), dtype=bool)
    valid[:, :k] = valid_k
    ids = np.full((n_rows, k_slots), EMPTY, dtype=np.int64)
    ids[:, :k] = np.where(valid_k, entries.cols[pick], EMPTY)
    rel = np.zeros((n_rows, k_slots, 2))
    rel[:, :k] = np.where(valid_k[..., None], entries.q[pick], 0.0)
    beta = np.zeros((n_rows, k_slots))
    beta[:, :k] = np.where(valid_k, entries.beta[pick], 0.0)
    is_relay = np.zeros((n_rows, k_slots), dtype=bool)
    is_relay[:, :k] = valid_k & ~entries.is_robot[pick]
    return {"ids": ids, "rel": rel, "beta": beta, "valid": valid, "is_relay": is_relay}


def _nearest(
    entries: _Entries,
    padded_beta: np.ndarray,
    column: np.ndarray,
    degree: np.ndarray,
    positions: np.ndarray,
    trees: list[cKDTree],
    shared_radius: bool = True,
) -> np.ndarray:
    """(B * N,) distance from each robot to its closest other robot (m), inf when N == 1.

    With one shared radius, robots beyond d2 are farther than any robot within it, so a row's
    nearest robot is its closest robot entry whenever it has one; isolated robots ask the tree.
    With per-robot radii a closer robot may be out of a pair's reach, so every robot asks.
    """
    n = positions.shape[1]
    robot_beta = padded_beta.copy()
    relay = ~entries.is_robot
    robot_beta[entries.rows[relay], column[relay]] = np.inf
    nearest_beta = robot_beta.min(axis=-1)
    if n == 1:
        return nearest_beta
    isolated = np.flatnonzero(degree == 0) if shared_radius else np.arange(degree.shape[0])
    for b in np.unique(isolated // n):
        here = isolated[isolated // n == b]
        nearest_beta[here] = _isolated_nearest_beta(trees[b], positions[b], here - b * n)
    return np.sqrt(nearest_beta)


def neighbor_table_kdtree(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    d2: Radius,
    max_neighbors: int,
) -> NeighborTable:
    """Neighbour tables through a k-d tree per copy, identical to the dense path.

    Args:
        positions: (B, N, 2) robot positions (m).
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay communication ranges (m).
        d2: sensing radius (m) or (B, N) per-robot radii (:data:`swarm_env.geometry.Radius`).
        max_neighbors: slots K per robot.

    Returns:
        The :class:`swarm_env.geometry.NeighborTable`, equal (``np.array_equal`` on every field,
        same dtypes) to :func:`swarm_env.geometry.neighbor_table`'s.
    """
    positions = np.asarray(positions, dtype=float)
    relay_positions = np.asarray(relay_positions, dtype=float)
    batch, n, _ = positions.shape
    trees = [cKDTree(positions[b]) for b in range(batch)]
    entries = _entries_in_range(positions, relay_positions, relay_ranges, d2, trees)
    n_in_range = np.bincount(entries.rows, minlength=batch * n)
    degree = np.bincount(entries.rows[entries.is_robot], minlength=batch * n)
    padded_beta, padded_index, column = _padded(entries, n_in_range)
    slots = _closest_first(entries, padded_beta, padded_index, max_neighbors)
    nearest = _nearest(
        entries, padded_beta, column, degree, positions, trees, np.ndim(d2) == 0
    )
    shape = (batch, n, max_neighbors)
    return NeighborTable(
        ids=slots["ids"].reshape(shape),
        rel=slots["rel"].reshape(shape + (2,)),
        beta=slots["beta"].reshape(shape),
        valid=slots["valid"].reshape(shape),
        is_relay=slots["is_relay"].reshape(shape),
        degree=degree.astype(np.int64).reshape(batch, n),
        n_in_range=n_in_range.astype(np.int64).reshape(batch, n),
        nearest=nearest.reshape(batch, n),
    )


def kdtree_min_robots(batch: int) -> int:
    """Smallest N for which the k-d tree path is faster at B = ``batch`` copies."""
    return next(n for b, n in reversed(KDTREE_MIN_ROBOTS_BY_BATCH) if batch >= b)


def neighbor_table_auto(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    d2: Radius,
    max_neighbors: int,
) -> NeighborTable:
    """Neighbour tables by the faster path: dense for few robots, else k-d tree.

    The switch is at :func:`kdtree_min_robots` (measured). Both paths return identical tables;
    the choice only changes speed and memory (the dense path allocates (B, N, N + R, 2) arrays).
    """
    batch, n = positions.shape[:2]
    if n < kdtree_min_robots(batch):
        return neighbor_table(positions, relay_positions, relay_ranges, d2, max_neighbors)
    return neighbor_table_kdtree(positions, relay_positions, relay_ranges, d2, max_neighbors)
