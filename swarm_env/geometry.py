"""Pure geometry on batched arrays: neighbour tables, signed angles, triplets and the 2-hop view.

Every function takes arrays with a leading batch dimension ``B`` (one environment copy per row),
so the ParallelEnv (B = 1) and the batch engine share them unchanged. Nodes are numbered robots
``0 .. N-1`` then relays ``N .. N+R-1`` (``docs/architecture.md``).

Angle orientation (Definition 2.3, signed): ``theta_ijk`` is measured at the central agent ``j``
from ``q_ji = q_i - q_j`` to ``q_jk = q_k - q_j``, counter-clockwise positive, in ``(-pi, pi]``.
With the clockwise quarter turn ``R_ot``, the force ``-chi R_ot q_ji`` of eq. 4.2 then turns ``i``
towards ``k`` whenever ``|theta| > pi/3``.
"""

from __future__ import annotations

import math
from dataclasses import InitVar, dataclass
from functools import cached_property, lru_cache

import numpy as np

EMPTY: int = -1
"""Node id stored in an empty neighbour slot."""
TARGET_ANGLE: float = math.pi / 3
"""Inter-agent angle of an equilateral triangle (rad), the compactness reference (Section 4)."""
CONSTANT_CACHE_SIZE: int = 64
"""Configurations whose constant masks and radii are kept (they cost more to build than to use)."""


Radius = float | np.ndarray
"""A robot sensing radius d2 (m): one float for every robot, or a (B, N) array of per-robot radii
(``EnvConfig.d2_spread``), where a robot link needs both robots in range (``min(r_i, r_j)``)."""


def pair_radius_sq(d2: Radius, b: np.ndarray, i: np.ndarray, j: np.ndarray) -> float | np.ndarray:
    """Squared link radius of robot pairs (copy ``b``, robots ``i`` and ``j``), elementwise.

    ``d2 * d2`` for a shared radius, else ``min(r_i, r_j)^2``.
    """
    if np.ndim(d2) == 0:
        return d2 * d2
    r = np.minimum(d2[b, i], d2[b, j])
    return r * r


def slot_reach(
    ids: np.ndarray, valid: np.ndarray, radius: Radius, relay_ranges: np.ndarray
) -> np.ndarray:
    """(B, N, K) reach (m) of the link to each neighbour slot: the pair's ``min(r_i, r_j)`` for a
    robot (``d2`` for a shared radius), the relay's own range for a relay (the rule of
    :func:`neighbor_table`), 0 for an empty slot.

    Args:
        ids: (B, N, K) neighbour node ids (robots ``0 .. N-1``, then relays).
        valid: (B, N, K) bool, the slot holds a neighbour.
        radius: the robots' sensing radius (:data:`Radius`).
        relay_ranges: (R,) relay ranges (m).
    """
    batch, n = ids.shape[:2]
    r = np.broadcast_to(np.asarray(radius, float), (batch, n))
    nodes = np.concatenate(
        [r, np.broadcast_to(np.asarray(relay_ranges, float), (batch, len(relay_ranges)))], axis=1
    )
    column = np.where(valid, ids, 0)
    other = np.take_along_axis(nodes, column.reshape(batch, -1), axis=1).reshape(ids.shape)
    # A relay's range alone decides its link; a robot pair needs both in range.
    is_robot = valid & (ids < n)
    own = np.broadcast_to(r[:, :, None], ids.shape)
    return np.where(valid, np.where(is_robot, np.minimum(own, other), other), 0.0)


def angle_error(theta: np.ndarray) -> np.ndarray:
    """| |theta| - pi/3 | (rad), the compactness error of a triplet."""
    return np.abs(np.abs(theta) - TARGET_ANGLE)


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

    @cached_property
    def robot(self) -> np.ndarray:
        """(B, N, K) bool: slot holds a robot neighbour."""
        return self.valid & ~self.is_relay

    @cached_property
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
    d2: Radius,
    max_neighbors: int,
) -> NeighborTable:
    """Neighbour tables by the dense O(N^2) path.

    Args:
        positions: (B, N, 2) robot positions (m).
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay communication ranges (m).
        d2: sensing radius (m), or (B, N) per-robot radii (:data:`Radius`).
        max_neighbors: slots K per robot.

    Returns:
        The :class:`NeighborTable`.
    """
    batch, n, _ = positions.shape
    nodes = node_positions(positions, relay_positions)
    n_nodes = nodes.shape[1]
    q = nodes[:, None, :, :] - positions[:, :, None, :]  # (B, N, N + R, 2)
    beta = np.einsum("...k,...k->...", q, q)
    not_self = _off_self(n, n_nodes)
    in_range = beta <= _radius_sq(n, relay_ranges, d2)
    in_range &= not_self
    robot_beta = np.where(not_self[:, :n], beta[..., :n], np.inf)
    nearest = np.sqrt(robot_beta.min(axis=-1)) if n > 1 else np.full((batch, n), np.inf)

    key = np.where(in_range, beta, np.inf)
    k = min(max_neighbors, n_nodes)
    order = np.argsort(key, axis=-1, kind="stable")[..., :k]
    # Flat positions of the picked columns: one take per field (take_along_axis builds its index
    # grid anew on every call).
    flat = order + (np.arange(batch * n) * n_nodes).reshape(batch, n, 1)
    valid = in_range.ravel().take(flat)
    # Tables are built at their full K slots (fewer nodes than K leave the tail empty).
    shape = (batch, n, max_neighbors)
    ids = np.full(shape, EMPTY)
    np.copyto(ids[..., :k], order, where=valid)
    rel = np.zeros(shape + (2,))
    np.copyto(rel[..., :k, :], q.reshape(-1, 2).take(flat, axis=0), where=valid[..., None])
    beta_table = np.zeros(shape)
    np.copyto(beta_table[..., :k], beta.ravel().take(flat), where=valid)
    valid_table = np.zeros(shape, bool)
    valid_table[..., :k] = valid
    is_relay = np.zeros(shape, bool)
    is_relay[..., :k] = valid & (order >= n)
    return NeighborTable(
        ids=ids,
        rel=rel,
        beta=beta_table,
        valid=valid_table,
        is_relay=is_relay,
        degree=in_range[..., :n].sum(axis=-1),
        n_in_range=in_range.sum(axis=-1),
        nearest=nearest,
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


def _radius_sq(n: int, relay_ranges: np.ndarray, d2: Radius) -> np.ndarray:
    """Squared link radius of each robot row and node column: (N + R,) for a shared d2 (d2^2 for
    robots, range^2 for relays); (B, N, N + R) for per-robot radii (min(r_i, r_j)^2 between
    robots)."""
    if np.ndim(d2) == 0:
        return _radius_sq_of(n, tuple(np.asarray(relay_ranges, float).tolist()), d2)
    r = np.asarray(d2, float)
    pair = np.minimum(r[:, :, None], r[:, None, :])
    relay = np.broadcast_to(
        np.asarray(relay_ranges, float) ** 2, (r.shape[0], n, len(relay_ranges))
    )
    return np.concatenate([pair * pair, relay], axis=-1)


@lru_cache(maxsize=CONSTANT_CACHE_SIZE)
def _radius_sq_of(n: int, relay_ranges: tuple[float, ...], d2: float) -> np.ndarray:
    """:func:`_radius_sq`, built once per configuration (read-only)."""
    out = np.concatenate([np.full(n, d2 * d2), np.asarray(relay_ranges, float) ** 2])
    out.flags.writeable = False
    return out


@lru_cache(maxsize=CONSTANT_CACHE_SIZE)
def _off_self(n: int, n_nodes: int) -> np.ndarray:
    """(N, N + R) read-only bool, False where a robot's row meets its own column."""
    mask = ~np.eye(n, n_nodes, dtype=bool)
    mask.flags.writeable = False
    return mask


def neighbor_rows(table: NeighborTable) -> np.ndarray:
    """(B, N, K) flat row ``b * N + j`` of the robot in each slot; ``B * N`` (a sentinel) elsewhere.

    Rows index arrays of shape (B * N + 1, ...) built by :func:`take_rows`.
    """
    batch, n, _ = table.ids.shape
    return np.where(table.robot, table.ids + (np.arange(batch) * n)[:, None, None], batch * n)


def take_rows(values: np.ndarray, rows: np.ndarray, fill: float | int | bool) -> np.ndarray:
    """Per-robot ``values`` (B, N, ...) at flat ``rows`` (from :func:`neighbor_rows`).

    The sentinel row ``B * N`` reads ``fill``, so masked slots need no ``np.where`` pass.
    """
    flat = values.reshape((-1,) + values.shape[2:])
    sentinel = np.full((1,) + flat.shape[1:], fill, dtype=values.dtype)
    return np.concatenate([flat, sentinel]).take(rows, axis=0)


def slot_of(
    table: NeighborTable, rows: np.ndarray, nodes: np.ndarray, *, dense: bool | None = None
) -> np.ndarray:
    """Where node ``nodes`` sits in the table of flat row ``rows``: slot + 1, or 0 if absent.

    ``rows`` (flat rows, ``B * N`` for none) and ``nodes`` (node ids >= 0; an id no table holds
    reads 0) broadcast together. Node ids are unique within a table, so the answer is well
    defined. With few nodes a dense (B * N + 1, N + R) slot map answers by one gather; it is never
    larger than one (B, N, K, K, K) array (``N + R <= K^3``). Larger swarms compare against each of
    the K slots in turn, O(N K^3) time but O(N K^2) memory, so nothing is (N, N). ``dense`` forces
    a path (both give identical answers).
    """
    batch, n, k_slots = table.ids.shape
    dtype = np.min_scalar_type(k_slots)
    # The map spans every node id present in the tables or the queries.
    width = max(int(table.ids.max(initial=0)), int(np.max(nodes, initial=0))) + 1
    if dense if dense is not None else width <= k_slots**3:
        # One spare column per row takes the writes of the empty slots, so the map is filled
        # without a boolean mask; queries (ids < width) never read it. The last row is the
        # sentinel's, all zeros.
        stride = width + 1
        slots = np.zeros((batch * n + 1) * stride, dtype)
        target = np.where(table.valid, table.ids, width).reshape(batch * n, k_slots)
        target += (np.arange(batch * n) * stride)[:, None]
        slots[target] = np.arange(1, k_slots + 1, dtype=dtype)
        return slots.take(rows * stride + nodes)
    ids = take_rows(table.ids, rows, EMPTY)  # (..., K)
    out = np.zeros(np.broadcast_shapes(rows.shape, nodes.shape), dtype)
    # One (B, N, K, K) pass per slot: a (B, N, K, K, K) match would cost K times the memory.
    for u in range(k_slots):
        np.putmask(out, ids[..., u] == nodes, dtype.type(u + 1))
    return out


@lru_cache(maxsize=CONSTANT_CACHE_SIZE)
def _off_diagonal(k_slots: int) -> np.ndarray:
    """(K, K) read-only bool, True off the diagonal: slot pairs ``s != t``."""
    mask = ~np.eye(k_slots, dtype=bool)
    mask.flags.writeable = False
    return mask


def _absent_node(table: NeighborTable) -> int:
    """A node id that no table holds (queries for it read slot 0)."""
    return int(table.ids.max(initial=0)) + 1


def pair_slots(table: NeighborTable) -> tuple[np.ndarray, np.ndarray]:
    """The slot lookups that the triplets and the 2-hop view share, by one :func:`slot_of` call.

    Args:
        table: the neighbour table.

    Returns:
        ``rows`` (B, N, K), from :func:`neighbor_rows`, and ``slots`` (B, N, K, K + 1) uint8:
        entry ``[s, t]`` for ``t < K`` is slot + 1 of the node in this robot's slot ``t`` within
        the table of the robot in its slot ``s``, entry ``[s, K]`` is slot + 1 of this robot
        itself there; 0 where the node is absent, slot ``s`` holds no robot or slot ``t`` is empty.
    """
    batch, n, k_slots = table.ids.shape
    rows = neighbor_rows(table)
    nodes = np.empty((batch, n, 1, k_slots + 1), np.int64)
    nodes[..., 0, :k_slots] = np.where(table.valid, table.ids, _absent_node(table))
    nodes[..., 0, k_slots] = np.arange(n)
    return rows, slot_of(table, rows[..., :, None], nodes)


def slot_angles(table: NeighborTable) -> np.ndarray:
    """(B, N, K, K) signed angle at each robot from its slot ``s`` to its slot ``t`` (rad).

    Computed where both slots hold a node, 0 elsewhere: the triplet angles and, read from the
    centre's row, the 2-hop angles. Equal bit for bit to :func:`signed_angle` of the two slots'
    vectors; only those entries are evaluated (most tables are partly empty).
    """
    batch, n, k_slots = table.ids.shape
    valid = table.valid.reshape(-1, k_slots)
    pick = np.flatnonzero(valid[:, :, None] & valid[:, None, :])  # flat (b, i, s, t)
    x = np.ascontiguousarray(table.rel[..., 0]).ravel()
    y = np.ascontiguousarray(table.rel[..., 1]).ravel()
    row = pick // k_slots  # flat (b, i, s)
    other = pick // (k_slots * k_slots) * k_slots + (pick - row * k_slots)  # flat (b, i, t)
    xs, ys, xt, yt = x[row], y[row], x[other], y[other]
    # cross2 and einsum's dot term by term; einsum's sum starts from +0.0, hence its + 0.0.
    cross = xs * yt - ys * xt + 0.0
    dot = xs * xt + ys * yt + 0.0
    out = np.zeros(batch * n * k_slots * k_slots)
    out[pick] = np.arctan2(cross, dot)
    return out.reshape(batch, n, k_slots, k_slots)


@dataclass(frozen=True)
class Triplets:
    """Triplets seen from their central agent ``j``: slot pair ``(s, t)`` of ``j``'s table.

    ``i`` is the robot in slot ``s`` and ``k`` the robot in slot ``t``; the triplet is ``(i, j, k)``
    (Definitions 2.1–2.3). Relays never form triplets.
    """

    theta: np.ndarray  # (B, N, K, K) signed angle theta_ijk at j (rad), 0 where not a triplet
    pair: np.ndarray  # (B, N, K, K) bool, s != t and both slots hold robots
    complete: np.ndarray  # (B, N, K, K) bool, i and k are also neighbours (Definition 2.2)

    @cached_property
    def connected(self) -> np.ndarray:
        """(B, N, K, K) bool: Connected Triplet, i and k not neighbours (Definition 2.1)."""
        return self.pair & ~self.complete

    @cached_property
    def connected_error(self) -> np.ndarray:
        """(B, N, K, K) :func:`angle_error` of each Connected Triplet (rad), 0 elsewhere."""
        return np.where(self.connected, angle_error(self.theta), 0.0)

    @cached_property
    def complete_per_centre(self) -> np.ndarray:
        """(B, N) int64 ordered slot pairs of each centre that are Complete Triplets."""
        return self.complete.sum(axis=(-1, -2))


def central_triplets(positions: np.ndarray, table: NeighborTable, d2: Radius) -> Triplets:
    """Classify every ordered slot pair of each robot's table as a triplet centred on it.

    Args:
        positions: (B, N, 2) robot positions (m).
        table: the neighbour table.
        d2: sensing radius (m) or per-robot radii (:data:`Radius`).
    """
    rows, slots = pair_slots(table)
    return _triplets(positions, table, d2, rows, slots, slot_angles(table))


def _triplets(
    positions: np.ndarray,
    table: NeighborTable,
    d2: Radius,
    rows: np.ndarray,
    slots: np.ndarray,
    angles: np.ndarray,
) -> Triplets:
    """:func:`central_triplets` from the shared lookups of :func:`pair_slots` and the angles."""
    robot = table.robot
    k_slots = robot.shape[-1]
    pair = robot[..., :, None] & robot[..., None, :] & _off_diagonal(k_slots)
    # k in i's table means linked (the table holds exactly the nodes with beta <= d2^2, by the
    # same formula); k absent is unlinked unless i's table overflowed, where only the distance
    # can tell.
    complete = pair & (slots[..., :k_slots] > 0)
    overflowed = table.overflow > 0
    if overflowed.any():
        # Only centres with an overflowed robot neighbour can hold such a triplet.
        near = take_rows(overflowed, rows, False)  # (B, N, K): slot s's robot overflowed
        b, c = np.nonzero(near.any(axis=-1))
        f, s, t = np.nonzero(pair[b, c] & ~complete[b, c] & near[b, c][..., :, None])
        b, c = b[f], c[f]
        ends_s, ends_t = table.ids[b, c, s], table.ids[b, c, t]
        diff = positions[b, ends_t] - positions[b, ends_s]
        complete[b, c, s, t] = np.einsum("...k,...k->...", diff, diff) <= pair_radius_sq(
            d2, b, ends_s, ends_t
        )
    return Triplets(theta=np.where(pair, angles, 0.0), pair=pair, complete=complete)


def slot_values(values: np.ndarray) -> np.ndarray:
    """(B * N + 1, K + 1) per-slot ``values`` (B, N, K) indexed by ``[flat row, slot + 1]``.

    Column 0 (absent) and the sentinel row read zeros, so a slot lookup of :func:`slot_of` reads
    the value of the slot it found, or 0.
    """
    batch, n, k_slots = values.shape
    out = np.zeros((batch * n + 1, k_slots + 1), values.dtype)
    out[:-1, 1:] = values.reshape(batch * n, k_slots)
    return out


@dataclass(frozen=True)
class HopTable:
    """One communication hop: what each robot neighbour ``j`` (slot ``s``) reports of its own table.

    Entry ``(s, t)`` of robot ``i`` is node ``k`` in slot ``t`` of ``j``'s table. Relays report
    nothing (their rows are empty). ``theta`` is ``theta_ijk`` measured by ``j`` (Section 4.2.1:
    "the central vertex ... can transmit this information to its neighbours").

    The fields are the compact form (flat rows and slot lookups into the neighbour table); the
    (B, N, K, K) views ``ids``, ``rel``, ``valid``, ``is_self``, ``is_relay``, ``phase``,
    ``my_phase`` and ``pair_phase`` are read from it on first use.
    """

    rows: np.ndarray  # (B, N, K) int64 flat row b * N + j of the robot in slot s, B * N if none
    self_slot: np.ndarray  # (B, N, K) uint8 slot + 1 of i in j's table, 0 if absent or no robot
    my_slot: np.ndarray  # (B, N, K, K) uint8 slot + 1 of k in i's own table, 0 if none or k == i
    pair_slot: np.ndarray  # (B, N, K, K) uint8 slot + 1 of robot t in robot s's table, else 0
    is_my_neighbor: np.ndarray  # (B, N, K, K) bool, k != i is also linked to i
    theta: np.ndarray  # (B, N, K, K) signed theta_ijk at j (rad), 0 where invalid or k == i
    source: InitVar[NeighborTable]
    """The neighbour table the hop is read from."""
    source_phase: InitVar[np.ndarray]
    """(B, N, K) int8 link phases of the table's slots."""

    def __post_init__(self, source: NeighborTable, source_phase: np.ndarray) -> None:
        object.__setattr__(self, "_source", source)
        object.__setattr__(self, "_source_phase", source_phase)

    @cached_property
    def ids(self) -> np.ndarray:
        """(B, N, K, K) node ids k, EMPTY where invalid."""
        return take_rows(self._source.ids, self.rows, EMPTY)

    @cached_property
    def rel(self) -> np.ndarray:
        """(B, N, K, K, 2) q_k - q_j (m), zeros where invalid."""
        return take_rows(self._source.rel, self.rows, 0.0)

    @cached_property
    def valid(self) -> np.ndarray:
        """(B, N, K, K) bool: neighbour s reports a node in its slot t."""
        return take_rows(self._source.valid, self.rows, False)

    @cached_property
    def is_self(self) -> np.ndarray:
        """(B, N, K, K) bool: k == i."""
        k_slots = self.rows.shape[-1]
        return self.self_slot[..., None] == np.arange(1, k_slots + 1, dtype=self.self_slot.dtype)

    @cached_property
    def is_relay(self) -> np.ndarray:
        """(B, N, K, K) bool: k is a relay."""
        return take_rows(self._source.is_relay, self.rows, False)

    @cached_property
    def phase(self) -> np.ndarray:
        """(B, N, K, K) int8 phase of link j-k (swarm_env.links)."""
        return take_rows(self._source_phase, self.rows, 0).astype(np.int8, copy=False)

    @cached_property
    def my_phase(self) -> np.ndarray:
        """(B, N, K, K) int8 phase of this robot's own link i-k (NONE if none)."""
        batch, n, _ = self.rows.shape
        own = np.arange(batch * n).reshape(batch, n, 1, 1)
        return slot_values(self._source_phase)[own, self.my_slot].astype(np.int8, copy=False)

    @cached_property
    def pair_phase(self) -> np.ndarray:
        """(B, N, K, K) int8 phase of link s-t of i's neighbours, as s has it."""
        phase_of = slot_values(self._source_phase)
        return phase_of[self.rows[..., :, None], self.pair_slot].astype(np.int8, copy=False)


def two_hop(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    table: NeighborTable,
    phase: np.ndarray,
    d2: Radius,
) -> tuple[Triplets, HopTable]:
    """The triplets centred on every robot and its 2-hop view, sharing their lookups and angles.

    The 2-hop view is built from the neighbour tables in O(N K^2).

    Args:
        positions: (B, N, 2) robot positions (m).
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).
        table: the neighbour table.
        phase: (B, N, K) int8 link phases of the table's slots.
        d2: sensing radius (m) or per-robot radii (:data:`Radius`).

    Returns:
        The :class:`Triplets` (as :func:`central_triplets`) and the :class:`HopTable`.
    """
    rows, slots = pair_slots(table)
    angles = slot_angles(table)
    triplets = _triplets(positions, table, d2, rows, slots, angles)
    hop = _hop(positions, relay_positions, relay_ranges, table, phase, d2, rows, slots, angles)
    return triplets, hop


def _hop(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    table: NeighborTable,
    phase: np.ndarray,
    d2: Radius,
    rows: np.ndarray,
    slots: np.ndarray,
    angles: np.ndarray,
) -> HopTable:
    """The 2-hop view of :func:`two_hop` from the shared lookups of :func:`pair_slots` and the
    slot angles."""
    robot = table.robot
    batch, n, k_slots = table.ids.shape
    self_slot = np.ascontiguousarray(slots[..., k_slots])
    # Robot i's entry (s, t) is row (j, u) of j's own lookups, u being i's slot in j's table:
    # slots[j, u, t] is where j's t-th node sits in i's table, and angles[j, u, t] is theta_ijk
    # as j measures it (q_ji is the same vector as -q_ij, bit for bit, unless a component is 0).
    # A zero sentinel row answers for slots without a robot.
    sentinel = batch * n * k_slots
    pick = np.where(self_slot > 0, rows * k_slots + self_slot - 1, sentinel)
    by_row = np.zeros((sentinel + 1, k_slots), slots.dtype)
    by_row[:-1] = slots[..., :k_slots].reshape(-1, k_slots)
    my_slot = by_row.take(pick, axis=0)
    by_row = np.zeros((sentinel + 1, k_slots))
    by_row[:-1] = angles.reshape(-1, k_slots)
    theta = by_row.take(pick, axis=0)
    # Where j's table dropped i (it overflowed) or a component of q_ij is exactly 0 (its sign of
    # zero could differ from q_ji's), look up and measure directly.
    redo = robot & ((self_slot == 0) | (table.rel[..., 0] == 0.0) | (table.rel[..., 1] == 0.0))
    if redo.any():
        b, c, s = np.nonzero(redo)
        j_rows = rows[b, c, s]
        ids_j = table.ids.reshape(-1, k_slots)[j_rows]
        others = table.valid.reshape(-1, k_slots)[j_rows] & (ids_j != c[:, None])
        nodes = np.where(others, ids_j, _absent_node(table))
        my_slot[b, c, s] = slot_of(table, (b * n + c)[:, None], nodes)
        measured = signed_angle(-table.rel[b, c, s][:, None, :],
                                table.rel.reshape(-1, k_slots, 2)[j_rows])
        theta[b, c, s] = np.where(others, measured, 0.0)
    # k in i's table is linked; absent, only an overflowed table leaves the distance to decide.
    linked = my_slot > 0
    overflowed = table.overflow > 0
    if overflowed.any():
        b, c = np.nonzero(overflowed)
        ids = take_rows(table.ids, rows[b, c], EMPTY)  # (F, K, K) the overflowed robots' hops
        others = take_rows(table.valid, rows[b, c], False) & (ids != c[:, None, None])
        f, s, t = np.nonzero(others & ~linked[b, c])
        b, c, kk = b[f], c[f], ids[f, s, t]
        diff = node_positions(positions, relay_positions)[b, kk] - positions[b, c]
        beta = np.einsum("...k,...k->...", diff, diff)
        if np.ndim(d2) == 0:
            linked[b, c, s, t] = beta <= _radius_sq(n, relay_ranges, d2)[kk]
        else:
            linked[b, c, s, t] = beta <= _radius_sq(n, relay_ranges, d2)[b, c, kk]
    pair_slot = slots[..., :k_slots] * robot[:, :, None, :]  # robot t only
    return HopTable(
        rows=rows,
        self_slot=self_slot,
        my_slot=my_slot,
        pair_slot=pair_slot,
        is_my_neighbor=linked,
        theta=theta,
        source=table,
        source_phase=phase,
    )
