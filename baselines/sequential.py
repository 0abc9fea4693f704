r"""The paper's sequential controller (eq. 5.2): ``u = alpha u1 + lambda u2``, ``alpha >> lambda``.

u1 is the dispersion law (:mod:`baselines.dispersion`, always on, with its per-link switching at
``t*_ij`` and ``t**_ij``); u2 is the compactness law (:mod:`baselines.compactness`) applied to the
END agent ``i`` of every triplet ``(i, j, k)``: ``j`` a robot neighbour of ``i`` (slot ``s``),
``k`` the t-th neighbour of ``j`` (the ``hop_*`` fields), a robot other than ``i``.

Gating, our reading of eq. (5.2) and of the pitfalls in the issue: a triplet acts from ``t*_ijk``,
when links ``j-i`` (``nbr_phase[s]``) and ``j-k`` (``hop_phase[s, t]``) are both CONFINED, and it
stays on until its third side ``i-k`` is itself CONFINED (``hop_my_phase[s, t]``), i.e. until the
triplet has become a confined Complete Triplet. Two literal readings fail: the paper's
``(i, k) in N^2_{j,d2} \ N^2_{j,d1}`` is empty on the theorems' own start set ``E(d1)`` (both
sides exactly ``d1``), and switching off as soon as ``i-k`` enters ``d2`` parks that side near
``d2``, beyond ``d1 + eta`` where psi^h (constant there) cannot pull it in. Keeping the force on
until ``i-k`` reaches ``d1 + switch_tol`` (the NEW -> CONFINED switch of ``t**_ik``) hands the
triangle over to psi on all three sides, whose common minimum is the equilateral triangle of side
``d1``.

Defaults (:data:`DEFAULT_LAMBDA`, with alpha = 1 and the dispersion scales of
:mod:`baselines.dispersion`): the angle of a three-robot chain closes at ``2 lambda K = 0.1`` 1/s,
60 times slower than a confined link relaxes (about 6.2 1/s), which is the time-scale separation
``alpha >> lambda`` asks for (the variable gain, largest at 60 degrees where ``K = e**2 K*``,
still leaves a factor 8); one triplet's speed ``lambda K |theta - pi/3| d1`` stays below
0.11 m/s (constant gain) and 0.08 m/s (variable gain, at most ``e K* w`` at 90 degrees), under
``max_speed``; and where a compactness force is balanced by the barriers (an unlinked triplet at
120 degrees inside a rhombus) the links give by about 1 cm (measured: sides 0.991 m, short
diagonal 1.010 m).
"""

from __future__ import annotations

import numpy as np

from baselines.compactness import (
    DEFAULT_GAIN,
    DEFAULT_WIDTH,
    ConstantGain,
    Gain,
    VariableGain,
    compactness_velocity,
)
from baselines.dispersion import (
    DEFAULT_ALPHA,
    DEFAULT_GAMMA_SCALE,
    DEFAULT_PSI_SCALE,
    DispersionController,
)
from baselines.protocol import ObsView, positive, read_view, register
from swarm_env.config import EnvConfig
from swarm_env.links import CONFINED
from swarm_env.observations import ObservationLayout

DEFAULT_LAMBDA: float = 0.05
"""lambda of eq. (5.2): weight of u2 (dimensionless); see the module docstring."""


def sequential_gate(view: ObsView) -> np.ndarray:
    """(N, K, K) bool: triplet ``(i, j = slot s, k = j's slot t)`` acts (module docstring)."""
    return (
        view.hop_robot
        & (view.nbr_phase == CONFINED)[..., None]
        & (view.hop_phase == CONFINED)
        & (view.hop_my_phase != CONFINED)
    )


@register("sequential")
class SequentialController(DispersionController):
    """Eq. (5.2) with the constant compactness gain of eq. (4.2).

    Reads the two-hop fields: the env must use ``observation="two_hop"`` (the default); another
    layout kind raises a ValueError here.

    Args:
        layout: the env's observation layout.
        config: the env's configuration.
        alpha: weight of u1 (dimensionless).
        lam: weight lambda of u2 (dimensionless), ``alpha >> lam``.
        gain: compactness gain K (1/(s rad)).
        gamma_scale: gain of gamma (m^2/s).
        psi_scale: gain of psi and psi^h (m^2/s).
    """

    needs_two_hop = True

    def __init__(
        self,
        layout: ObservationLayout,
        config: EnvConfig,
        *,
        alpha: float = DEFAULT_ALPHA,
        lam: float = DEFAULT_LAMBDA,
        gain: float = DEFAULT_GAIN,
        gamma_scale: float = DEFAULT_GAMMA_SCALE,
        psi_scale: float = DEFAULT_PSI_SCALE,
    ) -> None:
        super().__init__(layout, config, alpha=alpha, gamma_scale=gamma_scale, psi_scale=psi_scale)
        self.lam = positive("lam", lam)
        self.gain = self._make_gain(gain)

    def _make_gain(self, gain: float) -> Gain:
        return ConstantGain(gain)

    def gate(self, view: ObsView) -> np.ndarray:
        """Which triplets act (:func:`sequential_gate`)."""
        return sequential_gate(view)

    def u2(self, view: ObsView) -> np.ndarray:
        """``u2`` (m/s) without the weight lambda."""
        return compactness_velocity(view.nbr_rel, view.hop_theta, self.gate(view), self.gain)

    def velocities(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) velocities (m/s): ``alpha u1 + lambda u2`` (eq. 5.2)."""
        view = read_view(self.layout, obs)
        return self.alpha * self.u1(view) + self.lam * self.u2(view)

    def params(self) -> dict[str, object]:
        """The dispersion parameters, ``lambda`` and the gain (for reports)."""
        return {**super().params(), "lam": self.lam, "gain": self.gain}


@register("sequential-variable")
class SequentialVariableController(SequentialController):
    """Eq. (5.2) with the variable compactness gain of eqs. (4.4)-(4.5).

    Args:
        layout: the env's observation layout.
        config: the env's configuration.
        width: decay width w of the gain (rad), below pi/3 for Theorem 4.4.
        **kwargs: as :class:`SequentialController`; ``gain`` is K* = K(2 pi/3).
    """

    def __init__(
        self,
        layout: ObservationLayout,
        config: EnvConfig,
        *,
        width: float = DEFAULT_WIDTH,
        **kwargs: float,
    ) -> None:
        self._width = width
        super().__init__(layout, config, **kwargs)

    def _make_gain(self, gain: float) -> Gain:
        return VariableGain(gain, self._width)
