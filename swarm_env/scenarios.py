"""Initial conditions: the paper's cases (Tables 1 and 2) and random feasible generators.

A scenario is a pure value: the robots' start positions and the static relays (Section 6.1's base
station and human operator). Nothing here knows about the environment; every generator takes an
explicit ``np.random.Generator`` and is deterministic given it.

Link rule (docs/architecture.md): two robots are linked when their distance is ``<= d2``; a relay
and any node when their distance is ``<= range`` of that relay; two relays when it is ``<=`` the
larger of their ranges.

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
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

# Table 1's neighbour counts pin the relay ranges (d2 = 1.1 m). Case 1: the base station reaches
# agent 3 at 4.798 m but not agent 4 at 5.142 m; the operator reaches agent 1 at 1.697 m. Case 2:
# the operator must not reach agent 2 at 1.836 m. So base range in [4.798, 5.142) m and operator
# range in [1.697, 1.836) m; we take round values inside both intervals. Likewise Case 2's robot
# counts hold only for d2 in [1.044, 1.118) m (its 2-3 link must exist, its 3-4 link must not).
BASE_RANGE: float = 5.0
"""Communication range of the base station (m), inside Table 1's interval [4.798, 5.142)."""
OPERATOR_RANGE: float = 1.75
"""Communication range of the human operator (m), inside Table 1's interval [1.697, 1.836)."""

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


@dataclass(frozen=True)
class Relay:
    """A static relay node (Section 6.1): the base station or a human operator.

    Attributes:
        name: label, e.g. ``"base"`` or ``"operator"``.
        position: ``(x, y)`` in metres.
        range: communication range in metres (> 0); see the module's link rule.
    """

    name: str
    position: tuple[float, float]
    range: float

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Relay name must be a non-empty string, got {self.name!r}")
        try:
            x, y = (float(v) for v in self.position)
        except (TypeError, ValueError):
            raise ValueError(
                f"Relay {self.name!r}: position must be a pair (x, y) of numbers in metres, "
                f"got {self.position!r}"
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError(f"Relay {self.name!r}: position must be finite, got {self.position!r}")
        object.__setattr__(self, "position", (x, y))
        if isinstance(self.range, bool) or not isinstance(self.range, (int, float, np.floating)):
            raise TypeError(f"Relay {self.name!r}: range must be a number, got {self.range!r}")
        if not (math.isfinite(self.range) and self.range > 0.0):
            raise ValueError(
                f"Relay {self.name!r}: range must be a finite distance > 0 m, got {self.range!r}"
            )
        object.__setattr__(self, "range", float(self.range))


@dataclass(frozen=True, eq=False)
class Scenario:
    """Initial conditions of one episode.

    Attributes:
        name: scenario name (one of :data:`SCENARIO_NAMES`, or a user's label).
        positions: (N, 2) float64 robot positions in metres, read-only; robot ``i`` is node ``i``.
        relays: static relays, nodes ``N .. N + R - 1`` in this order.
    """

    name: str
    positions: np.ndarray  # (N, 2) float64, m
    relays: tuple[Relay, ...] = ()

    def __post_init__(self) -> None:
        positions = _validated_positions(self.positions, "positions")
        positions.flags.writeable = False
        object.__setattr__(self, "positions", positions)
        relays = tuple(self.relays)
        for k, relay in enumerate(relays):
            if not isinstance(relay, Relay):
                raise TypeError(f"relays[{k}] must be a Relay, got {type(relay).__name__}")
        object.__setattr__(self, "relays", relays)

    @property
    def n_agents(self) -> int:
        """Number of robots N."""
        return int(self.positions.shape[0])


def custom_scenario(
    positions: ArrayLike, relays: Sequence[Relay] = (), *, name: str = "custom"
) -> Scenario:
    """A user's own start.

    Args:
        positions: (N, 2) robot positions in metres, finite, no two robots at the same point.
        relays: static relays (base station, operators).
        name: label stored in the scenario.

    Raises:
        ValueError: on a bad shape, a non-finite coordinate or coincident robots; the message names
            the offending indices.
    """
    return Scenario(name=name, positions=positions, relays=tuple(relays))


def _validated_positions(positions: ArrayLike, arg: str) -> np.ndarray:
    """Copy of ``positions`` as (N, 2) float64, checked finite and free of coincident robots."""
    try:
        array = np.array(positions, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{arg} must be an (N, 2) array of numbers in metres: {err}") from None
    if array.ndim != 2 or array.shape[1] != 2 or array.shape[0] < 1:
        raise ValueError(f"{arg} must have shape (N, 2) with N >= 1, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array).all(axis=1))
    if bad.size:
        raise ValueError(
            f"{arg} must be finite; robots {bad.tolist()} have non-finite coordinates "
            f"{array[bad].tolist()}"
        )
    order = np.lexsort((array[:, 1], array[:, 0]))
    ordered = array[order]
    same = np.flatnonzero((ordered[1:] == ordered[:-1]).all(axis=1))
    if same.size:
        pairs = np.sort(np.stack([order[same], order[same + 1]], axis=1), axis=1)
        listed = ", ".join(f"({i}, {j}) at {tuple(array[i].tolist())}" for i, j in pairs)
        raise ValueError(f"{arg} must not contain coincident robots; robot pairs {listed} coincide")
    return array


# ---------------------------------------------------------------------------------------------
# The paper's cases (Tables 1 and 2), agents 1..N are robots 0..N-1.

_PAPER_BASE = (-4.0, 1.5)
_PAPER_OPERATOR = (2.4, -0.4)
_PAPER_POSITIONS: dict[str, tuple[tuple[float, float], ...]] = {
    "paper_case_1": ((1.2, 0.8), (1.3, 1.4), (0.78, 1.91), (1.0, 2.7)),
    "paper_case_2": ((0.4, 1.5), (1.5, 1.2), (0.5, 1.5), (1.6, 1.3)),
    "paper_case_3": ((0.0, 0.35), (0.4, 0.9), (0.2, 1.7)),
    "paper_case_4": ((0.1, 2.1), (0.3, 0.9), (0.6, 1.4), (1.2, 1.8)),
    "paper_case_5": ((1.1, 1.4), (1.35, 1.5), (1.25, 1.5)),
}
_PAPER_WITH_RELAYS = ("paper_case_1", "paper_case_2")


def _paper_relays() -> tuple[Relay, ...]:
    return (
        Relay("base", _PAPER_BASE, BASE_RANGE),
        Relay("operator", _PAPER_OPERATOR, OPERATOR_RANGE),
    )


def _paper_case(name: str, n_agents: int | None) -> Scenario:
    positions = _PAPER_POSITIONS[name]
    if n_agents is not None and n_agents != len(positions):
        raise ValueError(
            f"{name} has exactly {len(positions)} robots (Tables 1 and 2), got "
            f"n_agents={n_agents}; pass n_agents=None, or use a generated scenario for other sizes"
        )
    relays = _paper_relays() if name in _PAPER_WITH_RELAYS else ()
    return Scenario(name=name, positions=np.array(positions), relays=relays)


# ---------------------------------------------------------------------------------------------
# Generators.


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

    Args:
        n_agents: N >= 1.
        rng: the only source of randomness.
        d1: dispersion radius (m), > 0.
        d2: sensing radius (m), >= d1.
    """
    _check_n_agents(n_agents)
    _check_radii(d1, d2)
    min_sep = MIN_SEPARATION_FRACTION * d1
    positions = _cluster_positions(
        n_agents, rng, d1=d1, d2=d2, min_sep=min_sep, attempts=CLUSTER_MAX_RESTARTS + 1
    )
    return Scenario("random_cluster", positions - positions.mean(axis=0))


def _cluster_positions(
    n_agents: int,
    rng: np.random.Generator,
    *,
    d1: float,
    d2: float,
    min_sep: float,
    attempts: int,
) -> np.ndarray:
    """Uncentred :func:`random_cluster` positions: up to ``attempts`` growths, else the lattice."""
    if n_agents <= CLUSTER_GROWTH_MAX_AGENTS:
        for _ in range(attempts):
            positions = _grown_cluster(n_agents, rng, d1=d1, d2=d2, min_sep=min_sep)
            if positions is not None:
                return positions
    return _jittered_lattice(n_agents, rng, d1=d1, d2=d2)


def random_clusters(
    n_agents: int, rngs: Sequence[np.random.Generator], *, d1: float, d2: float
) -> np.ndarray:
    """:func:`random_cluster` for many generators at once: (B, N, 2) positions.

    Copy b is ``random_cluster(n_agents, rngs[b], d1=d1, d2=d2).positions``, bit for bit, and
    leaves ``rngs[b]`` in the same state: the first growth of every copy runs in lockstep on
    arrays (one candidate per copy at a time, with the same draws and the same arithmetic), and
    only copies that reach a dead end continue one by one. The batch engine draws its starts
    here; at N = 20 this is about 10x faster than B separate calls.

    Args:
        n_agents: N >= 1.
        rngs: one generator per copy.
        d1: dispersion radius (m), > 0.
        d2: sensing radius (m), >= d1.
    """
    _check_n_agents(n_agents)
    _check_radii(d1, d2)
    for b, rng in enumerate(rngs):
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rngs[{b}] must be a numpy.random.Generator, got {type(rng).__name__}")
    min_sep = MIN_SEPARATION_FRACTION * d1
    if n_agents > CLUSTER_GROWTH_MAX_AGENTS:
        grown = np.stack([_jittered_lattice(n_agents, rng, d1=d1, d2=d2) for rng in rngs])
    else:
        grown, alive = _grown_clusters(n_agents, rngs, d1=d1, d2=d2, min_sep=min_sep)
        for b in np.flatnonzero(~alive):
            grown[b] = _cluster_positions(
                n_agents, rngs[b], d1=d1, d2=d2, min_sep=min_sep, attempts=CLUSTER_MAX_RESTARTS
            )
    # Centred copy by copy, as random_cluster does (the same reduction over one (N, 2) array).
    return np.stack([p - p.mean(axis=0) for p in grown]).reshape(len(rngs), n_agents, 2)


def _grown_clusters(
    n_agents: int,
    rngs: Sequence[np.random.Generator],
    *,
    d1: float,
    d2: float,
    min_sep: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One :func:`_grown_cluster` per generator, in lockstep.

    Returns:
        (B, N, 2) positions and (B,) bool, False where that copy reached a dead end (its
        positions are then meaningless and its generator is where ``_grown_cluster`` would have
        returned ``None``).
    """
    batch = len(rngs)
    positions = np.zeros((batch, n_agents, 2))
    cells = np.zeros((batch, n_agents, 2), np.int64)  # cell of each placed robot
    active = np.zeros((batch, n_agents), np.int64)  # anchors, in the scalar list's order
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
            draw_u, radius, angle = rngs[b].random((3, CLUSTER_BATCH))
            radius = min_sep + (d1 - min_sep) * radius
            angle *= _FULL_TURN
            anchor_u[b] = draw_u
            offsets[b] = radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
            used[b] = 0
        k = used[g]
        slot = (anchor_u[g, k] * n_active[g]).astype(np.int64)  # int() of a value >= 0
        anchor = active[g, slot]
        candidate = positions[g, anchor] + offsets[g, k]
        cell = np.floor(candidate / d2).astype(np.int64)
        # Robots in the 3 x 3 cells around the candidate, as the scalar cell lists hold them.
        near = (robots < placed[g, None]) & (np.abs(cells[g] - cell[:, None, :]) <= 1).all(-1)
        diff = positions[g] - candidate[:, None, :]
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


def _grown_cluster(
    n_agents: int, rng: np.random.Generator, *, d1: float, d2: float, min_sep: float
) -> np.ndarray | None:
    """Robot-by-robot growth of :func:`random_cluster`, or ``None`` at a dead end.

    Candidates are checked only against robots in the 3 x 3 cells of side ``d2`` around them,
    which hold every robot within ``d2``.
    """
    positions = np.zeros((n_agents, 2))
    cells: dict[tuple[int, int], list[int]] = {(0, 0): [0]}
    active = [0]
    failures = [0] * n_agents
    placed = 1
    while placed < n_agents:
        if not active:
            return None
        anchor_u, radius, angle = rng.random((3, CLUSTER_BATCH))
        radius = min_sep + (d1 - min_sep) * radius
        angle *= _FULL_TURN
        offsets = radius[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
        for k in range(CLUSTER_BATCH):
            slot = int(anchor_u[k] * len(active))
            anchor = active[slot]
            candidate = positions[anchor] + offsets[k]
            cx = math.floor(candidate[0] / d2)
            cy = math.floor(candidate[1] / d2)
            near = [
                i
                for dx in (-1, 0, 1)
                for dy in (-1, 0, 1)
                for i in cells.get((cx + dx, cy + dy), ())
            ]
            dist = np.hypot(*(positions[near] - candidate).T)
            if ((dist >= min_sep) & ((dist <= d1) | (dist > d2))).all():
                positions[placed] = candidate
                cells.setdefault((cx, cy), []).append(placed)
                active.append(placed)
                placed += 1
                if placed == n_agents:
                    break
            else:
                failures[anchor] += 1
                if failures[anchor] >= CLUSTER_ATTEMPTS_PER_ANCHOR:
                    active[slot] = active[-1]
                    active.pop()
                    if not active:
                        break
    return positions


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
    _check_n_agents(n_agents)
    _check_radii(d1, d2)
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
    first ``(N - 4) % 3`` arms one more. Needs ``d2 <
    star_max_d2(d1)`` so that only consecutive robots of an arm, and the centre with the three
    tips, are linked.
    """
    _check_n_agents(n_agents)
    _check_radii(d1, d2)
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


def _check_n_agents(n_agents: int) -> None:
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)):
        raise TypeError(f"n_agents must be an int, got {n_agents!r}")
    if n_agents < 1:
        raise ValueError(f"n_agents must be >= 1, got n_agents={n_agents}")


def _check_radii(d1: float, d2: float) -> None:
    for arg, value in (("d1", d1), ("d2", d2)):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
            raise TypeError(f"{arg} must be a number of metres, got {value!r}")
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{arg} must be a finite distance > 0 m, got {value!r}")
    if d1 > d2:
        raise ValueError(f"need d1 <= d2 (d1 = xi * d2 with 0 < xi <= 1), got d1={d1}, d2={d2}")


# ---------------------------------------------------------------------------------------------
# Registry.

_Generator = Callable[..., Scenario]
_GENERATORS: dict[str, tuple[_Generator, int]] = {
    "random_cluster": (random_cluster, DEFAULT_CLUSTER_AGENTS),
    "chain": (chain, DEFAULT_CHAIN_AGENTS),
    "star": (star, DEFAULT_STAR_AGENTS),
}
SCENARIO_NAMES: tuple[str, ...] = (*_PAPER_POSITIONS, *_GENERATORS)
"""Valid names for :func:`make_scenario`."""


def make_scenario(
    name: str,
    *,
    n_agents: int | None,
    rng: np.random.Generator,
    d1: float,
    d2: float,
) -> Scenario:
    """Build the named scenario.

    Args:
        name: one of :data:`SCENARIO_NAMES`.
        n_agents: N, or ``None`` for the scenario's default. Paper cases fix N and accept only
            ``None`` or their own N.
        rng: source of randomness of the generated scenarios (unused by the paper cases).
        d1: dispersion radius (m).
        d2: sensing radius (m), ``>= d1``.

    Raises:
        ValueError: unknown name, N < 1, an N the case does not have, or radii the generator
            cannot honour.
    """
    if name not in SCENARIO_NAMES:
        raise ValueError(f"unknown scenario {name!r}; valid names: {', '.join(SCENARIO_NAMES)}")
    if n_agents is not None:
        _check_n_agents(n_agents)
        n_agents = int(n_agents)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    _check_radii(d1, d2)
    if name in _PAPER_POSITIONS:
        return _paper_case(name, n_agents)
    generator, default_n = _GENERATORS[name]
    return generator(default_n if n_agents is None else n_agents, rng, d1=d1, d2=d2)


def make_scenarios(
    name: str,
    *,
    n_agents: int | None,
    rngs: Sequence[np.random.Generator],
    d1: float,
    d2: float,
) -> tuple[np.ndarray, tuple[Relay, ...]]:
    """:func:`make_scenario` for many generators: their start positions, stacked.

    Copy b equals ``make_scenario(name, ..., rng=rngs[b])`` and leaves ``rngs[b]`` in the same
    state; ``random_cluster`` grows every copy at once (:func:`random_clusters`).

    Args:
        name, n_agents, d1, d2: as :func:`make_scenario`.
        rngs: one generator per copy (at least one).

    Returns:
        (B, N, 2) robot positions and the relays, which a named scenario fixes for every copy.
    """
    if name != "random_cluster":
        scenarios = [
            make_scenario(name, n_agents=n_agents, rng=rng, d1=d1, d2=d2) for rng in rngs
        ]
        return np.stack([s.positions for s in scenarios]), scenarios[0].relays
    if n_agents is not None:
        _check_n_agents(n_agents)
    default_n = _GENERATORS[name][1]
    n = default_n if n_agents is None else int(n_agents)
    return random_clusters(n, rngs, d1=d1, d2=d2), ()
