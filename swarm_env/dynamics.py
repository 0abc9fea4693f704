"""Single-integrator dynamics ``q_dot = u`` (eq. 2.1), and the barrier guard of its sampled step."""

from __future__ import annotations

import numpy as np

from swarm_env import links
from swarm_env.geometry import Radius, pair_radius_sq

GUARD_HALVINGS: int = 10
"""Halvings of a robot's step the barrier guard tries before it holds the robot still for the
step (a step of 2^-10 of the commanded one is 0.01 mm at the default speed)."""


def integrate(positions: np.ndarray, velocities: np.ndarray, dt: float) -> np.ndarray:
    """Exact solution of ``q_dot = u`` over ``dt`` with ``u`` held constant (zero-order hold).

    Args:
        positions: (B, N, 2) positions (m).
        velocities: (B, N, 2) velocities (m/s).
        dt: step (s).

    Returns:
        (B, N, 2) new positions (m).
    """
    return positions + dt * velocities


def guard_step(
    positions: np.ndarray,
    proposed: np.ndarray,
    link_ids: np.ndarray,
    protected: np.ndarray,
    phase: np.ndarray,
    *,
    d1: float,
    eta: float,
    d2: Radius,
    max_halvings: int = GUARD_HALVINGS,
) -> tuple[np.ndarray, np.ndarray]:
    """Shorten the steps that would break a link's constraint: Theorem 3.2's invariant, sampled.

    Theorem 3.2 holds in continuous time: psi's barrier keeps a CONFINED link in
    ``(d1 - eta, d1 + eta)`` and no link held since reset leaves ``d2``. A sampled step of
    length ``dt |u|`` can jump a barrier the flow never crosses. Each link slot is held to the
    constraint it faces once this step's switching (:func:`swarm_env.links.advance_phase`) is
    applied, so that promotion cannot hand the guard a link it then skips:

    * a protected link (``protected``) stays within ``d2`` (the pair's radius under per-robot
      radii), whatever its phase;
    * a CONFINED link stays in psi's open band;
    * a DISPERSING link stays below ``d1 + eta`` and a NEW one above ``d1 - eta``: if the step
      promotes it (within ``switch_tol`` of ``d1``), it lands inside the band, where psi's
      barrier holds it from then on.

    Each bound a link meets now is kept (a bound it already misses is not: nothing to keep);
    this is step rejection at the robot level. A proposed step is kept when every link keeps its
    bounds at the proposed positions; otherwise both ends of each offending link have their step
    halved and the check repeats. After ``max_halvings`` halvings a robot is held still for the
    step. Every pass shortens at least one robot's step, and two robots held still meet every
    bound they met (the link's length is unchanged), so the loop ends, in the worst case with
    every involved robot still: no kept bound is broken, at any step length, by construction.

    Args:
        positions: (B, N, 2) positions now (m).
        proposed: (B, N, 2) positions after the commanded step (m).
        link_ids: (B, N, K) neighbour ids of the link memory (robot ids below N; others ignored).
        protected: (B, N, K) bool, the slot's link is protected (:func:`swarm_env.links.protected`).
        phase: (B, N, K) the slots' phases now (:mod:`swarm_env.links`); NONE slots are ignored.
        d1: dispersion radius (m).
        eta: confinement half-width (m).
        d2: sensing radius (m), or (B, N) per-robot radii (the min rule).
        max_halvings: halvings before a robot is held still, >= 0.

    Returns:
        ``positions`` after the guarded step (B, N, 2), and ``guarded`` (B, N) bool: the robots
        whose step was shortened. Links held in neither end's table are not seen.
    """
    batch, n = positions.shape[:2]
    guarded = np.zeros((batch, n), bool)
    robot = (link_ids >= 0) & (link_ids < n) & (phase != links.NONE)
    if not robot.any():
        return proposed, guarded
    b, i, s = np.nonzero(robot)
    j = link_ids[b, i, s]
    kind = phase[b, i, s]
    # Squared bounds: psi's band is open; a link exists while beta <= d2^2 (the tables' rule).
    lo = np.where(kind != links.DISPERSING, (d1 - eta) ** 2, -np.inf)
    hi_open = np.where(kind != links.NEW, (d1 + eta) ** 2, np.inf)
    hi = np.where(protected[b, i, s], pair_radius_sq(d2, b, i, j), np.inf)

    def length_sq(q: np.ndarray) -> np.ndarray:
        diff = q[b, j] - q[b, i]
        return np.einsum("...k,...k->...", diff, diff)

    beta = length_sq(positions)
    # Only the bounds met now are kept (unmet ones are dropped one by one, never a link's others).
    lo = np.where(beta > lo, lo, -np.inf)
    hi_open = np.where(beta < hi_open, hi_open, np.inf)
    hi = np.where(beta <= hi, hi, np.inf)
    step = proposed - positions
    scale = np.ones((batch, n))
    floor = 0.5**max_halvings
    moved = proposed
    while True:
        beta = length_sq(moved)
        bad = (beta <= lo) | (beta >= hi_open) | (beta > hi)
        if not bad.any():
            return moved, guarded
        ends_b = np.concatenate([b[bad], b[bad]])
        ends = np.concatenate([i[bad], j[bad]])
        hit = np.zeros((batch, n), bool)
        hit[ends_b, ends] = True
        scale = np.where(hit, scale * 0.5, scale)
        scale = np.where(hit & (scale < floor), 0.0, scale)
        guarded |= hit
        moved = positions + scale[..., None] * step
