"""The network's components every step, for the whole batch (leading batch dimension B).

What :func:`swarm_env.metrics.connectivity` reads: the component labels of the working robots
and the relays from the step's neighbour tables, how many components there are, the share of
relays that reach the swarm, and the pieces cut off between two steps (``connectivity_lost``).
Whole-array numpy over every copy at once; the one-graph functions of :mod:`swarm_env.graph`
(whose node indexing and link rules these follow) are the per-copy reference.
"""

from __future__ import annotations

import operator

import numpy as np

from swarm_env.graph import squared_distances

NOT_IN_NETWORK: int = -1
"""Component label of a robot that is not in the network (it has failed: a failed robot relays
nothing, ``EnvConfig.failure_rate``)."""
SMALL_LABELS: int = 64
"""Most labels :func:`component_count` and :func:`relays_reachable` count in Python: below it a
loop over a list beats numpy's fixed cost per call (a single env's step has N + R labels)."""
SMALL_SLOTS: int = 256
"""Most neighbour slots (B N K) whose components :func:`batch_component_labels` finds by a
union-find over Python lists rather than in whole-array operations, whose fixed cost is larger
there."""


def relay_links(relay_positions: np.ndarray, relay_ranges: np.ndarray) -> np.ndarray:
    """(B, R, R) bool relay-relay links: within the larger of the two ranges (Section 6.1).

    Args:
        relay_positions: (B, R, 2) relay positions (m).
        relay_ranges: (R,) relay ranges (m).

    Returns:
        The symmetric link matrix, False on the diagonal; the rule of :func:`node_edges`.
    """
    ranges = np.asarray(relay_ranges, dtype=np.float64)
    if ranges.shape[0] == 0:
        return np.zeros((relay_positions.shape[0], 0, 0), bool)
    reach = np.maximum(ranges[:, None], ranges[None, :])
    beta = squared_distances(relay_positions[:, :, None, :], relay_positions[:, None, :, :])
    linked = beta <= reach * reach
    linked &= ~np.eye(ranges.shape[0], dtype=bool)
    return linked


def _smallest_node_components(size: int, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(size,) the smallest node of each node's component, for undirected edges ``u[e]-v[e]``.

    Min-label hooking with pointer jumping, in whole-array operations: every node points at a
    node no larger than itself (so the pointers form a forest whose roots are fixed points);
    each round, along every edge, the larger of the two roots is hooked under the smaller, then
    every pointer jumps to its root. A round with an edge between two roots removes at least one
    root, and the smallest node of a component is always a root, so the rounds end with one
    root per component: its smallest node. Far cheaper than a sparse solver's set-up on the
    small graphs of a step (a few rounds of O(E) work).
    """
    parent = np.arange(size, dtype=np.int64)
    while True:
        pu, pv = parent[u], parent[v]
        cross = pu != pv
        if not cross.any():
            return parent
        pu, pv = pu[cross], pv[cross]
        np.minimum.at(parent, np.maximum(pu, pv), np.minimum(pu, pv))
        while True:
            jumped = parent[parent]
            if np.array_equal(jumped, parent):
                break
            parent = jumped


def batch_component_labels(
    ids: np.ndarray,
    valid: np.ndarray,
    working: np.ndarray,
    relay_linked: np.ndarray,
    extra_edges: np.ndarray | None = None,
) -> np.ndarray:
    """Connected components of every copy's network of working robots and relays, at once.

    Robots are nodes ``0 .. N-1`` and relays ``N .. N+R-1`` (``docs/architecture.md``). The
    robot-robot and robot-relay links are read from each robot's neighbour slots, the
    relay-relay links from ``relay_linked``; a robot that is not working (and every link to it)
    is left out. All copies are solved together as one block-diagonal graph in whole-array
    operations (:func:`_smallest_node_components`), with no Python loop over robots or copies;
    up to :data:`SMALL_SLOTS` slots in all (a single env's step), a union-find over Python lists
    gives the same labels faster (:func:`_small_component_labels`).

    Args:
        ids: (B, N, K) int node ids of each robot's neighbours; entries where ``valid`` is
            False are ignored.
        valid: (B, N, K) bool, the slot holds a link.
        working: (B, N) bool, the robot is in the network (has not failed).
        relay_linked: (B, R, R) bool relay-relay links (:func:`relay_links`).
        extra_edges: optional (E, 3) int rows ``(copy, a, b)`` of further links (e.g. those a
            full neighbour table left out); links with a non-working robot end are ignored.

    Returns:
        (B, N + R) int64 labels: each node's label is the smallest node index of its component;
        :data:`NOT_IN_NETWORK` for robots that are not working.

    Raises:
        ValueError: on inconsistent shapes or node ids out of range.
    """
    ids = np.asarray(ids)
    valid = np.asarray(valid, dtype=bool)
    working = np.asarray(working, dtype=bool)
    relay_linked = np.asarray(relay_linked, dtype=bool)
    if ids.ndim != 3 or valid.shape != ids.shape:
        raise ValueError(
            f"ids and valid must share a (B, N, K) shape, got {ids.shape} and {valid.shape}."
        )
    batch, n, k = ids.shape
    if working.shape != (batch, n):
        raise ValueError(f"working must have shape {(batch, n)}, got {working.shape}.")
    if relay_linked.ndim != 3 or relay_linked.shape[0] != batch or (
        relay_linked.shape[1] != relay_linked.shape[2]
    ):
        raise ValueError(
            f"relay_linked must have shape ({batch}, R, R), got {relay_linked.shape}."
        )
    r = relay_linked.shape[1]
    m = n + r
    if ids.size <= SMALL_SLOTS and ids.dtype.kind in "iu":
        return _small_component_labels(ids, valid, working, relay_linked, extra_edges)
    if np.any(valid & ((ids < 0) | (ids >= m))):
        raise ValueError(
            f"ids must index nodes in [0, {m}) where valid, got {ids[valid].tolist()}."
        )
    node_working = np.concatenate([working, np.ones((batch, r), bool)], axis=1)  # (B, M)
    offset = (np.arange(batch, dtype=np.int64) * m)[:, None, None]
    target = np.where(valid, ids, 0) + offset  # (B, N, K) flat node index of each slot's end
    linked = valid & working[:, :, None] & node_working.ravel()[target]
    source = np.arange(batch * m, dtype=np.int64).reshape(batch, m, 1)[:, :n]  # (B, N, 1)
    u, v = [np.broadcast_to(source, linked.shape)[linked]], [target[linked]]
    if r:
        b, a, c = np.nonzero(relay_linked)
        u.append(b * m + n + a)
        v.append(b * m + n + c)
    if extra_edges is not None and len(extra_edges):
        extra = np.asarray(extra_edges, dtype=np.int64).reshape(-1, 3)
        both = node_working[extra[:, 0], extra[:, 1]] & node_working[extra[:, 0], extra[:, 2]]
        extra = extra[both]
        u.append(extra[:, 0] * m + extra[:, 1])
        v.append(extra[:, 0] * m + extra[:, 2])
    roots = _smallest_node_components(batch * m, np.concatenate(u), np.concatenate(v))
    labels = roots.reshape(batch, m) - offset[:, :, 0]
    labels[~node_working] = NOT_IN_NETWORK
    return labels


def _root(parent: list[int], x: int) -> int:
    """The root of node ``x`` in the union-find forest ``parent``, halving the path on the way."""
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


def _small_component_labels(
    ids: np.ndarray,
    valid: np.ndarray,
    working: np.ndarray,
    relay_linked: np.ndarray,
    extra_edges: np.ndarray | None,
) -> np.ndarray:
    """:func:`batch_component_labels` of a few small copies (arguments checked there but for
    the ids' range), by union-find over Python lists: the same labels, the same errors.

    Each union hooks the larger root under the smaller, so every root is the smallest node of
    its set, which is the label the whole-array solver gives.
    """
    batch, n, _ = ids.shape
    r = relay_linked.shape[1]
    m = n + r
    copy, robot, _ = np.nonzero(valid)
    ends = ids[valid].tolist()
    if ends and not (min(ends) >= 0 and max(ends) < m):
        raise ValueError(f"ids must index nodes in [0, {m}) where valid, got {ends}.")
    # Every copy's links: the slots', then the relay-relay links and the extra edges.
    links: list[list[tuple[int, int]]] = [[] for _ in range(batch)]
    for b, i, j in zip(copy.tolist(), robot.tolist(), ends, strict=True):
        links[b].append((i, j))
    if r:
        for b, a, c in np.argwhere(relay_linked).tolist():
            links[b].append((n + a, n + c))
    if extra_edges is not None and len(extra_edges):
        for b, a, c in np.asarray(extra_edges, dtype=np.int64).reshape(-1, 3).tolist():
            links[b].append((a, c))
    relays_working = [True] * r
    rows = []
    for robots_working, edges in zip(working.tolist(), links, strict=True):
        node_working = robots_working + relays_working
        parent = list(range(m))
        for a, c in edges:
            if node_working[a] and node_working[c]:
                # The two roots (the find of _root, inline: the loop's hot path).
                while parent[a] != a:
                    parent[a] = parent[parent[a]]
                    a = parent[a]
                while parent[c] != c:
                    parent[c] = parent[parent[c]]
                    c = parent[c]
                if a < c:
                    parent[c] = a
                elif c < a:
                    parent[a] = c
        rows.append([_root(parent, x) if node_working[x] else NOT_IN_NETWORK for x in range(m)])
    return np.array(rows, np.int64).reshape(batch, m)


def component_count(labels: np.ndarray) -> np.ndarray:
    """(B,) int64 components of the network of labels ``labels`` (:func:`batch_component_labels`):
    the nodes that are their component's smallest node. Nodes not in the network count in none."""
    labels = np.asarray(labels)
    if labels.size <= SMALL_LABELS:
        # A step's few labels: counted in Python, without numpy's per-call overhead.
        return np.array(
            [sum(map(operator.eq, row, range(len(row)))) for row in labels.tolist()], np.int64
        )
    return (labels == np.arange(labels.shape[-1])).sum(axis=-1).astype(np.int64, copy=False)


def relays_reachable(labels: np.ndarray, n_robots: int) -> np.ndarray:
    """(B,) float64 share of the relays whose component holds a working robot.

    A component's label is its smallest node and robots come first, so a relay is connected to
    the swarm exactly when its label is a robot's index. 1.0 without relays (none is cut off).
    """
    labels = np.asarray(labels)
    r = labels.shape[1] - n_robots
    if labels.size <= SMALL_LABELS:
        # The same float64 quotient (an exact count over r) as the array branch.
        n = int(n_robots)
        return np.array(
            [sum(label < n for label in row[n:]) / r if r else 1.0 for row in labels.tolist()],
            np.float64,
        )
    if r == 0:
        return np.ones(labels.shape[0])
    return np.add.reduce(labels[:, n_robots:] < n_robots, axis=-1, dtype=np.float64) / r


def cut_events(previous: np.ndarray, labels: np.ndarray, n_robots: int) -> np.ndarray:
    """(B,) int64 pieces cut off the network between two steps.

    The nodes followed are the robots in the network at both steps and the relays that were
    reachable (:func:`relays_reachable`) at the first. Each component of those nodes at the
    first step that now lies in ``p`` components counts ``p - 1`` events: a robot, a group of
    robots or a reachable relay cut off from the rest. Merges count nothing.

    Args:
        previous: (B, M) labels at the first step (:func:`batch_component_labels`).
        labels: (B, M) labels at the second.
        n_robots: robots N (nodes ``0 .. N-1``).
    """
    previous = np.asarray(previous, dtype=np.int64)
    labels = np.asarray(labels, dtype=np.int64)
    if previous.shape != labels.shape or previous.ndim != 2:
        raise ValueError(
            f"previous and labels must share a (B, M) shape, got {previous.shape} and "
            f"{labels.shape}."
        )
    batch, m = labels.shape
    if np.array_equal(previous, labels):
        # The common step: no component changed.
        return np.zeros(batch, np.int64)
    followed = (previous >= 0) & (labels >= 0)
    followed[:, n_robots:] &= previous[:, n_robots:] < n_robots
    copy = np.broadcast_to(np.arange(batch, dtype=np.int64)[:, None], (batch, m))[followed]
    before, after = previous[followed], labels[followed]
    pieces = np.unique((copy * m + before) * m + after)
    groups = np.unique(copy * m + before)
    return (
        np.bincount(pieces // (m * m), minlength=batch)
        - np.bincount(groups // m, minlength=batch)
    ).astype(np.int64, copy=False)
