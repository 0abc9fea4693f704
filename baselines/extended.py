"""Beyond the paper: an extended compactness law for swarms larger than the theory's N = 4.

Off by default (registry name ``extended``), and kept apart from the faithful controller. Two
changes to u2 of eq. (4.2); dispersion u1 and the sequential gating are unchanged
(:mod:`baselines.sequential`):

1. Angular adjacency. A triplet ``(i, j, k)`` acts only when ``i`` and ``k`` are consecutive
   around ``j`` among ``j``'s robot neighbours and the empty sector between them is less than
   pi: ``k`` is the CCW-next neighbour of ``i`` with ``0 < theta_ijk`` or the CW-next one with
   ``theta_ijk < 0``. The faithful law pulls every pair of ``j``'s neighbours to pi/3, so for
   more than two neighbours the pairs across an occupied sector (e.g. at 120 degrees inside a
   hexagon) fight the pairs that are already triangles, and the pair across a boundary robot's
   reflex outer sector is pushed through its other neighbours.
2. Reaction on the central agent. ``j`` moves by minus the sum of the forces its active
   triplets put on their ends, so every triplet's forces sum to zero. Dispersion forces are
   pairwise antisymmetric too, so the sum of all velocities vanishes and the swarm's centroid
   does not drift (the faithful law's unbalanced formations translate forever).

Each robot still acts on its own observation only: as an end agent ``i`` it reads ``j``'s
neighbourhood from the ``hop_*`` fields (``hop_theta`` gives every neighbour's angle about ``j``
from ``q_ji``); as a central agent ``j`` it reads its own slots (``nbr_rel_pos`` angles, the
phases ``nbr_phase`` and ``nbr_pair_phase``). Both views select the same ordered slot pairs and the
same gates: link ``j-i`` and ``j-k`` CONFINED, ``i-k`` not CONFINED.
"""

from __future__ import annotations

import numpy as np

from baselines.compactness import ConstantGain, Gain, VariableGain, chi, compactness_velocity
from baselines.protocol import ObsView, read_view, register
from baselines.sequential import SequentialController, sequential_gate
from swarm_env.config import EnvConfig
from swarm_env.geometry import rot_cw
from swarm_env.links import CONFINED
from swarm_env.observations import ObservationLayout


def adjacent(theta: np.ndarray, candidate: np.ndarray) -> np.ndarray:
    """Which candidates are the CCW-next or CW-next neighbour, with an empty sector below pi.

    Args:
        theta: (..., M) signed angles (rad, in (-pi, pi]) from a reference neighbour to each
            candidate, about the central agent.
        candidate: (..., M) bool, entry is another robot neighbour of the central agent.

    Returns:
        (..., M) bool: the candidate with the smallest positive angle, and the one with the
        largest negative angle (ties: all of them).
    """
    pos = candidate & (theta > 0.0)
    neg = candidate & (theta < 0.0)
    ccw = np.where(pos, theta, np.inf).min(axis=-1, keepdims=True)
    cw = np.where(neg, theta, -np.inf).max(axis=-1, keepdims=True)
    return (pos & (theta == ccw)) | (neg & (theta == cw))


def end_gate(view: ObsView) -> np.ndarray:
    """(N, K, K) bool: triplets ``(i, j = slot s, k = j's slot t)`` acting on this robot as end."""
    return sequential_gate(view) & adjacent(view.hop_theta, view.hop_robot)


def centre_triplets(view: ObsView) -> tuple[np.ndarray, np.ndarray]:
    """The central agent's own view of its active adjacent triplets.

    Returns:
        ``theta`` (N, K, K): signed angle at this robot from slot s to slot t (rad), and
        ``active`` (N, K, K) bool: ordered slot pair (s, t) is an active triplet ``(s, j, t)``.
    """
    rel = view.nbr_rel
    a, b = rel[:, :, None, :], rel[:, None, :, :]
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    theta = np.arctan2(cross, np.einsum("nstd,nstd->nst", *np.broadcast_arrays(a, b)))
    k = rel.shape[1]
    candidate = view.nbr_robot[:, :, None] & view.nbr_robot[:, None, :] & ~np.eye(k, dtype=bool)
    confined = view.nbr_phase == CONFINED
    active = (
        adjacent(theta, candidate)
        & confined[:, :, None]
        & confined[:, None, :]
        & (view.pair_phase != CONFINED)
    )
    return theta, active


def reaction_velocity(
    view: ObsView, gain: Gain, triplets: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """(N, 2) minus the sum of the u2 forces (m/s, unweighted) this robot's triplets exert.

    ``triplets`` is ``(theta, active)`` as :func:`centre_triplets` returns it (computed here when
    None), for a caller that acts on a subset of them.
    """
    theta, active = centre_triplets(view) if triplets is None else triplets
    c = np.where(active, chi(theta, gain), 0.0)
    # The force on end s is -chi R_ot q_js with q_js = nbr_rel[s] seen from the centre.
    on_ends = -np.einsum("ns,nsd->nd", c.sum(axis=-1), rot_cw(view.nbr_rel))
    return -on_ends


@register("extended")
class ExtendedController(SequentialController):
    """``u = alpha u1 + lambda (u2_adjacent + reaction)`` (module docstring); beyond the paper.

    Args:
        layout: the env's observation layout.
        config: the env's configuration.
        width: ``None`` for the constant gain (default), else the decay width (rad) of the
            variable gain of :class:`baselines.compactness.VariableGain`.
        **kwargs: as :class:`baselines.sequential.SequentialController`.
    """

    def __init__(
        self,
        layout: ObservationLayout,
        config: EnvConfig,
        *,
        width: float | None = None,
        **kwargs: float,
    ) -> None:
        self._width = width
        super().__init__(layout, config, **kwargs)

    def _make_gain(self, gain: float) -> Gain:
        return ConstantGain(gain) if self._width is None else VariableGain(gain, self._width)

    def gate(self, view: ObsView) -> np.ndarray:
        """Per-triplet weight of ``u2``: the chain-end gate (:func:`end_gate`)."""
        return end_gate(view)

    def u2(self, view: ObsView) -> np.ndarray:
        """``u2`` (m/s) without the weight lambda: the chain ends' term plus the reaction."""
        ends = compactness_velocity(view.nbr_rel, view.hop_theta, self.gate(view), self.gain)
        return ends + reaction_velocity(view, self.gain)

    def velocities(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) velocities (m/s): ``alpha u1 + lambda u2``."""
        view = read_view(self.layout, obs)
        return self.alpha * self.u1(view) + self.lam * self.u2(view)
