"""Per-link hybrid memory of the paper's controller (Sections 3.2 and 5.1).

The sequential controller (eq. 5.2) switches per link at ``t*_ij`` (psi switched on when an
initially close pair first reaches ``d1``) and ``t**_ij`` (a new edge's psi^h handed over to psi),
and per triplet at ``t*_ijk``. A policy must act on its observation alone, so this memory is
environment state: one ``int8`` phase per neighbour-table slot, carried from step to step by
neighbour identity.
"""

from __future__ import annotations

import numpy as np

NONE: int = 0
"""Empty slot, or a relay (relay links are not governed by the control law)."""
DISPERSING: int = 1
"""First seen closer than ``d1 - switch_tol``: gamma acts, psi is off (``t < t*_ij``)."""
CONFINED: int = 2
"""psi confines the link to ``(d1 - eta, d1 + eta)`` (after ``t*_ij`` or ``t**_ij``)."""
NEW: int = 3
"""First seen farther than ``d1 + switch_tol``: psi^h pulls it in until ``t**_ij``."""
N_PHASES: int = 3
"""Number of non-empty phases (the observation one-hot has this many columns)."""


def initial_phase(beta: np.ndarray, robot: np.ndarray, d1: float, switch_tol: float) -> np.ndarray:
    """Phase of a link when it is first seen.

    Args:
        beta: squared link lengths, any shape (m^2).
        robot: same shape, True where the slot holds a valid robot neighbour.
        d1: dispersion radius (m).
        switch_tol: switching tolerance (m), smaller than eta.

    Returns:
        ``int8`` phases of the same shape.
    """
    phase = np.where(
        beta < (d1 - switch_tol) ** 2,
        DISPERSING,
        np.where(beta <= (d1 + switch_tol) ** 2, CONFINED, NEW),
    )
    return np.where(robot, phase, NONE).astype(np.int8)


def advance_phase(
    phase: np.ndarray, beta: np.ndarray, d1: float, switch_tol: float
) -> np.ndarray:
    """Apply the switching instants ``t*_ij`` and ``t**_ij`` to carried phases.

    A C^2 gamma reaches ``d1`` only asymptotically, so "beta = d1^2 for the first time" is read as
    "beta within ``switch_tol`` of ``d1``" (``switch_tol < eta``).
    """
    reached_from_inside = (phase == DISPERSING) & (beta >= (d1 - switch_tol) ** 2)
    reached_from_outside = (phase == NEW) & (beta <= (d1 + switch_tol) ** 2)
    return np.where(reached_from_inside | reached_from_outside, CONFINED, phase).astype(np.int8)


def _carried(
    prev_ids: np.ndarray, prev_phase: np.ndarray, ids: np.ndarray, robot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(B, N, K, K_old) identity match of the new slots to the old ones, and the carried phase."""
    # (B, N, K_new, K_old): O(N K^2), the same order as the 2-hop observation. Phases other than
    # NONE are positive, so the largest matched phase is NONE exactly when no link was carried.
    match = (ids[..., :, None] == prev_ids[..., None, :]) & robot[..., None]
    carried = (match * prev_phase[..., None, :]).max(axis=-1)
    return match, carried


def carry_phase(
    prev_ids: np.ndarray,
    prev_phase: np.ndarray,
    ids: np.ndarray,
    robot: np.ndarray,
    beta: np.ndarray,
    d1: float,
    switch_tol: float,
) -> np.ndarray:
    """Carry each link's phase to the new neighbour table and advance it.

    Args:
        prev_ids: (B, N, K) previous neighbour node ids (-1 for empty slots).
        prev_phase: (B, N, K) previous phases.
        ids: (B, N, K) current neighbour node ids (-1 for empty slots).
        robot: (B, N, K) True where the current slot is a valid robot neighbour.
        beta: (B, N, K) current squared link lengths.
        d1: dispersion radius (m).
        switch_tol: switching tolerance (m).

    Returns:
        (B, N, K) ``int8`` phases for the current table. Links not in the previous table get
        :func:`initial_phase`; a link that left the table has lost its memory.
    """
    _, carried = _carried(prev_ids, prev_phase, ids, robot)
    return _advance_or_fresh(carried, robot, beta, d1, switch_tol)


def _advance_or_fresh(
    carried: np.ndarray, robot: np.ndarray, beta: np.ndarray, d1: float, switch_tol: float
) -> np.ndarray:
    seen = carried != NONE
    fresh = initial_phase(beta, robot, d1, switch_tol)  # NONE outside robot slots
    return np.where(seen, advance_phase(carried, beta, d1, switch_tol), fresh).astype(np.int8)


def carry_links(
    prev_ids: np.ndarray,
    prev_phase: np.ndarray,
    prev_initial: np.ndarray,
    ids: np.ndarray,
    robot: np.ndarray,
    beta: np.ndarray,
    d1: float,
    switch_tol: float,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`carry_phase`, and the ``initial`` flag (the link existed at reset) carried along.

    Returns:
        ``phase`` (B, N, K) int8 as :func:`carry_phase` and ``initial`` (B, N, K) bool: True where
        the slot's link was in the table at reset and has been held ever since.
    """
    match, carried = _carried(prev_ids, prev_phase, ids, robot)
    initial = (match & prev_initial[..., None, :]).any(axis=-1)
    return _advance_or_fresh(carried, robot, beta, d1, switch_tol), initial


def protected(phase: np.ndarray, initial: np.ndarray) -> np.ndarray:
    """Links whose loss breaks Theorem 3.2: those held since reset and those that reached CONFINED.

    A NEW link that has not yet been handed over to psi (before ``t**_ij``) sits where psi^h is
    flat, so nothing in the paper's law holds it: it may enter and leave freely.
    """
    return initial | (phase == CONFINED)
