"""Random feasible starts (``random_cluster``, ``chain``, ``star``) and a user's own start.

Every generator takes an explicit ``np.random.Generator`` and is deterministic given it.

Sets of the paper used below (Sections 3.1 and 4.1), with ``N_{i,d2}`` the robots within ``d2``:

* ``I(d1)``: every d2-neighbour pair is within ``d1`` (no pair in the band ``(d1, d2]``) and no two
  robots coincide -- the feasible starts of the dispersion controller (Theorem 3.2).
* ``D(d2, Delta)``: every robot has at most ``Delta`` d2-neighbours.
* ``E(d1)``: both edges of every Connected Triplet have length ``d1``.
* ``I''(d1, d2) = D(d2, 2) ∩ I(d1)``: our name for the chain starts (Case 3, Theorem 4.1's path
  graph, without requiring the exact lengths of ``E(d1)``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from swarm_env.scenarios.types import (
    Relay,
    Scenario,
    check_n_agents,
    check_radii,
    check_rng,
)

MIN_SEPARATION_FRACTION: float = 0.5
"""Minimum robot-robot distance of ``random_cluster`` as a fraction of ``d1``. Half of ``d1``
keeps the dispersion potential gamma (which diverges as the distance goes to 0) moderate at
start while still allowing dense clusters."""
CLUSTER_ATTEMPTS_PER_ANCHOR: int = 30
"""Failed placements after which a robot stops serving as an anchor for ``random_cluster``'s
growth (its neighbourhood is considered full)."""
CLUSTER_MAX_RESTARTS: int = 5
"""Fresh growths ``random_cluster`` tries after a dead end before using the lattice."""
CLUSTER_BATCH: int = 256
"""Candidate draws made per call to the generator in ``random_cluster``'s growth (speed only;
the result depends on it, so changing it changes every seeded cluster)."""
CLUSTER_GROWTH_MAX_AGENTS: int = 1000
"""Largest N grown robot by robot; larger swarms use the jittered triangular lattice."""
LATTICE_JITTER_FRACTION: float = 0.5
"""Jitter radius of the lattice fast path, as a fraction of the largest jitter that keeps the
lattice in ``I(d1)`` (half the smaller of the two slacks, see :func:`random_cluster`)."""

CHAIN_MIN_HALF_BEND: float = math.radians(4.0)
"""Smallest deviation (rad) of a chain segment's heading from the chain's axis. Consecutive
segments deviate to opposite sides, so every turn of a chain is at least twice this: its
inter-agent angles stay at least 8 degrees away from pi (Assumption 2.1). A star's arm turns at
least this much at its tip, where it leaves the on-axis first segment."""
CHAIN_MAX_HALF_BEND: float = math.radians(12.0)
"""Largest deviation (rad) of a chain segment's heading from the chain's axis. Every segment then
advances at least ``cos(12 deg)`` of its length along the axis, which keeps non-consecutive robots
farther apart than ``d2`` (see :func:`chain`)."""

STAR_MAX_ANGLE_DEVIATION: float = math.radians(10.0)
"""Largest deviation (rad) of each of the star's three central angles from 2 pi / 3."""
STAR_MIN_ANGLE_GAP: float = math.radians(2.0)
"""Smallest difference (rad) between any two of the star's central angles, so that Theorem 4.4's
"non-equal angles" holds with a margin and the singular equilibrium of Theorem 4.2 is avoided."""
STAR_MAX_TRIES: int = 1000
"""Rejection-sampling budget for the star's angles (about a third of the tries succeed)."""
STAR_ARMS: int = 3
"""Arms of the Fig. 7(a) star."""
STAR_MIN_AGENTS: int = STAR_ARMS + 1

DEFAULT_CLUSTER_AGENTS: int = 7
"""N of ``random_cluster`` when none is given: a hexagon around a centre once compact."""
DEFAULT_CHAIN_AGENTS: int = 4
"""N of ``chain`` when none is given: Theorem 4.1's four-robot path."""
DEFAULT_STAR_AGENTS: int = STAR_MIN_AGENTS
"""N of ``star`` when none is given: Fig. 7(a)'s four robots."""

_SQRT3 = math.sqrt(3.0)
_FULL_TURN = 2.0 * math.pi


def custom_scenario(
    positions: ArrayLike, relays: Sequence[Relay] = (), *, name: str = "custom"
) -> Scenario:
    """A user's own start.

    Args:
        positions: (N, 2) robot positions (m), finite, no two robots at the same point.
        relays: static relays (base station, operators).
        name: label stored in the scenario.

    Raises:
        ValueError: on a bad shape, a non-finite coordinate or coincident robots; the message names
            the offending indices.
    """
    return Scenario(name=name, positions=positions, relays=tuple(relays))


# ---------------------------------------------------------------------------------------------
# random_cluster: one grower, batched over generators.


def random_cluster(n_agents: int, rng: np.random.Generator, *, d1: float, d2: float) -> Scenario:
    """A random start in ``I(d1)`` whose d2-graph is connected, centred on the origin.

    For ``N <= CLUSTER_GROWTH_MAX_AGENTS`` the cluster grows one robot at a time: a candidate is
    placed at a distance ``U(min_sep, d1)`` and a uniform angle from a random anchor robot and is
    kept when, against every robot, its distance is at least ``min_sep = MIN_SEPARATION_FRACTION *
    d1`` and outside the band ``(d1, d2]``. Being within ``d1`` of its anchor, it joins the
    connected d2-graph. An anchor that fails ``CLUSTER_ATTEMPTS_PER_ANCHOR`` times is retired.
    Growth can reach a dead end (every anchor retired) when the band is wide (about 15 % of
    seeds at ``d2 = 1.5 d1``, none seen below ``1.4 d1``); it then restarts, up to
    ``CLUSTER_MAX_RESTARTS`` times, and falls back to the lattice below.

    Larger swarms use a fast path: the first N points (closest to the origin) of a triangular
    lattice with spacing ``a = (d2 / sqrt(3) + d1) / 2``, randomly rotated, each point jittered
    within a disk of radius ``j``. Lattice distances are ``a, sqrt(3) a, 2 a, ...``; with
    ``a + 2 j <= d1`` and ``sqrt(3) a - 2 j > d2`` nearest neighbours stay linked within ``d1`` and
    every other pair stays beyond ``d2``, so the lattice lies in ``I(d1)``. This needs
    ``d2 < sqrt(3) d1``.

    This is :func:`random_clusters` with one generator.

    Args:
        n_agents: N >= 1.
        rng: the only source of randomness.
        d1: dispersion radius (m), > 0.
        d2: sensing radius (m), >= d1.
    """
    check_rng(rng)
    return Scenario("random_cluster", random_clusters(n_agents, [rng], d1=d1, d2=d2)[0])


def random_clusters(
    n_agents: int, rngs: Sequence[np.random.Generator], *, d1: float, d2: float
) -> np.ndarray:
    """:func:`random_cluster` for many generators at once: (B, N, 2) positions.

    Copy b depends on ``rngs[b]`` alone: every growth runs in lockstep on arrays over the copies
    still growing (one candidate per copy at a time, each copy with its own draws), so copy b and
    the state it leaves ``rngs[b]`` in are the same whatever the other copies are, bit for bit.
    Copies that reach a dead end grow again together, up to ``CLUSTER_MAX_RESTARTS`` times; those
    still stuck, and every copy of a swarm above ``CLUSTER_GROWTH_MAX_AGENTS``, take the lattice.

    Args:
        n_agents: N >= 1.
        rngs: one generator per copy.
        d1: dispersion radius (m), > 0.
        d2: sensing radius (m), >= d1.
    """
    check_n_agents(n_agents)
    check_radii(d1, d2)
    for b, rng in enumerate(rngs):
        check_rng(rng, f"rngs[{b}]")
    min_sep = MIN_SEPARATION_FRACTION * d1
    grown = np.zeros((len(rngs), n_agents, 2))
    pending = np.arange(len(rngs))
    if n_agents <= CLUSTER_GROWTH_MAX_AGENTS:
        for _ in range(1 + CLUSTER_MAX_RESTARTS):
            if not pending.size:
                break
            positions, alive = _grown_clusters(
                n_agents, [rngs[b] for b in pending], d1=d1, d2=d2, min_sep=min_sep
            )
            grown[pending[alive]] = positions[alive]
            pending = pending[~alive]
    for b in pending:
        grown[b] = _jittered_lattice(n_agents, rngs[b], d1=d1, d2=d2)
    # Centred copy by copy: the same reduction over each (N, 2) array whatever B is.
    return np.stack([p - p.mean(axis=0) for p in grown]).reshape(len(rngs), n_agents, 2)


def _candidate_draws(
    rng: np.random.Generator, *, d1: float, min_sep: float
) -> tuple[np.ndarray, np.ndarray]:
    """One draw of ``CLUSTER_BATCH`` candidates: (CLUSTER_BATCH,) anchor uniforms in [0, 1) and
    (CLUSTER_BATCH, 2) offsets (m) at distance ``U(min_sep, d1)`` and a uniform angle."""
    anchor_u, radius, angle = rng.random((3, CLUSTER_BATCH))
    radius = min_sep + (d1 - min_sep) * radius
    angle *= _FULL_TURN
    return anchor_u, radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)


def _grown_clusters(
    n_agents: int,
    rngs: Sequence[np.random.Generator],
    *,
    d1: float,
    d2: float,
    min_sep: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One growth of :func:`random_cluster` per generator, in lockstep.

    Each step tries one candidate in every copy still growing; a candidate is checked only
    against the placed robots in the 3 x 3 cells of side ``d2`` around it, which hold every robot
    within ``d2``.

    Returns:
        (B, N, 2) positions and (B,) bool, False where that copy reached a dead end (its
        positions are then meaningless; its generator has made every draw of that growth).
    """
    batch = len(rngs)
    positions = np.zeros((batch, n_agents, 2))
    cells = np.zeros((batch, n_agents, 2), np.int64)  # cell of each placed robot
    active = np.zeros((batch, n_agents), np.int64)  # anchors; retiring moves the last one in
    n_active = np.ones(batch, np.int64)
    failures = np.zeros((batch, n_agents), np.int64)
    placed = np.ones(batch, np.int64)
    alive = np.ones(batch, bool)
    anchor_u = np.zeros((batch, CLUSTER_BATCH))
    offsets = np.zeros((batch, CLUSTER_BATCH, 2))
    used = np.full(batch, CLUSTER_BATCH)  # candidates of the current draw consumed
    robots = np.arange(n_agents)
    while True:
        g = np.flatnonzero(alive & (placed < n_agents))
        if not g.size:
            return positions, alive
        for b in g[used[g] == CLUSTER_BATCH]:
            anchor_u[b], offsets[b] = _candidate_draws(rngs[b], d1=d1, min_sep=min_sep)
            used[b] = 0
        k = used[g]
        slot = (anchor_u[g, k] * n_active[g]).astype(np.int64)  # int() of a value >= 0
        anchor = active[g, slot]
        candidate = positions[g, anchor] + offsets[g, k]
        cell = np.floor(candidate / d2).astype(np.int64)
        # Only the first max(placed) robots can be placed in any copy: the rest need no test.
        width = int(placed[g].max())
        near = (robots[:width] < placed[g, None]) & (
            np.abs(cells[g, :width] - cell[:, None, :]) <= 1
        ).all(-1)
        diff = positions[g, :width] - candidate[:, None, :]
        dist = np.hypot(diff[..., 0], diff[..., 1])
        fits = (dist >= min_sep) & ((dist <= d1) | (dist > d2))
        accept = (fits | ~near).all(axis=1)
        used[g] += 1
        a, r = g[accept], g[~accept]
        positions[a, placed[a]] = candidate[accept]
        cells[a, placed[a]] = cell[accept]
        active[a, n_active[a]] = placed[a]
        n_active[a] += 1
        placed[a] += 1
        anchor_r, slot_r = anchor[~accept], slot[~accept]
        failures[r, anchor_r] += 1
        retire = failures[r, anchor_r] >= CLUSTER_ATTEMPTS_PER_ANCHOR
        r, slot_r = r[retire], slot_r[retire]
        active[r, slot_r] = active[r, n_active[r] - 1]
        n_active[r] -= 1
        alive[r[n_active[r] == 0]] = False


def _jittered_lattice(
    n_agents: int, rng: np.random.Generator, *, d1: float, d2: float
) -> np.ndarray:
    """The fast path of :func:`random_cluster` (see there for why it lies in ``I(d1)``)."""
    if d2 >= _SQRT3 * d1:
        raise ValueError(
            f"random_cluster found no start for n_agents={n_agents}: growth is limited to "
            f"n_agents <= {CLUSTER_GROWTH_MAX_AGENTS} and hit dead ends, and the triangular "
            f"lattice needs d2 < sqrt(3) * d1; got d1={d1}, d2={d2}. Narrow the band (d1, d2]"
        )
    spacing = 0.5 * (d2 / _SQRT3 + d1)
    slack = min(d1 - spacing, _SQRT3 * spacing - d2)
    jitter = LATTICE_JITTER_FRACTION * 0.5 * slack
    # The N lattice points closest to the origin fill a disk of radius about
    # spacing * sqrt(N sqrt(3) / (2 pi)) ~ 0.53 spacing sqrt(N); the rhombic patch |u|, |v| <= M
    # contains the disk of radius M spacing sqrt(3) / 2, so M = isqrt(N) + 2 covers it with room.
    half_width = math.isqrt(n_agents) + 2
    steps = np.arange(-half_width, half_width + 1)
    u, v = np.meshgrid(steps, steps, indexing="ij")
    lattice = spacing * np.stack([u + 0.5 * v, 0.5 * _SQRT3 * v], axis=-1).reshape(-1, 2)
    norm = np.hypot(lattice[:, 0], lattice[:, 1])
    # Sort by distance, then by angle, so ties at equal radius resolve the same on every platform.
    order = np.lexsort((np.arctan2(lattice[:, 1], lattice[:, 0]), np.round(norm / spacing, 9)))
    points = lattice[order[:n_agents]]
    rotation = rng.uniform(0.0, _FULL_TURN)
    c, s = math.cos(rotation), math.sin(rotation)
    points = points @ np.array([[c, s], [-s, c]])
    jitter_radius = jitter * np.sqrt(rng.random(n_agents))
    jitter_angle = rng.uniform(0.0, _FULL_TURN, n_agents)
    return points + jitter_radius[:, None] * np.stack(
        [np.cos(jitter_angle), np.sin(jitter_angle)], axis=1
    )


# ---------------------------------------------------------------------------------------------
# chain and star: zig-zag paths.


def _zigzag_headings(
    n_segments: int, axis: float, rng: np.random.Generator, *, first_on_axis: bool
) -> np.ndarray:
    """Headings (rad) alternating to either side of ``axis``.

    Each deviates from ``axis`` by ``U(CHAIN_MIN_HALF_BEND, CHAIN_MAX_HALF_BEND)``.

    Alternating sides make consecutive deviations add up, so every turn is at least
    ``2 * CHAIN_MIN_HALF_BEND`` (or ``CHAIN_MIN_HALF_BEND`` after an on-axis first segment), while
    the heading never leaves the cone of half-angle ``CHAIN_MAX_HALF_BEND`` around ``axis``.
    """
    deviation = rng.uniform(CHAIN_MIN_HALF_BEND, CHAIN_MAX_HALF_BEND, n_segments)
    first_side = rng.choice((-1.0, 1.0))
    sides = first_side * np.where(np.arange(n_segments) % 2 == 0, 1.0, -1.0)
    headings = axis + sides * deviation
    if first_on_axis and n_segments:
        headings[0] = axis
    return headings


def _path(start: np.ndarray, lengths: np.ndarray, headings: np.ndarray) -> np.ndarray:
    """Vertices after ``start`` of the polyline with the given segment lengths and headings."""
    steps = lengths[:, None] * np.stack([np.cos(headings), np.sin(headings)], axis=1)
    return start + np.cumsum(steps, axis=0)


def chain_min_spacing(d2: float) -> float:
    """Shortest consecutive spacing (m) of :func:`chain`: ``d2 / (2 cos(CHAIN_MAX_HALF_BEND))``."""
    return d2 / (2.0 * math.cos(CHAIN_MAX_HALF_BEND))


def chain(n_agents: int, rng: np.random.Generator, *, d1: float, d2: float) -> Scenario:
    """A path graph in ``I''(d1, d2) = D(d2, 2) ∩ I(d1)`` with small random bends (cf. Case 3).

    Robot ``i`` is linked to ``i - 1`` and ``i + 1`` only. Spacings are ``U(s_min, d1)`` with
    ``s_min = d2 / (2 cos(CHAIN_MAX_HALF_BEND))``; headings zig-zag around a random axis (see
    :func:`_zigzag_headings`). Every segment advances at least ``s cos(CHAIN_MAX_HALF_BEND)`` along
    the axis, so robots two or more apart are farther than ``2 s_min cos(CHAIN_MAX_HALF_BEND) =
    d2``; every inter-agent angle is at least ``2 * CHAIN_MIN_HALF_BEND`` away from pi (Assumption
    2.1). Needs ``s_min < d1``, i.e. ``d2 < 2 d1 cos(CHAIN_MAX_HALF_BEND)``. Centred on the origin.
    """
    check_n_agents(n_agents)
    check_radii(d1, d2)
    min_spacing = chain_min_spacing(d2)
    if min_spacing >= d1:
        raise ValueError(
            f"chain needs d2 < 2 * d1 * cos(CHAIN_MAX_HALF_BEND) = "
            f"{2.0 * d1 * math.cos(CHAIN_MAX_HALF_BEND):.4f} m so that only consecutive robots "
            f"link; got d1={d1}, d2={d2}"
        )
    axis = rng.uniform(0.0, _FULL_TURN)
    lengths = rng.uniform(min_spacing, d1, n_agents - 1)
    headings = _zigzag_headings(n_agents - 1, axis, rng, first_on_axis=False)
    positions = np.vstack([np.zeros((1, 2)), _path(np.zeros(2), lengths, headings)])
    return Scenario("chain", positions - positions.mean(axis=0))


def star_max_d2(d1: float) -> float:
    """Largest d2 (m, exclusive) for which :func:`star`'s arms never see each other.

    Every arm robot lies at least ``d1`` from the centre inside a cone of half-angle
    ``CHAIN_MAX_HALF_BEND`` around its arm, and arms are at least ``2 pi / 3 -
    STAR_MAX_ANGLE_DEVIATION`` apart, so two robots of different arms are at least
    ``2 d1 sin(gap / 2)`` apart with ``gap`` the smallest angle between cones (>= 60 deg).
    """
    gap = _FULL_TURN / STAR_ARMS - STAR_MAX_ANGLE_DEVIATION - 2.0 * CHAIN_MAX_HALF_BEND
    return min(2.0 * d1 * math.sin(0.5 * gap), 2.0 * d1 * math.cos(CHAIN_MAX_HALF_BEND))


def _star_angles(rng: np.random.Generator) -> np.ndarray:
    """Three central angles (rad) summing to 2 pi, each within ``STAR_MAX_ANGLE_DEVIATION`` of
    2 pi / 3 and pairwise at least ``STAR_MIN_ANGLE_GAP`` apart (rejection sampling)."""
    for _ in range(STAR_MAX_TRIES):
        first_two = rng.uniform(-0.5, 0.5, 2) * STAR_MAX_ANGLE_DEVIATION
        deviation = np.append(first_two, -first_two.sum())
        gaps = np.abs(deviation[:, None] - deviation[None, :])[np.triu_indices(STAR_ARMS, 1)]
        if gaps.min() >= STAR_MIN_ANGLE_GAP:
            # The third deviation spans twice the range of the others; shuffle which arm gets it.
            return _FULL_TURN / STAR_ARMS + rng.permutation(deviation)
    raise RuntimeError(f"star: no unequal angles found in {STAR_MAX_TRIES} tries")


def star(n_agents: int, rng: np.random.Generator, *, d1: float, d2: float) -> Scenario:
    """Fig. 7(a)'s star in ``I'(d1, d2) = D(d2, 3) ∩ E(d1)``, central robot at the origin.

    Robot 0 is the centre; robots 1..3 sit at exactly ``d1`` from it, separated by three unequal
    angles near 2 pi / 3 (:func:`_star_angles`, Theorem 4.4's non-equal initial angles). For
    ``N > 4`` the arms continue outward as chains with spacing exactly ``d1`` (so ``E(d1)`` still
    holds) and zig-zag headings as in :func:`chain`. Robots 4 onwards continue the arm of robot 1,
    then that of robot 2, then that of robot 3; each arm gets ``(N - 4) // 3`` of them and the
    first ``(N - 4) % 3`` arms one more. Needs ``d2 < star_max_d2(d1)`` so that only consecutive
    robots of an arm, and the centre with the three tips, are linked.
    """
    check_n_agents(n_agents)
    check_radii(d1, d2)
    if n_agents < STAR_MIN_AGENTS:
        raise ValueError(f"star needs n_agents >= {STAR_MIN_AGENTS}, got n_agents={n_agents}")
    if d2 >= star_max_d2(d1):
        raise ValueError(
            f"star needs d2 < {star_max_d2(d1):.4f} m for d1={d1} m so that its arms do not see "
            f"each other; got d2={d2}"
        )
    rotation = rng.uniform(0.0, _FULL_TURN)
    arm_axes = rotation + np.concatenate([[0.0], np.cumsum(_star_angles(rng)[:-1])])
    extra = n_agents - STAR_MIN_AGENTS
    arm_sizes = [extra // STAR_ARMS + (arm < extra % STAR_ARMS) for arm in range(STAR_ARMS)]
    tips = d1 * np.stack([np.cos(arm_axes), np.sin(arm_axes)], axis=1)
    continuations = [
        _path(tip, np.full(size, d1), _zigzag_headings(size + 1, axis, rng, first_on_axis=True)[1:])
        for tip, axis, size in zip(tips, arm_axes, arm_sizes, strict=True)
    ]
    positions = np.vstack([np.zeros((1, 2)), tips, *continuations])
    return Scenario("star", positions)
