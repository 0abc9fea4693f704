"""Single-integrator dynamics ``q_dot = u`` (eq. 2.1), and the barrier guard of its sampled step."""

from __future__ import annotations

import numpy as np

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
    confined: np.ndarray,
    *,
    d1: float,
    eta: float,
    d2: Radius,
    max_halvings: int = GUARD_HALVINGS,
) -> tuple[np.ndarray, np.ndarray]:
    """Shorten the steps that would break a protected link: Theorem 3.2's invariant, sampled.

    Theorem 3.2 holds in continuous time: psi's barrier keeps a CONFINED link in
    ``(d1 - eta, d1 + eta)`` and no link held since reset leaves ``d2``. A sampled step of
    length ``dt |u|`` can jump a barrier the flow never crosses. This is step rejection at the
    robot level: a proposed step is kept when every protected link that holds its constraint now
    still holds it at the proposed positions; otherwise both ends of each offending link have their
    step halved and the check repeats. After ``max_halvings`` halvings a robot is held still for
    the step. Every pass shortens at least one robot's step and a robot held still cannot
    break a link with another one held still (the link's length is unchanged), so the loop ends,
    in the worst case with every involved robot still: no guarded link is broken, by construction.

    Args:
        positions: (B, N, 2) positions now (m).
        proposed: (B, N, 2) positions after the commanded step (m).
        link_ids: (B, N, K) neighbour ids of the link memory (robot ids below N; others ignored).
        protected: (B, N, K) bool, the slot's link is protected (held since reset or CONFINED).
        confined: (B, N, K) bool, the slot's link is CONFINED (its constraint is psi's band; the
            other protected links' is ``|q_ij| <= d2``).
        d1: dispersion radius (m).
        eta: confinement half-width (m).
        d2: sensing radius (m), or (B, N) per-robot radii (the min rule).
        max_halvings: halvings before a robot is held still, >= 0.

    Returns:
        ``positions`` after the guarded step (B, N, 2), and ``guarded`` (B, N) bool: the robots
        whose step was shortened. A link that already breaks its constraint now is not guarded
        (nothing to keep). Links held in neither end's table are not seen.
    """
    batch, n = positions.shape[:2]
    guarded = np.zeros((batch, n), bool)
    robot = (link_ids >= 0) & (link_ids < n) & protected
    if not robot.any():
        return proposed, guarded
    b, i, s = np.nonzero(robot)
    j = link_ids[b, i, s]
    is_confined = confined[b, i, s]
    lo = np.where(is_confined, (d1 - eta) ** 2, -np.inf)
    hi = np.where(is_confined, (d1 + eta) ** 2, pair_radius_sq(d2, b, i, j))

    def holds(q: np.ndarray) -> np.ndarray:
        diff = q[b, j] - q[b, i]
        beta = np.einsum("...k,...k->...", diff, diff)
        # psi's band is open; a link exists while beta <= d2^2 (the tables' rule).
        return np.where(is_confined, (beta > lo) & (beta < hi), beta <= hi)

    active = holds(positions)
    step = proposed - positions
    scale = np.ones((batch, n))
    floor = 0.5**max_halvings
    moved = proposed
    while True:
        bad = active & ~holds(moved)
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
