"""The fused step, compiled by numba: the transition and every stage after it, in one driver.

Imported only by :mod:`swarm_env.kernels` on the first compiled step (never by ``import
swarm_env``). The per-row stages are in :mod:`~swarm_env.kernels._rows`, the per-copy ones in
:mod:`~swarm_env.kernels._copies`; each reproduces the numpy stage it names, operation for
operation, so that the results are bit-identical. The one exception is ``atan2``: numpy's
``arctan2`` may run a vectorised (SVML) version that differs from the C library's by at most one
ulp, so the angles and what is computed from them (``theta`` fields, ``hop_theta``, the angle
potential and rewards) are bounded by ulps rather than equal (``tests/test_kernels.py`` states
the bounds).

Rows are flat robot indices ``b * N + i``. A step runs as phases, each a loop over work items of
:data:`ROW_CHUNK` rows or over copies (``prange`` in the parallel driver), each reading only what
earlier phases wrote:

    transition (per row) -> barrier guard (per copy, EnvConfig.barrier_guard)
    -> grid (per copy, N >= kernels.GRID_MIN_ROBOTS)
    -> tables + link memory + band links + potentials + slot angles, measured (noisy) positions
       and their angles (per row)
    -> triplets, band triangles, two-hop table and its observation (per row)
    -> local observation (per row) -> reach field and lost reports (per row, faults only)
    -> lost links, metrics, rewards (per copy)

Faults arrive as arrays numpy drew (``kernels.interface.Inputs``): per-robot radii replace d2 in
every pair test by ``min(r_i, r_j)``, failed robots stop, noise changes only what the observation
reads (``seen_rel`` / ``seen_angle``) and lost or failed robots' reports are zeroed last, as
:func:`swarm_env.core.observe_with_faults` does.

One body, two compilations: :data:`step_serial` and :data:`step_parallel` are :func:`_drive`
compiled without and with ``parallel=True`` (``prange`` is ``range`` in the first). The driver
takes the argument groups of :mod:`~swarm_env.kernels.interface` as plain tuples and unpacks
them into plain arrays and scalars before its loops; the loops and the stage functions see
nothing else. Keep it so: building the named tuples inside the driver made the parallel
compilation about 40 % slower, and an attempt that handed them on into the loops and the inlined
stages took minutes instead of seconds. The tests' swarms are below
:data:`swarm_env.kernels.PARALLEL_MIN_ROWS` robots except the one that checks the parallel driver
against the serial one, bit for bit.

numba's disk cache keys an entry by the function's qualified name, line and bytecode, not by its
options (``parallel``), and checks only the timestamp of the file that defines it, not of the
functions it calls (numba 0.6x, ``numba.core.caching``). So only the two drivers are cached, each
under its own name, and that name carries a digest of the compiled modules' source and of the
numeric constants they compile in (those imported from their owner modules included): editing
any of them recompiles the drivers at the next step. Old entries stay in ``__pycache__``, which
may be deleted at any time.
"""

from __future__ import annotations

import hashlib
import os
import sys
import types
from pathlib import Path

import numba
import numpy as np
from numba import njit, prange

from swarm_env.kernels import _copies, _rows, _sums, interface
from swarm_env.kernels._copies import (
    GRID_MAX_CELLS_PER_AXIS,
    copy_grid,
    copy_guard,
    copy_guard_breaks,
    copy_lost,
    copy_metrics,
    copy_rewards,
)
from swarm_env.kernels._rows import (
    W_ROWS,
    cell_radius,
    row_angles,
    row_hop_rows,
    row_links,
    row_local,
    row_potentials,
    row_reports,
    row_seen,
    row_table,
    row_transition,
    row_triplets,
)
from swarm_env.kernels.interface import P_D2SQ

__all__ = ["GRID_MAX_CELLS_PER_AXIS", "ROW_CHUNK", "step_parallel", "step_serial"]

THREADING_LAYER = "workqueue"
"""numba's threading layer unless ``NUMBA_THREADING_LAYER`` says otherwise: numba prefers OpenMP,
whose idle workers spin, which cost a shared 2-core machine a quarter to a third of the parallel
step (``benchmarks/results/threading_layer.md``)."""
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = THREADING_LAYER

ROW_CHUNK = 64
"""Robots per parallel work item (their scratch rows are allocated once per item)."""


def _drive(inputs, static, moved, table, memory, formation, hop, outcome, obs):
    """One reset (``stepping`` False) or step of every copy.

    The arguments are the groups of :data:`swarm_env.kernels.interface.GROUPS` as plain tuples,
    unpacked first into variables named as their fields (``Inputs`` and ``Static`` are read, the
    others written), and ``obs`` the (B, N, D) float32 observations.
    """
    (stepping, use_grid, state_positions, raw_actions, relay_positions, link_ids, link_phase,
     link_initial, potential_before, radii, alive, noise, lost) = inputs
    params, relay_r2, offsets, two_hop, unit_pairs, relay_range, reach_at, reported, guard = static
    positions, speeds, guarded = moved
    ids, rel, beta, valid, is_relay, degree, n_in_range, nearest = table
    phase, initial = memory
    (band_link, band_triangle, potential, slot_angle, triplet_theta, pair, complete, seen_rel,
     seen_angle) = formation
    hop_rows, hop_self_slot, hop_my_slot, hop_pair_slot, hop_is_my_neighbor, hop_theta = hop
    (links_lost, links_lost_total, n_dropped, dropped, metrics_i, metrics_f, terms,
     rewards) = outcome

    batch, n, kmax = beta.shape
    rows = batch * n
    chunks = (rows + ROW_CHUNK - 1) // ROW_CHUNK
    # Scratch the caller never reads (empty where unused).
    actions = np.empty((batch if stepping else 0, n, 2))  # clipped actions
    gridded = batch if use_grid else 0
    grid_ok = np.empty(batch, np.bool_)  # the copy was searched through its grid
    grid_cell = np.empty((gridded, n, 2), np.int64)  # each robot's cell (x, y)
    grid_order = np.empty((gridded, n), np.int64)  # robots sorted by cell key
    grid_keys = np.empty((gridded, n), np.int64)  # their sorted keys x * height + y
    grid_height = np.empty((gridded, 1), np.int64)  # cells along y
    robot_neighbors = np.empty((batch, n), np.int64)  # robots in the table
    band_links = np.empty((batch, n), np.int64)  # in-band links
    band_triangles = np.empty((batch, n), np.int64)  # band triangles at the robot
    complete_pairs = np.empty((batch, n), np.int64)  # complete triplets centred there
    triangle_error = np.empty((batch, n))  # largest band-triangle angle error (rad)
    open_error = np.empty((batch, n))  # largest open-triplet angle error (rad)
    d2sq = params[P_D2SQ]
    noisy = noise.shape[0] > 0  # then seen_rel and seen_angle are arrays of their own
    reports = reach_at >= 0 or lost.shape[0] > 0 or not np.all(alive)
    if stepping:
        for c in prange(chunks):
            for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
                row_transition(row // n, row % n, state_positions, raw_actions, alive, params,
                               positions, actions, speeds)
        if guard:
            breaks = np.empty(batch, np.bool_)
            for b in prange(batch):
                breaks[b] = copy_guard_breaks(b, state_positions, positions, link_ids, link_phase,
                                              link_initial, radii, d2sq, params)
            guarded[:] = False
            if np.any(breaks):
                for b in prange(batch):
                    copy_guard(b, state_positions, positions, link_ids, link_phase, link_initial,
                               radii, d2sq, params, guarded)
    for b in prange(batch):
        grid_ok[b] = use_grid and copy_grid(positions[b], cell_radius(radii, d2sq, b),
                                            grid_cell[b], grid_order[b], grid_keys[b],
                                            grid_height[b])
    for c in prange(chunks):
        work = np.empty((W_ROWS, kmax))
        kid = np.empty(kmax, np.int64)
        for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
            b, i = row // n, row % n
            row_table(b, i, positions, relay_positions, relay_r2, d2sq, radii, grid_ok,
                      grid_cell, grid_order, grid_keys, grid_height, ids, rel, beta, valid,
                      is_relay, degree, n_in_range, nearest, work, kid)
            row_hop_rows(b, i, ids, valid, is_relay, hop_rows)
            row_links(b, i, stepping, link_ids, link_phase, link_initial, ids, beta, valid,
                      is_relay, params, phase, initial)
            row_potentials(b, i, rel, beta, valid, is_relay, phase, initial, params, band_link,
                           robot_neighbors, band_links, potential, work)
            row_angles(b, i, rel, valid, slot_angle)
            if noisy:
                row_seen(b, i, rel, valid, noise, params, seen_rel)
                if two_hop:
                    row_angles(b, i, seen_rel, valid, seen_angle)
    for c in prange(chunks):
        for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
            b, i = row // n, row % n
            row_triplets(b, i, positions, relay_positions, relay_r2, d2sq, radii, params, ids,
                         rel, valid, is_relay, n_in_range, phase, band_link, two_hop,
                         triplet_theta, pair, complete, band_triangle, hop_self_slot, hop_my_slot,
                         hop_pair_slot, hop_is_my_neighbor, hop_theta, obs, offsets,
                         band_triangles, complete_pairs, triangle_error, open_error, slot_angle,
                         noisy, seen_rel, seen_angle)
    if not two_hop:
        for c in prange(chunks):
            for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
                b, i = row // n, row % n
                row_local(b, i, ids, seen_rel, valid, is_relay, phase, initial, complete,
                          robot_neighbors, band_links, band_triangles, obs, offsets)
    if reports:
        for c in prange(chunks):
            for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
                row_reports(row // n, row % n, ids, valid, is_relay, radii, relay_range, alive,
                            lost, reach_at, reported, obs)
    for b in prange(batch):
        if stepping:
            copy_lost(b, positions, link_ids, link_phase, link_initial, d2sq, radii, links_lost,
                      links_lost_total, dropped, n_dropped)
            copy_rewards(b, params, potential_before, potential, links_lost, actions, terms,
                         rewards)
        copy_metrics(b, ids, valid, band_link, degree, n_in_range, nearest, band_triangles,
                     complete_pairs, triangle_error, open_error, unit_pairs, metrics_i, metrics_f)


def _numeric_constants(module: types.ModuleType) -> list[tuple[str, object]]:
    return sorted(
        (name, value)
        for name, value in vars(module).items()
        if isinstance(value, (bool, int, float)) and not name.startswith("__")
    )


def _source_digest() -> str:
    """A digest of the compiled modules' source and of the numeric constants they compile in."""
    digest = hashlib.sha256()
    for module in (interface, _sums, _rows, _copies, sys.modules[__name__]):
        digest.update(Path(module.__file__).read_bytes())
        digest.update(repr(_numeric_constants(module)).encode())
    return digest.hexdigest()[:16]


def _compile(name: str, parallel: bool):
    """:func:`_drive` compiled (lazily, at its first call) and cached under its own name."""
    body = types.FunctionType(_drive.__code__, _drive.__globals__, name)
    body.__doc__ = _drive.__doc__
    body.__qualname__ = f"{name}_{_DIGEST}"
    return njit(cache=True, parallel=parallel)(body)


_DIGEST = _source_digest()
step_serial = _compile("step_serial", parallel=False)
"""The driver, one thread."""
step_parallel = _compile("step_parallel", parallel=True)
"""The driver, work items spread over numba's threads."""
