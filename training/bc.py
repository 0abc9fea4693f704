"""Behaviour cloning warm start: regress the policy's mean action on a scripted controller's.

Round 0 drives the batch engine with the expert's own action plus Gaussian noise; every later
round drives it with the cloned policy plus noise (DAgger), and every visited observation is
labelled with the action the expert would have taken there. The labels come from the expert's
public call on the observation dict (``controller({robot: obs})``): the scripted controllers are
distributed and memoryless, so one call on all the robots of all copies at once gives each robot
exactly the action it would get on its own swarm's dict. The critic can then be fitted to the
discounted returns of the last round, so that RL fine-tuning starts with a value function that
matches the cloned policy instead of one that would scramble it through noisy advantages.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import Logger

from baselines import make_controller
from swarm_env.vector import BatchEnv
from training.critic import team_view

BC_BATCH_SIZE: int = 512
"""Minibatch of the behaviour-cloning regression (samples)."""
FINAL_LR_FRACTION: float = 0.1
"""Learning rate at the end of each fit, as a fraction of the initial one."""
MAX_GRAD_NORM: float = 1.0
"""Gradient norm clip of the regression: a few labels sit at the barrier's saturation."""
STORAGE_DTYPE = np.float16
"""Observations are stored at half precision (relative error 5e-4, under a millimetre on the
metre-scale positions) to halve the dataset's memory; they are cast back to float32 per batch."""
ACTION_DIM: int = 2


@dataclass
class Dataset:
    """Collected robot samples."""

    obs: np.ndarray  # (M, D) STORAGE_DTYPE observations
    actions: np.ndarray  # (M, 2) float32 expert actions (labels)
    returns: np.ndarray  # (M,) float32 discounted return from each observation


def collect(
    engines: BatchEnv | Sequence[BatchEnv],
    expert: Callable[[dict[int, np.ndarray]], dict[int, np.ndarray]],
    actor: Callable[[np.ndarray], np.ndarray] | None,
    *,
    n_samples: int,
    stride: int,
    noise: float,
    gamma: float,
    rng: np.random.Generator,
    seed: int,
    critic_n_max: int | None = None,
) -> Dataset:
    """Drive ``engines`` and record expert-labelled samples, ``n_samples`` from each.

    Args:
        engines: the batch engine or engines (each reset here with ``seed``); one expert built
            on the first serves all of them (the scripted controllers read only the layout and
            the radii, which every engine of a training stage shares).
        expert: scripted controller, called on ``{robot index: observation}``.
        actor: (M, D) -> (M, 2) actions that drive the swarm; ``None`` drives with the expert.
        n_samples: robot observations to record.
        stride: record every ``stride``-th env step.
        noise: std of the Gaussian noise added to the executed actions.
        gamma: discount of the recorded returns.
        rng: source of the noise.
        seed: reset seed of the engine.
        critic_n_max: append each robot's view of the team state for teams of at most this
            many robots (:func:`training.critic.team_view`), for a centralised critic.
    """
    if isinstance(engines, BatchEnv):
        engines = [engines]
    parts = []
    for engine in engines:
        robots = engine.num_envs * engine.n_agents
        steps = -(-n_samples * stride // robots)
        obs, _ = engine.reset(seed=seed)
        flat_obs, labels, rewards, dones = [], [], [], []
        for t in range(steps):
            plain = obs.reshape(robots, -1)
            answer = expert(dict(enumerate(plain)))
            label = np.stack([answer[i] for i in range(robots)]).astype(np.float32)
            flat = plain
            if critic_n_max is not None:
                # A centralised critic's block after the observation, as the adapter builds it.
                view = team_view(engine.state_layout, engine.state(), critic_n_max)
                flat = np.concatenate([plain, view.reshape(robots, -1)], axis=1)
            drive = label if actor is None else actor(flat)
            executed = np.clip(drive + noise * rng.standard_normal(drive.shape), -1.0, 1.0)
            if t % stride == 0:
                flat_obs.append(flat.astype(STORAGE_DTYPE))
                labels.append(label)
            obs, reward, terminated, truncated, _ = engine.step(
                executed.reshape(engine.num_envs, engine.n_agents, ACTION_DIM)
            )
            rewards.append(reward.reshape(robots))
            dones.append(np.repeat(terminated | truncated, engine.n_agents))
        # Discounted returns backwards; the tail is cut at the end of the collection (a warm
        # start only needs the value's scale and shape, not its exact tail).
        returns = np.zeros((steps, robots))
        running = np.zeros(robots)
        for t in range(steps - 1, -1, -1):
            running = rewards[t] + gamma * running * ~dones[t]
            returns[t] = running
        parts.append(Dataset(
            obs=np.concatenate(flat_obs)[:n_samples],
            actions=np.concatenate(labels)[:n_samples],
            returns=returns[::stride].reshape(-1)[:n_samples].astype(np.float32),
        ))
    return Dataset(
        obs=np.concatenate([d.obs for d in parts]),
        actions=np.concatenate([d.actions for d in parts]),
        returns=np.concatenate([d.returns for d in parts]),
    )


def action_weights(labels: torch.Tensor, scale: float) -> torch.Tensor:
    """Per-sample weights ``(1 + scale) / (|a*| + scale)`` of the regression on labels ``a*``.

    A plain squared error is ruled by the large actions of dispersion and the barrier; the
    near-zero actions of an almost settled formation cost it nothing, so a clone's small
    residuals there (a few 0.01 normalised units) add up to a collective drift that keeps the
    swarm from settling. These weights are 1 at a unit action and ``(1 + scale) / scale`` at
    zero: the error allowed at equilibrium shrinks by the square root of that.
    """
    if not scale > 0.0:
        raise ValueError(f"scale must be > 0, got {scale!r}")
    return (1.0 + scale) / (torch.linalg.vector_norm(labels, dim=-1) + scale)


def imitation_loss(
    actions: torch.Tensor, labels: torch.Tensor, small_action_scale: float = 0.0
) -> torch.Tensor:
    """Squared error of (M, 2) ``actions`` to ``labels``: the mean, or the
    :func:`action_weights`-weighted mean when ``small_action_scale`` > 0."""
    err = ((actions - labels) ** 2).sum(dim=-1)
    if small_action_scale == 0.0:
        return err.mean()
    w = action_weights(labels, small_action_scale)
    return (w * err).sum() / w.sum()


def mean_action(policy: Any, obs: torch.Tensor) -> torch.Tensor:
    """The policy's deterministic action before clipping (PPO: Gaussian mean; SAC: tanh mean)."""
    if hasattr(policy, "actor"):
        return policy.actor(obs, deterministic=True)
    return policy.get_distribution(obs).distribution.mean


def _actor_parameters(policy: Any) -> list[torch.nn.Parameter]:
    if hasattr(policy, "actor"):
        return list(policy.actor.parameters())
    modules = [policy.mlp_extractor.policy_net, policy.action_net]
    if not policy.share_features_extractor:
        modules.append(policy.pi_features_extractor)
    else:
        # A shared extractor: its actor part (training.critic) or all of it.
        modules.append(getattr(policy.features_extractor, "actor", policy.features_extractor))
    return [p for m in modules for p in m.parameters()]


def _value_parameters(policy: Any) -> list[torch.nn.Parameter]:
    modules = [policy.mlp_extractor.value_net, policy.value_net]
    if not policy.share_features_extractor:
        modules.append(policy.vf_features_extractor)
    return [p for m in modules for p in m.parameters()]


def fit(
    parameters: list[torch.nn.Parameter],
    loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    inputs: np.ndarray,
    targets: np.ndarray,
    *,
    epochs: int,
    learning_rate: float,
    rng: np.random.Generator,
) -> float:
    """Minibatch Adam on ``loss_fn(obs batch, target batch)``; the last epoch's mean loss."""
    optimiser = torch.optim.Adam(parameters, lr=learning_rate)
    n = inputs.shape[0]
    total_batches = epochs * -(-n // BC_BATCH_SIZE)
    # Linear decay to a tenth: the saturated barrier labels make late full-rate steps noisy.
    schedule = torch.optim.lr_scheduler.LambdaLR(
        optimiser, lambda b: 1.0 - (1.0 - FINAL_LR_FRACTION) * min(b / total_batches, 1.0)
    )
    last = float("nan")
    for _ in range(epochs):
        order = rng.permutation(n)
        total = 0.0
        for start in range(0, n, BC_BATCH_SIZE):
            idx = order[start : start + BC_BATCH_SIZE]
            x = torch.as_tensor(inputs[idx].astype(np.float32))
            y = torch.as_tensor(targets[idx])
            loss = loss_fn(x, y)
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(parameters, MAX_GRAD_NORM)
            optimiser.step()
            schedule.step()
            total += float(loss.detach()) * idx.shape[0]
        last = total / n
    return last


def warm_start(
    model: BaseAlgorithm,
    engines: BatchEnv | Sequence[BatchEnv],
    *,
    expert_name: str = "sequential",
    n_samples: int = 40_000,
    rounds: int = 3,
    stride: int = 2,
    noise: float = 0.1,
    epochs: int = 15,
    learning_rate: float = 1e-3,
    fit_value: bool = True,
    gamma: float = 0.99,
    seed: int = 0,
    logger: Logger | None = None,
    critic_n_max: int | None = None,
    small_action_scale: float = 0.0,
) -> dict[str, float]:
    """Clone ``expert_name`` into ``model.policy`` in place (see the module docstring).

    Args:
        model: a freshly built PPO or SAC model.
        engines: batch engine(s) of the training distribution (reset here).
        expert_name: scripted controller to clone.
        n_samples: robot samples per round and engine.
        rounds: data rounds (1: expert-driven only).
        stride: record every ``stride``-th env step.
        noise: std of the exploration noise while collecting.
        epochs: passes over the aggregated data per round.
        learning_rate: Adam learning rate.
        fit_value: fit the critic to the last round's returns (PPO only).
        gamma: discount of those returns.
        seed: seed of the engine resets, the noise and the minibatch order.
        logger: SB3 logger to record ``bc/*`` into.
        critic_n_max: the adapter's ``n_max`` for a policy with a centralised critic
            (:mod:`training.critic`), whose observations carry the team view; None otherwise.
        small_action_scale: weight the regression towards small expert actions
            (:func:`action_weights`); 0 is the plain squared error.

    Returns:
        ``bc/action_mse`` (last round, last epoch), ``bc/expert_agreement_mse`` (the policy's
        squared error to the expert on a fresh policy-driven round), ``bc/value_mse`` if fitted.
    """
    rng = np.random.default_rng(seed)
    if isinstance(engines, BatchEnv):
        engines = [engines]
    expert = make_controller(expert_name, engines[0])
    policy = model.policy
    policy.set_training_mode(True)

    def actor(flat: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = mean_action(policy, torch.as_tensor(flat, dtype=torch.float32))
        return np.clip(out.numpy(), -1.0, 1.0)

    def action_loss(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        return imitation_loss(mean_action(policy, x), y, small_action_scale)

    data: list[Dataset] = []
    stats: dict[str, float] = {}
    for r in range(rounds + 1):
        last_round = r == rounds
        part = collect(
            engines,
            expert,
            None if r == 0 else actor,
            n_samples=n_samples,
            stride=stride,
            noise=noise,
            gamma=gamma,
            rng=rng,
            seed=seed + r * max(e.num_envs for e in engines),
            critic_n_max=critic_n_max,
        )
        if r > 0:
            with torch.no_grad():
                x = torch.as_tensor(part.obs.astype(np.float32))
                err = imitation_loss(mean_action(policy, x), torch.as_tensor(part.actions))
            stats["bc/expert_agreement_mse"] = float(err)
        if last_round:
            # The last round only measures the clone and feeds the critic.
            if fit_value and hasattr(policy, "predict_values"):
                stats["bc/value_mse"] = fit(
                    _value_parameters(policy),
                    lambda x, y: ((policy.predict_values(x).squeeze(-1) - y) ** 2).mean(),
                    part.obs,
                    part.returns,
                    epochs=epochs,
                    learning_rate=learning_rate,
                    rng=rng,
                )
            break
        data.append(part)
        stats["bc/action_mse"] = fit(
            _actor_parameters(policy),
            action_loss,
            np.concatenate([d.obs for d in data]),
            np.concatenate([d.actions for d in data]),
            epochs=epochs,
            learning_rate=learning_rate,
            rng=rng,
        )
    policy.set_training_mode(False)
    if logger is not None:
        for key, value in stats.items():
            logger.record(key, value)
    return stats


class ImitationTerm:
    """A decaying imitation term for RL fine-tuning (DAgger-style: the learner's own states).

    After every PPO rollout, ``samples`` of the rollout's observations (the states the current
    policy visits) are labelled with the expert's action, and the policy's own optimiser takes
    ``batches`` minibatch steps on ``weight * |mean action - expert action|^2``, ``weight``
    falling linearly from ``initial_weight`` to 0 over ``decay_timesteps``. The policy can then
    move away from its teacher where the reward pays for it: the pull shrinks to nothing. The
    optimiser is the policy's (its Adam moments shared with the PPO loss), so ``weight`` sets
    the pull relative to the policy gradient, which a separate Adam would normalise away.

    Args:
        expert: scripted controller, called on ``{robot index: observation}``.
        obs_size: length of a robot's observation (a critic block after it is not the expert's).
        initial_weight: the weight at the start of fine-tuning.
        decay_timesteps: timesteps over which the weight reaches 0.
        samples: observations labelled per rollout.
        batches: minibatch steps per rollout.
        rng: source of the sample choice.
    """

    def __init__(
        self,
        expert: Callable[[dict[int, np.ndarray]], dict[int, np.ndarray]],
        *,
        obs_size: int,
        initial_weight: float,
        decay_timesteps: int,
        samples: int,
        batches: int,
        rng: np.random.Generator,
    ) -> None:
        if not initial_weight >= 0:
            raise ValueError(f"initial_weight must be >= 0, got {initial_weight!r}")
        if decay_timesteps < 1 or samples < 1 or batches < 1:
            raise ValueError(
                "decay_timesteps, samples and batches must be >= 1, got "
                f"{decay_timesteps}, {samples}, {batches}"
            )
        self.expert = expert
        self.obs_size = obs_size
        self.initial_weight = float(initial_weight)
        self.decay_timesteps = int(decay_timesteps)
        self.samples = int(samples)
        self.batches = int(batches)
        self.rng = rng
        self.start: int | None = None

    def weight(self, timesteps: int) -> float:
        """The weight after ``timesteps`` of fine-tuning."""
        return self.initial_weight * max(0.0, 1.0 - timesteps / self.decay_timesteps)

    def apply(self, policy: Any, observations: np.ndarray, timesteps: int) -> dict[str, float]:
        """One round on ``observations`` (M, D) of the latest rollout; returns ``imitation/*``."""
        if self.start is None:
            self.start = timesteps
        weight = self.weight(timesteps - self.start)
        if weight == 0.0:
            return {"imitation/weight": 0.0}
        pick = self.rng.choice(observations.shape[0], min(self.samples, observations.shape[0]),
                               replace=False)
        obs = observations[pick].astype(np.float32)
        answer = self.expert(dict(enumerate(obs[:, : self.obs_size])))
        labels = torch.as_tensor(np.stack([answer[i] for i in range(obs.shape[0])]))
        x = torch.as_tensor(obs)
        policy.set_training_mode(True)
        total = 0.0
        size = -(-obs.shape[0] // self.batches)
        for k in range(self.batches):
            rows = slice(k * size, (k + 1) * size)
            loss = imitation_loss(mean_action(policy, x[rows]), labels[rows])
            policy.optimizer.zero_grad()
            (weight * loss).backward()
            torch.nn.utils.clip_grad_norm_(_actor_parameters(policy), MAX_GRAD_NORM)
            policy.optimizer.step()
            total += float(loss.detach())
        policy.set_training_mode(False)
        return {"imitation/weight": weight, "imitation/action_mse": total / self.batches}
