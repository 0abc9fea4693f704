"""The reward: potential-based shaping of a formation value whose best formation is the lattice.

The team's value of a formation is ``Phi(s) = sum_i phi_i(s)`` with per-robot potentials
(:data:`POTENTIAL_TERMS`, weights in :class:`swarm_env.config.RewardConfig`):

* ``band_links``: half of each in-band link, +1 per link (d1 - eta, d1 + eta) for the team, so
  that Phi rises with the compactness score band_links / a(N);
* ``spacing``: finite forms of the paper's gamma and psi (Section 3.1, eq. 8.1): minus
  ((|q_ij| - d1) / eta)^2 per link shorter than d1 and per protected link longer than d1, half
  to each end. It prices squeezing, and stretching a link that must not be lost;
* ``angle``: minus (g - pi/3)^2 over the gaps g between angularly adjacent robot neighbours of
  each robot, the widest gap faded out between 2 pi / 3 and pi (from pi on it is the outside
  of the formation). It is the paper's
  V_c (eq. 5.3) restricted to adjacent pairs: over all pairs, V_c would still prefer the square
  and the chain.

In ``"shaped"`` mode each robot earns ``phi_i(s') - phi_i(s)`` per step (Ng, Harada and Russell
1999: the optimal policies are unchanged and the undiscounted return is Phi(final) - Phi(start));
in ``"state"`` mode it earns ``phi_i(s')``. Two event terms are added in both modes: minus
``links_lost`` per protected link lost (half to each end) and minus ``effort * ||a||^2``. Every
term is blended with its team mean by ``team_ratio``; the blend keeps the team sum. The
derivation and the measured ranking are in ``docs/reward.md``.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from swarm_env.config import RewardConfig
from swarm_env.geometry import TARGET_ANGLE, NeighborTable
from swarm_env.metrics import Band

CONFIG_CACHE_SIZE: int = 64
"""Reward configurations whose weight vectors are kept (reading them every step costs more than
a term at small N)."""
POTENTIAL_TERMS: tuple[str, ...] = ("band_links", "spacing", "angle")
"""Terms of the formation value Phi, in the order of the potential array's first axis."""
EVENT_TERMS: tuple[str, ...] = ("links_lost", "effort")
"""Terms paid per step whatever the mode."""
TERM_NAMES: tuple[str, ...] = POTENTIAL_TERMS + EVENT_TERMS
"""Every reward term, in reporting order (``infos[agent]["reward/<term>"]``)."""
HALF: float = 0.5
"""A link's share of each of its two ends."""
FULL_TURN: float = 2.0 * math.pi
OPEN_GAP: float = 2.0 * math.pi / 3.0
"""Largest-gap size (rad) up to which a robot's widest gap is charged in full: three neighbours
120° apart surround a robot. From there to pi the charge fades out (a smoothstep), and a widest
gap of pi or more (all neighbours in a half-plane: the formation's boundary) is not charged, so
the angle potential is continuous when a boundary robot moves inward."""


def band_links_potential(band: Band) -> np.ndarray:
    """(B, N) half the in-band links of each robot (+1 per link for the team)."""
    return HALF * band.link.sum(axis=-1)


def spacing_potential(
    table: NeighborTable, protected: np.ndarray, d1: float, eta: float
) -> np.ndarray:
    """(B, N) minus half of ((|q_ij| - d1) / eta)^2 over each robot's links, both ends paying.

    Every link pays when shorter than d1 (the dispersion potential gamma, Section 3.1); a
    protected link (:func:`swarm_env.links.protected`) also pays when longer, like psi, so that
    stretching it towards d2, where it would be lost, costs more the closer it gets. A NEW link
    pays nothing beyond d1: psi^h is flat there and the link may come and go.
    """
    dev = (np.sqrt(table.beta) - d1) / eta
    charged = table.robot & ((dev < 0.0) | protected)
    return -HALF * np.where(charged, dev * dev, 0.0).sum(axis=-1)


def _fade(gap: np.ndarray) -> np.ndarray:
    """1 up to :data:`OPEN_GAP`, a smoothstep down to 0 at pi, 0 beyond."""
    x = np.clip((gap - OPEN_GAP) / (math.pi - OPEN_GAP), 0.0, 1.0)
    return 1.0 - x * x * (3.0 - 2.0 * x)


def adjacent_gaps(table: NeighborTable) -> tuple[np.ndarray, np.ndarray]:
    """Angles between angularly adjacent robot neighbours of each robot, and their charge.

    Returns:
        ``gaps`` (B, N, K) in [0, 2 pi] (rad) and ``weight`` (B, N, K) in [0, 1]: 1 for every gap
        of a robot with at least two robot neighbours except its widest, which is weighted by
        :func:`_fade` (0 once it is >= pi: the outside of the formation); 0 for empty entries.
        A robot with two neighbours is charged exactly on the paper's inter-agent angle |theta|.
    """
    robot = table.robot
    k = robot.shape[-1]
    bearing = np.where(robot, np.arctan2(table.rel[..., 1], table.rel[..., 0]), np.inf)
    bearing = np.sort(bearing, axis=-1)  # the robots' bearings first, ascending
    m = robot.sum(axis=-1, keepdims=True)
    slot = np.arange(k)
    wraps = slot + 1 >= m
    nxt = np.take_along_axis(bearing, np.where(wraps, 0, slot + 1), axis=-1)
    valid = (slot < m) & (m >= 2)
    gaps = np.where(valid, nxt - np.where(valid, bearing, 0.0) + wraps * FULL_TURN, 0.0)
    widest = slot == np.argmax(gaps, axis=-1)[..., None]
    weight = np.where(widest, _fade(gaps), 1.0)
    return gaps, np.where(valid, weight, 0.0)


def angle_potential(table: NeighborTable) -> np.ndarray:
    """(B, N) minus the weighted (g - pi/3)^2 over each robot's adjacent gaps (rad^2)."""
    gaps, weight = adjacent_gaps(table)
    err = gaps - TARGET_ANGLE
    return -(weight * err * err).sum(axis=-1)


def potentials(
    table: NeighborTable, band: Band, protected: np.ndarray, d1: float, eta: float
) -> np.ndarray:
    """(B, T, N) raw per-robot potentials of :data:`POTENTIAL_TERMS` (unweighted).

    Args:
        table: neighbour tables.
        band: the in-band links (:func:`swarm_env.metrics.band_of`).
        protected: (B, N, K) bool, the slot's link is protected.
        d1: dispersion radius (m).
        eta: confinement half-width (m).
    """
    return np.stack(
        [
            band_links_potential(band),
            spacing_potential(table, protected, d1, eta),
            angle_potential(table),
        ],
        axis=1,
    )


def links_lost_term(protected_lost_per_robot: np.ndarray) -> np.ndarray:
    """(B, N) minus half the protected links each robot lost this step."""
    return -HALF * protected_lost_per_robot


def connectivity_lost_term(events: np.ndarray, n_agents: int) -> np.ndarray:
    """(B, N) minus each step's connectivity-loss events (:func:`swarm_env.components.cut_events`),
    split evenly over the N robots (``EnvConfig.protect="connectivity"``).

    A cut is the network's, not one link's: which robot could have kept it is not known to any of
    them, so the team shares it, and the team pays one unit per event as it pays one per
    protected link lost under ``protect="links"``.
    """
    return -np.asarray(events, float)[:, None] * np.full(n_agents, 1.0 / n_agents)


def effort_term(actions: np.ndarray) -> np.ndarray:
    """(B, N) minus ||a||^2 of each robot's normalised action."""
    return -np.einsum("...k,...k->...", actions, actions)


def blend(values: np.ndarray, team_ratio: float) -> np.ndarray:
    """Blend per-robot values (..., N) with their team mean."""
    # np.mean's own arithmetic (sum, then divide by the count) without its Python wrapper.
    mean = np.add.reduce(values, axis=-1, keepdims=True) / values.shape[-1]
    return (1.0 - team_ratio) * values + team_ratio * mean


@lru_cache(maxsize=CONFIG_CACHE_SIZE)
def weights(reward: RewardConfig) -> np.ndarray:
    """(T,) read-only weights of :data:`TERM_NAMES`, built once per configuration."""
    out = np.array([getattr(reward, name) for name in TERM_NAMES], float)
    out.flags.writeable = False
    return out


def formation_value(
    reward: RewardConfig, potential: np.ndarray, links_lost_total: np.ndarray
) -> np.ndarray:
    """(B,) the team's value of the current formation under ``reward``.

    Shaped mode: the potential Phi (its weighted potentials plus minus ``links_lost`` per
    protected link lost since reset), so that a shaped episode's undiscounted return is
    Phi(final) - Phi(start) less the effort spent. State mode: what the team earns per step at
    rest there (the weighted potentials).
    """
    w = weights(reward)[: len(POTENTIAL_TERMS)]
    value = np.einsum("t,btn->b", w, potential)
    if reward.mode == "shaped":
        value = value - reward.links_lost * np.asarray(links_lost_total, float)
    return value


def compute_rewards(
    reward: RewardConfig,
    *,
    potential_before: np.ndarray,
    potential_after: np.ndarray,
    protected_lost_per_robot: np.ndarray,
    actions: np.ndarray,
    connectivity_lost: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per-robot rewards of one step and their weighted, blended terms.

    Args:
        reward: weights and mode.
        potential_before: (B, T, N) :func:`potentials` before the step.
        potential_after: (B, T, N) after it.
        protected_lost_per_robot: (B, N) protected links each robot lost in the step.
        actions: (B, N, 2) normalised actions applied.
        connectivity_lost: (B,) connectivity-loss events of the step under
            ``protect="connectivity"``: the ``links_lost`` term then charges these
            (:func:`connectivity_lost_term`) instead of the protected links; None (the default,
            ``protect="links"``) charges the protected links.

    Returns:
        ``total`` (B, N) and ``terms`` name -> (B, N) weighted, blended contribution.
    """
    if reward.mode == "shaped":
        earned = potential_after - potential_before
    else:
        earned = potential_after
    loss = (
        links_lost_term(protected_lost_per_robot)
        if connectivity_lost is None
        else connectivity_lost_term(connectivity_lost, actions.shape[1])
    )
    events = np.stack([loss, effort_term(actions)], axis=1)
    raw = np.concatenate([earned, events], axis=1)
    stacked = weights(reward)[None, :, None] * blend(raw, reward.team_ratio)
    terms = {name: stacked[:, t] for t, name in enumerate(TERM_NAMES)}
    return stacked.sum(axis=1), terms
