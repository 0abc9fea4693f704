"""The compiled step's per-row stages: each function does one robot's share of a numpy stage.

Rows are robots ``(b, i)``; each function reproduces the numpy stage it names, operation for
operation (bit-identical results, ``atan2`` aside: see :mod:`~swarm_env.kernels._step`), and
takes the arrays it reads and writes as plain arguments (the driver names them). A work item's
``(W_ROWS, K)`` float64 scratch is allocated once per item by the driver.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from swarm_env.geometry import EMPTY, TARGET_ANGLE
from swarm_env.kernels._sums import pairwise
from swarm_env.kernels.interface import (
    O_HOP_IS_MY_NEIGHBOR,
    O_HOP_IS_RELAY,
    O_HOP_IS_SELF,
    O_HOP_MY_PHASE,
    O_HOP_PHASE,
    O_HOP_REL_POS,
    O_HOP_THETA,
    O_HOP_VALID,
    O_NBR_BAND_LINKS,
    O_NBR_BAND_TRIANGLES,
    O_NBR_DEGREE,
    O_NBR_IS_RELAY,
    O_NBR_PAIR_LINKED,
    O_NBR_PAIR_PHASE,
    O_NBR_PHASE,
    O_NBR_PROTECTED,
    O_NBR_REL_POS,
    O_NBR_SHARED,
    O_NBR_VALID,
    P_BAND_HI,
    P_BAND_LO,
    P_D1,
    P_DT,
    P_ETA,
    P_MAX_SPEED,
    P_PHASE_HI,
    P_PHASE_LO,
    P_POSITION_BOUND,
    T_ANGLE,
    T_BAND_LINKS,
    T_SPACING,
)
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE
from swarm_env.rewards import FULL_TURN, HALF, OPEN_GAP

FADE_SPAN = math.pi - OPEN_GAP
"""The widest gap's charge fades out from OPEN_GAP to pi (swarm_env.rewards, its smoothstep)."""
W_BETA, W_X, W_Y, W_SPACING, W_BEARING, W_GAPS, W_TERMS, W_ROWS = 0, 1, 2, 3, 4, 5, 6, 7
"""Rows of a work item's (W_ROWS, K) float64 scratch."""


# -- radii ----------------------------------------------------------------------------------------
@njit(inline="always")
def pair_r2(radii, d2sq, b, i, j):
    """Squared link radius of robots i and j of copy b (geometry.pair_radius_sq): d2^2, or
    min(r_i, r_j)^2 under per-robot radii (``radii`` (B, N); empty (0, 0) for a shared d2)."""
    if radii.shape[0] == 0:
        return d2sq
    r = min(radii[b, i], radii[b, j])
    return r * r


@njit(inline="always")
def cell_radius(radii, d2sq, b):
    """The largest link radius of copy b (m): the grid's cells are at least this wide."""
    if radii.shape[0] == 0:
        return math.sqrt(d2sq)
    widest = radii[b, 0]
    for i in range(1, radii.shape[1]):
        widest = max(widest, radii[b, i])
    return widest


# -- phase A: tables, link memory, band links, potentials (per row) --------------------------------
@njit(inline="always")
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


@njit
def row_table(b, i, pos, relay, r2, d2sq, radii, grid_ok, cell, order, keys, gy_of,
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
                if bt <= pair_r2(radii, d2sq, b, i, j):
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
            if bt <= pair_r2(radii, d2sq, b, i, j):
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


@njit
def row_links(b, i, has_prev, prev_ids, prev_phase, prev_init, ids, beta, valid, is_relay,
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


@njit
def row_potentials(b, i, rel, beta, valid, is_relay, phase, initial, params, link, robots,
                   band_links, potential, work):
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
    robots[b, i] = m
    band_links[b, i] = n_band
    potential[b, T_BAND_LINKS, i] = HALF * n_band
    potential[b, T_SPACING, i] = -HALF * pairwise(spacing, 0, kmax)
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
    potential[b, T_ANGLE, i] = -pairwise(terms, 0, kmax)


@njit
def row_angles(b, i, rel, valid, ang):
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


@njit
def row_transition(b, i, state_pos, actions, alive, params, pos, act, speeds):
    """core.step's np.clip, failed robots' stop, velocity scaling, dynamics.integrate and speed
    norm of one robot."""
    vmax, dt = params[P_MAX_SPEED], params[P_DT]
    ax = min(max(actions[b, i, 0], -1.0), 1.0)
    ay = min(max(actions[b, i, 1], -1.0), 1.0)
    if not alive[b, i]:
        ax, ay = 0.0, 0.0
    act[b, i, 0] = ax
    act[b, i, 1] = ay
    vx, vy = vmax * ax, vmax * ay
    pos[b, i, 0] = state_pos[b, i, 0] + dt * vx
    pos[b, i, 1] = state_pos[b, i, 1] + dt * vy
    speeds[b, i] = math.sqrt(vx * vx + vy * vy)


@njit
def row_seen(b, i, rel, valid, noise, params, seen):
    """faults.measured of one robot: rel + noise in the valid slots, clipped to the observation
    bound, zeros elsewhere."""
    bound = params[P_POSITION_BOUND]
    for s in range(rel.shape[2]):
        for c in range(2):
            if valid[b, i, s]:
                seen[b, i, s, c] = min(max(rel[b, i, s, c] + noise[b, i, s, c], -bound), bound)
            else:
                seen[b, i, s, c] = 0.0


@njit(inline="always")
def row_hop_rows(b, i, ids, valid, is_relay, rows):
    """geometry.neighbor_rows of one robot."""
    n = ids.shape[1]
    batch = ids.shape[0]
    for s in range(ids.shape[2]):
        robot = valid[b, i, s] and not is_relay[b, i, s]
        rows[b, i, s] = ids[b, i, s] + b * n if robot else batch * n


# -- phase B: triplets, band triangles, the two-hop table and observation (per row) ---------------
@njit(inline="always")
def _slot_in(ids, b, row, node):
    """slot + 1 of ``node`` in robot ``row``'s table, 0 if absent."""
    for u in range(ids.shape[2]):
        if ids[b, row, u] == node:
            return u + 1
    return 0


@njit
def row_triplets(b, i, pos, relay, r2, d2sq, radii, params, ids, rel, valid, is_relay,
                 n_in_range, phase, link, two_hop, ttheta, pair, complete, triangle, self_slot,
                 my_slot, pair_slot, is_my_nb, htheta, obs, offs, band_triangles, complete_pairs,
                 triangle_error, open_error, ang, noisy, seen, seen_ang):
    """geometry's triplets and band_of's triangles of one robot, and under the two-hop
    observation its hop table and observation (from the measured ``seen`` / ``seen_ang`` when
    ``noisy``: core.observe_with_faults)."""
    kmax = ids.shape[2]
    blo, bhi = params[P_BAND_LO], params[P_BAND_HI]
    n_complete = 0
    n_triangle = 0
    tri_err = 0.0
    open_err = 0.0
    my_overflow = n_in_range[b, i] - valid_count(valid, b, i) > 0
    for s in range(kmax):
        robot_s = valid[b, i, s] and not is_relay[b, i, s]
        j = ids[b, i, s]
        j_overflow = False
        if robot_s:
            j_overflow = n_in_range[b, j] - valid_count(valid, b, j) > 0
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
                is_complete = dx * dx + dy * dy <= pair_r2(radii, d2sq, b, j, k)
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
            row_hop(b, i, s, robot_s, j, my_overflow, pos, relay, r2, d2sq, radii, ids, rel,
                    valid, is_relay, phase, complete, self_slot, my_slot, pair_slot, is_my_nb,
                    htheta, obs, offs, ang, noisy, seen, seen_ang)
    band_triangles[b, i] = n_triangle // 2
    complete_pairs[b, i] = n_complete // 2
    triangle_error[b, i] = tri_err
    open_error[b, i] = open_err
    if two_hop:
        row_obs_nbr(b, i, seen, valid, is_relay, phase, obs, offs)


@njit(inline="always")
def valid_count(valid, b, i):
    c = 0
    for s in range(valid.shape[2]):
        c += valid[b, i, s]
    return c


@njit(inline="always")
def _one_hot(obs, b, i, at, ph):
    """nbr/hop phase one-hot: columns DISPERSING, CONFINED, NEW."""
    obs[b, i, at] = ph == DISPERSING
    obs[b, i, at + 1] = ph == CONFINED
    obs[b, i, at + 2] = ph == NEW


@njit(inline="always")
def row_hop(b, i, s, robot_s, j, my_overflow, pos, relay, r2, d2sq, radii, ids, rel, valid,
            is_relay, phase, complete, self_slot, my_slot, pair_slot, is_my_nb, htheta, obs, offs,
            ang, noisy, seen, seen_ang):
    """Row s of geometry._hop for robot i, and its two-hop observation entries: the hop table
    from the true ``rel`` / ``ang``, the observation's positions and angles from the measured
    ``seen`` / ``seen_ang`` (the same arrays unless ``noisy``)."""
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
    sx, sy = -seen[b, i, s, 0], -seen[b, i, s, 1]
    seen_measure = me == 0 or sx == 0.0 or sy == 0.0
    for t in range(kmax):
        st = s * kmax + t
        other = robot_s and valid[b, j, t] and ids[b, j, t] != i
        mine = 0
        theta = 0.0
        seen_theta = 0.0
        linked = False
        if other:
            k = ids[b, j, t]
            mine = _slot_in(ids, b, i, k)
            if measure:
                bx, by = rel[b, j, t, 0], rel[b, j, t, 1]
                theta = math.atan2((ax * by - ay * bx) + 0.0, (ax * bx + ay * by) + 0.0)
            else:
                theta = ang[b, j, me - 1, t]
            seen_theta = theta
            if noisy:
                if seen_measure:
                    bx, by = seen[b, j, t, 0], seen[b, j, t, 1]
                    seen_theta = math.atan2((sx * by - sy * bx) + 0.0, (sx * bx + sy * by) + 0.0)
                else:
                    seen_theta = seen_ang[b, j, me - 1, t]
            linked = mine > 0
            if not linked and my_overflow:
                if k < n:
                    dx = pos[b, k, 0] - pos[b, i, 0]
                    dy = pos[b, k, 1] - pos[b, i, 1]
                    linked = dx * dx + dy * dy <= pair_r2(radii, d2sq, b, i, k)
                else:
                    dx = relay[b, k - n, 0] - pos[b, i, 0]
                    dy = relay[b, k - n, 1] - pos[b, i, 1]
                    linked = dx * dx + dy * dy <= r2[k - n]
        my_slot[b, i, s, t] = mine
        htheta[b, i, s, t] = theta
        is_my_nb[b, i, s, t] = linked
        # The observation entries of (s, t).
        obs[b, i, offs[O_NBR_PAIR_LINKED] + st] = complete[b, i, s, t]
        ps = pair_slot[b, i, s, t]
        pair_phase = phase[b, j, ps - 1] if ps > 0 else NONE
        _one_hot(obs, b, i, offs[O_NBR_PAIR_PHASE] + 3 * st, pair_phase)
        if robot_s:
            obs[b, i, offs[O_HOP_REL_POS] + 2 * st] = seen[b, j, t, 0]
            obs[b, i, offs[O_HOP_REL_POS] + 2 * st + 1] = seen[b, j, t, 1]
            obs[b, i, offs[O_HOP_VALID] + st] = valid[b, j, t]
            obs[b, i, offs[O_HOP_IS_RELAY] + st] = is_relay[b, j, t]
            _one_hot(obs, b, i, offs[O_HOP_PHASE] + 3 * st, phase[b, j, t])
        else:
            obs[b, i, offs[O_HOP_REL_POS] + 2 * st] = 0.0
            obs[b, i, offs[O_HOP_REL_POS] + 2 * st + 1] = 0.0
            obs[b, i, offs[O_HOP_VALID] + st] = 0.0
            obs[b, i, offs[O_HOP_IS_RELAY] + st] = 0.0
            _one_hot(obs, b, i, offs[O_HOP_PHASE] + 3 * st, NONE)
        obs[b, i, offs[O_HOP_IS_SELF] + st] = me == t + 1
        obs[b, i, offs[O_HOP_IS_MY_NEIGHBOR] + st] = linked
        obs[b, i, offs[O_HOP_THETA] + st] = np.float32(seen_theta)
        my_phase = phase[b, i, mine - 1] if mine > 0 else NONE
        _one_hot(obs, b, i, offs[O_HOP_MY_PHASE] + 3 * st, my_phase)


@njit(inline="always")
def row_obs_nbr(b, i, rel, valid, is_relay, phase, obs, offs):
    """The nbr_rel_pos, nbr_valid, nbr_is_relay and nbr_phase fields (both layouts)."""
    for s in range(rel.shape[2]):
        obs[b, i, offs[O_NBR_REL_POS] + 2 * s] = rel[b, i, s, 0]
        obs[b, i, offs[O_NBR_REL_POS] + 2 * s + 1] = rel[b, i, s, 1]
        obs[b, i, offs[O_NBR_VALID] + s] = valid[b, i, s]
        obs[b, i, offs[O_NBR_IS_RELAY] + s] = is_relay[b, i, s]
        _one_hot(obs, b, i, offs[O_NBR_PHASE] + 3 * s, phase[b, i, s])


# -- phase C: the local observation (per row) ------------------------------------------------------
@njit
def row_local(b, i, ids, rel, valid, is_relay, phase, initial, complete, robots, band_links,
              band_triangles, obs, offs):
    """The local observation of one robot (observations.build_local_observations)."""
    kmax = ids.shape[2]
    row_obs_nbr(b, i, rel, valid, is_relay, phase, obs, offs)
    for s in range(kmax):
        robot_s = valid[b, i, s] and not is_relay[b, i, s]
        protected = initial[b, i, s] or phase[b, i, s] == CONFINED
        obs[b, i, offs[O_NBR_PROTECTED] + s] = robot_s and protected
        shared = 0
        for t in range(kmax):
            shared += complete[b, i, s, t]
        obs[b, i, offs[O_NBR_SHARED] + s] = shared
        if robot_s:
            j = ids[b, i, s]
            obs[b, i, offs[O_NBR_DEGREE] + s] = robots[b, j]
            obs[b, i, offs[O_NBR_BAND_LINKS] + s] = band_links[b, j]
            obs[b, i, offs[O_NBR_BAND_TRIANGLES] + s] = band_triangles[b, j]
        else:
            obs[b, i, offs[O_NBR_DEGREE] + s] = 0.0
            obs[b, i, offs[O_NBR_BAND_LINKS] + s] = 0.0
            obs[b, i, offs[O_NBR_BAND_TRIANGLES] + s] = 0.0



# -- phase D: what faults do to the observation (per row) -----------------------------------------
@njit
def row_reports(b, i, ids, valid, is_relay, radii, relay_range, alive, lost, reach_at, reported,
                obs):
    """The ``nbr_reach`` field (geometry.slot_reach, per-robot radii only), then
    faults.drop_reports of one robot: the reported rows of the slots whose neighbour's report is
    lost or that hold a failed robot read 0 (faults.silent_slots)."""
    n = ids.shape[1]
    kmax = ids.shape[2]
    if reach_at >= 0:
        for s in range(kmax):
            reach = 0.0
            if valid[b, i, s]:
                node = ids[b, i, s]
                if is_relay[b, i, s]:
                    reach = relay_range[node - n]
                else:
                    reach = min(radii[b, i], radii[b, node])
            obs[b, i, reach_at + s] = reach
    has_lost = lost.shape[0] > 0
    for s in range(kmax):
        silent = has_lost and lost[b, i, s]
        if not silent and valid[b, i, s] and not is_relay[b, i, s]:
            silent = not alive[b, ids[b, i, s]]
        if silent:
            for f in range(reported.shape[0]):
                start, width = reported[f, 0], reported[f, 1]
                for c in range(start + s * width, start + (s + 1) * width):
                    obs[b, i, c] = 0.0
