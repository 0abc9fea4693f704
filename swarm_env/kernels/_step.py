"""The fused step, compiled by numba: the transition and every stage after it.

Imported only by :mod:`swarm_env.kernels` on the first compiled step (never by ``import
swarm_env``). Each function reproduces the numpy stage it names, operation for operation, so
that the results are bit-identical; the one exception is ``atan2``: numpy's ``arctan2`` may run a
vectorised (SVML) version that differs from the C library's by at most one ulp, so the angles and
what is computed from them (``theta`` fields, ``hop_theta``, the angle potential and rewards) are
bounded by ulps rather than equal (``tests/test_kernels.py`` states the bounds).

Rows are flat robot indices ``b * N + i``. A step runs as phases, each a loop over rows (``prange``
in the parallel driver) or over copies, each reading only what earlier phases wrote:

    transition (per row) -> grid (per copy, N >= 64)
    -> tables + link memory + band links + potentials + slot angles (per row)
    -> triplets, band triangles, two-hop table and its observation (per row)
    -> local observation (per row) -> lost links, metrics, rewards (per copy)
"""

from __future__ import annotations

import math
import os

import numba
import numpy as np
from numba import njit, prange

THREADING_LAYER = "workqueue"
"""numba's threading layer unless ``NUMBA_THREADING_LAYER`` says otherwise: numba prefers OpenMP,
whose idle workers spin, which cost a shared 2-core machine a quarter to a third of the parallel
step (``benchmarks/results/threading_layer.md``)."""
if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = THREADING_LAYER

EMPTY = -1
NONE, DISPERSING, CONFINED, NEW = 0, 1, 2, 3
TARGET_ANGLE = math.pi / 3
FULL_TURN = 2.0 * math.pi
OPEN_GAP = 2.0 * math.pi / 3.0
FADE_SPAN = math.pi - OPEN_GAP
HALF = 0.5
PAIRWISE_BLOCK = 128
"""numpy's pairwise-summation block (``PW_BLOCKSIZE``)."""
PAIRWISE_STACK = 64
"""Depth of the explicit stack of :func:`_pairwise` (a run halves at each level)."""
GRID_CELL_SLACK = 1.0001
"""Grid cells are this much wider than d2, so two robots within d2 lie in adjacent cells even
after the rounding of their cell coordinates."""
GRID_MAX_CELLS_PER_AXIS = 2**31
"""Beyond this many cells on an axis (a swarm spread over 2e9 d2) a copy is searched densely."""

ROW_CHUNK = 64
"""Robots per parallel work item (their scratch rows are allocated once per item)."""
W_BETA, W_X, W_Y, W_SPACING, W_BEARING, W_GAPS, W_TERMS, W_ROWS = 0, 1, 2, 3, 4, 5, 6, 7
"""Rows of a work item's (W_ROWS, K) float64 scratch."""

# Parameter vector, filled by swarm_env.kernels.constants in this order.
P_D2SQ, P_PHASE_LO, P_PHASE_HI, P_BAND_LO, P_BAND_HI, P_D1, P_ETA = 0, 1, 2, 3, 4, 5, 6
P_TEAM_RATIO, P_SHAPED, P_MAX_SPEED, P_DT, P_W0 = 7, 8, 9, 10, 11
# Metric rows.
MI_LINKS, MI_BAND_LINKS, MI_BAND_TRIANGLES, MI_COMPLETE, MI_OVERFLOW, MI_LOST, MI_DROPPED = (
    0, 1, 2, 3, 4, 5, 6,
)
MF_COMPACTNESS, MF_IN_G, MF_FRACTION, MF_TRI_ERR, MF_OPEN_ERR, MF_MEAN_DEGREE, MF_MIN_DIST = (
    0, 1, 2, 3, 4, 5, 6,
)
DEGREES = 180.0 / math.pi


@njit(cache=True, inline="always")
def _block_sum(a, lo, n):
    """numpy's pairwise sum of a block of at most PAIRWISE_BLOCK values (eight accumulators)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise(a, lo, n):
    """numpy's pairwise sum of ``a[lo:lo + n]`` (``pairwise_sum`` in loops_utils), bit for bit.

    numpy halves a run longer than a block (at a multiple of 8) and adds the halves' sums; the
    recursion is unrolled on an explicit stack (numba cannot cache recursive functions).
    """
    if n <= PAIRWISE_BLOCK:
        return _block_sum(a, lo, n)
    depth = PAIRWISE_STACK
    los = np.empty(depth, np.int64)
    ns = np.empty(depth, np.int64)
    stage = np.zeros(depth, np.int64)  # 0 fresh, 1 left half pending, 2 right half pending
    left = np.empty(depth)
    top = 0
    los[0], ns[0] = lo, n
    while True:
        if ns[top] <= PAIRWISE_BLOCK:
            value = _block_sum(a, los[top], ns[top])
            top -= 1
            while top >= 0 and stage[top] == 2:
                value = left[top] + value
                top -= 1
            if top < 0:
                return value
            # stage 1: the left half is done, push the right half.
            left[top] = value
            stage[top] = 2
            half = ns[top] // 2
            half -= half % 8
            los[top + 1], ns[top + 1], stage[top + 1] = los[top] + half, ns[top] - half, 0
            top += 1
        else:
            stage[top] = 1
            half = ns[top] // 2
            half -= half % 8
            los[top + 1], ns[top + 1], stage[top + 1] = los[top], half, 0
            top += 1


# -- phase 0: a grid per copy (large N) ------------------------------------------------------------
@njit(cache=True)
def _grid(pos, d2, cell, order, keys, gy_of):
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


# -- phase A: tables, link memory, band links, potentials (per row) --------------------------------
@njit(cache=True, inline="always")
def _insert(kb, kid, kx, ky, m, kmax, beta, node, qx, qy):
    """Insert (beta, node) into the closest-first list (ties by node id); returns the new size."""
    if m == kmax and not (beta < kb[m - 1] or (beta == kb[m - 1] and node < kid[m - 1])):
        return m
    p = m if m < kmax else kmax - 1
    while p > 0 and (beta < kb[p - 1] or (beta == kb[p - 1] and node < kid[p - 1])):
        kb[p] = kb[p - 1]
        kid[p] = kid[p - 1]
        kx[p] = kx[p - 1]
        ky[p] = ky[p - 1]
        p -= 1
    kb[p] = beta
    kid[p] = node
    kx[p] = qx
    ky[p] = qy
    return m + 1 if m < kmax else m


@njit(cache=True)
def _row_table(b, i, pos, relay, r2, d2sq, grid_ok, cell, order, keys, gy_of,
               ids, rel, beta, valid, is_relay, degree, n_in_range, nearest, work, kid):
    n = pos.shape[1]
    kmax = ids.shape[2]
    kb, kx, ky = work[W_BETA], work[W_X], work[W_Y]
    m = 0
    deg = 0
    total = 0
    best = np.inf
    px, py = pos[b, i, 0], pos[b, i, 1]
    if grid_ok[b]:
        gy = gy_of[b, 0]
        cx, cy = cell[b, i, 0], cell[b, i, 1]
        for dx in range(-1, 2):
            row = cx + dx
            lo_key = row * gy + max(cy - 1, 0)
            hi_key = row * gy + min(cy + 1, gy - 1)
            start = np.searchsorted(keys[b], lo_key, side="left")
            stop = np.searchsorted(keys[b], hi_key, side="right")
            for p in range(start, stop):
                j = order[b, p]
                if j == i:
                    continue
                qx = pos[b, j, 0] - px
                qy = pos[b, j, 1] - py
                bt = qx * qx + qy * qy
                best = min(best, bt)
                if bt <= d2sq:
                    deg += 1
                    m = _insert(kb, kid, kx, ky, m, kmax, bt, j, qx, qy)
        if deg == 0 and n > 1:
            for j in range(n):
                if j != i:
                    qx = pos[b, j, 0] - px
                    qy = pos[b, j, 1] - py
                    best = min(best, qx * qx + qy * qy)
    else:
        for j in range(n):
            if j == i:
                continue
            qx = pos[b, j, 0] - px
            qy = pos[b, j, 1] - py
            bt = qx * qx + qy * qy
            best = min(best, bt)
            if bt <= d2sq:
                deg += 1
                m = _insert(kb, kid, kx, ky, m, kmax, bt, j, qx, qy)
    total = deg
    for r in range(relay.shape[1]):
        qx = relay[b, r, 0] - px
        qy = relay[b, r, 1] - py
        bt = qx * qx + qy * qy
        if bt <= r2[r]:
            total += 1
            m = _insert(kb, kid, kx, ky, m, kmax, bt, n + r, qx, qy)
    for s in range(kmax):
        if s < m:
            ids[b, i, s] = kid[s]
            rel[b, i, s, 0] = kx[s]
            rel[b, i, s, 1] = ky[s]
            beta[b, i, s] = kb[s]
            valid[b, i, s] = True
            is_relay[b, i, s] = kid[s] >= n
        else:
            ids[b, i, s] = EMPTY
            rel[b, i, s, 0] = 0.0
            rel[b, i, s, 1] = 0.0
            beta[b, i, s] = 0.0
            valid[b, i, s] = False
            is_relay[b, i, s] = False
    degree[b, i] = deg
    n_in_range[b, i] = total
    nearest[b, i] = math.sqrt(best) if n > 1 else np.inf


@njit(cache=True)
def _row_links(b, i, has_prev, prev_ids, prev_phase, prev_init, ids, beta, valid, is_relay,
               params, phase, initial):
    """links.initial_phase at reset, links.carry_links after."""
    kmax = ids.shape[2]
    lo, hi = params[P_PHASE_LO], params[P_PHASE_HI]
    for t in range(kmax):
        robot = valid[b, i, t] and not is_relay[b, i, t]
        bt = beta[b, i, t]
        fresh = NONE
        if robot:
            fresh = DISPERSING if bt < lo else (CONFINED if bt <= hi else NEW)
        if not has_prev:
            phase[b, i, t] = fresh
            initial[b, i, t] = robot
            continue
        carried = NONE
        init = False
        if robot:
            node = ids[b, i, t]
            for u in range(kmax):
                if prev_ids[b, i, u] == node:
                    carried = max(carried, prev_phase[b, i, u])
                    init = init or prev_init[b, i, u]
        if carried != NONE:
            if (carried == DISPERSING and bt >= lo) or (carried == NEW and bt <= hi):
                carried = CONFINED
            phase[b, i, t] = carried
        else:
            phase[b, i, t] = fresh
        initial[b, i, t] = init


@njit(cache=True)
def _row_potentials(b, i, rel, beta, valid, is_relay, phase, initial, params, link, counts,
                    potential, work):
    """band_of's links, and rewards.potentials (band_links, spacing, angle) of one robot."""
    kmax = beta.shape[2]
    blo, bhi = params[P_BAND_LO], params[P_BAND_HI]
    d1, eta = params[P_D1], params[P_ETA]
    spacing, bearing = work[W_SPACING], work[W_BEARING]
    n_band = 0
    m = 0
    for s in range(kmax):
        robot = valid[b, i, s] and not is_relay[b, i, s]
        bt = beta[b, i, s]
        in_band = robot and bt > blo and bt < bhi
        link[b, i, s] = in_band
        n_band += in_band
        dev = (math.sqrt(bt) - d1) / eta
        protected = initial[b, i, s] or phase[b, i, s] == CONFINED
        spacing[s] = dev * dev if robot and (dev < 0.0 or protected) else 0.0
        if robot:
            # Insertion sort: the robots' bearings ascending (np.sort of where(robot, ., inf)).
            value = math.atan2(rel[b, i, s, 1], rel[b, i, s, 0])
            p = m
            while p > 0 and bearing[p - 1] > value:
                bearing[p] = bearing[p - 1]
                p -= 1
            bearing[p] = value
            m += 1
    counts[0, b, i] = m
    counts[1, b, i] = n_band
    potential[b, 0, i] = HALF * n_band
    potential[b, 1, i] = -HALF * _pairwise(spacing, 0, kmax)
    gaps = work[W_GAPS]
    gaps[:] = 0.0
    if m >= 2:
        for s in range(m):
            if s + 1 >= m:
                gaps[s] = (bearing[0] - bearing[s]) + FULL_TURN
            else:
                gaps[s] = (bearing[s + 1] - bearing[s]) + 0.0
    widest = 0
    for s in range(kmax):
        if gaps[s] > gaps[widest]:
            widest = s
    terms = work[W_TERMS]
    for s in range(kmax):
        weight = 0.0
        if s < m and m >= 2:
            weight = 1.0
            if s == widest:
                x = min(max((gaps[s] - OPEN_GAP) / FADE_SPAN, 0.0), 1.0)
                weight = 1.0 - x * x * (3.0 - 2.0 * x)
        err = gaps[s] - TARGET_ANGLE
        terms[s] = weight * err * err
    potential[b, 2, i] = -_pairwise(terms, 0, kmax)


@njit(cache=True)
def _row_angles(b, i, rel, valid, ang):
    """geometry.slot_angles of one robot: the signed angle from slot s to slot t where both hold
    a node, 0 elsewhere. atan2 is odd in y and cross(t, s) is exactly -cross(s, t), so the lower
    triangle is the upper one negated (half the atan2 calls), except where the cross product is
    zero (0 or pi both ways)."""
    kmax = rel.shape[2]
    for s in range(kmax):
        ang[b, i, s, s] = 0.0
        xs, ys = rel[b, i, s, 0], rel[b, i, s, 1]
        for t in range(s + 1, kmax):
            theta = 0.0
            cross = 0.0
            if valid[b, i, s] and valid[b, i, t]:
                xt, yt = rel[b, i, t, 0], rel[b, i, t, 1]
                cross = (xs * yt - ys * xt) + 0.0
                theta = math.atan2(cross, (xs * xt + ys * yt) + 0.0)
            ang[b, i, s, t] = theta
            # A zero cross product is +0.0 both ways (0 or pi either way round).
            ang[b, i, t, s] = theta if cross == 0.0 else -theta


@njit(cache=True)
def _row_transition(b, i, state_pos, actions, params, pos, act, speeds):
    """core.step's np.clip, velocity scaling, dynamics.integrate and speed norm of one robot."""
    vmax, dt = params[P_MAX_SPEED], params[P_DT]
    ax = min(max(actions[b, i, 0], -1.0), 1.0)
    ay = min(max(actions[b, i, 1], -1.0), 1.0)
    act[b, i, 0] = ax
    act[b, i, 1] = ay
    vx, vy = vmax * ax, vmax * ay
    pos[b, i, 0] = state_pos[b, i, 0] + dt * vx
    pos[b, i, 1] = state_pos[b, i, 1] + dt * vy
    speeds[b, i] = math.sqrt(vx * vx + vy * vy)


@njit(cache=True, inline="always")
def _row_hop_rows(b, i, ids, valid, is_relay, rows):
    """geometry.neighbor_rows of one robot."""
    n = ids.shape[1]
    batch = ids.shape[0]
    for s in range(ids.shape[2]):
        robot = valid[b, i, s] and not is_relay[b, i, s]
        rows[b, i, s] = ids[b, i, s] + b * n if robot else batch * n


# -- phase B: triplets, band triangles, the two-hop table and observation (per row) ---------------
@njit(cache=True, inline="always")
def _slot_in(ids, b, row, node):
    """slot + 1 of ``node`` in robot ``row``'s table, 0 if absent."""
    for u in range(ids.shape[2]):
        if ids[b, row, u] == node:
            return u + 1
    return 0


@njit(cache=True)
def _row_triplets(b, i, pos, relay, r2, d2sq, params, ids, rel, valid, is_relay, n_in_range,
                  phase, link, two_hop, ttheta, pair, complete, triangle, self_slot, my_slot,
                  pair_slot, is_my_nb, htheta, obs, offs, counts, rowstats, ang):
    kmax = ids.shape[2]
    blo, bhi = params[P_BAND_LO], params[P_BAND_HI]
    n_complete = 0
    n_triangle = 0
    tri_err = 0.0
    open_err = 0.0
    my_overflow = n_in_range[b, i] - _valid_count(valid, b, i) > 0
    for s in range(kmax):
        robot_s = valid[b, i, s] and not is_relay[b, i, s]
        j = ids[b, i, s]
        j_overflow = False
        if robot_s:
            j_overflow = n_in_range[b, j] - _valid_count(valid, b, j) > 0
        xs, ys = rel[b, i, s, 0], rel[b, i, s, 1]
        for t in range(kmax):
            robot_t = valid[b, i, t] and not is_relay[b, i, t]
            slot_st = 0
            if robot_s and valid[b, i, t]:
                slot_st = _slot_in(ids, b, j, ids[b, i, t])
            is_pair = robot_s and robot_t and s != t
            is_complete = is_pair and slot_st > 0
            if is_pair and not is_complete and j_overflow:
                k = ids[b, i, t]
                dx = pos[b, k, 0] - pos[b, j, 0]
                dy = pos[b, k, 1] - pos[b, j, 1]
                is_complete = dx * dx + dy * dy <= d2sq
            pair[b, i, s, t] = is_pair
            complete[b, i, s, t] = is_complete
            n_complete += is_complete
            theta = ang[b, i, s, t] if is_pair else 0.0
            ttheta[b, i, s, t] = theta
            error = abs(abs(theta) - TARGET_ANGLE)
            tri = False
            if link[b, i, s] and link[b, i, t]:
                sx = xs - rel[b, i, t, 0]
                sy = ys - rel[b, i, t, 1]
                third = sx * sx + sy * sy
                tri = third > blo and third < bhi
            triangle[b, i, s, t] = tri
            n_triangle += tri
            if tri:
                tri_err = max(tri_err, error)
            if is_pair and not is_complete:
                open_err = max(open_err, error)
            if two_hop:
                pair_slot[b, i, s, t] = slot_st if robot_t else 0
        if two_hop:
            _row_hop(b, i, s, robot_s, j, my_overflow, pos, relay, r2, d2sq, ids, rel, valid,
                     is_relay, phase, complete, self_slot, my_slot, pair_slot, is_my_nb, htheta,
                     obs, offs, ang)
    counts[2, b, i] = n_triangle // 2
    rowstats[0, b, i] = n_complete // 2
    rowstats[1, b, i] = tri_err
    rowstats[2, b, i] = open_err
    if two_hop:
        _row_obs_nbr(b, i, rel, valid, is_relay, phase, obs, offs)


@njit(cache=True, inline="always")
def _valid_count(valid, b, i):
    c = 0
    for s in range(valid.shape[2]):
        c += valid[b, i, s]
    return c


@njit(cache=True, inline="always")
def _one_hot(obs, b, i, at, ph):
    """nbr/hop phase one-hot: columns DISPERSING, CONFINED, NEW."""
    obs[b, i, at] = ph == DISPERSING
    obs[b, i, at + 1] = ph == CONFINED
    obs[b, i, at + 2] = ph == NEW


@njit(cache=True, inline="always")
def _row_hop(b, i, s, robot_s, j, my_overflow, pos, relay, r2, d2sq, ids, rel, valid, is_relay,
             phase, complete, self_slot, my_slot, pair_slot, is_my_nb, htheta, obs, offs, ang):
    """Row s of geometry._hop for robot i, and its two-hop observation entries."""
    n = pos.shape[1]
    kmax = ids.shape[2]
    me = 0
    if robot_s:
        me = _slot_in(ids, b, j, i)
    self_slot[b, i, s] = me
    ax, ay = -rel[b, i, s, 0], -rel[b, i, s, 1]
    # j's own angle from i to its t-th node is theta_ijk, bit for bit, unless j's table dropped i
    # or a component of q_ij is 0 (its sign of zero could differ): then it is measured here.
    measure = me == 0 or ax == 0.0 or ay == 0.0
    for t in range(kmax):
        st = s * kmax + t
        other = robot_s and valid[b, j, t] and ids[b, j, t] != i
        mine = 0
        theta = 0.0
        linked = False
        if other:
            k = ids[b, j, t]
            mine = _slot_in(ids, b, i, k)
            if measure:
                bx, by = rel[b, j, t, 0], rel[b, j, t, 1]
                theta = math.atan2((ax * by - ay * bx) + 0.0, (ax * bx + ay * by) + 0.0)
            else:
                theta = ang[b, j, me - 1, t]
            linked = mine > 0
            if not linked and my_overflow:
                if k < n:
                    dx = pos[b, k, 0] - pos[b, i, 0]
                    dy = pos[b, k, 1] - pos[b, i, 1]
                    linked = dx * dx + dy * dy <= d2sq
                else:
                    dx = relay[b, k - n, 0] - pos[b, i, 0]
                    dy = relay[b, k - n, 1] - pos[b, i, 1]
                    linked = dx * dx + dy * dy <= r2[k - n]
        my_slot[b, i, s, t] = mine
        htheta[b, i, s, t] = theta
        is_my_nb[b, i, s, t] = linked
        # The observation entries of (s, t).
        obs[b, i, offs[4] + st] = complete[b, i, s, t]
        ps = pair_slot[b, i, s, t]
        _one_hot(obs, b, i, offs[5] + 3 * st, phase[b, j, ps - 1] if ps > 0 else NONE)
        if robot_s:
            obs[b, i, offs[6] + 2 * st] = rel[b, j, t, 0]
            obs[b, i, offs[6] + 2 * st + 1] = rel[b, j, t, 1]
            obs[b, i, offs[7] + st] = valid[b, j, t]
            obs[b, i, offs[9] + st] = is_relay[b, j, t]
            _one_hot(obs, b, i, offs[12] + 3 * st, phase[b, j, t])
        else:
            obs[b, i, offs[6] + 2 * st] = 0.0
            obs[b, i, offs[6] + 2 * st + 1] = 0.0
            obs[b, i, offs[7] + st] = 0.0
            obs[b, i, offs[9] + st] = 0.0
            _one_hot(obs, b, i, offs[12] + 3 * st, NONE)
        obs[b, i, offs[8] + st] = me == t + 1
        obs[b, i, offs[10] + st] = linked
        obs[b, i, offs[11] + st] = np.float32(theta)
        _one_hot(obs, b, i, offs[13] + 3 * st, phase[b, i, mine - 1] if mine > 0 else NONE)


@njit(cache=True, inline="always")
def _row_obs_nbr(b, i, rel, valid, is_relay, phase, obs, offs):
    """The nbr_rel_pos, nbr_valid, nbr_is_relay and nbr_phase fields (both layouts)."""
    for s in range(rel.shape[2]):
        obs[b, i, offs[0] + 2 * s] = rel[b, i, s, 0]
        obs[b, i, offs[0] + 2 * s + 1] = rel[b, i, s, 1]
        obs[b, i, offs[1] + s] = valid[b, i, s]
        obs[b, i, offs[2] + s] = is_relay[b, i, s]
        _one_hot(obs, b, i, offs[3] + 3 * s, phase[b, i, s])


# -- phase C: the local observation (per row) ------------------------------------------------------
@njit(cache=True)
def _row_local(b, i, ids, rel, valid, is_relay, phase, initial, complete, counts, obs, offs):
    kmax = ids.shape[2]
    _row_obs_nbr(b, i, rel, valid, is_relay, phase, obs, offs)
    for s in range(kmax):
        robot_s = valid[b, i, s] and not is_relay[b, i, s]
        obs[b, i, offs[4] + s] = robot_s and (initial[b, i, s] or phase[b, i, s] == CONFINED)
        shared = 0
        for t in range(kmax):
            shared += complete[b, i, s, t]
        obs[b, i, offs[5] + s] = shared
        if robot_s:
            j = ids[b, i, s]
            obs[b, i, offs[6] + s] = counts[0, b, j]
            obs[b, i, offs[7] + s] = counts[1, b, j]
            obs[b, i, offs[8] + s] = counts[2, b, j]
        else:
            obs[b, i, offs[6] + s] = 0.0
            obs[b, i, offs[7] + s] = 0.0
            obs[b, i, offs[8] + s] = 0.0


# -- phase D: lost links, metrics, rewards (per copy) ----------------------------------------------
@njit(cache=True)
def _copy_lost(b, pos, prev_ids, prev_phase, prev_init, d2sq, per_robot, lost_total, dropped,
               n_dropped):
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
            if not dx * dx + dy * dy > d2sq:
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


@njit(cache=True)
def _copy_metrics(b, ids, valid, link, degree, n_in_range, nearest, counts, rowstats, bound,
                  metrics_i, metrics_f):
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
        overflow += n_in_range[b, i] - _valid_count(valid, b, i)
        band_tri += counts[2, b, i]
        in_tri += counts[2, b, i] > 0
        complete += np.int64(rowstats[0, b, i])
        tri_err = max(tri_err, rowstats[1, b, i])
        open_err = max(open_err, rowstats[2, b, i])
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


@njit(cache=True)
def _copy_rewards(b, params, before, after, per_robot, actions, stacked, total):
    """rewards.compute_rewards of copy b: weighted, blended terms and their sum."""
    n = after.shape[2]
    n_terms = stacked.shape[1]
    ratio = params[P_TEAM_RATIO]
    raw = np.empty(n)
    for t in range(n_terms):
        for i in range(n):
            if t < 3:
                if params[P_SHAPED] != 0.0:
                    raw[i] = after[b, t, i] - before[b, t, i]
                else:
                    raw[i] = after[b, t, i]
            elif t == 3:
                raw[i] = -HALF * per_robot[b, i]
            else:
                ax, ay = actions[b, i, 0], actions[b, i, 1]
                raw[i] = -(ax * ax + ay * ay)
        mean = _pairwise(raw, 0, n) / n
        w = params[P_W0 + t]
        for i in range(n):
            stacked[b, t, i] = w * ((1.0 - ratio) * raw[i] + ratio * mean)
    for i in range(n):
        acc = stacked[b, 0, i]
        for t in range(1, n_terms):
            acc += stacked[b, t, i]
        total[b, i] = acc


# -- drivers ---------------------------------------------------------------------------------------
@njit(cache=True)
def step_serial(state_pos, actions, relay, r2, params, moved, has_prev, prev_ids, prev_phase,
                prev_init, before, use_grid, grid_ok, cell, order, keys, gy_of, pos, act, speeds,
                i3, rel, beta, b3, phase, self_slot, i2, f2, potential, b4, u4, f4, two_hop, obs,
                offs, bound, metrics_i, metrics_f, dropped, stacked, total):
    batch, n, kmax = beta.shape
    rows = batch * n
    chunks = (rows + ROW_CHUNK - 1) // ROW_CHUNK
    d2sq = params[P_D2SQ]
    ids, hop_rows = i3[0], i3[1]
    valid, is_relay, initial, link = b3[0], b3[1], b3[2], b3[3]
    degree, n_in_range, counts, per_robot = i2[0], i2[1], i2[2:5], i2[5]
    nearest, rowstats = f2[0], f2[1:4]
    pair, complete, triangle, is_my_nb = b4[0], b4[1], b4[2], b4[3]
    my_slot, pair_slot = u4[0], u4[1]
    ttheta, htheta, ang = f4[0], f4[1], f4[2]
    lost_total, n_dropped = metrics_i[MI_LOST], metrics_i[MI_DROPPED]
    if moved:
        for c in range(chunks):
            for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
                _row_transition(row // n, row % n, state_pos, actions, params, pos, act, speeds)
    for b in range(batch):
        grid_ok[b] = use_grid and _grid(pos[b], math.sqrt(d2sq), cell[b], order[b], keys[b],
                                        gy_of[b])
    for c in range(chunks):
        work = np.empty((W_ROWS, kmax))
        kid = np.empty(kmax, np.int64)
        for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
            b, i = row // n, row % n
            _row_table(b, i, pos, relay, r2, d2sq, grid_ok, cell, order, keys, gy_of, ids, rel,
                       beta, valid, is_relay, degree, n_in_range, nearest, work, kid)
            _row_hop_rows(b, i, ids, valid, is_relay, hop_rows)
            _row_links(b, i, has_prev, prev_ids, prev_phase, prev_init, ids, beta, valid,
                       is_relay, params, phase, initial)
            _row_potentials(b, i, rel, beta, valid, is_relay, phase, initial, params, link,
                            counts, potential, work)
            _row_angles(b, i, rel, valid, ang)
    for c in range(chunks):
        for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
            b, i = row // n, row % n
            _row_triplets(b, i, pos, relay, r2, d2sq, params, ids, rel, valid, is_relay,
                          n_in_range, phase, link, two_hop, ttheta, pair, complete, triangle,
                          self_slot, my_slot, pair_slot, is_my_nb, htheta, obs, offs, counts,
                          rowstats, ang)
    if not two_hop:
        for c in range(chunks):
            for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
                b, i = row // n, row % n
                _row_local(b, i, ids, rel, valid, is_relay, phase, initial, complete, counts,
                           obs, offs)
    for b in range(batch):
        if has_prev:
            _copy_lost(b, pos, prev_ids, prev_phase, prev_init, d2sq, per_robot, lost_total,
                       dropped, n_dropped)
            _copy_rewards(b, params, before, potential, per_robot, act, stacked, total)
        _copy_metrics(b, ids, valid, link, degree, n_in_range, nearest, counts, rowstats, bound,
                      metrics_i, metrics_f)


@njit(cache=True, parallel=True)
def step_parallel(state_pos, actions, relay, r2, params, moved, has_prev, prev_ids, prev_phase,
                  prev_init, before, use_grid, grid_ok, cell, order, keys, gy_of, pos, act, speeds,
                  i3, rel, beta, b3, phase, self_slot, i2, f2, potential, b4, u4, f4, two_hop, obs,
                  offs, bound, metrics_i, metrics_f, dropped, stacked, total):
    batch, n, kmax = beta.shape
    rows = batch * n
    chunks = (rows + ROW_CHUNK - 1) // ROW_CHUNK
    d2sq = params[P_D2SQ]
    ids, hop_rows = i3[0], i3[1]
    valid, is_relay, initial, link = b3[0], b3[1], b3[2], b3[3]
    degree, n_in_range, counts, per_robot = i2[0], i2[1], i2[2:5], i2[5]
    nearest, rowstats = f2[0], f2[1:4]
    pair, complete, triangle, is_my_nb = b4[0], b4[1], b4[2], b4[3]
    my_slot, pair_slot = u4[0], u4[1]
    ttheta, htheta, ang = f4[0], f4[1], f4[2]
    lost_total, n_dropped = metrics_i[MI_LOST], metrics_i[MI_DROPPED]
    if moved:
        for c in prange(chunks):
            for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
                _row_transition(row // n, row % n, state_pos, actions, params, pos, act, speeds)
    for b in prange(batch):
        grid_ok[b] = use_grid and _grid(pos[b], math.sqrt(d2sq), cell[b], order[b], keys[b],
                                        gy_of[b])
    for c in prange(chunks):
        work = np.empty((W_ROWS, kmax))
        kid = np.empty(kmax, np.int64)
        for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
            b, i = row // n, row % n
            _row_table(b, i, pos, relay, r2, d2sq, grid_ok, cell, order, keys, gy_of, ids, rel,
                       beta, valid, is_relay, degree, n_in_range, nearest, work, kid)
            _row_hop_rows(b, i, ids, valid, is_relay, hop_rows)
            _row_links(b, i, has_prev, prev_ids, prev_phase, prev_init, ids, beta, valid,
                       is_relay, params, phase, initial)
            _row_potentials(b, i, rel, beta, valid, is_relay, phase, initial, params, link,
                            counts, potential, work)
            _row_angles(b, i, rel, valid, ang)
    for c in prange(chunks):
        for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
            b, i = row // n, row % n
            _row_triplets(b, i, pos, relay, r2, d2sq, params, ids, rel, valid, is_relay,
                          n_in_range, phase, link, two_hop, ttheta, pair, complete, triangle,
                          self_slot, my_slot, pair_slot, is_my_nb, htheta, obs, offs, counts,
                          rowstats, ang)
    if not two_hop:
        for c in prange(chunks):
            for row in range(c * ROW_CHUNK, min((c + 1) * ROW_CHUNK, rows)):
                b, i = row // n, row % n
                _row_local(b, i, ids, rel, valid, is_relay, phase, initial, complete, counts,
                           obs, offs)
    for b in prange(batch):
        if has_prev:
            _copy_lost(b, pos, prev_ids, prev_phase, prev_init, d2sq, per_robot, lost_total,
                       dropped, n_dropped)
            _copy_rewards(b, params, before, potential, per_robot, act, stacked, total)
        _copy_metrics(b, ids, valid, link, degree, n_in_range, nearest, counts, rowstats, bound,
                      metrics_i, metrics_f)
