"""Dispersion control u1 of Section 3 (eq. 3.2), and the dispersion-only controller.

Per robot ``i``, over its robot neighbours ``j`` (relay links are not governed by the law):

    u_i1 = - sum_j 2 dV_ij/dbeta_ij (q_i - q_j) = sum_j 2 dV_ij/dbeta_ij q_ij

with ``V_ij`` the potential that the link's phase selects (:func:`baselines.potentials.
pair_force_coefficient`): gamma while DISPERSING (``t < t*_ij``), gamma + psi once CONFINED
(after ``t*_ij`` or ``t**_ij``), gamma + psi^h while NEW. The phase is the env's per-link memory,
read from the observation, so the controller itself is memoryless.

Defaults. The barrier psi is stiff near ``d1``: for one pair at ``beta ~ d1**2``,
``d beta / dt = -8 alpha (dpsi/dbeta) beta`` and ``dpsi/dbeta ~ 2 s_psi x / (A C d1**2)`` with
``x = beta/d1**2 - 1``, ``A = e (2 - e)``, ``C = e (2 + e)``, ``e = eta/d1``: the link relaxes at
the rate ``16 alpha s_psi / (A C d1**2)``, about ``625 alpha s_psi`` 1/s at ``eta = 0.08 d1``.
The env holds each action for ``dt = 0.05`` s (explicit Euler), which is stable only when that
rate times ``dt`` stays below 2, and without overshoot below 1; the stiffest mode of a triangular
lattice of such links is three times the pair's (eigenvalue 6 k against 2 k).
:data:`DEFAULT_PSI_SCALE` = 0.01 m^2/s gives a pair rate of 6.2 1/s (``rate * dt = 0.31``), so
even a full lattice stays below 1, while the barrier still diverges at ``d1 -+ eta``
(continuous-time confinement does not depend on the scale).
gamma has zero slope at ``d1**2``, so its scale sets the speed of the dispersion near ``d1``, but
it is unbounded as robots close in, and the env's direction-preserving saturation then lets the
sum of the forces, not their size, decide the direction: a very close pair's gamma can carry one
of its robots straight through a neighbour's barrier within one or two 1 cm steps (Case 2, which
starts with pairs 0.10 and 0.14 m apart, crossed ``d1 - eta`` at a gamma scale of 1 m^2/s).
:data:`DEFAULT_GAMMA_SCALE` = 0.3 m^2/s keeps every confined link of the paper's cases inside its
barrier (closest approach 0.921 m in Case 2) while a pair first seen at ``0.5 d1`` still reaches
``d1 - switch_tol`` in 3.7 s (74 steps).

Known limit of the sampled loop: where dispersion is geometrically frustrated (e.g. four mutually
linked robots, which cannot all sit at ``d1``), gamma holds confined links pressed against psi's
barrier, where psi's curvature is unbounded; the zero-order hold then oscillates with period two
instead of resting at the continuous-time equilibrium.
"""

from __future__ import annotations

import numpy as np

from baselines.potentials import pair_force_coefficient
from baselines.protocol import (
    NeighbourView,
    ObservationController,
    positive,
    read_neighbours,
    register,
)
from swarm_env.config import EnvConfig
from swarm_env.observations import ObservationLayout

DEFAULT_ALPHA: float = 1.0
"""alpha of eq. (5.2): weight of u1 (dimensionless)."""
DEFAULT_GAMMA_SCALE: float = 0.3
"""Gain of gamma (m^2/s) of every controller built on u1 (``dispersion``, ``sequential``,
``sequential-variable``, ``extended``); see the module docstring for why it is not larger. Not
:data:`baselines.potentials.UNIT_SCALE`, the potentials' normalised form, which no controller
uses."""
DEFAULT_PSI_SCALE: float = 0.01
"""Gain of psi and psi^h (m^2/s) of every controller built on u1; see the module docstring for
why it is small (and :data:`DEFAULT_GAMMA_SCALE` for what it is not)."""
MIN_BETA: float = 1.0e-12
"""Floor on squared link lengths (m^2): coincident robots have no repulsion direction, and the
floor keeps gamma's slope finite so the force there is exactly zero instead of NaN."""


def dispersion_velocity(
    view: NeighbourView, d1: float, eta: float, gamma_scale: float, psi_scale: float
) -> np.ndarray:
    """u_i1 of eq. (3.2) for every robot.

    Args:
        view: decoded observations (:func:`baselines.protocol.read_neighbours`; any kind).
        d1: dispersion radius (m).
        eta: confinement half-width (m).
        gamma_scale: gain of gamma (m^2/s).
        psi_scale: gain of psi and psi^h (m^2/s).

    Returns:
        (N, 2) velocities (m/s).
    """
    beta = np.maximum(np.einsum("nkd,nkd->nk", view.nbr_rel, view.nbr_rel), MIN_BETA)
    coeff = pair_force_coefficient(beta, view.nbr_phase, d1, eta, gamma_scale, psi_scale)
    return 2.0 * np.einsum("nk,nkd->nd", coeff, view.nbr_rel)


@register("dispersion")
class DispersionController(ObservationController):
    """Dispersion only: ``u = alpha u1`` (eq. 3.2, Theorem 3.2).

    Args:
        layout: the env's observation layout.
        config: the env's configuration (``d1``, ``eta``, ``max_speed``).
        alpha: weight of u1 (dimensionless).
        gamma_scale: gain of gamma (m^2/s).
        psi_scale: gain of psi and psi^h (m^2/s).
    """

    def __init__(
        self,
        layout: ObservationLayout,
        config: EnvConfig,
        *,
        alpha: float = DEFAULT_ALPHA,
        gamma_scale: float = DEFAULT_GAMMA_SCALE,
        psi_scale: float = DEFAULT_PSI_SCALE,
    ) -> None:
        super().__init__(layout, config)
        self.alpha = positive("alpha", alpha)
        self.gamma_scale = positive("gamma_scale", gamma_scale)
        self.psi_scale = positive("psi_scale", psi_scale)

    def u1(self, view: NeighbourView) -> np.ndarray:
        """``u1`` (m/s) without the weight alpha."""
        c = self.config
        return dispersion_velocity(view, c.d1, c.eta, self.gamma_scale, self.psi_scale)

    def velocities(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) velocities (m/s): ``alpha u1``, the dispersion term alone."""
        return self.alpha * self.u1(read_neighbours(self.layout, obs))

    def params(self) -> dict[str, float]:
        """``alpha`` and the potentials' scales (for reports)."""
        return {"alpha": self.alpha, "gamma_scale": self.gamma_scale, "psi_scale": self.psi_scale}

