"""Reference controllers without a model: ``zero`` (every robot stays still) and ``random``."""

from __future__ import annotations

import numpy as np

from baselines.protocol import ObservationController, register
from swarm_env.config import EnvConfig
from swarm_env.observations import ObservationLayout


@register("zero")
class ZeroController(ObservationController):
    """Zero velocity for every robot: the floor any controller must beat."""

    guards_reach = False

    def velocities(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) zeros."""
        return np.zeros((obs.shape[0], 2))


@register("random")
class RandomController(ObservationController):
    """Velocities drawn uniformly on the disk of radius ``max_speed``, independently per robot.

    The only randomness is a ``np.random.Generator`` created here and reseeded by
    :meth:`reset`; ``seed`` in the constructor seeds the first episode. Unguarded (no
    :func:`baselines.protocol.guard_reach`): it is the reference of chance.

    Args:
        layout: the env's observation layout.
        config: the env's configuration (``max_speed``).
        seed: seed of the generator until the next :meth:`reset`.
    """

    guards_reach = False

    def __init__(
        self, layout: ObservationLayout, config: EnvConfig, *, seed: int | None = None
    ) -> None:
        super().__init__(layout, config)
        self._rng = np.random.default_rng(seed)

    def reset(self, seed: int | None = None) -> None:
        """Reseed the generator (a fresh unseeded one when ``seed`` is None)."""
        self._rng = np.random.default_rng(seed)

    def velocities(self, obs: np.ndarray) -> np.ndarray:
        """(N, 2) velocities (m/s) uniform on the disk of radius ``max_speed``."""
        n = obs.shape[0]
        # Uniform on the disk: sqrt of a uniform radius, uniform heading.
        radius = self.config.max_speed * np.sqrt(self._rng.random(n))
        heading = self._rng.uniform(0.0, 2.0 * np.pi, n)
        return radius[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
