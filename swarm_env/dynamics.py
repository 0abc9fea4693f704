"""Single-integrator dynamics ``q_dot = u`` (eq. 2.1)."""

from __future__ import annotations

import numpy as np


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
