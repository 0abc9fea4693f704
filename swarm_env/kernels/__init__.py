"""The compiled step: one fused kernel call for every stage after the transition.

:func:`sense_step` does in a couple of numba calls what :func:`swarm_env.core.sense`,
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
:data:`DEGREE_BOUND`,
``hop_theta`` by :data:`THETA32_BOUND`, and the angle potential and the rewards by
:data:`ANGLE_SUM_BOUND`.

Faults and other configurations the kernel does not model take the numpy path:
:func:`supports` is the one test (it reads the fault fields by name, so a configuration class
without them is supported).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm_env.config import EnvConfig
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
FAULT_FIELDS: tuple[tuple[str, Any], ...] = (
    ("position_noise_std", 0.0),
    ("d2_spread", 0.0),
    ("failure_rate", 0.0),
    ("message_loss", 0.0),
)
"""Fault fields (name, value when off): a configuration with any of them on takes the numpy
path, which models them."""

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
    """Whether the compiled step models ``config`` (no fault switched on)."""
    on = getattr(config, "faults_on", None)
    if on is not None:
        return not on
    return all(getattr(config, name, off) == off for name, off in FAULT_FIELDS)


@dataclass(frozen=True)
class Constants:
    """What the kernel reads of a configuration, built once per spec."""

    params: np.ndarray  # (9 + T,) float64, see swarm_env.kernels._step P_*
    relay_r2: np.ndarray  # (R,) squared relay ranges (m^2)
    offsets: np.ndarray  # (F,) int64 start of each observation field
    two_hop: bool
    bound: int  # a(N), max_unit_pairs


_CONSTANTS: dict[int, tuple[Any, Constants]] = {}
_CONSTANTS_SIZE = 64


def constants(
    config: EnvConfig, layout: ObservationLayout, relay_ranges: np.ndarray, n_agents: int
) -> Constants:
    """The kernel's :class:`Constants` of a spec (cached by the layout object's identity)."""
    key = id(layout)
    hit = _CONSTANTS.get(key)
    if hit is not None and hit[0][0] is layout and hit[0][1] is config:
        return hit[1]
    d1, d2, eta, tol = config.d1, config.d2, config.eta, config.switch_tol
    reward = config.reward
    params = np.array(
        [d2 * d2, (d1 - tol) ** 2, (d1 + tol) ** 2, (d1 - eta) ** 2, (d1 + eta) ** 2, d1, eta,
         reward.team_ratio, 1.0 if reward.mode == "shaped" else 0.0, *weights(reward).tolist()],
        dtype=np.float64,
    )
    names = TWO_HOP_FIELDS if layout.kind == "two_hop" else LOCAL_FIELDS
    if tuple(layout.slices) != names:
        raise RuntimeError(f"observation layout {tuple(layout.slices)} is not the kernel's {names}")
    out = Constants(
        params=params,
        relay_r2=np.asarray(relay_ranges, float) ** 2,
        offsets=np.array([layout.slices[name].start for name in names], np.int64),
        two_hop=layout.kind == "two_hop",
        bound=max_unit_pairs(n_agents),
    )
    if len(_CONSTANTS) >= _CONSTANTS_SIZE:
        _CONSTANTS.clear()
    _CONSTANTS[key] = ((layout, config), out)
    return out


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


_EMPTY_U8 = np.zeros((0, 0, 0, 0), np.uint8)
_EMPTY_U8_3 = np.zeros((0, 0, 0), np.uint8)
_EMPTY_BOOL = np.zeros((0, 0, 0, 0), bool)
_EMPTY_F8 = np.zeros((0, 0, 0, 0))


def sense_step(
    const: Constants,
    layout: ObservationLayout,
    positions: np.ndarray,
    relay_positions: np.ndarray,
    prev: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None,
    actions: np.ndarray | None,
    obs_out: np.ndarray | None = None,
) -> StepResult:
    """The compiled step after the transition.

    Args:
        const: :func:`constants` of the spec.
        layout: the observation layout.
        positions: (B, N, 2) float64 C-contiguous robot positions after the transition (m).
        relay_positions: (B, R, 2) float64 relay positions (m).
        prev: the previous link memory and potentials ``(link_ids, link_phase, link_initial,
            potential)``, None at reset.
        actions: (B, N, 2) clipped normalised actions (None at reset).
        obs_out: optional caller-owned C-contiguous (B, N, D) float32 observation buffer.
    """
    from swarm_env.kernels import _step

    batch, n = positions.shape[:2]
    k = layout.max_neighbors
    two_hop = const.two_hop
    shape = (batch, n, k)
    pairs = (batch, n, k, k)
    ids = np.empty(shape, np.int64)
    rel = np.empty(shape + (2,))
    beta = np.empty(shape)
    valid = np.empty(shape, bool)
    is_relay = np.empty(shape, bool)
    degree = np.empty((batch, n), np.int64)
    n_in_range = np.empty((batch, n), np.int64)
    nearest = np.empty((batch, n))
    phase = np.empty(shape, np.int8)
    initial = np.empty(shape, bool)
    link = np.empty(shape, bool)
    counts = np.empty((3, batch, n), np.int64)
    potential = np.empty((batch, 3, n))
    ttheta = np.empty(pairs)
    pair = np.empty(pairs, bool)
    complete = np.empty(pairs, bool)
    triangle = np.empty(pairs, bool)
    if two_hop:
        self_slot = np.empty(shape, np.uint8)
        my_slot = np.empty(pairs, np.uint8)
        pair_slot = np.empty(pairs, np.uint8)
        is_my_nb = np.empty(pairs, bool)
        htheta = np.empty(pairs)
    else:
        self_slot, my_slot, pair_slot, is_my_nb, htheta = (
            _EMPTY_U8_3, _EMPTY_U8, _EMPTY_U8, _EMPTY_BOOL, _EMPTY_F8
        )
    if obs_out is None:
        obs = np.empty((batch, n, layout.size), np.float32)
    else:
        _check_out(obs_out, (batch, n, layout.size))
        obs = obs_out
    rowstats = np.empty((batch, n, 3))
    ang = np.empty(pairs)
    use_grid = n >= GRID_MIN_ROBOTS
    grid_rows = n if use_grid else 0
    grid_ok = np.empty(batch, bool)
    cell = np.empty((batch, grid_rows, 2), np.int64)
    order = np.empty((batch, grid_rows), np.int64)
    keys = np.empty((batch, grid_rows), np.int64)
    gy_of = np.empty((batch, 1), np.int64)
    has_prev = prev is not None
    if has_prev:
        prev_ids, prev_phase, prev_init, before = (np.ascontiguousarray(a) for a in prev)
    else:
        prev_ids, prev_phase, prev_init = ids, phase, initial  # never read
        before = potential
    parallel = batch * n >= PARALLEL_MIN_ROWS
    phases = _step._phases_parallel if parallel else _step._phases_serial
    phases(
        positions, relay_positions, const.relay_r2, const.params, has_prev, prev_ids, prev_phase,
        prev_init, use_grid, grid_ok, cell, order, keys, gy_of, ids, rel, beta, valid, is_relay,
        degree, n_in_range, nearest, phase, initial, link, counts, potential, two_hop, ttheta,
        pair, complete, triangle, self_slot, my_slot, pair_slot, is_my_nb, htheta, obs,
        const.offsets, rowstats, ang,
    )
    metrics_i = np.empty((len(_INT_METRICS), batch), np.int64)
    metrics_f = np.empty((len(_FLOAT_METRICS), batch))
    if has_prev:
        per_robot = np.empty((batch, n), np.int64)
        lost_total = np.empty(batch, np.int64)
        dropped = np.empty((batch, n * k, 3), np.int64)
        n_dropped = np.empty(batch, np.int64)
        stacked = np.empty((batch, len(TERM_NAMES), n))
        total = np.empty((batch, n))
        act = actions
    else:
        # Placeholders of the right types, never read or written without a previous step.
        per_robot = degree
        lost_total = n_dropped = np.empty(batch, np.int64)
        dropped = cell
        stacked = potential
        total = nearest
        act = positions
    copies = _step._copies_parallel if parallel else _step._copies_serial
    copies(
        positions, const.params, has_prev, prev_ids, prev_phase, prev_init, ids, valid, link,
        degree, n_in_range, nearest, counts, rowstats, const.bound, metrics_i, metrics_f,
        per_robot, lost_total, dropped, n_dropped, before, potential, act, stacked, total,
    )
    table = NeighborTable(
        ids=ids, rel=rel, beta=beta, valid=valid, is_relay=is_relay, degree=degree,
        n_in_range=n_in_range, nearest=nearest,
    )
    triplets = Triplets(theta=ttheta, pair=pair, complete=complete)
    hop = None
    if two_hop:
        hop = HopTable(
            rows=np.where(table.robot, ids + (np.arange(batch) * n)[:, None, None], batch * n),
            self_slot=self_slot, my_slot=my_slot, pair_slot=pair_slot, is_my_neighbor=is_my_nb,
            theta=htheta, source=table, source_phase=phase,
        )
    metrics = dict(zip(_INT_METRICS, metrics_i, strict=True))
    metrics.update(zip(_FLOAT_METRICS, metrics_f, strict=True))
    lost = rewards = terms = None
    if has_prev:
        if n_dropped.any():
            rows = np.concatenate([dropped[b, : n_dropped[b]] for b in np.flatnonzero(n_dropped)])
        else:
            rows = np.zeros((0, 3), np.int64)
        lost = LostLinks(per_robot, lost_total, rows)
        rewards = total
        terms = {name: stacked[:, t] for t, name in enumerate(TERM_NAMES)}
    return StepResult(
        table=table, phase=phase, initial=initial, triplets=triplets, hop=hop,
        band=Band(link=link, triangle=triangle), obs=obs, potential=potential, metrics=metrics,
        lost=lost, rewards=rewards, terms=terms,
    )


def ordered_metrics(
    metrics: dict[str, np.ndarray], links_lost: np.ndarray, new_links_dropped: np.ndarray
) -> dict[str, np.ndarray]:
    """The kernel's metrics with the episode totals, in :data:`STEP_METRICS` order."""
    metrics["links_lost"] = links_lost
    metrics["new_links_dropped"] = new_links_dropped
    # No robot fails on the compiled path (failures take the numpy path).
    metrics["failed_agents"] = np.zeros(links_lost.shape[0], np.int64)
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
