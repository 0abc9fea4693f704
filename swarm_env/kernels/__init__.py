"""The compiled step: one fused kernel call for every stage of a step, for the whole batch.

:func:`sense_step` does in one numba call what :func:`swarm_env.core.transition`,
:func:`swarm_env.core.sense`,
:func:`swarm_env.metrics.lost_links`, :func:`swarm_env.core.observe`,
:func:`swarm_env.metrics.step_metrics`, :func:`swarm_env.rewards.potentials` and
:func:`swarm_env.rewards.compute_rewards` do in numpy, for the whole batch, and returns the same
dataclasses, so that :func:`swarm_env.core.step` has one production path and the numpy stages stay
as its test oracle.

Compilation is lazy: this module imports neither numba nor the compiled modules
(:mod:`swarm_env.kernels._step`, which drives :mod:`~swarm_env.kernels._rows`,
:mod:`~swarm_env.kernels._copies` and :mod:`~swarm_env.kernels._sums`) until the first compiled
step, and numba caches the machine code on disk (``cache=True``), so only the first step after an
install or an edit pays for it (``benchmarks/run.py`` reports that latency cold and cached). What
the kernel reads and writes is named once, in :mod:`swarm_env.kernels.interface` (plain Python).

Equality with the numpy stages (``tests/test_kernels.py``): integers, booleans, table floats,
observations other than ``hop_theta``, metrics other than the angle errors, and the band and
spacing potentials are bit-identical. Angles are the exception: numpy's ``arctan2`` may run a
vectorised (SVML) implementation that differs from the C library's ``atan2``, which numba calls,
by an ulp, so ``theta`` fields differ by at most :data:`THETA_BOUND`, the angle errors by
:data:`DEGREE_BOUND`, ``hop_theta`` by :data:`THETA32_BOUND`, and the angle potential and the
rewards by :data:`ANGLE_SUM_BOUND`.

Faults and the barrier guard run in the kernel too, under the same equality. The random draws
stay numpy's: the caller draws them from the env's generators, in their order, and hands the
arrays over (``radii``, ``alive`` after this step's failures, ``noise``, ``lost``), so for the
same actions the positions, the guard's shortened steps, the failures and the link memory are
bit-identical to the numpy stages'. Only the connectivity task (``protect="connectivity"``,
whose reward charges the network's cuts) takes the numpy path: :func:`supports` is the one test.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_env.config import PROTECT_LINKS, EnvConfig
from swarm_env.dynamics import GUARD_HALVINGS
from swarm_env.faults import REPORTED_FIELDS
from swarm_env.geometry import HopTable, NeighborTable, Triplets
from swarm_env.kernels import interface
from swarm_env.kernels.interface import FLOAT_METRICS, INT_METRICS, LOCAL_FIELDS, TWO_HOP_FIELDS
from swarm_env.metrics import STEP_METRICS, Band, LostLinks, max_unit_pairs
from swarm_env.observations import REACH_FIELD, ObservationLayout
from swarm_env.rewards import TERM_NAMES, weights

ENV_SWITCH = "SWARM_ENV_KERNELS"
"""Environment variable: ``0`` runs the numpy stages instead of the compiled step."""
THETA_BOUND: float = 2.0 * float(np.spacing(np.pi))
"""Largest difference (rad) between a compiled and a numpy angle (``theta`` fields): two float64
ulps of pi (an ulp from each ``atan2``)."""
DEGREE_BOUND: float = float(np.degrees(THETA_BOUND) + 2.0 * np.spacing(180.0))
"""Largest difference (degrees) of the angle-error metrics: THETA_BOUND in degrees plus the
rounding of the conversion (two ulps at 180 degrees)."""
THETA32_BOUND: float = float(np.spacing(np.float32(np.pi)))
"""Largest difference (rad) of ``hop_theta``: one float32 ulp of pi (the float64 angles round
to neighbouring float32 values)."""
ANGLE_SUM_BOUND: float = 1e-12
"""Largest absolute difference of the angle potential, rewards and reward terms: sums of at most
K squared gaps, each within a few ulps of 2 pi (the tests assert it on every case)."""
GRID_MIN_ROBOTS: int = 64
"""From this many robots a copy's neighbours are found through a grid of d2 cells (O(N)) instead
of comparing every pair (O(N^2)); both give the same table."""
PARALLEL_MIN_ROWS: int = 4096
"""Robots (B * N) from which the parallel driver runs: below, a thread launch costs more than the
step."""

_enabled: bool | None = None


def enabled() -> bool:
    """Whether :func:`swarm_env.core.step` runs the compiled step (numba importable, not
    switched off by ``SWARM_ENV_KERNELS=0`` or :func:`set_enabled`)."""
    global _enabled
    if _enabled is None:
        if os.environ.get(ENV_SWITCH, "1") == "0":
            _enabled = False
        else:
            import importlib.util

            _enabled = importlib.util.find_spec("numba") is not None
    return _enabled


def set_enabled(value: bool | None) -> None:
    """Force the compiled (True) or numpy (False) path; None re-reads the environment."""
    global _enabled
    _enabled = value


def supports(config: EnvConfig) -> bool:
    """Whether the compiled step models ``config``: the task ``protect="links"`` (its reward
    charges protected links), with any faults and the barrier guard; the numpy stages model the
    connectivity task."""
    return config.protect == PROTECT_LINKS


@dataclass(frozen=True)
class Constants:
    """What the kernel reads of a spec (:class:`~swarm_env.kernels.interface.Static`), built once
    per spec (``Spec.kernel_constants``)."""

    static: interface.Static
    args: tuple  # tuple(static): how it crosses into numba (a named tuple types slowly)

    @property
    def two_hop(self) -> bool:
        """Whether the observation is the two-hop one (else the local one)."""
        return self.static.two_hop


def constants(
    config: EnvConfig, layout: ObservationLayout, relay_ranges: np.ndarray, n_agents: int
) -> Constants | None:
    """The kernel's :class:`Constants` of a spec, None when it does not :func:`support
    <supports>` the configuration. Built once per spec (``Spec.kernel_constants`` keeps it)."""
    if not supports(config):
        return None
    d1, d2, eta, tol = config.d1, config.d2, config.eta, config.switch_tol
    reward = config.reward
    scalars = interface.Params(
        d2_sq=d2 * d2, phase_lo=(d1 - tol) ** 2, phase_hi=(d1 + tol) ** 2,
        band_lo=(d1 - eta) ** 2, band_hi=(d1 + eta) ** 2, d1=d1, eta=eta,
        team_ratio=reward.team_ratio, shaped=1.0 if reward.mode == "shaped" else 0.0,
        max_speed=config.max_speed, dt=config.dt, position_bound=layout.position_bound,
        guard_floor=0.5**GUARD_HALVINGS,
    )
    names = TWO_HOP_FIELDS if layout.kind == "two_hop" else LOCAL_FIELDS
    # Drawn radii (and only they) add the reach field, which the kernel fills from them.
    expected = names + ((REACH_FIELD,) if config.d2_spread > 0 else ())
    if tuple(layout.slices) != expected:
        raise RuntimeError(
            f"observation layout {tuple(layout.slices)} is not the kernel's {expected}"
        )
    k = layout.max_neighbors
    reported = [
        (layout.slices[name].start, (layout.slices[name].stop - layout.slices[name].start) // k)
        for name in REPORTED_FIELDS[layout.kind]
        if name in layout.slices
    ]
    static = interface.Static(
        params=np.array([*scalars, *weights(reward).tolist()], dtype=np.float64),
        relay_r2=np.asarray(relay_ranges, float) ** 2,
        offsets=np.array([layout.slices[name].start for name in names], np.int64),
        two_hop=layout.kind == "two_hop",
        unit_pairs=max_unit_pairs(n_agents),
        relay_range=np.array(relay_ranges, float).reshape(-1),
        reach_at=layout.slices[REACH_FIELD].start if config.d2_spread > 0 else -1,
        reported=np.array(reported, np.int64).reshape(-1, 2),
        guard=bool(config.barrier_guard),
    )
    return Constants(static=static, args=tuple(static))


@dataclass(frozen=True)
class StepResult:
    """Everything the compiled step computes, as the numpy stages' own types."""

    table: NeighborTable
    phase: np.ndarray
    initial: np.ndarray
    triplets: Triplets
    hop: HopTable | None
    band: Band
    obs: np.ndarray
    potential: np.ndarray  # (B, 3, N)
    metrics: dict[str, np.ndarray]  # STEP_METRICS less links_lost and new_links_dropped
    lost: LostLinks | None  # None at reset
    rewards: np.ndarray | None  # (B, N), None at reset
    terms: dict[str, np.ndarray] | None
    positions: np.ndarray  # (B, N, 2) positions after the step (the start at reset)
    speeds: np.ndarray  # (B, N) commanded speeds (m/s), empty at reset
    guarded: np.ndarray | None  # (B, N) bool robots whose step the guard shortened; None unguarded


_NO_STEP_2 = np.zeros((0, 0), np.float64)
_NO_STEP_3 = np.zeros((0, 0, 0), np.float64)
_NO_STEP_3I = np.zeros((0, 0, 0), np.int64)
_NO_PREV_I = np.zeros((0, 0, 0), np.int64)
_NO_PREV_P = np.zeros((0, 0, 0), np.int8)
_NO_PREV_B = np.zeros((0, 0, 0), bool)
_NO_RADII = np.zeros((0, 0), np.float64)
_NO_NOISE = np.zeros((0, 0, 0, 0), np.float64)
_NO_GUARD = np.zeros((0, 0), bool)


def sense_step(
    const: Constants,
    layout: ObservationLayout,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    prev: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
    actions: np.ndarray | None = None,
    obs_out: np.ndarray | None = None,
    *,
    radii: np.ndarray | None = None,
    alive: np.ndarray | None = None,
    noise: np.ndarray | None = None,
    lost: np.ndarray | None = None,
) -> StepResult:
    """The compiled reset (``prev`` None) or step, in one kernel call.

    Args:
        const: :func:`constants` of the spec.
        layout: the observation layout.
        positions: (B, N, 2) float64 robot positions (m): the start at reset, the state's
            positions before the step otherwise.
        relay_positions: (B, R, 2) float64 relay positions (m).
        prev: the state's link memory and potentials ``(link_ids, link_phase, link_initial,
            potential)``; None at reset.
        actions: (B, N, 2) float64 finite normalised actions (clipped here), with ``prev``.
        obs_out: optional caller-owned C-contiguous (B, N, D) float32 observation buffer.
        radii: (B, N) per-robot sensing radii (m, ``EnvConfig.d2_spread``); None: d2 for all.
        alive: (B, N) bool, the robots working after this step's failures (they stop, and their
            reports read empty); None: all.
        noise: (B, N, K, 2) measurement noise (``faults.StepFaults.noise``); None: none.
        lost: (B, N, K) bool lost reports (``faults.StepFaults.lost``); None: none.
    """
    from swarm_env.kernels import _step

    batch, n = positions.shape[:2]
    k = layout.max_neighbors
    shape = (batch, n, k)
    pairs = (batch, n, k, k)
    stepping = prev is not None
    use_grid = n >= GRID_MIN_ROBOTS
    state_positions = np.ascontiguousarray(positions, dtype=np.float64)
    radii = _NO_RADII if radii is None else np.ascontiguousarray(radii, dtype=np.float64)
    alive = np.ones((batch, n), bool) if alive is None else np.ascontiguousarray(alive)
    noisy = noise is not None
    noise = _NO_NOISE if noise is None else np.ascontiguousarray(noise, dtype=np.float64)
    lost = _NO_PREV_B if lost is None else np.ascontiguousarray(lost)
    # Each array named as its field of kernels.interface (tests/test_kernels.py checks the
    # tuples below against the classes); a few blocks split into arrays allocate less. The
    # kernel allocates its own scratch (interface.GROUPS).
    if stepping:
        link_ids, link_phase, link_initial, potential_before = (
            np.ascontiguousarray(a) for a in prev
        )
        raw_actions = np.ascontiguousarray(actions, dtype=np.float64)
        positions = np.empty((batch, n, 2))
        speeds = np.empty((batch, n))
        guarded = np.empty((batch, n), bool) if const.static.guard else _NO_GUARD
        dropped = np.empty((batch, n * k, 3), np.int64)
        terms = np.empty((batch, len(TERM_NAMES), n))
        rewards = np.empty((batch, n))
    else:
        link_ids, link_phase, link_initial = _NO_PREV_I, _NO_PREV_P, _NO_PREV_B
        potential_before = terms = _NO_STEP_3
        positions = raw_actions = state_positions
        speeds = rewards = _NO_STEP_2
        dropped = _NO_STEP_3I
        guarded = _NO_GUARD
    # (Indexing a block is faster than unpacking it by iteration.)
    slot_ints = np.empty((2,) + shape, np.int64)
    ids, hop_rows = slot_ints[0], slot_ints[1]
    slot_flags = np.empty((4,) + shape, bool)
    valid, is_relay, initial, band_link = slot_flags[0], slot_flags[1], slot_flags[2], slot_flags[3]
    rel = np.empty(shape + (2,))
    beta = np.empty(shape)
    phase = np.empty(shape, np.int8)
    hop_self_slot = np.empty(shape, np.uint8)
    robot_ints = np.empty((3, batch, n), np.int64)
    degree, n_in_range, links_lost = robot_ints[0], robot_ints[1], robot_ints[2]
    nearest = np.empty((batch, n))
    potential = np.empty((batch, 3, n))
    pair_flags = np.empty((4,) + pairs, bool)
    pair, complete = pair_flags[0], pair_flags[1]
    band_triangle, hop_is_my_neighbor = pair_flags[2], pair_flags[3]
    pair_slots = np.empty((2,) + pairs, np.uint8)
    hop_my_slot, hop_pair_slot = pair_slots[0], pair_slots[1]
    pair_angles = np.empty((3,) + pairs)
    triplet_theta, hop_theta, slot_angle = pair_angles[0], pair_angles[1], pair_angles[2]
    # The measured positions and their angles: the true ones unless there is noise.
    seen_rel, seen_angle = rel, slot_angle
    if noisy:
        seen_rel = np.empty(shape + (2,))
        seen_angle = np.empty(pairs) if const.two_hop else slot_angle
    per_copy = np.empty((len(INT_METRICS) + 2, batch), np.int64)
    metrics_i = per_copy[: len(INT_METRICS)]
    links_lost_total, n_dropped = per_copy[-2], per_copy[-1]
    metrics_f = np.empty((len(FLOAT_METRICS), batch))
    if obs_out is None:
        obs = np.empty((batch, n, layout.size), np.float32)
    else:
        _check_out(obs_out, (batch, n, layout.size))
        obs = obs_out
    inputs = (stepping, use_grid, state_positions, raw_actions, relay_positions, link_ids,
              link_phase, link_initial, potential_before, radii, alive, noise, lost)
    moved = (positions, speeds, guarded)
    table = (ids, rel, beta, valid, is_relay, degree, n_in_range, nearest)
    memory = (phase, initial)
    formation = (band_link, band_triangle, potential, slot_angle, triplet_theta, pair, complete,
                 seen_rel, seen_angle)
    hop = (hop_rows, hop_self_slot, hop_my_slot, hop_pair_slot, hop_is_my_neighbor, hop_theta)
    outcome = (links_lost, links_lost_total, n_dropped, dropped, metrics_i, metrics_f, terms,
               rewards)
    kernel = _step.step_parallel if batch * n >= PARALLEL_MIN_ROWS else _step.step_serial
    kernel(inputs, const.args, moved, table, memory, formation, hop, outcome, obs)
    nb_table = NeighborTable(
        ids=ids, rel=rel, beta=beta, valid=valid, is_relay=is_relay, degree=degree,
        n_in_range=n_in_range, nearest=nearest,
    )
    hop_table = None
    if const.two_hop:
        hop_table = HopTable(
            rows=hop_rows, self_slot=hop_self_slot, my_slot=hop_my_slot, pair_slot=hop_pair_slot,
            is_my_neighbor=hop_is_my_neighbor, theta=hop_theta, source=nb_table,
            source_phase=phase,
        )
    metrics = dict(zip(INT_METRICS, metrics_i, strict=True))
    metrics.update(zip(FLOAT_METRICS, metrics_f, strict=True))
    lost = None
    reward_terms = None
    if stepping:
        if n_dropped.any():
            rows = np.concatenate([dropped[b, : n_dropped[b]] for b in np.flatnonzero(n_dropped)])
        else:
            rows = _NO_DROPS
        lost = LostLinks(links_lost, links_lost_total, rows)
        reward_terms = dict(zip(TERM_NAMES, terms.transpose(1, 0, 2), strict=True))
    return StepResult(
        table=nb_table, phase=phase, initial=initial,
        triplets=Triplets(theta=triplet_theta, pair=pair, complete=complete), hop=hop_table,
        band=Band(link=band_link, triangle=band_triangle), obs=obs, potential=potential,
        metrics=metrics, lost=lost, rewards=rewards if stepping else None, terms=reward_terms,
        positions=positions, speeds=speeds, guarded=guarded if guarded.size else None,
    )


_NO_DROPS = np.zeros((0, 3), np.int64)
_NO_DROPS.flags.writeable = False


def ordered_metrics(
    metrics: dict[str, np.ndarray],
    links_lost: np.ndarray,
    new_links_dropped: np.ndarray,
    alive: np.ndarray | None = None,
    guarded: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The kernel's metrics with the episode totals, in :data:`STEP_METRICS` order, and
    ``failed_agents`` / ``guarded_robots`` counted from ``alive`` and ``guarded`` (B, N) (zeros
    when None), as :func:`swarm_env.metrics.step_metrics` reports them."""
    zeros = np.zeros(links_lost.shape[0], np.int64)
    metrics["links_lost"] = links_lost
    metrics["new_links_dropped"] = new_links_dropped
    metrics["failed_agents"] = zeros if alive is None else (~alive).sum(axis=-1)
    metrics["guarded_robots"] = zeros.copy() if guarded is None else guarded.sum(axis=-1)
    return {name: metrics[name] for name in STEP_METRICS}


def _check_out(out: Any, expected: tuple[int, ...]) -> None:
    if (
        not isinstance(out, np.ndarray)
        or out.shape != expected
        or out.dtype != np.float32
        or not out.flags.c_contiguous
    ):
        got = f"{out.dtype} {out.shape}" if isinstance(out, np.ndarray) else type(out).__name__
        raise ValueError(f"out must be a C-contiguous float32 array of shape {expected}, got {got}")
