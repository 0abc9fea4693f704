"""Reward terms as pure functions on explicit arrays, blended per robot with the team mean.

Each term returns a raw (B, N) value per robot (positive is good); :func:`compute_rewards` blends
it with its team mean by ``team_ratio`` and weights it:
``r_i = sum_term w_term * ((1 - team_ratio) * x_i + team_ratio * mean_j x_j)``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from swarm_env import graph
from swarm_env.config import EnvConfig, RewardConfig
from swarm_env.geometry import NeighborTable, Triplets
from swarm_env.metrics import triangles_per_robot

CONFIG_CACHE_SIZE: int = 64
"""Reward configurations whose weight vectors are kept (reading them costs more than a term)."""


def links_term(table: NeighborTable) -> np.ndarray:
    """Robot–robot links held by each robot (connectivity)."""
    return table.degree.astype(float)


def links_lost_term(lost_per_robot: np.ndarray) -> np.ndarray:
    """Minus the links each robot lost this step (connectivity)."""
    return -lost_per_robot.astype(float)


def algebraic_connectivity_term(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    d2: float,
) -> np.ndarray:
    """The team's Fiedler value, relays included, given to every robot (connectivity)."""
    batch, n = positions.shape[:2]
    n_nodes = n + relay_positions.shape[1]
    # One eigenvalue problem per copy: there is no batched sparse eigensolver to lean on.
    values = [
        graph.algebraic_connectivity(
            n_nodes, graph.node_edges(positions[b], relay_positions[b], relay_ranges, d2)
        )
        for b in range(batch)
    ]
    return np.repeat(np.asarray(values, float)[:, None], n, axis=1)


def angle_term(table: NeighborTable, triplets: Triplets) -> np.ndarray:
    """Minus (|theta| - pi/3)^2 summed over the Connected Triplets each robot is in (compactness).

    A triplet centred on ``j`` appears as the ordered slot pairs (s, t) and (t, s): the centre
    takes half of each, and the end in slot ``s`` takes the whole of (s, t), so every member of a
    triplet is charged its error once.
    """
    batch, n, k = table.ids.shape
    err = triplets.connected_error**2
    centre = err.sum(axis=(-1, -2)) / 2.0
    end_rows = np.where(table.robot, table.ids, 0) + (np.arange(batch) * n)[:, None, None]
    # Only Connected Triplets carry an error: the others would add +0.0 to their end's sum.
    pick = np.flatnonzero(triplets.connected)
    flat = end_rows.ravel()[pick // k]  # entry (b, c, s, t) charges the end in slot s
    ends = np.bincount(flat, weights=err.ravel()[pick], minlength=batch * n).reshape(batch, n)
    return -(centre + ends)


def complete_triplets_term(triplets: Triplets) -> np.ndarray:
    """Complete Triplets (triangles) each robot is part of (compactness)."""
    return triangles_per_robot(triplets).astype(float)


def spacing_term(table: NeighborTable, d1: float) -> np.ndarray:
    """Minus (|q_ij| - d1)^2 summed over each robot's robot links in its table (spacing)."""
    dev = np.sqrt(table.beta) - d1
    return -np.where(table.robot, dev * dev, 0.0).sum(axis=-1)


def collision_term(table: NeighborTable, collision_distance: float) -> np.ndarray:
    """Minus the robots closer than ``collision_distance`` to each robot (spacing)."""
    close = table.robot & (table.beta < collision_distance**2)
    return -close.sum(axis=-1).astype(float)


def effort_term(actions: np.ndarray) -> np.ndarray:
    """Minus ||a||^2 of each robot's normalised action (effort)."""
    return -np.einsum("...k,...k->...", actions, actions)


def blend(values: np.ndarray, team_ratio: float) -> np.ndarray:
    """Blend per-robot values (B, N) with their team mean."""
    # np.mean's own arithmetic (sum, then divide by the count) without its Python wrapper.
    mean = np.add.reduce(values, axis=-1, keepdims=True) / values.shape[-1]
    return (1.0 - team_ratio) * values + team_ratio * mean


@lru_cache(maxsize=CONFIG_CACHE_SIZE)
def _weights(w: RewardConfig) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Term names, (T,) weights and the indices of the non-zero ones, once per configuration."""
    names = w.term_names
    weights = np.array([getattr(w, name) for name in names], float)
    weights.flags.writeable = False
    active = np.flatnonzero(weights)
    active.flags.writeable = False
    return names, weights, active


def compute_rewards(
    config: EnvConfig,
    *,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    table: NeighborTable,
    triplets: Triplets,
    lost_per_robot: np.ndarray,
    actions: np.ndarray,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Total reward and its weighted, blended terms.

    Args:
        config: environment configuration (weights in ``config.reward``).
        positions: (B, N, 2) robot positions after the step (m).
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).
        table: neighbour tables after the step.
        triplets: triplets after the step.
        lost_per_robot: (B, N) links each robot lost this step.
        actions: (B, N, 2) normalised actions applied.

    Returns:
        ``total`` (B, N) and ``terms`` name -> (B, N); a zero-weight term is all zeros and is not
        computed.
    """
    w = config.reward
    raw = {
        "links": lambda: links_term(table),
        "links_lost": lambda: links_lost_term(lost_per_robot),
        "algebraic_connectivity": lambda: algebraic_connectivity_term(
            positions, relay_positions, relay_ranges, config.d2
        ),
        "angle": lambda: angle_term(table, triplets),
        "complete_triplets": lambda: complete_triplets_term(triplets),
        "spacing": lambda: spacing_term(table, config.d1),
        "collision": lambda: collision_term(table, config.collision_distance),
        "effort": lambda: effort_term(actions),
    }
    shape = positions.shape[:2]
    names, weights, active = _weights(w)
    # One stacked blend for every weighted term (the same element-wise operations as blend()
    # term by term); zero-weight terms stay exact zeros.
    stacked = np.zeros((len(names), *shape))
    if active.size:
        values = np.array([raw[names[t]]() for t in active])
        stacked[active] = weights[active, None, None] * blend(values, w.team_ratio)
    total = np.sum(stacked, axis=0)
    return total, dict(zip(names, stacked, strict=True))
