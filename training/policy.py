"""A trained SB3 policy as a baselines-style controller, and the neighbourhood feature network.

:class:`PolicyController` is callable on the ParallelEnv's observation dict, exactly like the
scripted controllers of :mod:`baselines`, so :func:`baselines.rollout` scores learned and scripted
controllers with the same code. Every robot runs the same network on its own observation
(parameter sharing), so a policy trained at one N runs unchanged at any other.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from baselines.protocol import ArrayController
from swarm_env.config import OBSERVATION_KINDS
from swarm_env.observations import ObservationLayout
from training.args import ACTION_HEADS, EQUIVARIANT_HEAD, LINEAR_HEAD
from training.checkpoint import inference_threads
from training.threads import INFERENCE_THREADS, check_threads

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
"""SB3 algorithms a checkpoint may come from, by the name used in ``--controller ALGO:PATH``."""
ACTION_DIM: int = 2


class PolicyController(ArrayController):
    """Deterministic actions of an SB3 policy, one robot at a time in one batch.

    Callable on the observation dict through :class:`baselines.protocol.ArrayController`, which
    stacks the robots' observations, checks their size and unstacks the actions.

    Args:
        policy: a trained algorithm (its ``.policy`` is used) or an SB3 policy.
        deterministic: use the mean action (the default) rather than a sample.
        threads: torch threads each call acts with, the caller's count restored after
            (:data:`training.threads.INFERENCE_THREADS`: one, since a call is one swarm's
            robots); ``None`` leaves torch's setting alone (for large batches).
        name: label for reports.
    """

    size_hint = "; was it trained with another max_neighbors?"

    def __init__(
        self,
        policy: BaseAlgorithm | BasePolicy,
        *,
        deterministic: bool = True,
        name: str = "policy",
        threads: int | None = INFERENCE_THREADS,
    ) -> None:
        if isinstance(policy, BaseAlgorithm):
            policy = policy.policy
        if not isinstance(policy, BasePolicy):
            raise TypeError(
                f"policy must be an SB3 algorithm or policy, got {type(policy).__name__}"
            )
        action_shape = tuple(policy.action_space.shape or ())
        if action_shape != (ACTION_DIM,):
            raise ValueError(
                f"policy {name!r} gives actions of shape {action_shape}, but a robot's action "
                f"has shape ({ACTION_DIM},): it was not trained on swarm_env"
            )
        self.policy = policy
        self.deterministic = bool(deterministic)
        self.name = name
        self.threads = check_threads(threads)
        width = int(np.prod(policy.observation_space.shape))
        # A centralised critic's block (training.critic) follows the robot's observation in
        # training; acting needs the observation only, so the block is padded with zeros.
        extractor = getattr(policy, "features_extractor", None)
        self.obs_dim = int(getattr(extractor, "obs_size", width))
        self._padding = width - self.obs_dim

    @classmethod
    def load(
        cls, path: str | Path, algo: str = "ppo", *, trust: bool = False, **kwargs: Any
    ) -> PolicyController:
        """Load a checkpoint saved by :func:`training.train.train` (or any SB3 ``.zip``).

        The policy is rebuilt from known classes and the checkpoint's plain settings, and only
        its weights are read (:func:`training.checkpoint.load_policy`): nothing in the file
        runs. A checkpoint that needs its pickled objects is refused unless ``trust``.

        Args:
            path: the ``.zip`` file.
            algo: ``"ppo"`` or ``"sac"``.
            trust: load with SB3's own loader, which unpickles (runs) the file's objects; only
                for a file you trust.
            **kwargs: passed to the constructor.

        Raises:
            FileNotFoundError: no file at ``path``.
            training.checkpoint.CheckpointError: a damaged or unsafe checkpoint (a ValueError).
        """
        from training.checkpoint import load_policy

        if algo not in ALGORITHMS:
            raise ValueError(f"algo must be one of {sorted(ALGORITHMS)}, got {algo!r}")
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no checkpoint at {str(path)!r}")
        kwargs.setdefault("name", f"{algo}:{path.name}")
        if trust:
            return cls(ALGORITHMS[algo].load(path, device="cpu"), **kwargs)
        return cls(load_policy(path, algo), **kwargs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(M, 2) float32 actions in [-1, 1] for stacked observations (M, D)."""
        obs = np.asarray(obs, dtype=np.float32)
        self.check_obs(obs)
        if obs.shape[0] == 0:
            return np.zeros((0, ACTION_DIM), np.float32)
        if self._padding:
            obs = np.concatenate([obs, np.zeros((obs.shape[0], self._padding), np.float32)], 1)
        with inference_threads(self.threads):
            actions, _ = self.policy.predict(obs, deterministic=self.deterministic)
        return np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)

    def __repr__(self) -> str:
        return f"PolicyController({self.name!r}, deterministic={self.deterministic})"


class SettlingPolicy(ActorCriticPolicy):
    """SB3's actor-critic policy whose mean velocity is shrunk towards zero by ``deadband``.

    The mean action vector m becomes ``m * max(1 - deadband / |m|, 0)`` (soft thresholding of
    its norm) before the Gaussian noise: a robot whose desired motion is below ``deadband``
    (normalised units) stands exactly still. A network whose outputs only approach zero near an
    equilibrium would otherwise keep every robot creeping above the env's convergence speed
    (1e-3 m/s, 0.005 in normalised units); the shrinkage lets the learned law settle the way a
    scripted one does, and it acts in training as in evaluation, so the policy learns with it.
    Its gradient is passed straight through (the identity's), so means inside the deadband keep
    learning: with the exact gradient a policy whose means all start inside never moves.

    Args:
        *args, **kwargs: those of :class:`stable_baselines3.common.policies.ActorCriticPolicy`.
        deadband: the norm (normalised action units) below which the mean action is zero.
    """

    def __init__(
        self, *args: Any, deadband: float = 0.0, action_head: str = LINEAR_HEAD, **kwargs: Any
    ) -> None:
        if not deadband >= 0.0:
            raise ValueError(f"deadband must be >= 0, got {deadband!r}")
        if action_head not in ACTION_HEADS:
            raise ValueError(f"action_head must be one of {ACTION_HEADS}, got {action_head!r}")
        self.deadband = float(deadband)
        self.action_head = action_head
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        if self.action_head == EQUIVARIANT_HEAD:
            extractor = self.pi_features_extractor
            vectors = getattr(extractor, "vector_features", None)
            hidden = self.net_arch.get("pi", []) if isinstance(self.net_arch, dict) else None
            if vectors is None or hidden != []:
                raise ValueError(
                    "action_head='equivariant' needs a slots extractor read directly by the head "
                    f"(policy=slots, net_arch pi=[]), got {type(extractor).__name__} and "
                    f"net_arch={self.net_arch!r}"
                )
            self.action_net = EquivariantHead(vectors)
            # SB3 built the optimiser over the linear head it made; rebuild it over this one.
            self.optimizer = self.optimizer_class(
                self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> Any:
        mean = self.action_net(latent_pi)
        if self.deadband > 0.0:
            norm = torch.linalg.vector_norm(mean, dim=-1, keepdim=True)
            shrunk = mean * torch.clamp(1.0 - self.deadband / norm.clamp_min(EPS), min=0.0)
            # Straight-through: the forward pass is shrunk, the gradient is the identity's, so a
            # mean inside the deadband still learns (an exact zero would pass no gradient, and a
            # policy that starts still would never learn to move).
            mean = mean + (shrunk - mean).detach()
        return self.action_dist.proba_distribution(mean, self.log_std)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["deadband"] = self.deadband
        data["action_head"] = self.action_head
        return data


class EquivariantHead(torch.nn.Module):
    """The action mean as a weighted sum of the extractor's 2-D vector features, no bias.

    The slot extractors' first ``2 * vectors`` features are ``vectors`` 2-D vectors, each a sum
    ``sum_s a_s q_s`` or ``sum_s b_s R_ot q_s`` with weights computed from rotation-invariant
    quantities. A plain linear head mixes their x and y components with different weights and
    adds the invariant features and a bias, so its output does not rotate with the world: it
    has a preferred world direction (the drift of a formation at rest) and a preferred spin.
    One scalar weight per vector, the same for both components, keeps the map equivariant:
    rotating every robot's neighbourhood rotates its action (translations change nothing, as the
    observation is relative), so the law has the form of the paper's (eqs. 3.2, 4.2) and a
    formation whose per-link weights vanish is at rest.

    Args:
        vectors: the 2-D vectors at the front of the features (2 per channel: along, across).
        init_std: standard deviation of the initial weights (small, like SB3's 0.01 gain).
    """

    def __init__(self, vectors: int, init_std: float = 0.01) -> None:
        super().__init__()
        if vectors < 1:
            raise ValueError(f"vectors must be >= 1, got {vectors}")
        self.vectors = vectors
        self.weight = torch.nn.Parameter(torch.randn(vectors) * init_std)

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        """(M, 2) action means of (M, F) features whose first ``2 * vectors`` are the vectors."""
        v = latent[:, : 2 * self.vectors].reshape(latent.shape[0], self.vectors, ACTION_DIM)
        return torch.einsum("mkd,k->md", v, self.weight)


class NeighbourhoodExtractor(BaseFeaturesExtractor):
    """Features of one robot's observation built like the scripted laws: sums over its slots.

    The paper's controller is a sum of per-link forces along ``q_ij`` (dispersion, eq. 3.2) and
    per-triplet forces along ``R_ot q_ji`` (compactness, eq. 4.2), each scaled by a function of
    rotation-invariant quantities (link length, phase, angle). This extractor gives a network the
    same form without fixing any function. A pair MLP reads the invariants of each hop entry
    ``(s, t)`` (neighbour ``s``'s t-th neighbour); a slot MLP reads those of each neighbour slot
    ``s`` together with the sum over ``t`` of the pair outputs. They produce ``channels`` scalar
    weights per slot, and the features are the weighted sums ``sum_s a_s q_s`` and
    ``sum_s b_s R_ot q_s`` (``channels`` 2-D vectors each), plus ``pooled`` invariant sums for
    the critic. Empty slots and entries are masked out, so the features do not depend on the
    slot order or on how many slots are filled: the same weights serve any N. The MLPs are shared
    across slots (deep sets), hence small.

    Args:
        observation_space: the env's observation space (its size fixes ``max_neighbors``).
        hidden: width of the two hidden layers of each MLP.
        channels: weighted vector sums of each kind.
        pooled: invariant features summed over slots.
    """

    def __init__(
        self,
        observation_space: gymnasium.spaces.Box,
        hidden: int = 64,
        channels: int = 8,
        pooled: int = 32,
    ) -> None:
        self.layout = layout_for(int(observation_space.shape[0]))
        super().__init__(observation_space, features_dim=4 * channels + pooled)
        self.channels, self.pooled = channels, pooled
        self.vector_features = 2 * channels
        """2-D vectors at the front of the features (along, then across; x, y interleaved)."""
        self.pair_net = _mlp(PAIR_INPUTS, hidden, channels + pooled)
        self.slot_net = _mlp(SLOT_INPUTS + pooled, hidden, 2 * channels + pooled)

    def _field(self, obs: torch.Tensor, name: str, slots: int) -> torch.Tensor:
        sl = self.layout.slices[name]
        return obs[:, sl].reshape(obs.shape[0], *self.layout.shapes[name])[:, :slots]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(M, features_dim) features of stacked two-hop observations (M, D)."""
        c, m = self.channels, obs.shape[0]
        # Empty slots add nothing, so trailing slots empty in the whole batch are cut, and the
        # pair MLP runs on the filled hop entries only: at N = 4 to 10 a robot fills about 9 of
        # its K x K entries, so the dense table would be mostly zeros.
        slots = _used_prefix(obs[:, self.layout.slices["nbr_valid"]])
        rel = self._field(obs, "nbr_rel_pos", slots)  # (M, S, 2)
        slot_mask = self._field(obs, "nbr_valid", slots)  # (M, S)
        dist = torch.linalg.vector_norm(rel, dim=-1, keepdim=True)
        slot_inv = torch.cat(
            [
                dist,
                slot_mask[..., None],
                self._field(obs, "nbr_is_relay", slots)[..., None],
                self._field(obs, "nbr_phase", slots),
            ],
            dim=-1,
        )  # (M, S, SLOT_INPUTS)
        slot_rows, values = _gather_entries(obs, self.layout, HOP_ENTRY_FIELDS, slots)
        hop_rel, fields = values[:, :2], values[:, 2:]
        theta = fields[:, HOP_THETA_COLUMN, None]
        pair_inv = torch.cat(
            [
                slot_inv.reshape(m * slots, -1).index_select(0, slot_rows),
                torch.linalg.vector_norm(hop_rel, dim=-1, keepdim=True),
                torch.ones_like(theta),  # hop_valid: only filled entries are here
                fields[:, :HOP_THETA_COLUMN],
                theta,
                theta.abs(),
                fields[:, HOP_THETA_COLUMN + 1 :],
            ],
            dim=-1,
        )  # (R, PAIR_INPUTS), R filled entries
        pair_values = self.pair_net(pair_inv)
        pair_out = pair_values.new_zeros(m * slots, pair_values.shape[-1]).index_add(
            0, slot_rows, pair_values
        ).reshape(m, slots, -1)  # (M, S, c + p): sums over each slot's entries
        slot_in = torch.cat([slot_inv, pair_out[..., c:]], dim=-1)
        slot_out = masked_apply(self.slot_net, slot_in, slot_mask)  # (M, S, 2c + p)
        along = slot_out[..., :c]  # (M, S, c) weights of q_s
        across = slot_out[..., c : 2 * c] + pair_out[..., :c]  # (M, S, c) weights of R_ot q_s
        rot = torch.stack([rel[..., 1], -rel[..., 0]], dim=-1)  # R_ot q_s
        v_along = torch.einsum("mkc,mkd->mcd", along, rel).reshape(m, 2 * c)
        v_across = torch.einsum("mkc,mkd->mcd", across, rot).reshape(m, 2 * c)
        invariant = slot_out[..., 2 * c :].sum(dim=1)  # (M, p)
        return torch.cat([v_along, v_across, invariant], dim=-1)


HOP_ENTRY_FIELDS: tuple[str, ...] = (
    "hop_rel_pos",
    "hop_is_self",
    "hop_is_relay",
    "hop_is_my_neighbor",
    "hop_theta",
    "hop_phase",
    "hop_my_phase",
)
"""Per-entry fields of the two-hop table the pair MLP reads, in the order of its inputs."""
HOP_THETA_COLUMN: int = 3
"""Column of ``hop_theta`` among the gathered fields after ``hop_rel_pos``."""


def _gather_entries(
    obs: torch.Tensor, layout: ObservationLayout, names: tuple[str, ...], slots: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """The filled entries ``(m, s, t)`` of the hop table, read in one gather.

    Returns:
        (R,) row ``m * slots + s`` of each entry's slot in a flattened (M, slots) table, and
        (R, F) the entries' ``names`` fields, concatenated in that order.
    """
    k = layout.max_neighbors
    hop_valid = obs[:, layout.slices["hop_valid"]]  # (M, K * K)
    rows, entry = torch.nonzero(hop_valid > VALID_THRESHOLD, as_tuple=True)
    columns = []
    for name in names:
        width = int(np.prod(layout.shapes[name][2:], dtype=int))
        start = layout.slices[name].start
        columns.append(start + entry[:, None] * width + torch.arange(width))
    values = obs[rows[:, None], torch.cat(columns, dim=1)]
    return rows * slots + torch.div(entry, k, rounding_mode="floor"), values


def masked_apply(net: torch.nn.Module, inputs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``net(inputs) * mask`` computed on the set entries only (the others are exact zeros).

    The neighbourhood tables are sparse (at N = 4 to 10 about 9 of a robot's 64 hop entries
    are filled), so running the MLP on the packed rows of the set entries and scattering the
    results back does the same arithmetic on a seventh of the rows; the gradient is the same.

    Args:
        net: maps (R, F) to (R, O).
        inputs: (..., F) entries.
        mask: (...) 0/1 flags of the entries that count.

    Returns:
        (..., O): ``net`` of the set entries, zeros elsewhere.
    """
    lead, features = inputs.shape[:-1], inputs.shape[-1]
    rows = torch.nonzero(mask.reshape(-1) > VALID_THRESHOLD).squeeze(1)
    values = net(inputs.reshape(-1, features).index_select(0, rows))
    out = values.new_zeros(lead.numel(), values.shape[-1]).index_add(0, rows, values)
    return out.reshape(*lead, values.shape[-1])


def _used_prefix(valid: torch.Tensor) -> int:
    """1 + the last column of (M, K) flags that is set in some row (at least 1)."""
    used = torch.nonzero(valid.amax(dim=0) > VALID_THRESHOLD)
    return max(int(used[-1, 0]) + 1 if used.numel() else 1, 1)


VALID_THRESHOLD: float = 0.5
"""Flags in the observation are 0 or 1."""
SLOT_INPUTS: int = 6
"""Per slot: distance, valid, relay, one-hot phase (3)."""
PAIR_INPUTS: int = SLOT_INPUTS + 13
"""Per hop entry ``(s, t)``: its slot's inputs, hop distance, valid, self, relay, my-neighbour,
theta, |theta|, hop phase (3), my phase to k (3). The ``nbr_pair_*`` fields are left out: they
are indexed by two of this robot's own slots, not by a hop entry, and ``hop_is_my_neighbor`` with
``hop_my_phase`` already say which of a neighbour's neighbours this robot is linked to."""


def _mlp(inputs: int, hidden: int, outputs: int) -> torch.nn.Sequential:
    return torch.nn.Sequential(
        torch.nn.Linear(inputs, hidden),
        torch.nn.ReLU(),
        torch.nn.Linear(hidden, hidden),
        torch.nn.ReLU(),
        torch.nn.Linear(hidden, outputs),
    )


def layout_for(size: int, kind: str = "two_hop") -> ObservationLayout:
    """The ``kind`` layout whose vector has ``size`` entries (the position bound moves no slice)."""
    for k in range(1, MAX_SLOTS_SEARCHED + 1):
        layout = ObservationLayout(max_neighbors=k, position_bound=1.0, kind=kind)
        if layout.size == size:
            return layout
        if layout.size > size:
            break
    raise ValueError(
        f"observation size {size} matches no swarm_env {kind!r} ObservationLayout "
        f"(max_neighbors 1 .. {MAX_SLOTS_SEARCHED})"
    )


def observation_kind(size: int) -> str:
    """The observation kind (``two_hop`` or ``local``) whose layout has ``size`` entries."""
    kinds = []
    for kind in OBSERVATION_KINDS:
        try:
            layout_for(size, kind)
        except ValueError:
            continue
        kinds.append(kind)
    if len(kinds) != 1:
        raise ValueError(f"observation size {size} matches the kinds {kinds}, expected one")
    return kinds[0]


class LocalNeighbourhoodExtractor(BaseFeaturesExtractor):
    """:class:`NeighbourhoodExtractor` for the ``local`` observation: slots and pairs of slots.

    The ``local`` observation has no hop table, so the pair MLP reads pairs ``(s, t)`` of this
    robot's own slots: the invariants of both slots, the distance ``|q_s - q_t|`` and the cosine
    and sine of the angle from ``q_s`` to ``q_t`` (what the compactness law needs). A slot MLP
    reads each slot's invariants (distance, flags, phase and the neighbour's reported summaries)
    and the sum over ``t`` of the pair outputs; its ``channels`` weights
    per slot scale ``q_s`` and ``R_ot q_s``. Masked sums over slots make the features independent
    of the slot order and of how many slots are filled, so one network serves every N.

    Args:
        observation_space: the env's ``local`` observation space.
        hidden: width of the two hidden layers of each MLP.
        channels: weighted vector sums of each kind.
        pooled: invariant features summed over slots.
    """

    def __init__(
        self,
        observation_space: gymnasium.spaces.Box,
        hidden: int = 64,
        channels: int = 8,
        pooled: int = 32,
    ) -> None:
        self.layout = layout_for(int(observation_space.shape[0]), "local")
        super().__init__(observation_space, features_dim=4 * channels + pooled)
        self.channels, self.pooled = channels, pooled
        self.vector_features = 2 * channels
        """2-D vectors at the front of the features (as :class:`NeighbourhoodExtractor`'s)."""
        self.pair_net = _mlp(2 * LOCAL_SLOT_INPUTS + LOCAL_PAIR_EXTRA, hidden, channels + pooled)
        self.slot_net = _mlp(LOCAL_SLOT_INPUTS + pooled, hidden, 2 * channels + pooled)

    def _get(self, obs: torch.Tensor, name: str, slots: int | None = None) -> torch.Tensor:
        x = obs[:, self.layout.slices[name]].reshape(obs.shape[0], *self.layout.shapes[name])
        return x if slots is None else x[:, :slots]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(M, features_dim) features of stacked local observations (M, D)."""
        c, m = self.channels, obs.shape[0]
        slots = _used_prefix(obs[:, self.layout.slices["nbr_valid"]])
        rel = self._get(obs, "nbr_rel_pos", slots)  # (M, S, 2)
        valid = self._get(obs, "nbr_valid", slots)[..., None]  # (M, S, 1)
        dist = torch.linalg.vector_norm(rel, dim=-1, keepdim=True)
        reported = [
            self._get(obs, f"nbr_{name}", slots)[..., None]
            for name in ("protected", "shared", "degree", "band_links", "band_triangles")
        ]
        slot_inv = torch.cat(
            [
                dist,
                valid,
                self._get(obs, "nbr_is_relay", slots)[..., None],
                self._get(obs, "nbr_phase", slots),
                *reported,
            ],
            dim=-1,
        )  # (M, S, LOCAL_SLOT_INPUTS)
        # The pair MLP runs on the pairs of filled slots only (s != t), packed.
        pair_mask = valid * valid.transpose(1, 2) * (1.0 - torch.eye(slots))  # (M, S, S)
        rows, s_idx, t_idx = torch.nonzero(pair_mask > VALID_THRESHOLD, as_tuple=True)
        flat_inv = slot_inv.reshape(m * slots, -1)
        first, second = rows * slots + s_idx, rows * slots + t_idx
        rel_s, rel_t = rel[rows, s_idx], rel[rows, t_idx]  # (R, 2)
        norm = (dist[rows, s_idx] * dist[rows, t_idx]).clamp_min(EPS)  # (R, 1)
        cross = rel_s[:, :1] * rel_t[:, 1:] - rel_s[:, 1:] * rel_t[:, :1]
        dot = (rel_s * rel_t).sum(-1, keepdim=True)
        pair_inv = torch.cat(
            [
                flat_inv.index_select(0, first),
                flat_inv.index_select(0, second),
                torch.linalg.vector_norm(rel_t - rel_s, dim=-1, keepdim=True),
                dot / norm,
                cross / norm,
            ],
            dim=-1,
        )  # (R, 2 * LOCAL_SLOT_INPUTS + LOCAL_PAIR_EXTRA)
        pair_values = self.pair_net(pair_inv)
        pair_out = pair_values.new_zeros(m * slots, pair_values.shape[-1]).index_add(
            0, first, pair_values
        ).reshape(m, slots, -1)  # (M, S, c + p): sums over t
        slot_in = torch.cat([slot_inv, pair_out[..., c:]], dim=-1)
        slot_out = masked_apply(self.slot_net, slot_in, valid[..., 0])
        along = slot_out[..., :c]
        across = slot_out[..., c : 2 * c] + pair_out[..., :c]
        rot = torch.stack([rel[..., 1], -rel[..., 0]], dim=-1)
        v_along = torch.einsum("mkc,mkd->mcd", along, rel).reshape(m, 2 * c)
        v_across = torch.einsum("mkc,mkd->mcd", across, rot).reshape(m, 2 * c)
        return torch.cat([v_along, v_across, slot_out[..., 2 * c :].sum(dim=1)], dim=-1)


LOCAL_SLOT_INPUTS: int = 11
"""Per slot of the ``local`` observation: distance, valid, relay, one-hot phase (3), protected,
and the four reported summaries (shared, degree, band links, band triangles)."""
LOCAL_PAIR_EXTRA: int = 3
"""Per pair of slots besides both slots' inputs: |q_s - q_t|, cos and sin of the angle s -> t."""
EPS: float = 1e-9
"""Floor (m^2) of a product of two distances, for the empty slots' masked entries."""


MAX_SLOTS_SEARCHED: int = 64
"""Largest max_neighbors :func:`layout_for` tries."""
