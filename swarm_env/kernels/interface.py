"""What the compiled step reads and writes, by name (plain Python: no numba).

:mod:`swarm_env.kernels` builds these and the compiled modules (:mod:`~swarm_env.kernels._step`
and the modules it calls) read them, so each order below is written once:

- :class:`Params`, the configuration's scalars: the kernel's ``params`` vector is these, in this
  order, then the reward weights (:data:`swarm_env.rewards.TERM_NAMES` order); the ``P_*``
  indices are looked up here by name.
- :data:`TWO_HOP_FIELDS` / :data:`LOCAL_FIELDS`, the observation fields the kernel writes; the
  ``offsets`` vector holds each field's first column in that order and the ``O_*`` indices name
  its entries (the first four fields are common to both kinds).
- :data:`INT_METRICS` / :data:`FLOAT_METRICS`, the team metrics' rows (``MI_*``, ``MF_*``).
- The reward terms' rows of the (B, T, N) terms array (``T_*``, from
  :data:`swarm_env.rewards.TERM_NAMES`).
- The argument groups of the driver, one named tuple per stage (:data:`GROUPS`). They cross
  into numba as plain tuples in the order of their fields (numba types a named-tuple argument
  several times slower at every call, and building one inside the parallel driver costs its
  compilation about 40 % more), and the driver unpacks each into variables named as its fields.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from swarm_env.rewards import POTENTIAL_TERMS, TERM_NAMES


class Params(NamedTuple):
    """The configuration scalars the kernel reads (the head of its ``params`` vector)."""

    d2_sq: float  # d2^2 (m^2): two robots sense each other up to it
    phase_lo: float  # (d1 - switch_tol)^2: a fresh link closer is DISPERSING
    phase_hi: float  # (d1 + switch_tol)^2: a fresh link farther is NEW
    band_lo: float  # (d1 - eta)^2: psi's band is (band_lo, band_hi), open
    band_hi: float  # (d1 + eta)^2
    d1: float  # dispersion radius (m)
    eta: float  # confinement half-width (m)
    team_ratio: float  # reward blend with the team mean
    shaped: float  # 1.0 for shaped rewards (the potentials' change), 0.0 for the potentials
    max_speed: float  # m/s per unit of action
    dt: float  # step (s)
    position_bound: float  # observation bound (m): a noisy relative position is clipped to it
    guard_floor: float  # 0.5^GUARD_HALVINGS: a guarded step scaled below it is held still


def _param(name: str) -> int:
    return Params._fields.index(name)


P_D2SQ, P_PHASE_LO, P_PHASE_HI = _param("d2_sq"), _param("phase_lo"), _param("phase_hi")
P_BAND_LO, P_BAND_HI = _param("band_lo"), _param("band_hi")
P_D1, P_ETA = _param("d1"), _param("eta")
P_TEAM_RATIO, P_SHAPED = _param("team_ratio"), _param("shaped")
P_MAX_SPEED, P_DT = _param("max_speed"), _param("dt")
P_POSITION_BOUND, P_GUARD_FLOOR = _param("position_bound"), _param("guard_floor")
P_W0: int = len(Params._fields)
"""Index of the first reward weight in ``params`` (term t at ``P_W0 + t``)."""

TWO_HOP_FIELDS: tuple[str, ...] = (
    "nbr_rel_pos", "nbr_valid", "nbr_is_relay", "nbr_phase", "nbr_pair_linked", "nbr_pair_phase",
    "hop_rel_pos", "hop_valid", "hop_is_self", "hop_is_relay", "hop_is_my_neighbor", "hop_theta",
    "hop_phase", "hop_my_phase",
)
LOCAL_FIELDS: tuple[str, ...] = (
    "nbr_rel_pos", "nbr_valid", "nbr_is_relay", "nbr_phase", "nbr_protected", "nbr_shared",
    "nbr_degree", "nbr_band_links", "nbr_band_triangles",
)
"""The observation fields in the order of the kernel's ``offsets`` (checked against the layout)."""
COMMON_FIELDS: tuple[str, ...] = ("nbr_rel_pos", "nbr_valid", "nbr_is_relay", "nbr_phase")
"""The fields both kinds start with, at the same ``offsets`` entries."""
if any(kind[: len(COMMON_FIELDS)] != COMMON_FIELDS for kind in (TWO_HOP_FIELDS, LOCAL_FIELDS)):
    raise RuntimeError("both observation kinds must start with the common fields")

O_NBR_REL_POS, O_NBR_VALID, O_NBR_IS_RELAY, O_NBR_PHASE = (
    COMMON_FIELDS.index(f) for f in COMMON_FIELDS
)
O_NBR_PAIR_LINKED = TWO_HOP_FIELDS.index("nbr_pair_linked")
O_NBR_PAIR_PHASE = TWO_HOP_FIELDS.index("nbr_pair_phase")
O_HOP_REL_POS = TWO_HOP_FIELDS.index("hop_rel_pos")
O_HOP_VALID = TWO_HOP_FIELDS.index("hop_valid")
O_HOP_IS_SELF = TWO_HOP_FIELDS.index("hop_is_self")
O_HOP_IS_RELAY = TWO_HOP_FIELDS.index("hop_is_relay")
O_HOP_IS_MY_NEIGHBOR = TWO_HOP_FIELDS.index("hop_is_my_neighbor")
O_HOP_THETA = TWO_HOP_FIELDS.index("hop_theta")
O_HOP_PHASE = TWO_HOP_FIELDS.index("hop_phase")
O_HOP_MY_PHASE = TWO_HOP_FIELDS.index("hop_my_phase")
O_NBR_PROTECTED = LOCAL_FIELDS.index("nbr_protected")
O_NBR_SHARED = LOCAL_FIELDS.index("nbr_shared")
O_NBR_DEGREE = LOCAL_FIELDS.index("nbr_degree")
O_NBR_BAND_LINKS = LOCAL_FIELDS.index("nbr_band_links")
O_NBR_BAND_TRIANGLES = LOCAL_FIELDS.index("nbr_band_triangles")

INT_METRICS: tuple[str, ...] = (
    "links", "band_links", "band_triangles", "complete_triplets", "overflow",
)
"""Rows of the (M_i, B) int64 team metrics (names of :data:`swarm_env.metrics.STEP_METRICS`)."""
FLOAT_METRICS: tuple[str, ...] = (
    "compactness", "in_G", "fraction_in_band_triangle", "triangle_angle_error_deg",
    "open_triplet_angle_error_deg", "mean_degree", "min_distance",
)
"""Rows of the (M_f, B) float64 team metrics."""
MI_LINKS, MI_BAND_LINKS, MI_BAND_TRIANGLES, MI_COMPLETE, MI_OVERFLOW = (
    INT_METRICS.index(m)
    for m in ("links", "band_links", "band_triangles", "complete_triplets", "overflow")
)
MF_COMPACTNESS, MF_IN_G, MF_FRACTION = (
    FLOAT_METRICS.index(m) for m in ("compactness", "in_G", "fraction_in_band_triangle")
)
MF_TRI_ERR = FLOAT_METRICS.index("triangle_angle_error_deg")
MF_OPEN_ERR = FLOAT_METRICS.index("open_triplet_angle_error_deg")
MF_MEAN_DEGREE = FLOAT_METRICS.index("mean_degree")
MF_MIN_DIST = FLOAT_METRICS.index("min_distance")

N_POTENTIALS: int = len(POTENTIAL_TERMS)
"""The first reward terms are the potentials, rows of the (B, 3, N) potential array."""
T_BAND_LINKS, T_SPACING, T_ANGLE = (
    TERM_NAMES.index(t) for t in ("band_links", "spacing", "angle")
)
T_LINKS_LOST, T_EFFORT = TERM_NAMES.index("links_lost"), TERM_NAMES.index("effort")
KERNEL_TERMS: tuple[str, ...] = POTENTIAL_TERMS + ("links_lost", "effort")
"""The reward terms the kernel computes, in its order (checked against rewards.TERM_NAMES)."""
if TERM_NAMES != KERNEL_TERMS:
    raise RuntimeError(f"reward terms {TERM_NAMES} are not the kernel's {KERNEL_TERMS}")


# -- the driver's argument groups ------------------------------------------------------------------
# B copies, N robots, R relays, K slots, T reward terms, D observation floats.
class Inputs(NamedTuple):
    """What a call reads of the state (empty arrays at a reset, which has none) and of the fault
    draws, which numpy makes (swarm_env.faults: the kernel draws nothing)."""

    stepping: bool  # False at reset: no transition, link memory, lost links or rewards
    use_grid: bool  # find neighbours through a grid of cells >= the largest radius (else pairs)
    state_positions: np.ndarray  # (B, N, 2) float64 before the step (the start at reset)
    raw_actions: np.ndarray  # (B, N, 2) float64 finite normalised actions, not clipped yet
    relay_positions: np.ndarray  # (B, R, 2) float64
    link_ids: np.ndarray  # (B, N, K) int64 the link memory: neighbour ids
    link_phase: np.ndarray  # (B, N, K) int8 its phases
    link_initial: np.ndarray  # (B, N, K) bool its held-since-reset flags
    potential_before: np.ndarray  # (B, 3, N) float64 the potentials before the step
    radii: np.ndarray  # (B, N) float64 per-robot sensing radii (m); (0, 0): every robot has d2
    alive: np.ndarray  # (B, N) bool working after this step's failures (a failed robot stops)
    noise: np.ndarray  # (B, N, K, 2) float64 measurement noise per slot (m); empty: none
    lost: np.ndarray  # (B, N, K) bool the slot's report is lost; empty: none


class Static(NamedTuple):
    """What a call reads of the spec (built once per spec: kernels.Constants)."""

    params: np.ndarray  # (P_W0 + T,) float64: Params, then the reward weights
    relay_r2: np.ndarray  # (R,) float64 squared relay ranges (m^2)
    offsets: np.ndarray  # (F,) int64 first column of each observation field (O_*)
    two_hop: bool  # the two-hop observation (else the local one)
    unit_pairs: int  # a(N), metrics.max_unit_pairs: the compactness denominator
    relay_range: np.ndarray  # (R,) float64 relay ranges (m): a relay slot's nbr_reach
    reach_at: int  # first column of nbr_reach (per-robot radii only), -1 when absent
    reported: np.ndarray  # (F, 2) int64 first column and per-slot width of each reported field
    guard: bool  # the barrier guard (dynamics.guard_step) shortens the transition


class Moved(NamedTuple):
    """The transition (at a reset, the start positions and an empty array)."""

    positions: np.ndarray  # (B, N, 2) float64 positions after the step
    speeds: np.ndarray  # (B, N) float64 commanded speeds (m/s)
    guarded: np.ndarray  # (B, N) bool the guard shortened the robot's step; (0, 0) unguarded


class Table(NamedTuple):
    """The neighbour table (geometry.NeighborTable)."""

    ids: np.ndarray  # (B, N, K) int64 closest-first node ids (EMPTY when none)
    rel: np.ndarray  # (B, N, K, 2) float64 relative positions (m)
    beta: np.ndarray  # (B, N, K) float64 squared distances (m^2)
    valid: np.ndarray  # (B, N, K) bool
    is_relay: np.ndarray  # (B, N, K) bool
    degree: np.ndarray  # (B, N) int64 robots in range
    n_in_range: np.ndarray  # (B, N) int64 nodes in range, in the table or not
    nearest: np.ndarray  # (B, N) float64 distance to the nearest robot (m)


class Memory(NamedTuple):
    """The link memory after the step (links.carry_links)."""

    phase: np.ndarray  # (B, N, K) int8
    initial: np.ndarray  # (B, N, K) bool


class Formation(NamedTuple):
    """Band (metrics.Band), potentials and triplets (geometry.Triplets)."""

    band_link: np.ndarray  # (B, N, K) bool the slot's link is in psi's band
    band_triangle: np.ndarray  # (B, N, K, K) bool slots s, t close a band triangle
    potential: np.ndarray  # (B, 3, N) float64 rows T_BAND_LINKS, T_SPACING, T_ANGLE
    slot_angle: np.ndarray  # (B, N, K, K) float64 geometry.slot_angles (scratch)
    triplet_theta: np.ndarray  # (B, N, K, K) float64 the triplets' angles
    pair: np.ndarray  # (B, N, K, K) bool
    complete: np.ndarray  # (B, N, K, K) bool
    seen_rel: np.ndarray  # (B, N, K, 2) float64 rel as measured (faults.measured); rel if exact
    seen_angle: np.ndarray  # (B, N, K, K) float64 slot angles of seen_rel; slot_angle if exact


class Hop(NamedTuple):
    """The two-hop table (geometry.HopTable; all but hop_rows for the two-hop kind only)."""

    hop_rows: np.ndarray  # (B, N, K) int64 flat rows b * N + j of the robot slots (B * N else)
    hop_self_slot: np.ndarray  # (B, N, K) uint8 slot + 1 of i in its s-th neighbour's table
    hop_my_slot: np.ndarray  # (B, N, K, K) uint8 slot + 1 in i's table of the hop node
    hop_pair_slot: np.ndarray  # (B, N, K, K) uint8 slot + 1 in s's table of i's t-th node
    hop_is_my_neighbor: np.ndarray  # (B, N, K, K) bool
    hop_theta: np.ndarray  # (B, N, K, K) float64


class Outcome(NamedTuple):
    """Lost links, team metrics and rewards (lost links and rewards unwritten at reset)."""

    links_lost: np.ndarray  # (B, N) int64 protected links lost this step at each end
    links_lost_total: np.ndarray  # (B,) int64 protected links lost this step
    n_dropped: np.ndarray  # (B,) int64 used rows of dropped
    dropped: np.ndarray  # (B, N * K, 3) int64 rows (b, i, j) of the NEW links dropped
    metrics_i: np.ndarray  # (len(INT_METRICS), B) int64
    metrics_f: np.ndarray  # (len(FLOAT_METRICS), B) float64
    terms: np.ndarray  # (B, T, N) float64 weighted, blended reward terms
    rewards: np.ndarray  # (B, N) float64 their sum


GROUPS: tuple[type, ...] = (Inputs, Static, Moved, Table, Memory, Formation, Hop, Outcome)
"""The driver's arguments, in order (then the (B, N, D) float32 observations). Field names are
unique across groups: the driver and kernels.sense_step name each array by its field
(``tests/test_kernels.py`` checks both against these classes). Most of what the caller never
reads (the grid, the clipped actions, the per-robot counts) is scratch the driver allocates
itself: a small array costs more to create in Python and hand over than in numba. The slot
angles are the exception: numpy allocates a large array on huge pages, numba does not, and at
B * N in the tens of thousands the page faults would cost more than the hand-over."""
