"""Compactness control u2 of Section 4: constant gain (eq. 4.2) and variable gain (eqs. 4.4-4.5).

Per-agent sum (trusting it over the matrix form (4.3), which carries sign typos): the END agent
``i`` of each triplet ``(i, j, k)`` centred on its robot neighbour ``j`` moves by

    u_i2 = - sum_{(j, k)} chi_ijk R_ot q_ji,
    chi_ijk = K(theta_ijk) (theta_ijk - sign(theta_ijk) pi/3)

with ``q_ji = q_i - q_j``, ``R_ot`` the clockwise quarter turn ``(x, y) -> (y, -x)`` and
``theta_ijk`` the signed angle at ``j`` from ``q_ji`` to ``q_jk`` (CCW positive), as ``j``
reports it (``hop_theta``). With this orientation the force turns ``i`` about ``j`` towards ``k``
when ``|theta| > pi/3`` (and away when smaller): the proof of Theorem 4.3 gives
``d theta / dt = -2 K (theta - sign(theta) pi/3)`` for a chain of three, so ``|theta| -> pi/3``.
The central agent takes no reaction (the paper's law; see :mod:`baselines.extended`).

Gating (which triplets act) is the sequential controller's business (:mod:`baselines.sequential`);
here :func:`compactness_velocity` takes the mask.

Gains:

* :class:`ConstantGain`: ``K(|theta|) = K`` (eq. 4.2).
* :class:`VariableGain`: eq. (4.4) ``K = k'(|theta|) / k(|theta|)**2``, read as a function of
  ``|theta|`` (the literal ``dk(|theta|)/d theta`` is odd in ``theta``, which would flip the force
  for negative angles) with ``k > 0`` increasing, so ``K >= 0``. Since ``k'/k**2 = -d(1/k)/dx``,
  choosing ``k(x) = 1 / (c + K* w exp(-(x - 2 pi/3) / w))`` gives

      K(|theta|) = K* exp(-(|theta| - 2 pi/3) / w),

  largest for small angles (the "priority" of Section 4.3). ``K*`` is the gain at the singular
  star angle 2 pi/3, so with ``K* = K`` the constant and the variable controllers agree at
  Theorem 4.2's equilibrium and differ only in the slope there. Why it must decay steeply: for
  Fig. 7(a)'s star with arm angles ``a, b, c`` (sum ``2 pi``), each arm turns at rate
  ``f(ahead) - f(behind)`` with ``f(x) = K(x) (x - pi/3)``, so ``da/dt = f(b) + f(c) - 2 f(a)``;
  linearised at ``a = b = c = 2 pi/3`` this is ``da/dt = -3 f'(2 pi/3) da``. The star is stable
  (Theorem 4.2) iff ``f'(2 pi/3) > 0``; with the exponential ``f'(x) = K(x) (1 - (x - pi/3)/w)``,
  so the star is unstable (Theorem 4.4) iff ``w < pi/3``. A gentler slope (``w >= pi/3``, or any
  gain with ``d ln K / d|theta| > -3/pi`` at 2 pi/3) leaves Case 4 stuck at 120 degrees.
  ``w = pi/6`` (:data:`DEFAULT_WIDTH`) gives ``f'(2 pi/3) = -K*``, a growth rate ``3 lambda K*``
  of the star's angle differences, and makes ``f`` decrease beyond ``pi/3 + w = 90`` degrees,
  which also destabilises the state that follows (one triangle plus a free arm at 150 degrees
  from both its ends). ``c`` (the upper asymptote ``1/c`` of ``k``) does not enter ``K``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from baselines.protocol import positive
from swarm_env.geometry import TARGET_ANGLE, rot_cw

STAR_ANGLE: float = 2.0 * math.pi / 3
"""Inter-agent angle of Theorem 4.2's singular star (rad)."""
DEFAULT_GAIN: float = 1.0
"""K of eq. (4.2), and K* = K(2 pi/3) of the variable gain (1/(s rad)): chi in rad/s per rad."""
DEFAULT_WIDTH: float = math.pi / 6
"""Decay width w of the variable gain (rad); must be below pi/3 (module docstring)."""
STAR_STABILITY_WIDTH: float = math.pi / 3
"""The width at and above which the exponential gain leaves the 2 pi/3 star stable (rad)."""
DEFAULT_K_OFFSET: float = 1.0
"""``c`` of the shape function k (dimensionless); it cancels out of K."""


@dataclass(frozen=True)
class ConstantGain:
    """``K(|theta|) = gain`` (eq. 4.2)."""

    gain: float = DEFAULT_GAIN

    def __post_init__(self) -> None:
        positive("gain", self.gain, "1/(s rad)")

    def __call__(self, abs_theta: np.ndarray) -> np.ndarray:
        """Gain (1/(s rad)) at ``|theta|`` (rad)."""
        return np.full(np.shape(abs_theta), float(self.gain))


@dataclass(frozen=True)
class VariableGain:
    """``K(|theta|) = gain exp(-(|theta| - 2 pi/3) / width)`` (eq. 4.4, module docstring)."""

    gain: float = DEFAULT_GAIN
    width: float = DEFAULT_WIDTH
    k_offset: float = DEFAULT_K_OFFSET

    def __post_init__(self) -> None:
        positive("gain", self.gain, "1/(s rad)")
        positive("width", self.width, "rad")
        positive("k_offset", self.k_offset, "dimensionless")

    def shape(self, abs_theta: np.ndarray) -> np.ndarray:
        """The paper's ``k(|theta|) = 1 / (c + K* w exp(-(|theta| - 2 pi/3) / w))``, > 0, rising."""
        x = np.asarray(abs_theta, dtype=np.float64)
        return 1.0 / (self.k_offset + self.gain * self.width * self._decay(x))

    def __call__(self, abs_theta: np.ndarray) -> np.ndarray:
        """Gain (1/(s rad)) at ``|theta|`` (rad): ``k'(|theta|) / k(|theta|)**2``."""
        return self.gain * self._decay(np.asarray(abs_theta, dtype=np.float64))

    def _decay(self, x: np.ndarray) -> np.ndarray:
        return np.exp(-(x - STAR_ANGLE) / self.width)


Gain = ConstantGain | VariableGain


def chi(theta: np.ndarray, gain: Gain) -> np.ndarray:
    """``chi = K(|theta|) (theta - sign(theta) pi/3)`` (rad/s), elementwise."""
    theta = np.asarray(theta, dtype=np.float64)
    return gain(np.abs(theta)) * (theta - np.sign(theta) * TARGET_ANGLE)


def compactness_velocity(
    nbr_rel: np.ndarray, hop_theta: np.ndarray, active: np.ndarray, gain: Gain
) -> np.ndarray:
    """u_i2 of eq. (4.2)/(4.5) for every robot, as the end agent of its active triplets.

    Args:
        nbr_rel: (N, K, 2) ``q_j - q_i`` of robot ``i``'s neighbour slots (m).
        hop_theta: (N, K, K) signed ``theta_ijk`` at neighbour ``j`` (slot s) towards ``j``'s
            t-th neighbour ``k`` (rad).
        active: (N, K, K) bool, triplet ``(i, j, k)`` acts.
        gain: the gain function of ``|theta|``.

    Returns:
        (N, 2) velocities (m/s).
    """
    c = np.where(active, chi(hop_theta, gain), 0.0)
    q_ji = -nbr_rel
    # Every triplet on slot s pushes along the same direction -R_ot q_ji: sum chi over t first.
    return -np.einsum("ns,nsd->nd", c.sum(axis=-1), rot_cw(q_ji))

