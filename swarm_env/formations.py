"""Canonical formations at link length ``spacing``: the shapes the measures are judged on.

Each function returns (N, 2) robot positions (m) centred on their mean, for ``positions=`` or
``reset(options={"positions": ...})``. :func:`lattice` reaches the most pairs at distance
``spacing`` that N points can have (Harborth's a(N), :func:`swarm_env.metrics.max_unit_pairs`) for
the sizes checked in the tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

SQRT3: float = math.sqrt(3.0)
ZIGZAG_ANGLE: float = math.pi / 2
"""Interior angle of :func:`zigzag` (rad): wide enough that robots two apart (sqrt(2) spacing) are
not linked at any d2 below 1.41 spacing, so the zigzag stays a chain."""
STAR_ARMS: int = 3


def _centred(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, dtype=float)
    return points - points.mean(axis=0)


def _check(n_agents: int, spacing: float) -> None:
    if isinstance(n_agents, bool) or not isinstance(n_agents, (int, np.integer)) or n_agents < 1:
        raise ValueError(f"n_agents must be an int >= 1, got {n_agents!r}")
    if not (isinstance(spacing, (int, float)) and math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a finite number > 0 (m), got {spacing!r}")


def lattice(n_agents: int, spacing: float = 1.0) -> np.ndarray:
    """The densest patch of the triangular lattice: each robot added where it closes most links.

    Greedy growth from one site; ties go to the site nearest the patch's centroid, then to the
    smaller bearing, so the result is deterministic (the rhombus at N = 4, the hexagon with its
    centre at N = 7).
    """
    _check(n_agents, spacing)
    unit = np.array([[1.0, 0.0], [0.5, SQRT3 / 2]])
    steps = [(1, 0), (0, 1), (-1, 1), (-1, 0), (0, -1), (1, -1)]
    chosen = [(0, 0)]
    taken = {(0, 0)}
    while len(chosen) < n_agents:
        centre = np.mean([np.array(c) @ unit for c in chosen], axis=0)
        best = None
        for u, v in {(c[0] + a, c[1] + b) for c in chosen for a, b in steps} - taken:
            contacts = sum((u + a, v + b) in taken for a, b in steps)
            p = np.array([u, v]) @ unit - centre
            key = (-contacts, round(float(p @ p), 9), round(math.atan2(p[1], p[0]), 9))
            if best is None or key < best[0]:
                best = (key, (u, v))
        chosen.append(best[1])
        taken.add(best[1])
    return _centred(spacing * (np.array(chosen, float) @ unit))


def strip(n_agents: int, spacing: float = 1.0) -> np.ndarray:
    """Two rows of equilateral triangles side by side (2N - 3 links)."""
    _check(n_agents, spacing)
    i = np.arange(n_agents)
    return _centred(spacing * np.stack([0.5 * i, (i % 2) * SQRT3 / 2], axis=-1))


def square(n_agents: int, spacing: float = 1.0) -> np.ndarray:
    """A square grid, row by row, ceil(sqrt(N)) robots wide."""
    _check(n_agents, spacing)
    width = math.isqrt(n_agents - 1) + 1
    i = np.arange(n_agents)
    return _centred(spacing * np.stack([i % width, i // width], axis=-1).astype(float))


def chain(n_agents: int, spacing: float = 1.0) -> np.ndarray:
    """A straight chain (N - 1 links, every angle pi)."""
    _check(n_agents, spacing)
    return _centred(spacing * np.stack([np.arange(n_agents), np.zeros(n_agents)], axis=-1))


def zigzag(n_agents: int, spacing: float = 1.0) -> np.ndarray:
    """A chain whose every interior angle is :data:`ZIGZAG_ANGLE` (N - 1 links)."""
    _check(n_agents, spacing)
    half = ZIGZAG_ANGLE / 2
    i = np.arange(n_agents)
    return _centred(spacing * np.stack([i * math.sin(half), (i % 2) * math.cos(half)], axis=-1))


def star(n_agents: int, spacing: float = 1.0) -> np.ndarray:
    """A centre robot with :data:`STAR_ARMS` straight arms 120° apart, filled round-robin."""
    _check(n_agents, spacing)
    points = [np.zeros(2)]
    for m in range(n_agents - 1):
        arm, depth = m % STAR_ARMS, m // STAR_ARMS + 1
        angle = 2 * math.pi * arm / STAR_ARMS
        points.append(depth * np.array([math.cos(angle), math.sin(angle)]))
    return _centred(spacing * np.array(points))


FORMATIONS: dict[str, Callable[[int, float], np.ndarray]] = {
    "lattice": lattice,
    "strip": strip,
    "square": square,
    "zigzag": zigzag,
    "chain": chain,
    "star": star,
}
"""The canonical formations by name."""
