"""Beyond the paper: a compactness controller for any N, built on the paper's potentials.

Registry name ``lattice``; off by default and kept apart from the faithful controller
(``sequential`` stays exactly eq. 5.2). It acts on the two-hop observation only, like every
scripted controller (:mod:`baselines.protocol`). The paper's theory stops at N = 4; this law keeps
its structure -- a dispersion part built on gamma and psi (eq. 3.2) weighted by alpha, and an
angle part toward pi/3 (eq. 4.2) weighted by lambda << alpha -- and changes four things, each
aimed at one way the faithful and the ``extended`` laws jam beyond N = 4.

Per robot ``i``, with ``q_ij = q_j - q_i`` over its robot neighbour slots ``j``:

    v_i = S_i D_i [ alpha sum_j 2 c_ij q_ij + lambda (u_i2^adj + r_i) ]

1. Pair coefficient ``c_ij`` by the link's phase (compare :func:`baselines.potentials.
   pair_force_coefficient`, eq. 3.2):

   * DISPERSING (``t < t*_ij``): ``dgamma/dbeta``, its pair speed ``2 |c| |q_ij|`` capped at
     ``gamma_speed``. gamma is unbounded as robots close in; uncapped, a frustrated pair (one that
     cannot reach ``d1`` without breaking a confined link, e.g. inside four mutually linked
     robots) saturates both robots at full speed against psi's barrier and chatters. Capped, the
     barrier (unbounded) always wins and the pair rests.
   * CONFINED (after ``t*_ij`` / ``t**_ij``): ``dgamma/dbeta + dpsi/dbeta`` as in eq. (3.2), so
     every confined link keeps psi's barrier ``(d1 - eta, d1 + eta)``: Theorem 3.2's guarantee.
   * NEW: ``dgamma/dbeta + k_new (beta - d1**2) / d1**2`` for ``beta > d1**2``: a lattice-seeking
     spring to ``d1`` over all of ``(d1, d2]``. psi^h is constant beyond ``d1 + eta`` (Section
     3.1), so under eq. (3.2) a new link that appears in ``(d1 + eta, d2]`` is parked there
     (claim 2's seed 8); the spring pulls it to ``d1 + switch_tol``, where the env hands it to
     psi (``t**_ij``). At the hand-over the spring's coefficient, ``k_new ((1 + tol)**2 - 1)``,
     is of the order of psi's (0.020 vs 0.035 1/s at the defaults).

2. Angle term between angularly adjacent neighbours, with reaction (:mod:`baselines.extended`):
   a triplet ``(i, j, k)`` acts when ``i`` and ``k`` are consecutive around ``j`` (empty sector
   below pi), links ``j-i`` and ``j-k`` are CONFINED and ``i-k`` is not, with eq. (4.2)'s
   ``chi = K (theta - sign(theta) pi/3)``; the central agent takes minus the force on the ends,
   so the swarm's centroid does not drift. When the nearer of an end's two adjacent triplets
   about a centre is closing (below ``chi``'s peak ``pi/3 + width``, 84 degrees) and the farther
   is beyond :func:`far_side_max` (65.4 degrees at the defaults: up to it both triangles can be
   in the band at once), only the nearer acts. Pulled both ways, an end in a sector of about pi
   rests where ``chi`` balances (measured: 70.6 and 108.4 degrees), one spoke short of a
   triangle; pulled to the nearer side alone it closes it. Wider on both sides, both act as
   before: their pulls nearly cancel, which keeps a wide sector from deciding a rhombus's
   diagonal against a closing one.

3. ``D_i``, the damping of the sampled loop: ``D_i = 1 / max(1, 2 dt H_i)`` with
   ``H_i = sum_j |d(2 c_ij r_ij)/dr_ij|``, the radial stiffness of robot ``i``'s links. The env
   integrates with explicit Euler at ``dt``; near psi's barriers the stiffness is unbounded and the
   plain gradient step overshoots (the period-two chatter of :mod:`baselines.dispersion`'s
   "known limit"). Dividing by the Jacobi diagonal makes the step matrix ``dt D H`` of every
   Laplacian-like link system have eigenvalues in ``[0, 1]`` (Gershgorin, counting both ends of
   each link): no overshoot, no chatter. Where the stiffness is below ``1 / (2 dt)`` (10 1/s at
   the default ``dt``; a confined link near ``d1`` has 6.2) the law is the unscaled gradient.

4. ``S_i``, the barrier safeguard: the step ``dt min(|v_i|, max_speed)`` is scaled down to at most
   ``(1 - safety) m_i / 2``, with ``m_i`` the smallest margin of robot ``i``'s protected-by-phase
   links: a CONFINED link's distance to the nearer barrier ``d1 -+ eta``, a DISPERSING link's
   distance to ``d2``. Each end of a link then moves by less than half its margin, so by the
   triangle inequality no CONFINED link crosses psi's barrier and no DISPERSING link leaves
   ``d2`` in one step, whatever the other end does: Theorem 3.2's margin kept by construction in
   the sampled loop, not only in continuous time, for every link both ends hold in their tables.
   A robot with more than ``max_neighbors`` nodes in range drops the farthest from its table, and
   a confined link dropped that way is unguarded at that end (measured once in the unguarded
   held-out runs, N = 50: see ``docs/beyond_the_paper.md``); the env's barrier guard
   (``EnvConfig.barrier_guard``, on in the held-out runs) reads both ends' link memory and
   closes that hole in the integration. (A link held since reset but first seen NEW,
   beyond ``d1 + switch_tol``, is not visible as protected in the two-hop observation; the only
   such link in the paper, Case 2's A2-A3 at 1.044 m, is CONFINED two steps in.)

5. Closing the network round a failed robot (``EnvConfig.failure_rate > 0`` only): a failed
   robot stops and stays in the world, sensed by its neighbours, and sends no one-hop report,
   so its slot reads a robot with an empty report (:func:`baselines.protocol.
   silent_neighbours`). The working robots' network leaves it out, so a failed robot that joined
   two parts of the swarm cuts it in two. Its working neighbours treat the link as
   :data:`FAILED`: no psi, no angle triplets, and a spring ``k_failed (beta / rho**2 - 1)`` to
   the gather distance ``rho = gather d1`` (:data:`DEFAULT_FAILED_GATHER`), under half the
   smallest reach, so that the robots gathered round a failed one all see each other and the
   network closes again round it. The spring pushes back below rho (no collision with the
   static robot), and the safeguard keeps the link inside its reach (margin to the reach, as a
   DISPERSING link's) and every other link as before.

Reach: with per-robot radii (``EnvConfig.d2_spread > 0``) the observation carries each link's
reach ``min(r_i, r_j)`` (``nbr_reach``), and the margins to ``d2`` above are margins to it
(:func:`baselines.protocol.decode_reach`; ``d2`` itself without the field).

Finally a deadband: a robot whose velocity is below ``deadband`` (m/s) stays still, so residual
forces below the loop's convergence threshold do not keep a settled formation creeping.

Defaults (:data:`DEFAULT_K_NEW`, :data:`DEFAULT_GAMMA_SPEED`, ...) were chosen on the tuning
seeds recorded in ``docs/beyond_the_paper.md`` and scored on disjoint held-out seeds there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from baselines.compactness import (
    STAR_ANGLE,
    ConstantGain,
    Gain,
    VariableGain,
    compactness_velocity,
)
from baselines.dispersion import (
    DEFAULT_ALPHA,
    DEFAULT_GAMMA_SCALE,
    DEFAULT_PSI_SCALE,
    MIN_BETA,
)
from baselines.extended import adjacent, centre_triplets, reaction_velocity
from baselines.potentials import dgamma_dbeta, dpsi_dbeta
from baselines.protocol import (
    ObservationController,
    ObsView,
    decode_reach,
    positive,
    read_view,
    register,
    silent_neighbours,
)
from baselines.sequential import DEFAULT_LAMBDA, sequential_gate
from swarm_env.config import EnvConfig
from swarm_env.geometry import TARGET_ANGLE
from swarm_env.links import CONFINED, DISPERSING, NEW
from swarm_env.observations import ObservationLayout

DEFAULT_K_NEW: float = 0.5
"""Spring coefficient of a NEW link beyond ``d1`` (1/s per unit of ``beta / d1**2 - 1``)."""
DEFAULT_K_DISPERSING: float = 0.2
"""Outward spring of a DISPERSING link below ``d1`` (1/s per unit of ``1 - beta / d1**2``)."""
DEFAULT_GAMMA_SPEED: float = 0.1
"""Cap (m/s) on the pair speed ``2 |dgamma/dbeta| |q_ij|`` of a DISPERSING link."""
DEFAULT_GAIN_AT_TARGET: float = 3.0
"""K(pi/3) of the angle term's variable gain (1/(s rad)): the closing rate of a nearly closed
triangle is ``2 lambda K(pi/3) = 0.3`` 1/s, 20 times slower than a confined link relaxes."""
DEFAULT_WIDTH: float = math.radians(24.0)
"""Decay width w of the variable gain (rad), below the pi/3 that Theorem 4.4 needs; with it
``chi = K (theta - pi/3)`` peaks at ``pi/3 + w = 84`` degrees, so a robot alone in a sector of pi
between two neighbours (90 degrees each side) is pulled to the nearer one instead of resting."""
DEFAULT_SAFETY: float = 0.1
"""Fraction of each link's half margin the safeguard keeps in reserve (dimensionless)."""
DEFAULT_DEADBAND: float = 2.0e-4
"""Speed (m/s) below which a robot does not move; below the env's ``convergence_speed``."""
FAILED: int = -2
"""The controller's own phase code (not an env phase) of a link to a failed robot (item 5)."""
DEFAULT_FAILED_GATHER: float = 0.45
"""Distance to a failed neighbour that its working neighbours gather to, as a fraction of d1:
under half the smallest reach a draw of ``d2_spread`` <= 0.1 gives (0.99 m), so every robot
gathered round one failed robot is within reach of every other (item 5)."""
DEFAULT_K_FAILED: float = 0.1
"""Spring (1/s per unit of ``beta / rho**2 - 1``) pulling a robot to the gather distance rho of
a failed neighbour: 0.8 m/s (saturated) at d1, 9 cm/s at 0.6 m."""
STIFFNESS_STEP: float = 1.0e-6
"""Relative step of the central difference that measures ``dc/dbeta`` (dimensionless)."""


def pair_coefficient(
    beta: np.ndarray,
    phase: np.ndarray,
    *,
    d1: float,
    eta: float,
    gamma_scale: float,
    psi_scale: float,
    k_new: float,
    k_dispersing: float,
    gamma_speed: float,
) -> np.ndarray:
    """``c_ij`` (1/s) of item 1 of the module docstring, elementwise; 0 where ``phase`` is NONE."""
    b = np.maximum(beta, MIN_BETA)
    g = dgamma_dbeta(b, d1, gamma_scale)
    # Pair speed 2 |c| r capped: |c| <= gamma_speed / (2 r).
    g_dispersing = np.maximum(g, -gamma_speed / (2.0 * np.sqrt(b)))
    psi = dpsi_dbeta(b, d1, eta, psi_scale)
    # The lattice spring acts on every link inside (d1 - eta, d2]: outward below d1, inward above.
    x = b / d1**2 - 1.0
    spring = np.where(b > (d1 - eta) ** 2, k_new * x, 0.0)
    push = k_dispersing * np.minimum(x, 0.0)
    return np.select(
        [phase == DISPERSING, phase == CONFINED, phase == NEW],
        [g_dispersing + push, g + psi + spring, g + spring],
        0.0,
    )


def coefficient_and_stiffness(
    coefficient: Callable[[np.ndarray, np.ndarray], np.ndarray],
    beta: np.ndarray,
    phase: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``c`` (1/s) of ``coefficient(beta, phase)`` and the radial stiffness
    ``|d(2 c r)/dr|`` (1/s) of its pair force (item 3), by a central difference in beta."""
    c = coefficient(beta, phase)
    h = STIFFNESS_STEP * beta
    dc = (coefficient(beta + h, phase) - coefficient(beta - h, phase)) / (2 * h)
    # d(2 c r)/dr = 2 c + 2 r dc/dbeta 2 r.
    return c, np.abs(2.0 * c + 4.0 * beta * dc)


def lattice_gate(view: ObsView) -> np.ndarray:
    """(N, K, K) bool: adjacent triplets acting on this robot as their end (item 2)."""
    return sequential_gate(view) & adjacent(view.hop_theta, view.hop_robot)


def far_side_max(d1: float, eta: float) -> float:
    """Largest angle (rad) at a centre between two spokes of length d1 whose ends are closer
    than ``d1 + eta``: ``2 asin((d1 + eta) / (2 d1))``, 65.4 degrees at the defaults."""
    return 2.0 * math.asin(min(1.0, (d1 + eta) / (2.0 * d1)))


def nearer_side(
    abs_theta: np.ndarray, active: np.ndarray, far: float, near: float
) -> np.ndarray:
    """``active`` less the farther of an end's two adjacent triplets about one centre when the
    nearer is closing (within ``near``) and the farther is beyond ``far`` (item 2).

    Args:
        abs_theta: (..., M) |angle| (rad) at the centre from the end to each candidate.
        active: (..., M) bool, the candidate's triplet acts.
        far: angle (rad) up to which both sides act (:func:`far_side_max`).
        near: angle (rad) up to which the nearer side is closing: the peak of ``chi``,
            ``pi/3 + width``; wider on both sides, both act and the wide pulls balance.
    """
    a = np.where(active, abs_theta, np.inf)
    nearest = a.min(axis=-1, keepdims=True)
    return active & ((a <= nearest) | (a <= far) | (nearest > near))


@register("lattice")
class LatticeController(ObservationController):
    """Compactness at any N (module docstring); beyond the paper.

    Args:
        layout: the env's observation layout (two-hop kind).
        config: the env's configuration.
        alpha: weight of the pair part (dimensionless).
        lam: weight lambda of the angle part (dimensionless), ``alpha >> lam``.
        gain: angle gain K(pi/3) (1/(s rad)).
        width: the variable gain's decay width (rad); ``None`` for the constant gain ``gain``.
        gamma_scale: gain of gamma (m^2/s).
        psi_scale: gain of psi (m^2/s).
        k_new: NEW-link spring (1/s).
        gamma_speed: cap on a dispersing pair's speed (m/s).
        safety: reserve fraction of the barrier safeguard, in [0, 1).
        deadband: speed below which a robot stays still (m/s), ``>= 0``.
        safeguard: apply the barrier safeguard ``S_i`` (item 4).
        damping: apply the stiffness damping ``D_i`` (item 3).
        one_side: an end whose nearer adjacent triplet about a centre is closing drops the
            farther one beyond :func:`far_side_max` (item 2).
        close_failed: gather round failed neighbours (item 5); acts only under
            ``failure_rate > 0``.
        gather: gather distance to a failed neighbour, a fraction of d1 in (0, 1).
        k_failed: spring to the gather distance (1/s).
    """

    needs_two_hop = True

    def __init__(
        self,
        layout: ObservationLayout,
        config: EnvConfig,
        *,
        alpha: float = DEFAULT_ALPHA,
        lam: float = DEFAULT_LAMBDA,
        gain: float = DEFAULT_GAIN_AT_TARGET,
        width: float | None = DEFAULT_WIDTH,
        gamma_scale: float = DEFAULT_GAMMA_SCALE,
        psi_scale: float = DEFAULT_PSI_SCALE,
        k_new: float = DEFAULT_K_NEW,
        k_dispersing: float = DEFAULT_K_DISPERSING,
        gamma_speed: float = DEFAULT_GAMMA_SPEED,
        safety: float = DEFAULT_SAFETY,
        deadband: float = DEFAULT_DEADBAND,
        safeguard: bool = True,
        damping: bool = True,
        one_side: bool = True,
        close_failed: bool = True,
        gather: float = DEFAULT_FAILED_GATHER,
        k_failed: float = DEFAULT_K_FAILED,
    ) -> None:
        super().__init__(layout, config)
        self.alpha = positive("alpha", alpha)
        self.lam = positive("lam", lam)
        gain = positive("gain", gain)
        if width is None:
            self.gain: Gain = ConstantGain(gain)
        else:
            # VariableGain is parametrised by its value at 2 pi/3 (baselines.compactness).
            at_star = gain * math.exp(-(STAR_ANGLE - TARGET_ANGLE) / positive("width", width))
            self.gain = VariableGain(at_star, width)
        self.gamma_scale = positive("gamma_scale", gamma_scale)
        self.psi_scale = positive("psi_scale", psi_scale)
        self.k_new = positive("k_new", k_new)
        self.k_dispersing = positive("k_dispersing", k_dispersing)
        self.gamma_speed = positive("gamma_speed", gamma_speed)
        if not 0.0 <= safety < 1.0:
            raise ValueError(f"safety must lie in [0, 1), got {safety!r}")
        if not deadband >= 0.0:
            raise ValueError(f"deadband must be >= 0 m/s, got {deadband!r}")
        self.safety = float(safety)
        self.deadband = float(deadband)
        self.safeguard = bool(safeguard)
        self.damping = bool(damping)
        self.one_side = bool(one_side)
        self.close_failed = bool(close_failed)
        self.gather = positive("gather", gather)
        if not self.gather < 1.0:
            raise ValueError(f"gather must lie in (0, 1) (a fraction of d1), got {gather!r}")
        self.k_failed = positive("k_failed", k_failed)
        # chi = K (theta - pi/3) with K decaying over ``width`` peaks at pi/3 + width.
        self.closing = TARGET_ANGLE + (DEFAULT_WIDTH if width is None else float(width))

    def _coefficient(self, beta: np.ndarray, phase: np.ndarray) -> np.ndarray:
        c = self.config
        rho_sq = (self.gather * c.d1) ** 2
        # To a failed neighbour: a spring to rho both ways (item 5).
        to_failed = self.k_failed * (np.maximum(beta, MIN_BETA) / rho_sq - 1.0)
        return np.where(phase == FAILED, to_failed, self._law_coefficient(beta, phase))

    def _law_coefficient(self, beta: np.ndarray, phase: np.ndarray) -> np.ndarray:
        c = self.config
        return pair_coefficient(
            beta,
            phase,
            d1=c.d1,
            eta=c.eta,
            gamma_scale=self.gamma_scale,
            psi_scale=self.psi_scale,
            k_new=self.k_new,
            k_dispersing=self.k_dispersing,
            gamma_speed=self.gamma_speed,
        )

    def pair_velocity(self, view: ObsView) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) unweighted pair part ``sum_j 2 c_ij q_ij`` (m/s) and (N,) stiffness H_i (1/s)."""
        rel, phase = view.nbr_rel, view.nbr_phase
        beta = np.maximum(np.einsum("nkd,nkd->nk", rel, rel), MIN_BETA)
        coeff, stiffness = coefficient_and_stiffness(self._coefficient, beta, phase)
        velocity = 2.0 * np.einsum("nk,nkd->nd", coeff, rel)
        counted = (phase > 0) | (phase == FAILED)
        return velocity, np.where(counted, stiffness, 0.0).sum(axis=-1)

    def angle_velocity(self, view: ObsView) -> np.ndarray:
        """(N, 2) unweighted angle part: adjacent triplets as ends, plus the centre's reaction."""
        gate = lattice_gate(view)
        theta, active = centre_triplets(view)
        if self.one_side:
            far = far_side_max(self.config.d1, self.config.eta)
            gate = nearer_side(np.abs(view.hop_theta), gate, far, self.closing)
            active = nearer_side(np.abs(theta), active, far, self.closing)
        ends = compactness_velocity(view.nbr_rel, view.hop_theta, gate, self.gain)
        # The centre takes minus the force on its ends, for the same triplets the ends act on.
        return ends + reaction_velocity(view, self.gain, (theta, active))

    def margins(self, view: ObsView, reach: np.ndarray | float | None = None) -> np.ndarray:
        """(N,) smallest margin (m) of each robot's CONFINED, DISPERSING and FAILED links (inf:
        none); ``reach`` is each slot's link reach (m), ``d2`` when None."""
        c = self.config
        reach = c.d2 if reach is None else reach
        r = np.linalg.norm(view.nbr_rel, axis=-1)
        confined = np.minimum(r - (c.d1 - c.eta), (c.d1 + c.eta) - r)
        to_reach = (view.nbr_phase == DISPERSING) | (view.nbr_phase == FAILED)
        margin = np.where(
            view.nbr_phase == CONFINED,
            confined,
            np.where(to_reach, reach - r, np.inf),
        )
        return margin.min(axis=-1, initial=np.inf)

    def read(self, obs: np.ndarray) -> tuple[ObsView, np.ndarray]:
        """The decoded two-hop view, links to failed neighbours marked :data:`FAILED` (item 5,
        under ``failure_rate > 0``), and (N, K) each slot's reach (m)."""
        view = read_view(self.layout, obs)
        if self.close_failed and self.config.failure_rate > 0:
            failed = silent_neighbours(self.layout, obs)
            view = replace(view, nbr_phase=np.where(failed, np.int8(FAILED), view.nbr_phase))
        return view, decode_reach(self.layout, obs, self.config)

    def velocities(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) velocities (m/s) from stacked two-hop observations."""
        return self.view_velocities(*self.read(obs))

    def view_velocities(
        self, view: ObsView, reach: np.ndarray | float | None = None
    ) -> np.ndarray:
        """(N, 2) velocities (m/s) of the decoded observation ``view`` (items 1-5); ``reach``
        is each slot's link reach (m), ``d2`` when None."""
        pair, stiffness = self.pair_velocity(view)
        v = self.alpha * pair + self.lam * self.angle_velocity(view)
        dt, vmax = self.config.dt, self.config.max_speed
        if self.damping:
            v = v / np.maximum(1.0, 2.0 * dt * self.alpha * stiffness)[:, None]
        speed = np.linalg.norm(v, axis=-1)
        if self.safeguard:
            # The env moves a robot by dt min(|v|, max_speed) (direction-preserving saturation):
            # cap that speed itself, so the saturation cannot undo the safeguard.
            allowed = (1.0 - self.safety) * np.maximum(self.margins(view, reach), 0.0) / (2.0 * dt)
            capped = np.minimum(np.minimum(speed, vmax), allowed)
            v = v * np.where(speed > capped, capped / np.maximum(speed, 1e-300), 1.0)[:, None]
            speed = np.minimum(speed, capped)
        return np.where((speed < self.deadband)[:, None], 0.0, v)

    def params(self) -> dict[str, object]:
        """The law's gains and scales (for reports)."""
        return {
            "alpha": self.alpha,
            "lam": self.lam,
            "gain": self.gain,
            "gamma_scale": self.gamma_scale,
            "psi_scale": self.psi_scale,
            "k_new": self.k_new,
            "k_dispersing": self.k_dispersing,
            "gamma_speed": self.gamma_speed,
            "safety": self.safety,
            "deadband": self.deadband,
            "safeguard": self.safeguard,
            "damping": self.damping,
            "one_side": self.one_side,
            "close_failed": self.close_failed,
            "gather": self.gather,
            "k_failed": self.k_failed,
        }
