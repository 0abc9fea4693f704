"""Naive reference implementations of the pure core modules, used only by the tests.

Everything here is written one node at a time, with plain Python loops, straight from the paper's
definitions (Section 2.2, Definitions 2.1-2.3) and ``docs/architecture.md``, so that the
vectorised code in ``swarm_env`` is checked against an independent reading rather than against
itself. Angles use the paper's ``arccos`` (eq. 2.3) and take their sign from the cross product,
not ``atan2``. Functions take the same batched arrays as the code under test and loop over the
batch too.

It also holds the random scenes shared by the hypothesis tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

EMPTY = -1
"""Node id of an empty neighbour slot."""
NONE, DISPERSING, CONFINED, NEW = 0, 1, 2, 3
"""Link phases of the architecture notes."""
PHASE_COLUMNS = (DISPERSING, CONFINED, NEW)
"""Order of the one-hot phase columns in the observation."""
TARGET_ANGLE = math.pi / 3
"""Equilateral inter-agent angle (rad)."""

# ----------------------------------------------------------------------------------------------
# Scenes
# ----------------------------------------------------------------------------------------------

MAX_ROBOTS = 12
MAX_RELAYS = 2
MAX_SLOTS = 8
MAX_BATCH = 3
LATTICE_STEP = 0.5
"""Grid step (m) of lattice scenes: dyadic, so every distance and sum is exact in float64."""
LATTICE_RADII = (0.5, 0.75, 1.0, 1.25)
"""Sensing radii (m) of lattice scenes: several fall exactly on lattice distances."""
LATTICE_RELAY_RANGES = (0.5, 1.0, 1.5)


@dataclass(frozen=True)
class Scene:
    """A batch of configurations plus the parameters the core functions take."""

    positions: np.ndarray  # (B, N, 2) robot positions (m)
    relay_positions: np.ndarray  # (B, R, 2) relay positions (m)
    relay_ranges: np.ndarray  # (R,) relay ranges (m)
    d1: float
    d2: float
    switch_tol: float
    k: int  # max_neighbors
    seed: int  # for the scene's own extra draws (phases, actions)

    @property
    def n(self) -> int:
        return self.positions.shape[1]

    @property
    def batch(self) -> int:
        return self.positions.shape[0]

    def rng(self) -> np.random.Generator:
        return np.random.default_rng(self.seed + 1)


def continuous_scene(seed: int, n: int, n_relays: int, k: int, batch: int, spread: float) -> Scene:
    """Uniform random robots in a square sized by ``spread`` (small spread: crowded, overflow)."""
    rng = np.random.default_rng(seed)
    d2 = float(rng.uniform(0.6, 1.5))
    d1 = float(rng.uniform(0.5, 0.95)) * d2
    switch_tol = float(rng.uniform(0.01, 0.1)) * d1
    side = spread * d2 * math.sqrt(n)
    positions = rng.uniform(0.0, side, size=(batch, n, 2))
    relay_positions = rng.uniform(-0.5 * side, 1.5 * side, size=(batch, n_relays, 2))
    relay_ranges = rng.uniform(0.3, 3.0, size=n_relays) * d2
    return Scene(positions, relay_positions, relay_ranges, d1, d2, switch_tol, k, seed)


def lattice_scene(seed: int, n: int, n_relays: int, k: int, batch: int) -> Scene:
    """Distinct nodes on a dyadic grid: exact distance ties, collinear triplets, links at d2."""
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n + n_relays)) + 1
    cells = np.array([(x, y) for x in range(side) for y in range(side)], dtype=float)
    positions = np.empty((batch, n, 2))
    relay_positions = np.empty((batch, n_relays, 2))
    for b in range(batch):
        chosen = cells[rng.choice(len(cells), size=n + n_relays, replace=False)] * LATTICE_STEP
        positions[b], relay_positions[b] = chosen[:n], chosen[n:]
    d2 = float(rng.choice(LATTICE_RADII))
    d1 = 0.75 * d2
    switch_tol = 0.0625 * d2
    relay_ranges = rng.choice(LATTICE_RELAY_RANGES, size=n_relays).astype(float)
    return Scene(positions, relay_positions, relay_ranges, d1, d2, switch_tol, k, seed)


@st.composite
def scenes(
    draw: st.DrawFn,
    *,
    min_n: int = 1,
    max_n: int = MAX_ROBOTS,
    lattice: bool | None = None,
    max_batch: int = MAX_BATCH,
) -> Scene:
    """Random scenes: N robots, 0..2 relays, K in 1..8 (often fewer than in range), B copies.

    The sizes come from the drawn seed rather than from hypothesis integers, which pile up at
    their lower bound (a third of the examples would have N = 1).
    """
    seed = draw(st.integers(0, 2**31 - 1))
    sizes = np.random.default_rng(seed + 2)
    n = int(sizes.integers(min_n, max_n + 1))
    n_relays = int(sizes.integers(0, MAX_RELAYS + 1))
    k = int(sizes.integers(1, MAX_SLOTS + 1))
    batch = int(sizes.integers(1, max_batch + 1))
    use_lattice = draw(st.booleans()) if lattice is None else lattice
    if use_lattice:
        return lattice_scene(seed, n, n_relays, k, batch)
    spread = draw(st.sampled_from((0.3, 0.6, 1.0, 1.5)))
    return continuous_scene(seed, n, n_relays, k, batch, spread)


def well_conditioned(scene: Scene, margin: float = 1e-6) -> bool:
    """No squared distance within ``margin`` of a threshold or of another in the same row.

    Transformed scenes (rotated, relabelled) round differently; away from every threshold and tie
    their tables, masks and phases cannot change.
    """
    d1, tol = scene.d1, scene.switch_tol
    thresholds = [scene.d2**2, (d1 - tol) ** 2, (d1 + tol) ** 2]
    thresholds += [float(r) ** 2 for r in scene.relay_ranges]
    for b in range(scene.batch):
        nodes = all_nodes(scene.positions[b], scene.relay_positions[b])
        for i in range(scene.n):
            row = sorted(squared_distance(nodes[i], nodes[m]) for m in range(len(nodes)) if m != i)
            if any(abs(x - t) < margin for x in row for t in thresholds):
                return False
            if any(b2 - b1 < margin for b1, b2 in zip(row, row[1:], strict=False)):
                return False
    return True


# ----------------------------------------------------------------------------------------------
# Geometry
# ----------------------------------------------------------------------------------------------


def squared_distance(a: np.ndarray, b: np.ndarray) -> float:
    """beta between two points (eq. 2.2)."""
    dx = float(b[0]) - float(a[0])
    dy = float(b[1]) - float(a[1])
    return dx * dx + dy * dy


def all_nodes(positions: np.ndarray, relay_positions: np.ndarray) -> list[np.ndarray]:
    """Robots then relays."""
    return [np.asarray(p, float) for p in positions] + [
        np.asarray(p, float) for p in relay_positions
    ]


def link_radius(a: int, b: int, n: int, d2: float, relay_ranges: np.ndarray) -> float:
    """Radius of the link rule: d2 between robots, the relay's range, the larger of two relays'."""
    a_relay, b_relay = a >= n, b >= n
    if not a_relay and not b_relay:
        return d2
    if a_relay and b_relay:
        return max(float(relay_ranges[a - n]), float(relay_ranges[b - n]))
    return float(relay_ranges[(a if a_relay else b) - n])


def linked(nodes: list[np.ndarray], a: int, b: int, n: int, d2: float, ranges: np.ndarray) -> bool:
    """Whether distinct nodes ``a`` and ``b`` are linked."""
    radius = link_radius(a, b, n, d2, ranges)
    return squared_distance(nodes[a], nodes[b]) <= radius * radius


def inter_agent_angle(qi: np.ndarray, qj: np.ndarray, qk: np.ndarray) -> float:
    """theta_ijk at centre j (eq. 2.3), signed counter-clockwise from q_ji to q_jk."""
    ax, ay = float(qi[0]) - float(qj[0]), float(qi[1]) - float(qj[1])
    bx, by = float(qk[0]) - float(qj[0]), float(qk[1]) - float(qj[1])
    cosine = (ax * bx + ay * by) / (math.hypot(ax, ay) * math.hypot(bx, by))
    magnitude = math.acos(min(1.0, max(-1.0, cosine)))
    cross = ax * by - ay * bx
    # A collinear triplet (cross == 0) keeps the non-negative arccos: pi, never -pi.
    return -magnitude if cross < 0 else magnitude


def neighbour_table(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    d2: float,
    k: int,
) -> dict[str, np.ndarray]:
    """Every robot's candidates in range, sorted by (distance, id), first ``k`` kept."""
    batch, n, _ = positions.shape
    out = {
        "ids": np.full((batch, n, k), EMPTY, np.int64),
        "rel": np.zeros((batch, n, k, 2)),
        "beta": np.zeros((batch, n, k)),
        "valid": np.zeros((batch, n, k), bool),
        "is_relay": np.zeros((batch, n, k), bool),
        "robot": np.zeros((batch, n, k), bool),
        "degree": np.zeros((batch, n), np.int64),
        "n_in_range": np.zeros((batch, n), np.int64),
        "overflow": np.zeros((batch, n), np.int64),
        "nearest": np.full((batch, n), np.inf),
    }
    for b in range(batch):
        nodes = all_nodes(positions[b], relay_positions[b])
        for i in range(n):
            candidates = []
            for m in range(len(nodes)):
                if m == i:
                    continue
                beta = squared_distance(nodes[i], nodes[m])
                if m < n:
                    out["nearest"][b, i] = min(out["nearest"][b, i], math.sqrt(beta))
                if linked(nodes, i, m, n, d2, relay_ranges):
                    candidates.append((beta, m))
                    out["degree"][b, i] += m < n
            candidates.sort()
            out["n_in_range"][b, i] = len(candidates)
            out["overflow"][b, i] = max(0, len(candidates) - k)
            for slot, (beta, m) in enumerate(candidates[:k]):
                out["ids"][b, i, slot] = m
                out["rel"][b, i, slot] = nodes[m] - nodes[i]
                out["beta"][b, i, slot] = beta
                out["valid"][b, i, slot] = True
                out["is_relay"][b, i, slot] = m >= n
                out["robot"][b, i, slot] = m < n
    return out


def triplets(positions: np.ndarray, table: dict[str, np.ndarray], d2: float) -> dict:
    """Every ordered slot pair (s, t) of centre j's table: Connected/Complete and theta_ijk."""
    batch, n, k = table["ids"].shape
    theta = np.zeros((batch, n, k, k))
    pair = np.zeros((batch, n, k, k), bool)
    complete = np.zeros((batch, n, k, k), bool)
    for b in range(batch):
        for j in range(n):
            for s in range(k):
                for t in range(k):
                    i, m = table["ids"][b, j, s], table["ids"][b, j, t]
                    if s == t or not table["robot"][b, j, s] or not table["robot"][b, j, t]:
                        continue
                    pair[b, j, s, t] = True
                    # Definition 2.2: i also senses k; otherwise Definition 2.1 (Connected).
                    complete[b, j, s, t] = (
                        squared_distance(positions[b, i], positions[b, m]) <= d2 * d2
                    )
                    theta[b, j, s, t] = inter_agent_angle(
                        positions[b, i], positions[b, j], positions[b, m]
                    )
    return {"theta": theta, "pair": pair, "complete": complete, "connected": pair & ~complete}


def hop_table(
    positions: np.ndarray,
    relay_positions: np.ndarray,
    relay_ranges: np.ndarray,
    table: dict[str, np.ndarray],
    phase: np.ndarray,
    d2: float,
) -> dict[str, np.ndarray]:
    """What each robot neighbour j (slot s) of robot i reports of its t-th neighbour k."""
    batch, n, k = table["ids"].shape
    shape = (batch, n, k, k)
    out = {
        "ids": np.full(shape, EMPTY, np.int64),
        "rel": np.zeros(shape + (2,)),
        "valid": np.zeros(shape, bool),
        "is_self": np.zeros(shape, bool),
        "is_relay": np.zeros(shape, bool),
        "is_my_neighbor": np.zeros(shape, bool),
        "theta": np.zeros(shape),
        "phase": np.zeros(shape, np.int8),
        "my_phase": np.zeros(shape, np.int8),
        "pair_phase": np.zeros(shape, np.int8),
    }
    for b in range(batch):
        nodes = all_nodes(positions[b], relay_positions[b])
        ids = table["ids"][b]
        for i in range(n):
            own = list(ids[i])
            for s in range(k):
                if not table["robot"][b, i, s]:
                    continue  # empty slot or relay: reports nothing
                j = ids[i, s]
                for t in range(k):
                    node = ids[j, t]
                    if table["valid"][b, j, t]:
                        out["ids"][b, i, s, t] = node
                        out["rel"][b, i, s, t] = nodes[node] - nodes[j]
                        out["valid"][b, i, s, t] = True
                        out["is_self"][b, i, s, t] = node == i
                        out["is_relay"][b, i, s, t] = node >= n
                        out["phase"][b, i, s, t] = phase[b, j, t]
                        if node != i:
                            out["is_my_neighbor"][b, i, s, t] = linked(
                                nodes, i, node, n, d2, relay_ranges
                            )
                            out["theta"][b, i, s, t] = inter_agent_angle(
                                nodes[i], nodes[j], nodes[node]
                            )
                            if node in own:
                                out["my_phase"][b, i, s, t] = phase[b, i, own.index(node)]
                    # Link between i's neighbours in slots s and t, as j = slot s holds it.
                    other = ids[i, t]
                    if table["robot"][b, i, t] and other in list(ids[j]):
                        out["pair_phase"][b, i, s, t] = phase[b, j, list(ids[j]).index(other)]
    return out


# ----------------------------------------------------------------------------------------------
# Link phases
# ----------------------------------------------------------------------------------------------


def first_phase(beta: float, d1: float, switch_tol: float) -> int:
    """Phase of a robot link when first seen (thresholds on beta, as the notes state them)."""
    if beta < (d1 - switch_tol) ** 2:
        return DISPERSING
    if beta > (d1 + switch_tol) ** 2:
        return NEW
    return CONFINED


def next_phase(phase: int, beta: float, d1: float, switch_tol: float) -> int:
    """t*_ij: DISPERSING reaches d1 - tol; t**_ij: NEW reaches d1 + tol. CONFINED stays."""
    if phase == DISPERSING and beta >= (d1 - switch_tol) ** 2:
        return CONFINED
    if phase == NEW and beta <= (d1 + switch_tol) ** 2:
        return CONFINED
    return phase


def carried_phases(
    prev_ids: np.ndarray,
    prev_phase: np.ndarray,
    ids: np.ndarray,
    robot: np.ndarray,
    beta: np.ndarray,
    d1: float,
    switch_tol: float,
) -> np.ndarray:
    """Each current robot link takes its phase from the same neighbour in the previous row."""
    out = np.zeros(ids.shape, np.int8)
    for idx in np.ndindex(ids.shape[:-1]):
        memory = {int(m): int(p) for m, p in zip(prev_ids[idx], prev_phase[idx], strict=True) if p}
        for slot in range(ids.shape[-1]):
            if not robot[idx + (slot,)]:
                continue
            node, b2 = int(ids[idx + (slot,)]), float(beta[idx + (slot,)])
            if node in memory:
                out[idx + (slot,)] = next_phase(memory[node], b2, d1, switch_tol)
            else:
                out[idx + (slot,)] = first_phase(b2, d1, switch_tol)
    return out


def random_phases(robot: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Arbitrary non-empty phases on robot slots, NONE elsewhere."""
    return np.where(robot, rng.integers(DISPERSING, NEW + 1, size=robot.shape), NONE).astype(
        np.int8
    )


# ----------------------------------------------------------------------------------------------
# Observations
# ----------------------------------------------------------------------------------------------


def one_hot(phase: int) -> list[float]:
    """One-hot row of a phase; NONE is all zeros."""
    return [1.0 if phase == column else 0.0 for column in PHASE_COLUMNS]


def observation_fields(
    table: dict[str, np.ndarray], phase: np.ndarray, trip: dict, hop: dict
) -> dict[str, np.ndarray]:
    """Every observation field, per robot, from the oracle tables."""
    batch, n, k = table["ids"].shape
    hot = np.zeros((batch, n, k, len(PHASE_COLUMNS)))
    hop_names = ("phase", "my_phase", "pair_phase")
    hop_hot = {name: np.zeros((batch, n, k, k, len(PHASE_COLUMNS))) for name in hop_names}
    for b in range(batch):
        for i in range(n):
            for s in range(k):
                hot[b, i, s] = one_hot(phase[b, i, s])
                for t in range(k):
                    for name in hop_hot:
                        hop_hot[name][b, i, s, t] = one_hot(hop[name][b, i, s, t])
    return {
        "nbr_rel_pos": table["rel"],
        "nbr_valid": table["valid"],
        "nbr_is_relay": table["is_relay"],
        "nbr_phase": hot,
        "nbr_pair_linked": trip["complete"],
        "nbr_pair_phase": hop_hot["pair_phase"],
        "hop_rel_pos": hop["rel"],
        "hop_valid": hop["valid"],
        "hop_is_self": hop["is_self"],
        "hop_is_relay": hop["is_relay"],
        "hop_is_my_neighbor": hop["is_my_neighbor"],
        "hop_theta": hop["theta"],
        "hop_phase": hop_hot["phase"],
        "hop_my_phase": hop_hot["my_phase"],
    }


# ----------------------------------------------------------------------------------------------
# Metrics
# ----------------------------------------------------------------------------------------------


def triangles_per_robot(table: dict[str, np.ndarray], trip: dict) -> np.ndarray:
    """(B, N) unordered pairs of robot neighbours in j's table that sense each other."""
    batch, n, k = table["ids"].shape
    out = np.zeros((batch, n), np.int64)
    for b in range(batch):
        for j in range(n):
            for s in range(k):
                for t in range(s + 1, k):
                    out[b, j] += bool(trip["complete"][b, j, s, t])
    return out


def geometric_triangles(positions: np.ndarray, d2: float) -> np.ndarray:
    """(B,) robot triples that all sense each other, from positions alone."""
    batch, n, _ = positions.shape
    out = np.zeros(batch, np.int64)
    for b in range(batch):
        p = positions[b]

        def close(a: int, c: int, p: np.ndarray = p) -> bool:
            return squared_distance(p[a], p[c]) <= d2 * d2

        for i in range(n):
            for j in range(i + 1, n):
                for m in range(j + 1, n):
                    out[b] += close(i, j) and close(j, m) and close(i, m)
    return out


def step_metrics(
    positions: np.ndarray, table: dict, trip: dict, d2: float, links_lost: np.ndarray
) -> dict[str, np.ndarray]:
    """The per-step team metrics, each (B,)."""
    batch, n, k = table["ids"].shape
    per_robot = triangles_per_robot(table, trip)
    out = {name: np.zeros(batch) for name in ("links", "mean_degree", "complete_triplets")}
    out |= {"fraction_in_triangle": np.zeros(batch), "max_angle_error_deg": np.zeros(batch)}
    out |= {"min_distance": np.full(batch, np.inf), "overflow": np.zeros(batch)}
    for b in range(batch):
        pairs = 0
        for i in range(n):
            for j in range(i + 1, n):
                beta = squared_distance(positions[b, i], positions[b, j])
                pairs += beta <= d2 * d2
                out["min_distance"][b] = min(out["min_distance"][b], math.sqrt(beta))
        out["links"][b] = pairs
        out["mean_degree"][b] = 2.0 * pairs / n
        out["complete_triplets"][b] = sum(per_robot[b]) // 3
        out["fraction_in_triangle"][b] = sum(1 for x in per_robot[b] if x > 0) / n
        worst = 0.0
        for j in range(n):
            for s in range(k):
                for t in range(k):
                    if trip["connected"][b, j, s, t]:
                        err = abs(abs(trip["theta"][b, j, s, t]) - TARGET_ANGLE)
                        worst = max(worst, math.degrees(err))
        out["max_angle_error_deg"][b] = worst
        out["overflow"][b] = sum(table["overflow"][b])
    out["links_lost"] = np.asarray(links_lost)
    return out


def lost_links(
    positions: np.ndarray, prev_ids: np.ndarray, prev_robot: np.ndarray, d2: float
) -> tuple[np.ndarray, np.ndarray]:
    """Links of the previous tables now longer than d2: per robot, and undirected per copy."""
    batch, n, k = prev_ids.shape
    per_robot = np.zeros((batch, n), np.int64)
    total = np.zeros(batch, np.int64)
    for b in range(batch):
        gone = set()
        for i in range(n):
            for s in range(k):
                if not prev_robot[b, i, s]:
                    continue
                j = int(prev_ids[b, i, s])
                if squared_distance(positions[b, i], positions[b, j]) > d2 * d2:
                    per_robot[b, i] += 1
                    gone.add(frozenset((i, j)))
        total[b] = len(gone)
    return per_robot, total


# ----------------------------------------------------------------------------------------------
# Rewards
# ----------------------------------------------------------------------------------------------


def fiedler_value(
    positions: np.ndarray, relay_positions: np.ndarray, relay_ranges: np.ndarray, d2: float
) -> float:
    """lambda_2 of the Laplacian of one copy's graph over robots and relays (0 below 2 nodes)."""
    nodes = all_nodes(positions, relay_positions)
    n = len(positions)
    size = len(nodes)
    if size < 2:
        return 0.0
    lap = np.zeros((size, size))
    for a in range(size):
        for c in range(a + 1, size):
            if linked(nodes, a, c, n, d2, relay_ranges):
                lap[a, c] = lap[c, a] = -1.0
                lap[a, a] += 1.0
                lap[c, c] += 1.0
    return float(np.sort(np.linalg.eigvalsh(lap))[1])


def reward_terms(
    scene: Scene,
    table: dict,
    trip: dict,
    lost_per_robot: np.ndarray,
    actions: np.ndarray,
    collision_distance: float,
) -> dict[str, np.ndarray]:
    """Every raw (unweighted, unblended) reward term, (B, N)."""
    batch, n, k = table["ids"].shape
    terms = {
        name: np.zeros((batch, n))
        for name in (
            "links",
            "links_lost",
            "algebraic_connectivity",
            "angle",
            "complete_triplets",
            "spacing",
            "collision",
            "effort",
        )
    }
    per_robot_triangles = triangles_per_robot(table, trip)
    for b in range(batch):
        fiedler = fiedler_value(
            scene.positions[b], scene.relay_positions[b], scene.relay_ranges, scene.d2
        )
        for j in range(n):
            terms["links"][b, j] = table["degree"][b, j]
            terms["links_lost"][b, j] = -lost_per_robot[b, j]
            terms["algebraic_connectivity"][b, j] = fiedler
            terms["complete_triplets"][b, j] = per_robot_triangles[b, j]
            terms["effort"][b, j] = -(actions[b, j, 0] ** 2 + actions[b, j, 1] ** 2)
            for s in range(k):
                if not table["robot"][b, j, s]:
                    continue
                dist = math.sqrt(table["beta"][b, j, s])
                terms["spacing"][b, j] -= (dist - scene.d1) ** 2
                terms["collision"][b, j] -= dist < collision_distance
                # Each unordered Connected Triplet {i, k} centred on j charges all three members.
                for t in range(s + 1, k):
                    if trip["connected"][b, j, s, t]:
                        err = (abs(trip["theta"][b, j, s, t]) - TARGET_ANGLE) ** 2
                        for member in (j, table["ids"][b, j, s], table["ids"][b, j, t]):
                            terms["angle"][b, member] -= err
    return terms


def blend(values: np.ndarray, team_ratio: float) -> np.ndarray:
    """Each robot's value mixed with its copy's team mean."""
    out = np.zeros_like(values, dtype=float)
    for b in range(values.shape[0]):
        mean = sum(values[b]) / len(values[b])
        for i in range(values.shape[1]):
            out[b, i] = (1.0 - team_ratio) * values[b, i] + team_ratio * mean
    return out
