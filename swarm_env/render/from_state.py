"""Frames from an environment's state arrays: links, Complete Triplets and the triangles of
G(d1, d2), all read from swarm_env's own neighbour tables and triangle functions.

The links are :func:`swarm_env.graph.node_edges` (relay-relay links included); the triangles are
:func:`swarm_env.geometry.central_triplets` (Complete Triplets) and
:func:`swarm_env.metrics.band_of` (in-band triangles) on a neighbour table wide enough that no
robot's table overflows, so every triangle is found exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from swarm_env import graph
from swarm_env.config import EnvConfig
from swarm_env.geometry import NeighborTable, central_triplets
from swarm_env.metrics import band_of
from swarm_env.render.frame import Frame, float_array, positive_distance
from swarm_env.spatial import neighbor_table_auto

DEFAULT_ETA: float = EnvConfig.eta
"""Confinement half-width eta (m) of :func:`frame_from_state` when none is given: the config's
default, so the in-band triangles are those the default reward and metrics count."""
TRIANGLE_VERTICES: int = 3


def full_neighbor_table(
    positions: np.ndarray, relay_positions: np.ndarray, relay_ranges: np.ndarray, d2: float
) -> NeighborTable:
    """The (B = 1) neighbour table of one copy with a slot for every node in range of any robot.

    Args:
        positions: (N, 2) robot positions (m).
        relay_positions: (R, 2) relay positions (m).
        relay_ranges: (R,) relay communication ranges (m).
        d2: sensing radius (m).
    """
    args = (positions[None], relay_positions[None], relay_ranges, d2)
    # n_in_range counts before truncation, so one slot is enough to learn how many are needed.
    widest = int(neighbor_table_auto(*args, 1).n_in_range.max(initial=0))
    return neighbor_table_auto(*args, max(widest, 1))


def triangles_of_pairs(pairs: np.ndarray, table: NeighborTable) -> np.ndarray:
    """(T, 3) robot triples, each triangle once, from the slot pairs that close one.

    Args:
        pairs: (1, N, K, K) bool, True where robot c and the robots in its slots s and t form a
            triangle (e.g. ``Triplets.complete`` or ``Band.triangle``), symmetric in s and t.
        table: the neighbour table the slots index.

    Returns:
        int64 rows ``(c, i, k)`` with ``c < i < k``, sorted.
    """
    c, slot_s, slot_t = np.nonzero(pairs[0])
    i, k = table.ids[0, c, slot_s], table.ids[0, c, slot_t]
    # Each triangle is seen at all three vertices in both slot orders; keep the one seen from
    # its smallest vertex with the other two in increasing order.
    keep = (c < i) & (i < k)
    rows = np.stack([c[keep], i[keep], k[keep]], axis=1).astype(np.int64)
    return rows[np.lexsort(rows.T[::-1])]


def triangles_of_state(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    *,
    d1: float,
    d2: float,
    eta: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The Complete Triplets and the in-band triangles of one copy.

    Args:
        positions: (N, 2) robot positions (m).
        relay_positions: (R, 2) relay positions (m).
        relay_ranges: (R,) relay communication ranges (m).
        d1: dispersion radius (m).
        d2: sensing radius (m).
        eta: confinement half-width (m): in-band sides lie in (d1 - eta, d1 + eta).

    Returns:
        (T, 3) and (T_b, 3) int64 robot triples, as :func:`triangles_of_pairs`.
    """
    if positions.shape[0] < TRIANGLE_VERTICES:
        empty = np.zeros((0, TRIANGLE_VERTICES), np.int64)
        return empty, empty.copy()
    table = full_neighbor_table(positions, relay_positions, relay_ranges, d2)
    complete = central_triplets(positions[None], table, d2).complete
    band = band_of(table, d1, eta).triangle
    return triangles_of_pairs(complete, table), triangles_of_pairs(band, table)


def frame_from_state(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    relay_names: Sequence[str],
    d1: float,
    d2: float,
    *,
    eta: float = DEFAULT_ETA,
    trails: np.ndarray | None = None,
    title: str = "",
) -> Frame:
    """A :class:`Frame` of one environment copy, derived from its state arrays alone.

    Args:
        positions: (N, 2) robot positions (m).
        relay_positions: (R, 2) relay positions (m).
        relay_ranges: (R,) relay communication ranges (m).
        relay_names: R relay names.
        d1: dispersion radius (m).
        d2: sensing radius (m).
        eta: confinement half-width (m) of the in-band triangles (G(d1, d2)); default the
            config's.
        trails: optional (T_steps, N, 2) past positions (m).
        title: panel title.
    """
    positions = float_array("positions", positions, (None, 2), "(N, 2)")
    relay_positions = float_array("relay_positions", relay_positions, (None, 2), "(R, 2)")
    n_relays = relay_positions.shape[0]
    relay_ranges = float_array("relay_ranges", relay_ranges, (n_relays,), f"(R,) = ({n_relays},)")
    d2 = positive_distance("d2", d2)
    triangles, band = triangles_of_state(
        positions,
        relay_positions,
        relay_ranges,
        d1=positive_distance("d1", d1),
        d2=d2,
        eta=positive_distance("eta", eta),
    )
    return Frame(
        positions=positions,
        relay_positions=relay_positions,
        relay_ranges=relay_ranges,
        relay_names=tuple(relay_names),
        edges=graph.node_edges(positions, relay_positions, relay_ranges, d2),
        triangles=triangles,
        band_triangles=band,
        d1=d1,
        d2=d2,
        trails=trails,
        title=title,
    )


def frame_from_env(
    env: Any, positions: np.ndarray, *, title: str = "", trails: np.ndarray | None = None
) -> Frame:
    """A :class:`Frame` of ``env``'s relays and radii with the robots at ``positions``.

    Args:
        env: a :class:`swarm_env.CompactFormationEnv` after ``reset``.
        positions: (N, 2) robot positions (m), e.g. a recorded step of a rollout.
        title: panel title.
        trails: optional (T_steps, N, 2) past positions (m).
    """
    return frame_from_state(
        positions,
        env.swarm_state.relay_positions[0],
        env.relay_ranges,
        env.relay_names,
        env.config.d1,
        env.config.d2,
        eta=env.config.eta,
        trails=trails,
        title=title,
    )
