"""Bearing-only triangular formation control after Bishop (2011a), as compared in Section 6.3.

Section 6.3 describes the comparison law: "each agent measures two inter-agent bearings in a local
coordinate system and is tasked with establishing and maintaining a desired angular separation
relative to its neighbours", with the prescribed separation ``alpha_i* = pi/3`` for every agent.
Bishop's paper itself is not available to us, so we implement the law of that family derived from
the description, and document it exactly:

    u_i = k_B (alpha_i* - alpha_i) (b_ij + b_ik)

with ``b_ij``, ``b_ik`` the unit bearings from robot ``i`` to its two neighbours ``j`` and ``k``
and ``alpha_i = angle(b_ij, b_ik)`` in ``[0, pi]`` the angle they subtend at ``i``. ``b_ij +
b_ik`` points along the bisector into the angle, towards the segment ``jk``; moving along it
widens the angle, so the agent approaches ``jk`` when its angle is too small and backs away when
it is too large. Only bearings enter (no distance, no scale control): the law is invariant to
scaling the formation, so its final size is whatever the transient leaves, which is the point of
the comparison (Fig. 12(c)). Its magnitude ``2 k_B |alpha_i* - alpha_i| cos(alpha_i / 2)``
vanishes for collinear agents, the degenerate configuration that Assumption 2.1 and Bishop's own
assumptions exclude.

Acting on observations only, each robot uses its two closest robot neighbours (slots are sorted
closest first; relays are ignored) and stays still with fewer than two: the law assumes
all-to-all sensing of a triangle, which our env only provides while every side is within ``d2``.

Measured on Case 5 (sides 0.10-0.27 m at the start): the angles reach pi/3 within 0.03 degrees
and the triangle contracts to a side of 0.124 m, whereas the paper's Fig. 12(c) shows Bishop's
own law growing it to about 15 d2. Bishop's exact law (and its unicycle model) may move agents
differently; what both share is that nothing fixes the scale.
"""

from __future__ import annotations

import math

import numpy as np

from baselines.protocol import ObservationController, positive, read_neighbours, register
from swarm_env.config import EnvConfig
from swarm_env.observations import ObservationLayout

DEFAULT_TARGET: float = math.pi / 3
"""Prescribed angular separation alpha_i* (rad), as in Section 6.3."""
DEFAULT_BEARING_GAIN: float = 0.1
"""k_B (m/(s rad)): a 1 rad error moves the agent at up to 0.2 m/s = max_speed."""
BEARINGS_USED: int = 2
"""Bearings each agent measures (Bishop's triangle)."""


@register("bishop")
class BishopController(ObservationController):
    """Bishop (2011a)-style bearing-only control to ``alpha_i* = pi/3`` (module docstring).

    Args:
        layout: the env's observation layout.
        config: the env's configuration (``max_speed``).
        gain: k_B (m/(s rad)).
        target: alpha_i* (rad), in (0, pi).
    """

    def __init__(
        self,
        layout: ObservationLayout,
        config: EnvConfig,
        *,
        gain: float = DEFAULT_BEARING_GAIN,
        target: float = DEFAULT_TARGET,
    ) -> None:
        super().__init__(layout, config)
        self.gain = positive("gain", gain)
        self.target = positive("target", target)
        if not self.target < math.pi:
            raise ValueError(f"target must lie in (0, pi) rad, got {target!r}")

    def velocities(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) velocities (m/s): the bearing-only law on each robot's neighbour slots."""
        view = read_neighbours(self.layout, obs)
        robot = view.nbr_robot
        # Stable sort of "not a robot" keeps the robot slots first, closest first.
        first = np.argsort(~robot, axis=1, kind="stable")[:, :BEARINGS_USED]
        rel = np.take_along_axis(view.nbr_rel, first[..., None], axis=1)  # (N, 2, 2)
        norm = np.linalg.norm(rel, axis=-1, keepdims=True)
        bearings = rel / np.where(norm > 0.0, norm, 1.0)
        b1, b2 = bearings[:, 0], bearings[:, 1]
        cross = b1[:, 0] * b2[:, 1] - b1[:, 1] * b2[:, 0]
        angle = np.arctan2(np.abs(cross), np.einsum("nd,nd->n", b1, b2))
        has_two = robot.sum(axis=1) >= BEARINGS_USED
        speed = np.where(has_two, self.gain * (self.target - angle), 0.0)
        return speed[:, None] * (b1 + b2)

    def params(self) -> dict[str, float]:
        """The gain and the target angle (for reports)."""
        return {"gain": self.gain, "target": self.target}
