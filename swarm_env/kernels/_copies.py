"""The compiled step's per-copy stages: the neighbour grid, lost links, metrics and rewards.

Each function reproduces the numpy stage it names for copy ``b``, operation for operation
(bit-identical results); :mod:`~swarm_env.kernels._step` calls them in its per-copy loops.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm_env.kernels._rows import pair_r2, valid_count
from swarm_env.kernels._sums import pairwise
from swarm_env.kernels.interface import (
    MF_COMPACTNESS,
    MF_FRACTION,
    MF_IN_G,
    MF_MEAN_DEGREE,
    MF_MIN_DIST,
    MF_OPEN_ERR,
    MF_TRI_ERR,
    MI_BAND_LINKS,
    MI_BAND_TRIANGLES,
    MI_COMPLETE,
    MI_LINKS,
    MI_OVERFLOW,
    N_POTENTIALS,
    P_BAND_HI,
    P_BAND_LO,
    P_GUARD_FLOOR,
    P_SHAPED,
    P_TEAM_RATIO,
    P_W0,
    T_LINKS_LOST,
)
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE
from swarm_env.rewards import HALF

GRID_CELL_SLACK = 1.0001
"""Grid cells are this much wider than d2, so two robots within d2 lie in adjacent cells even
after the rounding of their cell coordinates."""
GRID_MAX_CELLS_PER_AXIS = 2**31
"""Beyond this many cells on an axis (a swarm spread over 2e9 d2) a copy is searched densely."""
DEGREES = 180.0 / math.pi


# -- phase 0: a grid per copy (large N) ------------------------------------------------------------
@njit
def copy_grid(pos, d2, cell, order, keys, gy_of):
    """Cells of width about d2 for copy rows ``pos`` (N, 2): sorted keys cx * gy + cy.

    Returns False when the swarm spans too many cells (the copy is then searched densely).
    """
    n = pos.shape[0]
    xmin, ymin, xmax, ymax = pos[0, 0], pos[0, 1], pos[0, 0], pos[0, 1]
    for i in range(n):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
    size = d2 * GRID_CELL_SLACK
    span_x = (xmax - xmin) / size
    span_y = (ymax - ymin) / size
    if not (span_x < GRID_MAX_CELLS_PER_AXIS and span_y < GRID_MAX_CELLS_PER_AXIS):
        return False
    gy_i = np.int64(math.floor(span_y)) + 1
    raw = np.empty(n, np.int64)
    for i in range(n):
        cx = np.int64(math.floor((pos[i, 0] - xmin) / size))
        cy = np.int64(math.floor((pos[i, 1] - ymin) / size))
        cell[i, 0] = cx
        cell[i, 1] = cy
        raw[i] = cx * gy_i + cy
    srt = np.argsort(raw)
    for m in range(n):
        order[m] = srt[m]
        keys[m] = raw[srt[m]]
    gy_of[0] = gy_i
    return True


# -- phase 0: the barrier guard (per copy) ---------------------------------------------------------
@njit
def _guard_bounds(b, pos, ids, phase, initial, radii, d2sq, params):
    """dynamics.guard_step's squared bounds (lo, hi_open, hi), each (N, K), of copy b's links at
    the positions ``pos`` before the step: a bound a link misses now is dropped (+-inf)."""
    n = pos.shape[1]
    kmax = ids.shape[2]
    lo = np.full((n, kmax), -np.inf)
    hi_open = np.full((n, kmax), np.inf)
    hi = np.full((n, kmax), np.inf)
    for i in range(n):
        for s in range(kmax):
            j = ids[b, i, s]
            kind = phase[b, i, s]
            if j < 0 or j >= n or kind == NONE:
                continue
            low = params[P_BAND_LO] if kind != DISPERSING else -np.inf
            high_open = params[P_BAND_HI] if kind != NEW else np.inf
            protected = initial[b, i, s] or kind == CONFINED
            high = pair_r2(radii, d2sq, b, i, j) if protected else np.inf
            dx = pos[b, j, 0] - pos[b, i, 0]
            dy = pos[b, j, 1] - pos[b, i, 1]
            beta = dx * dx + dy * dy
            lo[i, s] = low if beta > low else -np.inf
            hi_open[i, s] = high_open if beta < high_open else np.inf
            hi[i, s] = high if beta <= high else np.inf
    return lo, hi_open, hi


@njit
def _guard_hits(b, q, ids, phase, lo, hi_open, hi, hit):
    """Mark in ``hit`` (N,) both ends of every link of copy b that breaks a kept bound at the
    copy's positions ``q`` (N, 2); returns whether one did."""
    n = q.shape[0]
    kmax = ids.shape[2]
    hit[:] = False
    any_bad = False
    for i in range(n):
        for s in range(kmax):
            j = ids[b, i, s]
            if j < 0 or j >= n or phase[b, i, s] == NONE:
                continue
            dx = q[j, 0] - q[i, 0]
            dy = q[j, 1] - q[i, 1]
            beta = dx * dx + dy * dy
            if beta <= lo[i, s] or beta >= hi_open[i, s] or beta > hi[i, s]:
                hit[i] = True
                hit[j] = True
                any_bad = True
    return any_bad


@njit
def copy_guard_breaks(b, state_pos, pos, ids, phase, initial, radii, d2sq, params):
    """Whether copy b's commanded step ``pos`` breaks a bound: dynamics.guard_step's first pass."""
    lo, hi_open, hi = _guard_bounds(b, state_pos, ids, phase, initial, radii, d2sq, params)
    hit = np.empty(pos.shape[1], np.bool_)
    return _guard_hits(b, pos[b], ids, phase, lo, hi_open, hi, hit)


@njit
def copy_guard(b, state_pos, pos, ids, phase, initial, radii, d2sq, params, guarded):
    """dynamics.guard_step of copy b, once some copy's first pass broke a bound: ``pos`` holds the
    commanded step and is overwritten by the guarded one.

    numpy's loop runs over every copy at once, so from its second pass on every robot's
    position is ``positions + scale * step`` (the commanded one when scale is 1, but rounded
    anew): each copy here evaluates its first pass at the commanded positions and every later
    one at the rescaled positions, as numpy does, and stops when its own links keep their bounds
    (its positions no longer change after that).
    """
    n = pos.shape[1]
    lo, hi_open, hi = _guard_bounds(b, state_pos, ids, phase, initial, radii, d2sq, params)
    floor = params[P_GUARD_FLOOR]
    proposed = pos[b].copy()
    scale = np.ones(n)
    hit = np.empty(n, np.bool_)
    for i in range(n):
        guarded[b, i] = False
    bad = _guard_hits(b, proposed, ids, phase, lo, hi_open, hi, hit)
    while True:
        if bad:
            for i in range(n):
                if hit[i]:
                    scale[i] = scale[i] * 0.5
                    if scale[i] < floor:
                        scale[i] = 0.0
                    guarded[b, i] = True
        for i in range(n):
            for c in range(2):
                pos[b, i, c] = state_pos[b, i, c] + scale[i] * (proposed[i, c] - state_pos[b, i, c])
        bad = _guard_hits(b, pos[b], ids, phase, lo, hi_open, hi, hit)
        if not bad:
            return


# -- phase D: lost links, metrics, rewards (per copy) ----------------------------------------------
@njit
def copy_lost(b, pos, prev_ids, prev_phase, prev_init, d2sq, radii, per_robot, lost_total,
              dropped, n_dropped):
    """metrics.lost_links of copy b (rows (i, j) of dropped links in (i, slot) order)."""
    n = pos.shape[1]
    kmax = prev_ids.shape[2]
    for i in range(n):
        per_robot[b, i] = 0
    total = 0
    count = 0
    for i in range(n):
        for s in range(kmax):
            j = prev_ids[b, i, s]
            if j < 0 or j >= n:
                continue
            dx = pos[b, j, 0] - pos[b, i, 0]
            dy = pos[b, j, 1] - pos[b, i, 1]
            if not dx * dx + dy * dy > pair_r2(radii, d2sq, b, i, j):
                continue
            known = False
            prot = prev_init[b, i, s] or prev_phase[b, i, s] == CONFINED
            for u in range(kmax):
                if prev_ids[b, j, u] == i:
                    known = True
                    prot = prot or prev_init[b, j, u] or prev_phase[b, j, u] == CONFINED
            if not (i < j or not known):
                continue
            if prot:
                per_robot[b, i] += 1
                per_robot[b, j] += 1
                total += 1
            else:
                dropped[b, count, 0] = b
                dropped[b, count, 1] = min(i, j)
                dropped[b, count, 2] = max(i, j)
                count += 1
    lost_total[b] = total
    n_dropped[b] = count


@njit
def copy_metrics(b, ids, valid, link, degree, n_in_range, nearest, band_triangles,
                 complete_pairs, triangle_error, open_error, bound, metrics_i, metrics_f):
    """metrics.step_metrics of copy b (links_lost and new_links_dropped are the caller's)."""
    n = ids.shape[1]
    kmax = ids.shape[2]
    deg_sum = 0
    band_links = 0
    band_tri = 0
    complete = 0
    overflow = 0
    in_tri = 0
    tri_err = 0.0
    open_err = 0.0
    min_dist = np.inf
    for i in range(n):
        deg_sum += degree[b, i]
        for s in range(kmax):
            band_links += link[b, i, s] and ids[b, i, s] > i
        overflow += n_in_range[b, i] - valid_count(valid, b, i)
        band_tri += band_triangles[b, i]
        in_tri += band_triangles[b, i] > 0
        complete += complete_pairs[b, i]
        tri_err = max(tri_err, triangle_error[b, i])
        open_err = max(open_err, open_error[b, i])
        min_dist = min(min_dist, nearest[b, i])
    metrics_i[MI_LINKS, b] = deg_sum // 2
    metrics_i[MI_BAND_LINKS, b] = band_links
    metrics_i[MI_BAND_TRIANGLES, b] = band_tri // 3
    metrics_i[MI_COMPLETE, b] = complete // 3
    metrics_i[MI_OVERFLOW, b] = overflow
    metrics_f[MF_COMPACTNESS, b] = min(band_links / bound, 1.0) if bound else 1.0
    metrics_f[MF_IN_G, b] = 1.0 if in_tri == n else 0.0
    metrics_f[MF_FRACTION, b] = in_tri / n
    metrics_f[MF_TRI_ERR, b] = tri_err * DEGREES
    metrics_f[MF_OPEN_ERR, b] = open_err * DEGREES
    metrics_f[MF_MEAN_DEGREE, b] = deg_sum / n
    metrics_f[MF_MIN_DIST, b] = min_dist


@njit
def copy_rewards(b, params, before, after, per_robot, actions, stacked, total):
    """rewards.compute_rewards of copy b: weighted, blended terms and their sum."""
    n = after.shape[2]
    n_terms = stacked.shape[1]
    ratio = params[P_TEAM_RATIO]
    raw = np.empty(n)
    for t in range(n_terms):
        for i in range(n):
            if t < N_POTENTIALS:
                if params[P_SHAPED] != 0.0:
                    raw[i] = after[b, t, i] - before[b, t, i]
                else:
                    raw[i] = after[b, t, i]
            elif t == T_LINKS_LOST:
                raw[i] = -HALF * per_robot[b, i]
            else:  # T_EFFORT, the last term (kernels.interface checks the terms)
                ax, ay = actions[b, i, 0], actions[b, i, 1]
                raw[i] = -(ax * ax + ay * ay)
        mean = pairwise(raw, 0, n) / n
        w = params[P_W0 + t]
        for i in range(n):
            stacked[b, t, i] = w * ((1.0 - ratio) * raw[i] + ratio * mean)
    for i in range(n):
        acc = stacked[b, 0, i]
        for t in range(1, n_terms):
            acc += stacked[b, t, i]
        total[b, i] = acc

