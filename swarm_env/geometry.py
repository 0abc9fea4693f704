"""Pure geometry on batched arrays: pairwise vectors, neighbour tables, signed angles, triplets.

Every function takes arrays with a leading batch dimension ``B`` (one environment copy per row),
so the ParallelEnv (B = 1) and the batch engine share them unchanged. Nodes are numbered robots
``0 .. N-1`` then relays ``N .. N+R-1`` (``docs/architecture.md``).

Angle orientation (Definition 2.3, signed): ``theta_ijk`` is measured at the central agent ``j``
from ``q_ji = q_i - q_j`` to ``q_jk = q_k - q_j``, counter-clockwise positive, in ``(-pi, pi]``.
With the clockwise quarter turn ``R_ot``, the force ``-chi R_ot q_ji`` of eq. 4.2 then turns ``i``
towards ``k`` whenever ``|theta| > pi/3``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EMPTY: int = -1
"""Node id stored in an empty neighbour slot."""


def pairwise(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairwise vectors and squared distances (eq. 2.2).

    Args:
        positions: (B, N, 2) robot positions (m).

    Returns:
        ``q`` (B, N, N, 2) with ``q[b, i, j] = q_j - q_i`` (the paper's ``q_ij``) and
        ``beta`` (B, N, N) squared distances (m^2).
    """
    q = positions[:, None, :, :] - positions[:, :, None, :]
    beta = np.einsum("...k,...k->...", q, q)
    return q, beta


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of the 2-D cross product ``a_x b_y - a_y b_x`` over the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def signed_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Signed angle from ``a`` to ``b`` (rad, counter-clockwise positive, in (-pi, pi])."""
    # Exactly antiparallel vectors can give a cross product of -0.0, for which atan2 returns -pi;
    # adding +0.0 turns it into +0.0 so the range stays (-pi, pi].
    return np.arctan2(cross2(a, b) + 0.0, np.einsum("...k,...k->...", a, b))


def rot_cw(v: np.ndarray) -> np.ndarray:
    """The paper's ``R_ot``: rotation by pi/2 clockwise, ``(x, y) -> (y, -x)``."""
    return np.stack([v[..., 1], -v[..., 0]], axis=-1)


@dataclass(frozen=True)
class NeighborTable:
    """Each robot's neighbours within range, closest first, in ``K`` fixed slots.

    Candidates are the other robots with ``beta_ij <= d2^2`` and the relays whose own range covers
    the robot. They are sorted by distance (ties by node id); the first ``K = max_neighbors`` fill
    the slots, the rest are dropped from the table and counted in ``overflow``. Empty slots hold
    ``EMPTY`` ids and zeros.
    """

    ids: np.ndarray  # (B, N, K) int64 node ids, EMPTY in empty slots
    rel: np.ndarray  # (B, N, K, 2) q_j - q_i (m), zeros in empty slots
    beta: np.ndarray  # (B, N, K) squared distances (m^2), zeros in empty slots
    valid: np.ndarray  # (B, N, K) bool, slot holds a neighbour
    is_relay: np.ndarray  # (B, N, K) bool, slot holds a relay
    degree: np.ndarray  # (B, N) int64 robot neighbours within d2, before truncation
    n_in_range: np.ndarray  # (B, N) int64 nodes (robots + relays) in range, before truncation
    nearest: np.ndarray  # (B, N) distance to the closest other robot (m), inf when N == 1

    @property
    def robot(self) -> np.ndarray:
        """(B, N, K) bool: slot holds a robot neighbour."""
        return self.valid & ~self.is_relay

    @property
    def overflow(self) -> np.ndarray:
        """(B, N) int64 nodes in range left out of the table."""
        return self.n_in_range - self.valid.sum(axis=-1)


def node_positions(positions: np.ndarray, relay_positions: np.ndarray) -> np.ndarray:
    """(B, N + R, 2) positions of all nodes, robots first."""
    return np.concatenate([positions, relay_positions], axis=1)


def neighbor_table(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    d2: float,
    max_neighbors: int,
) -> NeighborTable:
    """Neighbour tables by the dense O(N^2) path.

    Args:
        positions: (B, N, 2) robot positions (m).
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay communication ranges (m).
        d2: sensing radius (m).
        max_neighbors: slots K per robot.

    Returns:
        The :class:`NeighborTable`.
    """
    batch, n, _ = positions.shape
    nodes = node_positions(positions, relay_positions)
    q = nodes[:, None, :, :] - positions[:, :, None, :]  # (B, N, N + R, 2)
    beta = np.einsum("...k,...k->...", q, q)
    radius_sq = np.concatenate([np.full(n, d2 * d2), np.asarray(relay_ranges, float) ** 2])
    in_range = beta <= radius_sq
    self_mask = np.eye(n, nodes.shape[1], dtype=bool)
    in_range &= ~self_mask
    robot_beta = np.where(self_mask[:, :n], np.inf, beta[..., :n])
    nearest = np.sqrt(robot_beta.min(axis=-1)) if n > 1 else np.full((batch, n), np.inf)

    key = np.where(in_range, beta, np.inf)
    k = min(max_neighbors, nodes.shape[1])
    order = np.argsort(key, axis=-1, kind="stable")[..., :k]
    valid = np.take_along_axis(in_range, order, axis=-1)
    ids = np.where(valid, order, EMPTY)
    table = NeighborTable(
        ids=ids,
        rel=np.where(valid[..., None], np.take_along_axis(q, order[..., None], axis=-2), 0.0),
        beta=np.where(valid, np.take_along_axis(beta, order, axis=-1), 0.0),
        valid=valid,
        is_relay=valid & (order >= n),
        degree=in_range[..., :n].sum(axis=-1),
        n_in_range=in_range.sum(axis=-1),
        nearest=nearest,
    )
    return pad_table(table, max_neighbors)


def pad_table(table: NeighborTable, max_neighbors: int) -> NeighborTable:
    """Pad a table with fewer than ``max_neighbors`` slots (fewer nodes than K) with empty slots."""
    missing = max_neighbors - table.ids.shape[-1]
    if missing <= 0:
        return table

    def pad(a: np.ndarray, value: float | int | bool, extra: int = 0) -> np.ndarray:
        widths = [(0, 0)] * a.ndim
        widths[a.ndim - 1 - extra] = (0, missing)
        return np.pad(a, widths, constant_values=value)

    return NeighborTable(
        ids=pad(table.ids, EMPTY),
        rel=pad(table.rel, 0.0, extra=1),
        beta=pad(table.beta, 0.0),
        valid=pad(table.valid, False),
        is_relay=pad(table.is_relay, False),
        degree=table.degree,
        n_in_range=table.n_in_range,
        nearest=table.nearest,
    )


def gather_rows(values: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Rows of a per-robot array for the robots named by ``ids``.

    Args:
        values: (B, N, ...) per-robot values.
        ids: (B, ...) robot ids in ``0 .. N-1`` (callers mask invalid entries).

    Returns:
        (B, *ids.shape[1:], ...) gathered values.
    """
    batch = np.arange(values.shape[0]).reshape((-1,) + (1,) * (ids.ndim - 1))
    return values[batch, ids]


def adjacent(
    positions: np.ndarray,
    nodes: np.ndarray,
    relay_ranges: np.ndarray,
    i: np.ndarray,
    k: np.ndarray,
    d2: float,
) -> np.ndarray:
    """Whether robot ``i`` and node ``k`` are linked, by the link rule of the architecture notes.

    Args:
        positions: (B, N, 2) robot positions.
        nodes: (B, N + R, 2) node positions.
        relay_ranges: (R,) relay ranges (m).
        i: (B, ...) robot ids.
        k: (B, ...) node ids (robots or relays), same shape as ``i``, ``i != k``.
        d2: sensing radius (m).
    """
    n = positions.shape[1]
    diff = gather_rows(nodes, k) - gather_rows(positions, i)
    beta = np.einsum("...k,...k->...", diff, diff)
    radius_sq = np.concatenate([np.full(n, d2 * d2), np.asarray(relay_ranges, float) ** 2])
    return beta <= radius_sq[k]


@dataclass(frozen=True)
class Triplets:
    """Triplets seen from their central agent ``j``: slot pair ``(s, t)`` of ``j``'s table.

    ``i`` is the robot in slot ``s`` and ``k`` the robot in slot ``t``; the triplet is ``(i, j, k)``
    (Definitions 2.1–2.3). Relays never form triplets.
    """

    theta: np.ndarray  # (B, N, K, K) signed angle theta_ijk at j (rad), 0 where not a triplet
    pair: np.ndarray  # (B, N, K, K) bool, s != t and both slots hold robots
    complete: np.ndarray  # (B, N, K, K) bool, i and k are also neighbours (Definition 2.2)

    @property
    def connected(self) -> np.ndarray:
        """(B, N, K, K) bool: Connected Triplet, i and k not neighbours (Definition 2.1)."""
        return self.pair & ~self.complete


def central_triplets(positions: np.ndarray, table: NeighborTable, d2: float) -> Triplets:
    """Classify every ordered slot pair of each robot's table as a triplet centred on it.

    Args:
        positions: (B, N, 2) robot positions (m).
        table: the neighbour table.
        d2: sensing radius (m).
    """
    robot = table.robot
    k_slots = robot.shape[-1]
    pair = robot[..., :, None] & robot[..., None, :] & ~np.eye(k_slots, dtype=bool)
    theta = signed_angle(table.rel[..., :, None, :], table.rel[..., None, :, :])
    ids = np.where(robot, table.ids, 0)
    diff = gather_rows(positions, ids[..., None, :]) - gather_rows(positions, ids[..., :, None])
    complete = pair & (np.einsum("...k,...k->...", diff, diff) <= d2 * d2)
    return Triplets(theta=np.where(pair, theta, 0.0), pair=pair, complete=complete)


@dataclass(frozen=True)
class HopTable:
    """One communication hop: what each robot neighbour ``j`` (slot ``s``) reports of its own table.

    Entry ``(s, t)`` of robot ``i`` is node ``k`` in slot ``t`` of ``j``'s table. Relays report
    nothing (their rows are empty). ``theta`` is ``theta_ijk`` measured by ``j`` (Section 4.2.1:
    "the central vertex ... can transmit this information to its neighbours").
    """

    ids: np.ndarray  # (B, N, K, K) node ids k, EMPTY where invalid
    rel: np.ndarray  # (B, N, K, K, 2) q_k - q_j (m), zeros where invalid
    valid: np.ndarray  # (B, N, K, K) bool
    is_self: np.ndarray  # (B, N, K, K) bool, k == i
    is_relay: np.ndarray  # (B, N, K, K) bool, k is a relay
    is_my_neighbor: np.ndarray  # (B, N, K, K) bool, k != i is also linked to i
    theta: np.ndarray  # (B, N, K, K) signed theta_ijk at j (rad), 0 where invalid or k == i
    phase: np.ndarray  # (B, N, K, K) int8 phase of link j-k (swarm_env.links)
    my_phase: np.ndarray  # (B, N, K, K) int8 phase of this robot's own link i-k (NONE if none)
    pair_phase: np.ndarray  # (B, N, K, K) int8 phase of link s-t of i's neighbours, as s has it


def hop_table(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    table: NeighborTable,
    phase: np.ndarray,
    d2: float,
) -> HopTable:
    """Build the 2-hop view of every robot from the neighbour tables, O(N K^2).

    Args:
        positions: (B, N, 2) robot positions (m).
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).
        table: the neighbour table.
        phase: (B, N, K) int8 link phases of the table's slots.
        d2: sensing radius (m).
    """
    robot = table.robot
    j = np.where(robot, table.ids, 0)  # (B, N, K)
    valid = robot[..., None] & gather_rows(table.valid, j)  # (B, N, K, K)
    ids = np.where(valid, gather_rows(table.ids, j), EMPTY)
    rel = np.where(valid[..., None], gather_rows(table.rel, j), 0.0)
    n = positions.shape[1]
    i = np.broadcast_to(np.arange(n)[None, :, None, None], ids.shape)
    is_self = valid & (ids == i)
    others = valid & ~is_self
    k = np.where(others, ids, 0)  # masked entries point anywhere valid; `others` hides them
    if others.any():
        nodes = node_positions(positions, relay_positions)
        linked = adjacent(positions, nodes, relay_ranges, i, k, d2)
    else:
        linked = np.zeros_like(others)
    theta = signed_angle(-table.rel[..., :, None, :], rel)
    hop_phase = np.where(valid, gather_rows(phase, j), 0).astype(np.int8)
    # (B, N, K, K, K) id matches, O(N K^3): where k sits in i's own table, and where i's neighbour
    # t sits in neighbour s's table.
    mine = (ids[..., None] == table.ids[:, :, None, None, :]) & others[..., None]
    my_phase = np.where(mine, phase[:, :, None, None, :], 0).max(axis=-1)
    theirs = (ids[:, :, :, None, :] == table.ids[:, :, None, :, None]) & valid[:, :, :, None, :]
    theirs &= robot[:, :, None, :, None]
    pair_phase = np.where(theirs, hop_phase[:, :, :, None, :], 0).max(axis=-1)
    return HopTable(
        ids=ids,
        rel=rel,
        valid=valid,
        is_self=is_self,
        is_relay=valid & gather_rows(table.is_relay, j),
        is_my_neighbor=others & linked,
        theta=np.where(others, theta, 0.0),
        phase=hop_phase,
        my_phase=my_phase.astype(np.int8),
        pair_phase=pair_phase.astype(np.int8),
    )
