"""The paper's formation metrics as pure functions of the neighbour tables (Section 6).

Per-step metrics here cost O(N K^2), like the tables. The graph metrics whose exact cost is
superlinear (algebraic connectivity, connectivity, hops, coverage) are computed on demand by
:func:`graph_metrics` from :mod:`swarm_env.graph`.
"""

from __future__ import annotations

import numpy as np

from swarm_env import graph

# TARGET_ANGLE and angle_error are triplet geometry (Triplets caches the errors); they stay
# importable from here.
from swarm_env.geometry import (  # noqa: F401
    TARGET_ANGLE,
    NeighborTable,
    Triplets,
    angle_error,
    gather_rows,
)

ORDERINGS_PER_TRIANGLE_CENTRE: int = 2
"""A triangle appears at each centre as the ordered slot pairs (s, t) and (t, s)."""
CENTRES_PER_TRIANGLE: int = 3

STEP_METRICS: tuple[str, ...] = (
    "links",
    "mean_degree",
    "complete_triplets",
    "fraction_in_triangle",
    "max_angle_error_deg",
    "links_lost",
    "min_distance",
    "overflow",
)
"""Team metrics computed every step (each a (B,) array)."""
GRAPH_METRICS: tuple[str, ...] = (
    "algebraic_connectivity",
    "connected",
    "robots_connected",
    "hops_from_base",
    "coverage",
)
"""Metrics computed on demand by :func:`graph_metrics`."""


def triangles_per_robot(triplets: Triplets) -> np.ndarray:
    """(B, N) number of Complete Triplets (triangles) each robot is a vertex of."""
    return triplets.complete_per_centre // ORDERINGS_PER_TRIANGLE_CENTRE


def _mean_last(values: np.ndarray) -> np.ndarray:
    """``values.mean(axis=-1)`` of integer or bool values by np.mean's own arithmetic (a float64
    sum divided by the count) without its Python wrapper, a tenth of a small step."""
    return np.add.reduce(values, axis=-1, dtype=np.float64) / values.shape[-1]


def lost_links(
    positions: np.ndarray, prev_ids: np.ndarray, prev_robot: np.ndarray, d2: float
) -> tuple[np.ndarray, np.ndarray]:
    """Robot–robot links of the previous tables that are now longer than d2.

    Args:
        positions: (B, N, 2) current robot positions (m).
        prev_ids: (B, N, K) previous neighbour ids.
        prev_robot: (B, N, K) bool, previous slot held a robot.
        d2: sensing radius (m).

    Returns:
        ``per_robot`` (B, N) links each robot lost this step, and ``total`` (B,) undirected links
        lost, each counted once even when only one end had it in its table.
    """
    j = np.where(prev_robot, prev_ids, 0)
    diff = gather_rows(positions, j) - positions[:, :, None, :]
    lost = prev_robot & (np.einsum("...k,...k->...", diff, diff) > d2 * d2)
    batch = positions.shape[0]
    per_robot = lost.sum(axis=-1)
    if not per_robot.any():
        return per_robot, np.zeros(batch, np.int64)
    # Lost links are rare: look each one up in the other end's previous table.
    b, i, s = np.nonzero(lost)
    j = j[b, i, s]
    reverse_known = (prev_ids[b, j] == i[:, None]).any(axis=-1)
    counted_here = (i < j) | ~reverse_known
    return per_robot, np.bincount(b[counted_here], minlength=batch).astype(np.int64, copy=False)


def step_metrics(
    table: NeighborTable, triplets: Triplets, links_lost_total: np.ndarray
) -> dict[str, np.ndarray]:
    """The per-step team metrics.

    Args:
        table: neighbour tables.
        triplets: triplets centred on each robot.
        links_lost_total: (B,) links lost since reset.

    Returns:
        ``links`` robot–robot links within d2; ``mean_degree`` robot neighbours per robot;
        ``complete_triplets`` triangles of robots; ``fraction_in_triangle`` robots in at least one
        Complete Triplet; ``max_angle_error_deg`` the largest | |theta| - 60° | over Connected
        Triplets (0 when there are none); ``links_lost`` since reset; ``min_distance`` between two
        robots (m, inf for one robot); ``overflow`` nodes in range left out of the tables. Triangle
        counts are read from the tables, exact while ``overflow`` is 0.
    """
    degree = table.degree
    per_robot_triangles = triangles_per_robot(triplets)
    errors = triplets.connected_error
    return {
        "links": degree.sum(axis=-1) // 2,
        "mean_degree": _mean_last(degree),
        "complete_triplets": per_robot_triangles.sum(axis=-1) // CENTRES_PER_TRIANGLE,
        "fraction_in_triangle": _mean_last(per_robot_triangles > 0),
        "max_angle_error_deg": np.degrees(errors.max(axis=(-1, -2, -3))),
        "links_lost": np.asarray(links_lost_total),
        "min_distance": table.nearest.min(axis=-1),
        "overflow": table.overflow.sum(axis=-1),
    }


def graph_metrics(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    relay_names: tuple[str, ...],
    d2: float,
) -> dict[str, object]:
    """Graph metrics of one copy, relays included (on demand).

    Args:
        positions: (N, 2) robot positions (m).
        relay_positions: (R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).
        relay_names: relay names; the first named ``"base"`` is the hop source.
        d2: sensing radius (m).

    Returns:
        ``algebraic_connectivity`` lambda_2 of the Laplacian over robots and relays;
        ``connected`` whether that graph is connected; ``robots_connected`` whether the robots'
        d2-graph is; ``hops_from_base`` a list of hop counts per node (robots then relays, -1 if
        unreachable), or ``None`` without a base relay; ``coverage`` the area (m^2) of the convex
        hull of the robots, the "area coverage" that dispersion increases.
    """
    n, r = positions.shape[0], relay_positions.shape[0]
    edges = graph.node_edges(positions, relay_positions, relay_ranges, d2)
    hops = None
    if "base" in relay_names:
        hops = graph.hops_from(n + relay_names.index("base"), n + r, edges).tolist()
    return {
        "algebraic_connectivity": graph.algebraic_connectivity(n + r, edges),
        "connected": graph.is_connected(n + r, edges),
        "robots_connected": graph.is_connected(n + r, edges, nodes=np.arange(n)),
        "hops_from_base": hops,
        "coverage": graph.convex_hull_area(positions),
    }
