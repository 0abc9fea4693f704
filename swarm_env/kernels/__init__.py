"""The compiled step: one fused kernel call for every stage of a step, for the whole batch.

:func:`sense_step` does in one numba call what :func:`swarm_env.core.transition`,
:func:`swarm_env.core.sense`,
:func:`swarm_env.metrics.lost_links`, :func:`swarm_env.core.observe`,
:func:`swarm_env.metrics.step_metrics`, :func:`swarm_env.rewards.potentials` and
:func:`swarm_env.rewards.compute_rewards` do in numpy, for the whole batch, and returns the same
dataclasses, so that :func:`swarm_env.core.step` has one production path and the numpy stages stay
as its test oracle.

Compilation is lazy: this module imports neither numba nor the compiled module
(:mod:`swarm_env.kernels._step`) until the first compiled step, and numba caches the machine code
on disk (``cache=True``), so only the first step after an install or an edit pays for it
(``benchmarks/run.py`` reports that latency cold and cached).

Equality with the numpy stages (``tests/test_kernels.py``): integers, booleans, table floats,
observations other than ``hop_theta``, metrics other than the angle errors, and the band and
spacing potentials are bit-identical. Angles are the exception: numpy's ``arctan2`` may run a
vectorised (SVML) implementation that differs from the C library's ``atan2``, which numba calls,
by an ulp, so ``theta`` fields differ by at most :data:`THETA_BOUND`, the angle errors by
:data:`DEGREE_BOUND`, ``hop_theta`` by :data:`THETA32_BOUND`, and the angle potential and the
rewards by :data:`ANGLE_SUM_BOUND`.

Faults, the barrier guard and the connectivity task take the numpy path, which models them:
:func:`supports` is the one test (``EnvConfig.faults_on``, ``barrier_guard``, ``protect``;
per-robot radii, failures, noise, message loss and the guard's step rejection are not in the
kernel). Its signature leaves room for them: the tables read one squared radius per robot pair
test, so per-robot radii (the min rule) and an ``alive`` mask would be extra arrays.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_env.config import PROTECT_LINKS, EnvConfig
from swarm_env.geometry import HopTable, NeighborTable, Triplets
from swarm_env.metrics import STEP_METRICS, Band, LostLinks, max_unit_pairs
from swarm_env.observations import ObservationLayout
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
"""Robots (B * N) from which the parallel drivers run: below, a thread launch costs more than the
step."""

TWO_HOP_FIELDS: tuple[str, ...] = (
    "nbr_rel_pos", "nbr_valid", "nbr_is_relay", "nbr_phase", "nbr_pair_linked", "nbr_pair_phase",
    "hop_rel_pos", "hop_valid", "hop_is_self", "hop_is_relay", "hop_is_my_neighbor", "hop_theta",
    "hop_phase", "hop_my_phase",
)
LOCAL_FIELDS: tuple[str, ...] = (
    "nbr_rel_pos", "nbr_valid", "nbr_is_relay", "nbr_phase", "nbr_protected", "nbr_shared",
    "nbr_degree", "nbr_band_links", "nbr_band_triangles",
)
"""The observation fields in the order the kernel writes them (checked against the layout)."""
_INT_METRICS = ("links", "band_links", "band_triangles", "complete_triplets", "overflow")
_FLOAT_METRICS = (
    "compactness", "in_G", "fraction_in_band_triangle", "triangle_angle_error_deg",
    "open_triplet_angle_error_deg", "mean_degree", "min_distance",
)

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
    """Whether the compiled step models ``config``: no fault, no barrier guard, and the task
    ``protect="links"`` (its reward charges protected links); the numpy stages model the rest."""
    return not config.faults_on and not config.barrier_guard and config.protect == PROTECT_LINKS


@dataclass(frozen=True)
class Constants:
    """What the kernel reads of a configuration, built once per spec."""

    params: np.ndarray  # (11 + T,) float64, in the order of swarm_env.kernels._step's P_*
    relay_r2: np.ndarray  # (R,) squared relay ranges (m^2)
    offsets: np.ndarray  # (F,) int64 start of each observation field
    two_hop: bool
    bound: int  # a(N), max_unit_pairs


def constants(
    config: EnvConfig, layout: ObservationLayout, relay_ranges: np.ndarray, n_agents: int
) -> Constants | None:
    """The kernel's :class:`Constants` of a spec, None when it does not :func:`support
    <supports>` the configuration. Built once per spec (``Spec.kernel_constants`` keeps it)."""
    if not supports(config):
        return None
    d1, d2, eta, tol = config.d1, config.d2, config.eta, config.switch_tol
    reward = config.reward
    params = np.array(
        [d2 * d2, (d1 - tol) ** 2, (d1 + tol) ** 2, (d1 - eta) ** 2, (d1 + eta) ** 2, d1, eta,
         reward.team_ratio, 1.0 if reward.mode == "shaped" else 0.0, config.max_speed,
         config.dt, *weights(reward).tolist()],
        dtype=np.float64,
    )
    names = TWO_HOP_FIELDS if layout.kind == "two_hop" else LOCAL_FIELDS
    if tuple(layout.slices) != names:
        raise RuntimeError(f"observation layout {tuple(layout.slices)} is not the kernel's {names}")
    return Constants(
        params=params,
        relay_r2=np.asarray(relay_ranges, float) ** 2,
        offsets=np.array([layout.slices[name].start for name in names], np.int64),
        two_hop=layout.kind == "two_hop",
        bound=max_unit_pairs(n_agents),
    )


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


_NO_GRID_BOOL = np.zeros(0, bool)
_NO_GRID_CELL = np.zeros((0, 0, 2), np.int64)
_NO_GRID_ROWS = np.zeros((0, 0), np.int64)
_NO_STEP_2 = np.zeros((0, 0), np.float64)
_NO_STEP_3 = np.zeros((0, 0, 0), np.float64)
_NO_STEP_3I = np.zeros((0, 0, 0), np.int64)
_NO_PREV_I = np.zeros((0, 0, 0), np.int64)
_NO_PREV_P = np.zeros((0, 0, 0), np.int8)
_NO_PREV_B = np.zeros((0, 0, 0), bool)


def sense_step(
    const: Constants,
    layout: ObservationLayout,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    prev: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None,
    actions: np.ndarray | None = None,
    obs_out: np.ndarray | None = None,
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
    """
    from swarm_env.kernels import _step

    batch, n = positions.shape[:2]
    k = layout.max_neighbors
    shape = (batch, n, k)
    pairs = (batch, n, k, k)
    has_prev = prev is not None
    state_pos = np.ascontiguousarray(positions, dtype=np.float64)
    if has_prev:
        pos = np.empty((batch, n, 2))
        act = np.empty((batch, n, 2))
        speeds = np.empty((batch, n))
        prev_ids, prev_phase, prev_init, before = (np.ascontiguousarray(a) for a in prev)
        raw_actions = np.ascontiguousarray(actions, dtype=np.float64)
        dropped = np.empty((batch, n * k, 3), np.int64)
        stacked = np.empty((batch, len(TERM_NAMES), n))
        total = np.empty((batch, n))
    else:
        pos = state_pos
        act = raw_actions = state_pos
        speeds = total = _NO_STEP_2
        prev_ids, prev_phase, prev_init = _NO_PREV_I, _NO_PREV_P, _NO_PREV_B
        before = stacked = _NO_STEP_3
        dropped = _NO_STEP_3I
    i3 = np.empty((2,) + shape, np.int64)  # ids, hop rows
    rel = np.empty(shape + (2,))
    beta = np.empty(shape)
    b3 = np.empty((4,) + shape, bool)  # valid, is_relay, initial, band link
    phase = np.empty(shape, np.int8)
    self_slot = np.empty(shape, np.uint8)
    i2 = np.empty((6, batch, n), np.int64)  # degree, n_in_range, 3 counts, protected losses
    f2 = np.empty((4, batch, n))  # nearest, 3 per-robot metric summaries
    potential = np.empty((batch, 3, n))
    b4 = np.empty((4,) + pairs, bool)  # pair, complete, band triangle, hop is_my_neighbor
    u4 = np.empty((2,) + pairs, np.uint8)  # hop my_slot, pair_slot
    f4 = np.empty((3,) + pairs)  # triplet theta, hop theta, slot angles
    if obs_out is None:
        obs = np.empty((batch, n, layout.size), np.float32)
    else:
        _check_out(obs_out, (batch, n, layout.size))
        obs = obs_out
    use_grid = n >= GRID_MIN_ROBOTS
    if use_grid:
        grid_ok = np.empty(batch, bool)
        cell = np.empty((batch, n, 2), np.int64)
        order = np.empty((batch, n), np.int64)
        keys = np.empty((batch, n), np.int64)
        gy_of = np.empty((batch, 1), np.int64)
    else:
        grid_ok = np.zeros(batch, bool)
        cell, order, keys, gy_of = _NO_GRID_CELL, _NO_GRID_ROWS, _NO_GRID_ROWS, _NO_GRID_ROWS
    metrics_i = np.empty((len(_INT_METRICS) + 2, batch), np.int64)
    metrics_f = np.empty((len(_FLOAT_METRICS), batch))
    kernel = _step.step_parallel if batch * n >= PARALLEL_MIN_ROWS else _step.step_serial
    kernel(
        state_pos, raw_actions, relay_positions, const.relay_r2, const.params, has_prev,
        has_prev, prev_ids, prev_phase, prev_init, before, use_grid, grid_ok, cell, order, keys,
        gy_of, pos, act, speeds, i3, rel, beta, b3, phase, self_slot, i2, f2, potential, b4, u4,
        f4, const.two_hop, obs, const.offsets, const.bound, metrics_i, metrics_f, dropped,
        stacked, total,
    )
    valid, is_relay, initial, link = b3
    table = NeighborTable(
        ids=i3[0], rel=rel, beta=beta, valid=valid, is_relay=is_relay, degree=i2[0],
        n_in_range=i2[1], nearest=f2[0],
    )
    pair, complete, triangle, is_my_nb = b4
    triplets = Triplets(theta=f4[0], pair=pair, complete=complete)
    hop = None
    if const.two_hop:
        hop = HopTable(
            rows=i3[1], self_slot=self_slot, my_slot=u4[0], pair_slot=u4[1],
            is_my_neighbor=is_my_nb, theta=f4[1], source=table, source_phase=phase,
        )
    metrics = dict(zip(_INT_METRICS, metrics_i, strict=False))
    metrics.update(zip(_FLOAT_METRICS, metrics_f, strict=True))
    lost = rewards = terms = None
    if has_prev:
        n_dropped = metrics_i[-1]
        if n_dropped.any():
            rows = np.concatenate([dropped[b, : n_dropped[b]] for b in np.flatnonzero(n_dropped)])
        else:
            rows = _NO_DROPS
        lost = LostLinks(i2[5], metrics_i[-2], rows)
        rewards = total
        terms = dict(zip(TERM_NAMES, stacked.transpose(1, 0, 2), strict=True))
    return StepResult(
        table=table, phase=phase, initial=initial, triplets=triplets, hop=hop,
        band=Band(link=link, triangle=triangle), obs=obs, potential=potential, metrics=metrics,
        lost=lost, rewards=rewards, terms=terms, positions=pos, speeds=speeds,
    )


_NO_DROPS = np.zeros((0, 3), np.int64)
_NO_DROPS.flags.writeable = False


def ordered_metrics(
    metrics: dict[str, np.ndarray], links_lost: np.ndarray, new_links_dropped: np.ndarray
) -> dict[str, np.ndarray]:
    """The kernel's metrics with the episode totals, in :data:`STEP_METRICS` order."""
    metrics["links_lost"] = links_lost
    metrics["new_links_dropped"] = new_links_dropped
    # No robot fails on the compiled path (failures take the numpy path).
    metrics["failed_agents"] = np.zeros(links_lost.shape[0], np.int64)
    metrics["guarded_robots"] = np.zeros(links_lost.shape[0], np.int64)  # the guard is numpy's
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
