"""The paper's formation metrics as pure functions of the neighbour tables (Section 6).

Per-step metrics here cost O(N K^2), like the tables. The graph metrics whose exact cost is
superlinear (algebraic connectivity, connectivity, hops, coverage) are computed on demand by
:func:`graph_metrics` from :mod:`swarm_env.graph`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from swarm_env import components, graph
from swarm_env.geometry import (
    NeighborTable,
    Radius,
    Triplets,
    angle_error,
    gather_rows,
    pair_radius_sq,
)

ORDERINGS_PER_TRIANGLE_CENTRE: int = 2
"""A triangle appears at each centre as the ordered slot pairs (s, t) and (t, s)."""
CENTRES_PER_TRIANGLE: int = 3

STEP_METRICS: tuple[str, ...] = (
    "links",
    "band_links",
    "compactness",
    "in_G",
    "fraction_in_band_triangle",
    "band_triangles",
    "complete_triplets",
    "triangle_angle_error_deg",
    "open_triplet_angle_error_deg",
    "links_lost",
    "new_links_dropped",
    "mean_degree",
    "min_distance",
    "overflow",
    "failed_agents",
    "guarded_robots",
)
"""Team metrics computed every step (each a (B,) array); see :func:`step_metrics`."""
GRAPH_METRICS: tuple[str, ...] = (
    "algebraic_connectivity",
    "connected",
    "robots_connected",
    "working_robots_connected",
    "hops_from_base",
    "coverage",
)
"""Metrics computed on demand by :func:`graph_metrics`."""
CONNECTIVITY_METRICS: tuple[str, ...] = ("components", "relays_reachable", "connectivity_lost")
"""Team connectivity metrics computed every step on both paths (each a (B,) array); see
:func:`connectivity` and :func:`connectivity_metrics`."""
TEAM_METRICS: tuple[str, ...] = STEP_METRICS + CONNECTIVITY_METRICS
"""Every per-step team metric, in the order ``infos`` and ``env.metrics()`` report them."""


def max_unit_pairs(n_agents: int) -> int:
    """a(N) = floor(3N - sqrt(12N - 3)): the most pairs at the minimum distance among N points.

    Harborth's theorem (OEIS A047932): a(4) = 5 (the rhombus), a(7) = 12 (the hexagon with its
    centre), a(10) = 19, a(20) = 44; the densest formations at spacing d1 reach it. Computed in
    integers: floor(3N - sqrt(m)) = 3N - ceil(sqrt(m)).
    """
    n = int(n_agents)
    if n < 1:
        raise ValueError(f"n_agents must be >= 1, got {n_agents!r}")
    m = 12 * n - 3
    root = math.isqrt(m)
    return 3 * n - (root if root * root == m else root + 1)


def in_band(beta: np.ndarray, robot: np.ndarray, d1: float, eta: float) -> np.ndarray:
    """Robot links whose length lies in psi's band (d1 - eta, d1 + eta) (the set F, Section 3.1).

    Args:
        beta: squared link lengths (m^2), any shape.
        robot: same shape, True where the slot holds a robot neighbour.
        d1: dispersion radius (m).
        eta: confinement half-width (m).
    """
    return robot & (beta > (d1 - eta) ** 2) & (beta < (d1 + eta) ** 2)


@dataclass(frozen=True)
class Band:
    """The links and triangles of a step that lie in psi's band: what G(d1, d2) is made of.

    ``triangle[b, c, s, t]`` is True when the robots in slots s and t of robot c's table and c
    itself form a triangle whose three sides lie in (d1 - eta, d1 + eta): a Complete Triplet of
    G(d1, d2) (Section 4.1), seen from its vertex c.
    """

    link: np.ndarray  # (B, N, K) bool, slot's robot link is in the band
    triangle: np.ndarray  # (B, N, K, K) bool, in-band triangle (c, slot s, slot t)

    @cached_property
    def triangles_per_robot(self) -> np.ndarray:
        """(B, N) int64 in-band triangles each robot is a vertex of."""
        return self.triangle.sum(axis=(-1, -2)) // ORDERINGS_PER_TRIANGLE_CENTRE


def band_of(table: NeighborTable, d1: float, eta: float) -> Band:
    """The in-band links and triangles of the neighbour tables (exact while nothing overflows)."""
    link = in_band(table.beta, table.robot, d1, eta)
    pair = link[..., :, None] & link[..., None, :]
    side = table.rel[..., :, None, :] - table.rel[..., None, :, :]
    third = np.einsum("...k,...k->...", side, side)
    # The third side in the band is also within d2 (d1 + eta < d2): a Complete Triplet.
    triangle = pair & (third > (d1 - eta) ** 2) & (third < (d1 + eta) ** 2)
    return Band(link=link, triangle=triangle)


def triangles_per_robot(triplets: Triplets) -> np.ndarray:
    """(B, N) number of Complete Triplets (triangles) each robot is a vertex of."""
    return triplets.complete_per_centre // ORDERINGS_PER_TRIANGLE_CENTRE


def _mean_last(values: np.ndarray) -> np.ndarray:
    """``values.mean(axis=-1)`` of integer or bool values by np.mean's own arithmetic (a float64
    sum divided by the count) without its Python wrapper, a tenth of a small step."""
    return np.add.reduce(values, axis=-1, dtype=np.float64) / values.shape[-1]


@dataclass(frozen=True)
class LostLinks:
    """Robot–robot links of the previous tables that are now longer than d2."""

    protected_per_robot: np.ndarray  # (B, N) protected links lost this step at each of their ends
    protected: np.ndarray  # (B,) undirected protected links lost this step
    dropped: np.ndarray  # (M, 3) int64 rows (copy, i, j), i < j: unprotected links that broke


def lost_links(
    positions: np.ndarray,
    prev_ids: np.ndarray,
    prev_robot: np.ndarray,
    prev_protected: np.ndarray,
    d2: Radius,
) -> LostLinks:
    """Robot–robot links of the previous tables that are now longer than d2, by kind.

    Args:
        positions: (B, N, 2) current robot positions (m).
        prev_ids: (B, N, K) previous neighbour ids.
        prev_robot: (B, N, K) bool, previous slot held a robot.
        prev_protected: (B, N, K) bool, that link was protected (:func:`swarm_env.links.protected`).
        d2: sensing radius (m) or per-robot radii (:data:`swarm_env.geometry.Radius`).

    An undirected link is counted once even when only one end had it in its table; it is
    protected when either end's memory says so.
    """
    j = np.where(prev_robot, prev_ids, 0)
    diff = gather_rows(positions, j) - positions[:, :, None, :]
    batch, n = positions.shape[:2]
    radius_sq = pair_radius_sq(
        d2, np.arange(batch)[:, None, None], np.arange(n)[None, :, None], j
    )
    lost = prev_robot & (np.einsum("...k,...k->...", diff, diff) > radius_sq)
    per_robot = np.zeros((batch, n), np.int64)
    if not lost.any():
        return LostLinks(per_robot, np.zeros(batch, np.int64), np.zeros((0, 3), np.int64))
    # Lost links are rare: look each one up in the other end's previous table.
    b, i, s = np.nonzero(lost)
    j = j[b, i, s]
    reverse = prev_ids[b, j] == i[:, None]  # (M, K) the other end's slot of this link
    reverse_known = reverse.any(axis=-1)
    is_protected = prev_protected[b, i, s] | (reverse & prev_protected[b, j]).any(axis=-1)
    counted_here = (i < j) | ~reverse_known
    charged = counted_here & is_protected
    # Both ends pay a protected loss, even an end whose table had dropped the link.
    np.add.at(per_robot, (b[charged], i[charged]), 1)
    np.add.at(per_robot, (b[charged], j[charged]), 1)
    protected_total = np.bincount(b[charged], minlength=batch)
    keep = counted_here & ~is_protected
    lo, hi = np.minimum(i, j)[keep], np.maximum(i, j)[keep]
    dropped = np.stack([b[keep], lo, hi], axis=-1).astype(np.int64)
    return LostLinks(per_robot, protected_total.astype(np.int64, copy=False), dropped)


def step_metrics(
    table: NeighborTable,
    triplets: Triplets,
    band: Band,
    links_lost_total: np.ndarray,
    new_links_dropped_total: np.ndarray,
    failed_agents: np.ndarray | None = None,
    guarded_robots: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The per-step team metrics (:data:`STEP_METRICS`).

    Args:
        table: neighbour tables.
        triplets: triplets centred on each robot.
        band: the in-band links and triangles (:func:`band_of`).
        links_lost_total: (B,) protected links lost since reset.
        new_links_dropped_total: (B,) distinct unprotected links dropped since reset.
        failed_agents: (B,) robots failed since reset (``EnvConfig.failure_rate``); None for 0.
        guarded_robots: (B,) robots whose step the barrier guard shortened this step
            (``EnvConfig.barrier_guard``); None for 0.

    Returns:
        ``links`` robot–robot links within d2; ``band_links`` those in (d1 - eta, d1 + eta);
        ``compactness`` band_links / a(N) (:func:`max_unit_pairs`), clipped to 1 (a band of
        width 2 eta can hold a few more near-d1 pairs than exact unit distances; 1.0 for N = 1);
        ``in_G`` 1.0 when every robot is a vertex of an in-band triangle (G(d1, d2), Section 4.1);
        ``fraction_in_band_triangle`` the robots that are; ``band_triangles`` the in-band
        triangles; ``complete_triplets`` every triangle of the d2-graph, whatever its sides;
        ``triangle_angle_error_deg`` the largest | |theta| - 60° | inside in-band triangles;
        ``open_triplet_angle_error_deg`` the same over Connected Triplets (0 when none: in a
        lattice the boundary's 120° triplets stay open); ``links_lost`` protected links lost since
        reset (links held since reset or CONFINED: Theorem 3.2's claim); ``new_links_dropped``
        distinct NEW links that appeared and broke again, each pair counted once an episode;
        ``mean_degree`` robot neighbours per robot; ``min_distance`` between two robots (m, inf
        for one robot); ``overflow`` nodes in range left out of the tables; ``failed_agents``
        robots that have failed (they stay in the world as static nodes and every other metric
        counts them as robots); ``guarded_robots`` robots whose step the barrier guard shortened
        this step. Counts read from the tables are exact while ``overflow`` is 0.
    """
    degree = table.degree
    n = degree.shape[-1]
    per_robot_band = band.triangles_per_robot
    band_links = (band.link & (table.ids > np.arange(n)[:, None])).sum(axis=(-1, -2))
    bound = max_unit_pairs(n)
    compactness = np.minimum(band_links / bound, 1.0) if bound else np.ones(degree.shape[0])
    in_triangle = per_robot_band > 0
    inner = np.where(band.triangle, angle_error(triplets.theta), 0.0)
    return {
        "links": degree.sum(axis=-1) // 2,
        "band_links": band_links,
        "compactness": compactness,
        "in_G": in_triangle.all(axis=-1).astype(np.float64),
        "fraction_in_band_triangle": _mean_last(in_triangle),
        "band_triangles": per_robot_band.sum(axis=-1) // CENTRES_PER_TRIANGLE,
        "complete_triplets": triangles_per_robot(triplets).sum(axis=-1) // CENTRES_PER_TRIANGLE,
        "triangle_angle_error_deg": np.degrees(inner.max(axis=(-1, -2, -3))),
        "open_triplet_angle_error_deg": np.degrees(
            triplets.connected_error.max(axis=(-1, -2, -3))
        ),
        "links_lost": np.asarray(links_lost_total),
        "new_links_dropped": np.asarray(new_links_dropped_total),
        "mean_degree": _mean_last(degree),
        "min_distance": table.nearest.min(axis=-1),
        "overflow": table.overflow.sum(axis=-1),
        "failed_agents": (
            np.zeros(degree.shape[0], np.int64)
            if failed_agents is None
            else np.asarray(failed_agents, np.int64)
        ),
        "guarded_robots": (
            np.zeros(degree.shape[0], np.int64)
            if guarded_robots is None
            else np.asarray(guarded_robots, np.int64)
        ),
    }


def graph_metrics(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    relay_names: tuple[str, ...],
    d2: float | np.ndarray,
    alive: np.ndarray | None = None,
) -> dict[str, object]:
    """Graph metrics of one copy, relays included (on demand).

    Args:
        positions: (N, 2) robot positions (m).
        relay_positions: (R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).
        relay_names: relay names; the first named ``"base"`` is the hop source.
        d2: sensing radius (m), or (N,) per-robot radii (``EnvConfig.d2_spread``).
        alive: (N,) bool, the robots that have not failed (``EnvConfig.failure_rate``); None
            for all.

    Returns:
        ``algebraic_connectivity`` lambda_2 of the Laplacian over robots and relays;
        ``connected`` whether that graph is connected; ``robots_connected`` whether the robots'
        d2-graph is; ``working_robots_connected`` whether the robots that have not failed are,
        among themselves (a failed robot relays nothing); ``hops_from_base`` a list of hop counts
        per node (robots then relays, -1 if unreachable), or ``None`` without a base relay;
        ``coverage`` the area (m^2) of the convex hull of the robots, the "area coverage" that
        dispersion increases.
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
        "working_robots_connected": graph.is_connected(
            n + r, edges, nodes=np.arange(n) if alive is None else np.flatnonzero(alive)
        ),
        "hops_from_base": hops,
        "coverage": graph.convex_hull_area(positions),
    }


@dataclass(frozen=True)
class Connectivity:
    """The network of a step: the working robots and the relays, and what it cut off."""

    labels: np.ndarray  # (B, N + R) int64 smallest node of each node's component, -1: failed
    components: np.ndarray  # (B,) int64 components of working robots and relays
    relays_reachable: np.ndarray  # (B,) float64 share of relays connected to a working robot
    cut: np.ndarray  # (B,) int64 pieces cut off since the previous step (0 at reset)


def connectivity(
    table: NeighborTable,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    d2: Radius,
    alive: np.ndarray,
    previous: np.ndarray | None = None,
    previous_ids: np.ndarray | None = None,
    previous_alive: np.ndarray | None = None,
) -> Connectivity:
    """The network's components, the relays it reaches and the pieces it lost (every step).

    Links are read from the step's neighbour tables (which both the compiled and the numpy
    step build identically), relay-relay links from the relay positions. A robot whose table
    overflowed (``overflow`` > 0: nodes in range left out of its K slots) may miss links there,
    so the copies where any did take their links from the positions instead
    (:func:`swarm_env.graph.node_edges`, the same rules): the result is exact in every case.

    Args:
        table: the step's neighbour tables.
        positions: (B, N, 2) robot positions (m).
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).
        d2: sensing radius (m) or (B, N) per-robot radii (:data:`swarm_env.geometry.Radius`).
        alive: (B, N) bool, the robots that have not failed (a failed robot relays nothing).
        previous: (B, N + R) labels of the previous step, or None at reset.
        previous_ids: (B, N, K) the previous step's neighbour ids, with ``previous_alive``
            (B, N): a copy whose robots keep their sets of neighbours, whose working robots
            are unchanged and whose tables are not full (so none overflowed, now or then)
            keeps its ``previous`` labels; only the other copies are solved (none, most steps).

    Returns:
        The :class:`Connectivity`; ``cut`` counts :func:`swarm_env.components.cut_events`.
    """
    n, batch = positions.shape[1], positions.shape[0]
    if previous is not None and _unchanged(table, alive, previous_ids, previous_alive):
        # Most steps: every copy keeps its tables in slot order, so the network is the
        # previous step's (the shortcut of the general check below, in a few byte compares).
        return _previous_network(previous, n)
    if previous is None or previous_ids is None or previous_alive is None:
        solve = np.arange(batch)
    else:
        # A copy's network is unchanged when its working robots are, no table is full (slots
        # fill closest first, so an empty last slot means none overflowed, now or then) and
        # every robot keeps its set of neighbours. Slots are sorted by distance: the same order
        # (most copies) is the same set without sorting; the others compare sorted.
        kept = (alive == previous_alive).all(axis=-1) & ~table.valid[..., -1].any(axis=-1)
        same = (table.ids == previous_ids).all(axis=(1, 2))
        check = np.flatnonzero(kept & ~same)
        if check.size:
            same[check] = (
                np.sort(table.ids[check], axis=-1) == np.sort(previous_ids[check], axis=-1)
            ).all(axis=(1, 2))
        solve = np.flatnonzero(~(kept & same))
    if previous is not None and solve.size == 0:
        return _previous_network(previous, n)
    # Copies are independent (one block each of a block-diagonal graph): solve the changed ones.
    extra = None
    overflowing = solve[table.overflow[solve].any(axis=-1)]
    if overflowing.size:
        # Rare (squeezed starts): the few copies whose tables are incomplete, one by one.
        rows = []
        for k, b in zip(np.searchsorted(solve, overflowing).tolist(), overflowing.tolist(),
                        strict=True):
            radius = d2 if np.ndim(d2) == 0 else d2[b]
            edges = graph.node_edges(positions[b], relay_positions[b], relay_ranges, radius)
            rows.append(np.column_stack([np.full(edges.shape[0], k, np.int64), edges]))
        extra = np.concatenate(rows)
    solved = components.batch_component_labels(
        table.ids[solve], table.valid[solve], alive[solve],
        components.relay_links(relay_positions[solve], relay_ranges), extra,
    )
    cut = np.zeros(batch, np.int64)
    if previous is None:
        labels = solved
    else:
        labels = previous.copy()
        labels[solve] = solved
        cut[solve] = components.cut_events(previous[solve], solved, n)
    return Connectivity(
        labels=labels,
        components=components.component_count(labels),
        relays_reachable=components.relays_reachable(labels, n),
        cut=cut,
    )


def _same_ints(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two integer or bool arrays hold the same values, shape and dtype, by their bytes
    (a tenth of ``np.array_equal``'s cost on a step's small arrays). Equal bytes are equal values;
    a bool array whose bytes are not 0/1 may read as unequal, which only costs the full check."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _unchanged(
    table: NeighborTable,
    alive: np.ndarray,
    previous_ids: np.ndarray | None,
    previous_alive: np.ndarray | None,
) -> bool:
    """Whether every copy keeps its working robots and its tables slot by slot, with no table
    full: the case in which :func:`connectivity`'s per-copy check keeps every copy's labels."""
    return (
        previous_ids is not None
        and previous_alive is not None
        and _same_ints(table.ids, previous_ids)
        and _same_ints(alive, previous_alive)
        and not np.count_nonzero(table.valid[..., -1])
    )


def _previous_network(previous: np.ndarray, n: int) -> Connectivity:
    """The network of a step in which no copy's network changed: the previous labels."""
    # Relays never move, so an unchanged network reaches the same relays.
    return Connectivity(
        labels=previous,
        components=components.component_count(previous),
        relays_reachable=components.relays_reachable(previous, n),
        cut=np.zeros(previous.shape[0], np.int64),
    )


def connectivity_metrics(
    network: Connectivity, connectivity_lost_total: np.ndarray
) -> dict[str, np.ndarray]:
    """The per-step connectivity metrics (:data:`CONNECTIVITY_METRICS`).

    Returns:
        ``components`` connected components of the working robots and the relays (1 when the
        swarm is one network that reaches every relay); ``relays_reachable`` the share of relays
        connected to a working robot (1.0 without relays); ``connectivity_lost`` events since
        reset in which a robot, a group of robots or a reachable relay was cut off from the rest
        (:func:`swarm_env.components.cut_events`; a failure that splits the working robots counts).
    """
    return {
        "components": network.components,
        "relays_reachable": network.relays_reachable,
        "connectivity_lost": np.asarray(connectivity_lost_total),
    }
