"""Naive reference implementations of the pure core modules, used only by the tests.

Everything here is written one node at a time, with plain Python loops, straight from the paper's
definitions (Section 2.2, Definitions 2.1-2.3) and ``docs/architecture.md``, so that the
vectorised code in ``swarm_env`` is checked against an independent reading rather than against
itself. Angles use the paper's ``arccos`` (eq. 2.3) and take their sign from the cross product,
not ``atan2``; only the angle potential's neighbour bearings are ``atan2``, a bearing being what
it sorts. The measures of G(d1, d2) (band links, in-band triangles, compactness) are counted from
the positions, pair by pair and triple by triple, rather than from the tables. Functions take the
same batched arrays as the code under test and loop over the batch too.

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


def well_conditioned(scene: Scene, margin: float = 1e-6, radii: tuple[float, ...] = ()) -> bool:
    """No squared distance within ``margin`` of a threshold or of another in the same row.

    Transformed scenes (rotated, relabelled) round differently; away from every threshold and tie
    their tables, masks and phases cannot change. ``radii`` adds thresholds (m), such as the band
    edges d1 - eta and d1 + eta.
    """
    d1, tol = scene.d1, scene.switch_tol
    thresholds = [scene.d2**2, (d1 - tol) ** 2, (d1 + tol) ** 2]
    thresholds += [r * r for r in radii]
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


def carried_initial(
    prev_ids: np.ndarray, prev_initial: np.ndarray, ids: np.ndarray, robot: np.ndarray
) -> np.ndarray:
    """A current robot link is initial when the same neighbour held an initial link before."""
    out = np.zeros(ids.shape, bool)
    for idx in np.ndindex(ids.shape[:-1]):
        held = {int(m) for m, flag in zip(prev_ids[idx], prev_initial[idx], strict=True) if flag}
        for slot in range(ids.shape[-1]):
            out[idx + (slot,)] = bool(robot[idx + (slot,)]) and int(ids[idx + (slot,)]) in held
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


def max_unit_pairs(n: int) -> int:
    """Harborth's a(N) = floor(3N - sqrt(12N - 3)), in floats (exact for the N tests use)."""
    return math.floor(3 * n - math.sqrt(12 * n - 3))


def in_band(beta: float, d1: float, eta: float) -> bool:
    """A squared length strictly inside psi's band (d1 - eta, d1 + eta)."""
    return (d1 - eta) ** 2 < beta < (d1 + eta) ** 2


def band_pairs(p: np.ndarray, d1: float, eta: float) -> list[tuple[int, int]]:
    """Robot pairs (i < j) of one copy whose distance lies in the band, from positions alone."""
    n = len(p)
    return [
        (i, j)
        for i in range(n)
        for j in range(i + 1, n)
        if in_band(squared_distance(p[i], p[j]), d1, eta)
    ]


def band_triangles(p: np.ndarray, d1: float, eta: float) -> list[tuple[int, int, int]]:
    """Robot triples (i < j < m) of one copy whose three sides all lie in the band."""
    pairs = set(band_pairs(p, d1, eta))
    n = len(p)
    return [
        (i, j, m)
        for i in range(n)
        for j in range(i + 1, n)
        for m in range(j + 1, n)
        if (i, j) in pairs and (j, m) in pairs and (i, m) in pairs
    ]


def interior_angle(a: np.ndarray, centre: np.ndarray, c: np.ndarray) -> float:
    """The unsigned angle at ``centre`` of the triangle (a, centre, c) (rad)."""
    return abs(inter_agent_angle(a, centre, c))


def step_metrics(
    positions: np.ndarray,
    table: dict[str, np.ndarray],
    trip: dict,
    d1: float,
    eta: float,
    d2: float,
    links_lost: np.ndarray,
    new_links_dropped: np.ndarray,
) -> dict[str, np.ndarray]:
    """The per-step team metrics, each (B,).

    The band measures (``band_links`` .. ``triangle_angle_error_deg``) come from the positions
    alone, so they equal the code's table-based ones only while no table overflows;
    ``complete_triplets`` and ``open_triplet_angle_error_deg`` come from the oracle tables.
    """
    batch, n, k = table["ids"].shape
    per_robot = triangles_per_robot(table, trip)
    names = (
        "links", "band_links", "compactness", "in_G", "fraction_in_band_triangle",
        "band_triangles", "complete_triplets", "triangle_angle_error_deg",
        "open_triplet_angle_error_deg", "mean_degree", "overflow",
    )  # fmt: skip
    out = {name: np.zeros(batch) for name in names}
    out["min_distance"] = np.full(batch, np.inf)
    bound = max_unit_pairs(n)
    for b in range(batch):
        p = positions[b]
        pairs = 0
        for i in range(n):
            for j in range(i + 1, n):
                beta = squared_distance(p[i], p[j])
                pairs += beta <= d2 * d2
                out["min_distance"][b] = min(out["min_distance"][b], math.sqrt(beta))
        out["links"][b] = pairs
        out["mean_degree"][b] = 2.0 * pairs / n
        band = len(band_pairs(p, d1, eta))
        out["band_links"][b] = band
        # a(1) = 0: a single robot is as compact as it can be.
        out["compactness"][b] = 1.0 if bound == 0 else min(band / bound, 1.0)
        triangles = band_triangles(p, d1, eta)
        out["band_triangles"][b] = len(triangles)
        vertices = {v for tri in triangles for v in tri}
        out["in_G"][b] = float(len(vertices) == n)
        out["fraction_in_band_triangle"][b] = len(vertices) / n
        worst = 0.0
        for i, j, m in triangles:
            for a, centre, c in ((j, i, m), (i, j, m), (i, m, j)):
                angle = interior_angle(p[a], p[centre], p[c])
                worst = max(worst, math.degrees(abs(angle - TARGET_ANGLE)))
        out["triangle_angle_error_deg"][b] = worst
        out["complete_triplets"][b] = sum(per_robot[b]) // 3
        worst = 0.0
        for j in range(n):
            for s in range(k):
                for t in range(k):
                    if trip["connected"][b, j, s, t]:
                        err = abs(abs(trip["theta"][b, j, s, t]) - TARGET_ANGLE)
                        worst = max(worst, math.degrees(err))
        out["open_triplet_angle_error_deg"][b] = worst
        out["overflow"][b] = sum(table["overflow"][b])
    out["links_lost"] = np.asarray(links_lost)
    out["new_links_dropped"] = np.asarray(new_links_dropped)
    out["failed_agents"] = np.zeros(batch, np.int64)  # the oracle's robots never fail
    out["guarded_robots"] = np.zeros(batch, np.int64)  # the oracle integrates unguarded
    return out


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


def band_triangles_per_robot(positions: np.ndarray, d1: float, eta: float) -> np.ndarray:
    """(B, N) in-band triangles each robot is a vertex of, from positions alone."""
    batch, n, _ = positions.shape
    out = np.zeros((batch, n), np.int64)
    for b in range(batch):
        for tri in band_triangles(positions[b], d1, eta):
            for v in tri:
                out[b, v] += 1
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


@dataclass(frozen=True)
class LostLinks:
    """The robot links of the previous tables that broke, by kind."""

    per_robot: np.ndarray  # (B, N) protected links lost that the robot is an end of
    protected: np.ndarray  # (B,) undirected protected links lost
    dropped: set  # {(copy, i, j)}, i < j: unprotected links lost


def lost_links(
    positions: np.ndarray,
    prev_ids: np.ndarray,
    prev_robot: np.ndarray,
    prev_protected: np.ndarray,
    d2: float,
) -> LostLinks:
    """Links of the previous tables now longer than d2, one undirected link at a time.

    A link is protected when either end's previous slot says so. ``per_robot`` counts each
    protected link at both of its ends, whether or not an end still had it in its table: the
    reward pays half of it to each end.
    """
    batch, n, k = prev_ids.shape
    per_robot = np.zeros((batch, n), np.int64)
    total = np.zeros(batch, np.int64)
    dropped = set()
    for b in range(batch):
        lost: dict[tuple[int, int], bool] = {}
        for i in range(n):
            for s in range(k):
                if not prev_robot[b, i, s]:
                    continue
                j = int(prev_ids[b, i, s])
                if squared_distance(positions[b, i], positions[b, j]) > d2 * d2:
                    key = (min(i, j), max(i, j))
                    lost[key] = lost.get(key, False) or bool(prev_protected[b, i, s])
        for (i, j), is_protected in lost.items():
            if is_protected:
                total[b] += 1
                per_robot[b, i] += 1
                per_robot[b, j] += 1
            else:
                dropped.add((b, i, j))
    return LostLinks(per_robot, total, dropped)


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


# ----------------------------------------------------------------------------------------------
# Rewards
# ----------------------------------------------------------------------------------------------

POTENTIAL_TERMS = ("band_links", "spacing", "angle")
EVENT_TERMS = ("links_lost", "effort")
OPEN_GAP = 2.0 * math.pi / 3.0
"""Widest gap (rad) still charged in full; the charge fades to 0 at pi."""


def gap_weight(gap: float) -> float:
    """The widest gap's charge: 1 up to 2 pi / 3, a smoothstep down to 0 at pi, 0 beyond."""
    x = min(max((gap - OPEN_GAP) / (math.pi - OPEN_GAP), 0.0), 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def adjacent_gaps(bearings: list[float]) -> list[tuple[float, float]]:
    """(gap, weight) between angularly adjacent bearings (rad); the widest gap is faded."""
    if len(bearings) < 2:
        return []
    ordered = sorted(bearings)
    gaps = [ordered[m + 1] - ordered[m] for m in range(len(ordered) - 1)]
    gaps.append(ordered[0] - ordered[-1] + 2.0 * math.pi)
    widest = gaps.index(max(gaps))  # either one when two tie: both give the same sum
    return [(g, gap_weight(g) if m == widest else 1.0) for m, g in enumerate(gaps)]


def potentials(
    table: dict[str, np.ndarray], protected: np.ndarray, d1: float, eta: float
) -> dict[str, np.ndarray]:
    """Each robot's raw potentials (B, N), from the robot neighbours in its table.

    ``protected`` (B, N, K): the slot's link is protected, so it pays for stretching as well.
    """
    batch, n, k = table["ids"].shape
    out = {name: np.zeros((batch, n)) for name in POTENTIAL_TERMS}
    for b in range(batch):
        for i in range(n):
            bearings = []
            for s in range(k):
                if not table["robot"][b, i, s]:
                    continue
                beta = float(table["beta"][b, i, s])
                dx, dy = (float(v) for v in table["rel"][b, i, s])
                bearings.append(math.atan2(dy, dx))
                if in_band(beta, d1, eta):
                    out["band_links"][b, i] += 0.5
                r = math.sqrt(beta)
                if r < d1 or (r > d1 and protected[b, i, s]):
                    out["spacing"][b, i] -= 0.5 * ((r - d1) / eta) ** 2
            for gap, weight in adjacent_gaps(bearings):
                out["angle"][b, i] -= weight * (gap - TARGET_ANGLE) ** 2
    return out


def blend(values: np.ndarray, team_ratio: float) -> np.ndarray:
    """Each robot's value mixed with its copy's team mean."""
    out = np.zeros_like(values, dtype=float)
    for b in range(values.shape[0]):
        mean = sum(values[b]) / len(values[b])
        for i in range(values.shape[1]):
            out[b, i] = (1.0 - team_ratio) * values[b, i] + team_ratio * mean
    return out


def rewards(
    weights: dict[str, float],
    mode: str,
    team_ratio: float,
    before: dict[str, np.ndarray],
    after: dict[str, np.ndarray],
    protected_lost_per_robot: np.ndarray,
    actions: np.ndarray,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per-robot rewards (B, N) and their weighted, blended terms.

    Shaped: each potential pays its change; state: its value after the step. Both add minus half
    a protected link lost per end and minus the squared action norm.
    """
    batch, n = protected_lost_per_robot.shape
    raw = {}
    for name in POTENTIAL_TERMS:
        raw[name] = np.zeros((batch, n))
        for b in range(batch):
            for i in range(n):
                change = after[name][b, i] - before[name][b, i]
                raw[name][b, i] = change if mode == "shaped" else after[name][b, i]
    raw["links_lost"] = np.zeros((batch, n))
    raw["effort"] = np.zeros((batch, n))
    for b in range(batch):
        for i in range(n):
            raw["links_lost"][b, i] = -0.5 * protected_lost_per_robot[b, i]
            raw["effort"][b, i] = -(actions[b, i, 0] ** 2 + actions[b, i, 1] ** 2)
    terms = {name: weights[name] * blend(raw[name], team_ratio) for name in raw}
    total = np.zeros((batch, n))
    for value in terms.values():
        total = total + value
    return total, terms


def formation_value(
    weights: dict[str, float], mode: str, potential: dict[str, np.ndarray], links_lost: np.ndarray
) -> np.ndarray:
    """(B,) the team's weighted potentials, less ``links_lost`` per protected loss when shaped."""
    batch, n = potential[POTENTIAL_TERMS[0]].shape
    out = np.zeros(batch)
    for b in range(batch):
        for name in POTENTIAL_TERMS:
            out[b] += weights[name] * sum(potential[name][b, i] for i in range(n))
        if mode == "shaped":
            out[b] -= weights["links_lost"] * links_lost[b]
    return out
