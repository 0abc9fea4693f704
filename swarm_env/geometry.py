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

    width = table.ids.shape[-1]

    def pad(a: np.ndarray, value: float | int | bool, extra: int = 0) -> np.ndarray:
        # A filled array and one slice copy: np.pad costs ~40 us a call, a third of a small step.
        axis = a.ndim - 1 - extra
        shape = a.shape[:axis] + (max_neighbors,) + a.shape[axis + 1 :]
        out = np.full(shape, value, dtype=a.dtype)
        out[(slice(None),) * axis + (slice(0, width),)] = a
        return out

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


def _radius_sq(n: int, relay_ranges: np.ndarray, d2: float) -> np.ndarray:
    """(N + R,) squared link radius of each node: d2^2 for robots, range^2 for relays."""
    return np.concatenate([np.full(n, d2 * d2), np.asarray(relay_ranges, float) ** 2])


def neighbour_rows(table: NeighborTable) -> np.ndarray:
    """(B, N, K) flat row ``b * N + j`` of the robot in each slot; ``B * N`` (a sentinel) elsewhere.

    Rows index arrays of shape (B * N + 1, ...) built by :func:`take_rows`.
    """
    batch, n, _ = table.ids.shape
    return np.where(table.robot, table.ids + (np.arange(batch) * n)[:, None, None], batch * n)


def take_rows(values: np.ndarray, rows: np.ndarray, fill: float | int | bool) -> np.ndarray:
    """Per-robot ``values`` (B, N, ...) at flat ``rows`` (from :func:`neighbour_rows`).

    The sentinel row ``B * N`` reads ``fill``, so masked slots need no ``np.where`` pass.
    """
    flat = values.reshape((-1,) + values.shape[2:])
    sentinel = np.full((1,) + flat.shape[1:], fill, dtype=values.dtype)
    return np.concatenate([flat, sentinel]).take(rows, axis=0)


def slot_of(
    table: NeighborTable, rows: np.ndarray, nodes: np.ndarray, *, dense: bool | None = None
) -> np.ndarray:
    """Where node ``nodes`` sits in the table of flat row ``rows``: slot + 1, or 0 if absent.

    ``rows`` (flat rows, ``B * N`` for none) and ``nodes`` (node ids >= 0) broadcast together.
    Node ids are unique within a table, so the answer is well defined. With few nodes a dense
    (B * N + 1, N + R) slot map answers by one gather; it is never larger than one
    (B, N, K, K, K) array (``N + R <= K^3``). Larger swarms compare against each of the K slots
    in turn, O(N K^3) time but O(N K^2) memory, so nothing is (N, N). ``dense`` forces a path
    (both give identical answers).
    """
    batch, n, k_slots = table.ids.shape
    dtype = np.min_scalar_type(k_slots)
    # The map spans every node id present in the tables or the queries.
    width = max(int(table.ids.max(initial=0)), int(np.max(nodes, initial=0))) + 1
    if dense if dense is not None else width <= k_slots**3:
        slots = np.zeros((batch * n + 1, width), dtype)
        valid = table.valid
        row = np.broadcast_to(np.arange(batch * n).reshape(batch, n, 1), valid.shape)[valid]
        slot = np.broadcast_to(np.arange(1, k_slots + 1, dtype=dtype), valid.shape)[valid]
        slots[row, table.ids[valid]] = slot
        return slots[rows, nodes]
    ids = take_rows(table.ids, rows, EMPTY)  # (..., K)
    out = np.zeros(np.broadcast_shapes(rows.shape, nodes.shape), dtype)
    # One (B, N, K, K) pass per slot: a (B, N, K, K, K) match would cost K times the memory.
    for u in range(k_slots):
        out = np.where(ids[..., u] == nodes, dtype.type(u + 1), out)
    return out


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
    rows = neighbour_rows(table)
    # k in i's table means linked (the table holds exactly the nodes with beta <= d2^2, by the
    # same formula); k absent is unlinked unless i's table overflowed, where only the distance
    # can tell.
    complete = pair & (slot_of(table, rows[..., :, None], ids[..., None, :]) > 0)
    unsure = pair & ~complete & take_rows(table.overflow > 0, rows, False)[..., :, None]
    if unsure.any():
        b, c, s, t = np.nonzero(unsure)
        diff = positions[b, ids[b, c, t]] - positions[b, ids[b, c, s]]
        complete[b, c, s, t] = np.einsum("...k,...k->...", diff, diff) <= d2 * d2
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
    batch, n, k_slots = table.ids.shape
    # Empty slots of a table hold EMPTY ids, zeros and NONE phases, and non-robot slots read the
    # sentinel row, so every gathered field is already masked.
    rows = neighbour_rows(table)  # (B, N, K)
    valid = take_rows(table.valid, rows, False)  # (B, N, K, K)
    ids = take_rows(table.ids, rows, EMPTY)
    rel = take_rows(table.rel, rows, 0.0)
    hop_phase = take_rows(phase, rows, 0).astype(np.int8, copy=False)
    i = np.arange(n)[None, :, None, None]
    is_self = valid & (ids == i)
    others = valid & ~is_self
    k = np.where(others, ids, 0)  # masked entries point anywhere valid; `others` hides them
    own = np.arange(batch * n).reshape(batch, n, 1, 1)
    # phase_of[row, slot + 1] is that slot's phase; column 0 (absent) and the sentinel read NONE.
    phase_of = np.zeros((batch * n + 1, k_slots + 1), np.int8)
    phase_of[:-1, 1:] = phase.reshape(batch * n, k_slots)
    my_slot = slot_of(table, own, k)
    my_phase = np.where(others, phase_of[own, my_slot], 0).astype(np.int8)
    # k in i's table is linked; absent, only an overflowed table leaves the distance to decide.
    linked = my_slot > 0
    unsure = others & ~linked & (table.overflow > 0)[..., None, None]
    if unsure.any():
        b, c, s, t = np.nonzero(unsure)
        nodes = node_positions(positions, relay_positions)
        kk = k[b, c, s, t]
        diff = nodes[b, kk] - positions[b, c]
        beta = np.einsum("...k,...k->...", diff, diff)
        linked[b, c, s, t] = beta <= _radius_sq(n, relay_ranges, d2)[kk]
    theta = signed_angle(-table.rel[..., :, None, :], rel)
    # Link s-t as neighbour s has it: where i's neighbour t sits in s's table.
    t_ids = np.where(robot, table.ids, 0)[:, :, None, :]
    pair_slot = slot_of(table, rows[..., :, None], t_ids)
    pair_phase = np.where(robot[:, :, None, :], phase_of[rows[..., :, None], pair_slot], 0)
    return HopTable(
        ids=ids,
        rel=rel,
        valid=valid,
        is_self=is_self,
        is_relay=take_rows(table.is_relay, rows, False),
        is_my_neighbor=others & linked,
        theta=np.where(others, theta, 0.0),
        phase=hop_phase,
        my_phase=my_phase,
        pair_phase=pair_phase.astype(np.int8),
    )
