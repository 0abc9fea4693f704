"""A centralised critic (MAPPO-style) for the shared per-robot policy.

The actor stays :class:`training.policy.NeighbourhoodExtractor` on the robot's own observation;
the critic reads the team state (``BatchEnv.state()``: positions, link memory, working robots,
the episode clock) as robot i sees it, so one value network serves every robot and every N:

* :func:`team_view` turns the (B, S) global state into a (B, N, C) block per robot: the other
  robots sorted by distance from i (closest first, zero-padded to ``n_max - 1`` rows), each row
  ``q_j - q_i``, its distance, robot j's state and i's memory of the link i-j; then robot i's
  own summary and the clock. Sorting by distance makes the block invariant to relabelling.
* :class:`training.vec_env.SwarmVecEnv` with ``critic_state=True`` appends that block to every
  robot's observation (SB3 stores one observation per sample), and :class:`CentralCriticPolicy`
  splits it again: the actor never reads the block, the value MLP reads only the block. At
  deployment the block is absent: :class:`training.policy.PolicyController` pads it with zeros,
  which the actor ignores.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from swarm_env.core import StateLayout
from training.policy import LocalNeighbourhoodExtractor, NeighbourhoodExtractor, SettlingPolicy

ROW_FEATURES: tuple[str, ...] = (
    "valid",
    "dx",
    "dy",
    "distance",
    "alive",
    "dispersing",
    "confined",
    "new",
    "protected",
    "degree",
    "protected_links",
)
"""Per other robot j, as robot i sees it: the row is filled, q_j - q_i (m), |q_j - q_i| (m),
j works, the one-hot phase of i's link to j, that link is protected, j's links and j's protected
links (counts from j's own memory)."""
SELF_FEATURES: tuple[str, ...] = ("alive", "degree", "protected_links", "step_fraction", "size")
"""Robot i's own: it works, its links, its protected links; the clock (steps / max_steps) and
N / n_max."""


def critic_size(n_max: int) -> int:
    """Length of :func:`team_view`'s block for teams of at most ``n_max`` robots."""
    return (n_max - 1) * len(ROW_FEATURES) + len(SELF_FEATURES)


def team_view(layout: StateLayout, states: np.ndarray, n_max: int) -> np.ndarray:
    """Each robot's view of the team state.

    Args:
        layout: the state layout of ``states`` (N robots).
        states: (B, S) float32 global states (``BatchEnv.state()``).
        n_max: the largest N the critic serves (pads the rows), ``>= N``.

    Returns:
        (B, N, :func:`critic_size` (n_max)) float32.
    """
    n = layout.n_agents
    if n_max < n:
        raise ValueError(f"n_max must be >= the state's {n} robots, got {n_max}")
    states = np.asarray(states, np.float32)
    batch = states.shape[0]
    pos = layout.get(states, "robot_pos")  # (B, N, 2)
    phase = layout.get(states, "link_phase")  # (B, N, N, 3)
    protected = layout.get(states, "link_protected")  # (B, N, N)
    alive = layout.get(states, "alive")  # (B, N)
    clock = layout.get(states, "step_fraction")  # (B, 1)
    degree = phase.sum(axis=(2, 3))  # (B, N) links in each robot's memory
    guarded = protected.sum(axis=2)  # (B, N)
    rel = pos[:, None, :, :] - pos[:, :, None, :]  # (B, N, N, 2): [i, j] = q_j - q_i
    dist = np.linalg.norm(rel, axis=-1)  # (B, N, N)
    # Self sorts first (distance -1), then is dropped: coincident robots keep their rows.
    order = np.argsort(np.where(np.eye(n, dtype=bool), -1.0, dist), axis=2, kind="stable")
    others = order[:, :, 1:]  # (B, N, N - 1)

    def pick(values: np.ndarray) -> np.ndarray:  # (B, N, N, ...) -> (B, N, N - 1, ...)
        idx = others.reshape(others.shape + (1,) * (values.ndim - 3))
        return np.take_along_axis(values, idx, axis=2)

    def of_j(values: np.ndarray) -> np.ndarray:  # (B, N) per robot j -> (B, N, N - 1)
        return np.take_along_axis(np.broadcast_to(values[:, None, :], (batch, n, n)), others, 2)

    rows = np.concatenate(
        [
            np.ones((batch, n, n - 1, 1), np.float32),
            pick(rel),
            pick(dist[..., None]),
            of_j(alive)[..., None],
            pick(phase),
            pick(protected[..., None]),
            of_j(degree)[..., None],
            of_j(guarded)[..., None],
        ],
        axis=-1,
    )  # (B, N, N - 1, len(ROW_FEATURES))
    padded = np.zeros((batch, n, n_max - 1, len(ROW_FEATURES)), np.float32)
    padded[:, :, : n - 1] = rows
    own = np.stack(
        [
            alive,
            degree,
            guarded,
            np.broadcast_to(clock, (batch, n)),
            np.full((batch, n), n / n_max, np.float32),
        ],
        axis=-1,
    )  # (B, N, len(SELF_FEATURES))
    return np.concatenate([padded.reshape(batch, n, -1), own], axis=-1).astype(np.float32)


class ActorCriticExtractor(BaseFeaturesExtractor):
    """The actor's features of the observation part, followed by the critic block unchanged.

    Args:
        observation_space: observation (``obs_size`` entries) followed by the critic block.
        obs_size: length of the robot's own observation.
        local: the observation is the ``local`` kind (else ``two_hop``).
        **actor_kwargs: those of the actor's extractor (hidden, channels, pooled).
    """

    def __init__(
        self,
        observation_space: gymnasium.spaces.Box,
        obs_size: int,
        local: bool = False,
        **actor_kwargs: Any,
    ) -> None:
        total = int(observation_space.shape[0])
        if not 0 < obs_size < total:
            raise ValueError(f"obs_size must lie in (0, {total}), got {obs_size}")
        actor_space = gymnasium.spaces.Box(
            observation_space.low[:obs_size], observation_space.high[:obs_size], dtype=np.float32
        )
        cls = LocalNeighbourhoodExtractor if local else NeighbourhoodExtractor
        actor = cls(actor_space, **actor_kwargs)
        super().__init__(observation_space, features_dim=actor.features_dim + total - obs_size)
        self.actor = actor
        self.obs_size = obs_size
        self.actor_dim = actor.features_dim
        self.critic_dim = total - obs_size
        self.vector_features = actor.vector_features

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """The actor's features of the observation part, then the critic block."""
        return torch.cat([self.actor(obs[:, : self.obs_size]), obs[:, self.obs_size :]], dim=-1)


class SplitMlpExtractor(torch.nn.Module):
    """SB3's ``mlp_extractor`` for :class:`ActorCriticExtractor`'s features: the policy latent is
    the actor's features (the action head is linear on them, as in the IPPO policy); the value
    latent is an MLP of the critic block only."""

    def __init__(
        self,
        actor_dim: int,
        critic_dim: int,
        net_arch: list[int],
        activation: type[torch.nn.Module],
    ) -> None:
        super().__init__()
        self.actor_dim = actor_dim
        layers: list[torch.nn.Module] = []
        width = critic_dim
        for hidden in net_arch:
            layers += [torch.nn.Linear(width, hidden), activation()]
            width = hidden
        self.policy_net = torch.nn.Identity()
        self.value_net = torch.nn.Sequential(*layers)
        self.latent_dim_pi = actor_dim
        self.latent_dim_vf = width

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The policy and the value latents."""
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        """The policy latent: the actor's features."""
        return features[:, : self.actor_dim]

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        """The value latent: the MLP of the critic block."""
        return self.value_net(features[:, self.actor_dim :])


class CentralCriticPolicy(SettlingPolicy):
    """:class:`training.policy.SettlingPolicy` whose value reads the critic block only.

    Build it with ``features_extractor_class=ActorCriticExtractor``,
    ``share_features_extractor=True`` (the extractor computes both parts once) and
    ``net_arch={"pi": [], "vf": [...]}``.
    """

    def _build_mlp_extractor(self) -> None:
        extractor = self.features_extractor
        if not isinstance(extractor, ActorCriticExtractor):
            raise TypeError(
                "CentralCriticPolicy needs features_extractor_class=ActorCriticExtractor, got "
                f"{type(extractor).__name__}"
            )
        arch = self.net_arch
        vf = list(arch.get("vf", [])) if isinstance(arch, dict) else list(arch)
        self.mlp_extractor = SplitMlpExtractor(
            extractor.actor_dim, extractor.critic_dim, vf, self.activation_fn
        )
