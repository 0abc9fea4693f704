"""Training arguments: a dataclass with a docstring per field, shown by ``swarm-env train --help``.

Nothing here imports torch or Stable-Baselines3, so building the CLI stays cheap.

Seed plan (every start is drawn from its seed, so disjoint seeds are disjoint episodes):

* training environments and behaviour cloning: :data:`TRAIN_SEED_BASE` (10^9) and up;
* validation, the periodic evaluations during training that pick ``best_model.zip``:
  ``eval_seed_offset .. eval_seed_offset + eval_seeds - 1``, by default 10000 .. 10007;
* the held-out report, the default of ``swarm-env evaluate``: :data:`REPORT_SEED_BASE` ..
  ``REPORT_SEED_BASE + REPORT_SEED_COUNT - 1`` = 20000 .. 20019, never used to train, validate or
  select a model (:class:`TrainArgs` rejects validation seeds that meet it); defined in
  :mod:`baselines.seeds` (no torch, no ``training``) and re-exported here;
* a count ``--seeds M`` means 0 .. M-1, the seeds of the scripted controllers' reproduction runs:
  disjoint from training and validation, but not held out from the scripted controllers' design.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import json
import re
import types
import typing
from collections import Counter
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from baselines import controller_names
from baselines.seeds import (  # noqa: F401 (re-exported)
    REPORT_SEED_BASE,
    REPORT_SEED_COUNT,
    report_seeds,
)
from swarm_env.cli import KEY_VALUE_SEPARATOR, parse_key_values  # noqa: F401 (re-exported)
from swarm_env.config import EnvConfig, make_config, make_reward_config
from swarm_env.scenarios import SCENARIO_NAMES, make_scenario

ALGOS: tuple[str, ...] = ("ppo", "sac")
BACKENDS: tuple[str, ...] = ("sb3", "rllib")
"""Training backends: Stable-Baselines3 on the batch engine, or RLlib's PPO on Ray."""
ACTIVATIONS: tuple[str, ...] = ("relu", "tanh")
POLICIES: tuple[str, ...] = ("slots", "mlp")
CRITICS: tuple[str, ...] = ("local", "team")
LINEAR_HEAD = "linear"
"""SB3's action head: a linear map of all the features, with a bias."""
EQUIVARIANT_HEAD = "equivariant"
"""training.policy.EquivariantHead: one weight per vector feature, so the action rotates with the
world."""
ACTION_HEADS: tuple[str, ...] = (LINEAR_HEAD, EQUIVARIANT_HEAD)
"""Action heads of the PPO slots policy (``action_head``)."""
SEED_STRIDE: int = 1_000_003
"""Offset (a prime) between the environment seeds of runs with successive ``seed`` values, of
curriculum stages and of resumed runs, so their start streams never overlap."""
TRAIN_SEED_BASE: int = 1_000_000_000
"""Training environments (and behaviour cloning) are seeded from here up, far from every
evaluation seed (the seed plan is in the module docstring): no training episode starts where an
evaluation episode does."""
SEED_LIST_SEPARATOR = ","
_COUNT = re.compile(r"\d+", re.ASCII)
_SEED_ITEM = re.compile(r"(\d+)(?:-(\d+))?", re.ASCII)
"""A seed ``7`` or an inclusive range ``100-119``."""


@dataclass
class TrainArgs:
    """Arguments of :func:`training.train.train`."""

    out_dir: Path = Path("runs/ppo")
    """Run folder: logs/ (CSV, TensorBoard), checkpoints/, model.zip, args.json, summary.json."""
    algo: str = "ppo"
    """Algorithm: ppo (default) or sac."""
    scenarios: tuple[str, ...] = ("random_cluster",)
    """Start generators to train on (a mixture: one batch engine per scenario and N). Paper cases
    fix N, so list them only with their own N."""
    n_agents: tuple[int, ...] = (4,)
    """Swarm sizes N to train on (a mixture, as for scenarios)."""
    curriculum: tuple[int, ...] = ()
    """Optional curriculum over N: train on each N in turn for an equal share of total_timesteps
    (replaces n_agents). Every stage steps n_envs * curriculum[0] robots, so each N must divide
    that."""
    n_envs: int = 16
    """Swarm copies per batch engine (SB3 sees n_envs * N robot sub-envs per engine)."""
    max_steps: int = 500
    """Training episode horizon (env steps); evaluation uses eval_max_steps."""
    reward: dict[str, Any] = field(default_factory=dict)
    """Reward overrides, KEY=VALUE, fields of swarm_env.RewardConfig: mode (shaped or state),
    team_ratio, and the term weights band_links, spacing, angle, links_lost, effort."""
    env: dict[str, Any] = field(default_factory=dict)
    """Other environment overrides, KEY=VALUE (fields of swarm_env.EnvConfig, e.g. d2=1.1)."""
    total_timesteps: int = 1_000_000
    """Training budget in SB3 timesteps: one per robot per env step. 0 with bc: clone only (no RL
    update; model.zip is the clone)."""
    seed: int = 0
    """Seed of everything: torch, SB3, the environments, behaviour cloning."""
    learning_rate: float = 3e-4
    """Adam learning rate of the RL algorithm."""
    n_steps: int = 128
    """PPO: env steps per sub-env per rollout (the buffer holds n_steps * robots samples)."""
    batch_size: int = 1024
    """Minibatch size (samples)."""
    n_epochs: int = 5
    """PPO: passes over each rollout buffer."""
    gamma: float = 0.99
    """Discount factor per env step."""
    gae_lambda: float = 0.95
    """PPO: GAE lambda."""
    clip_range: float = 0.2
    """PPO: policy ratio clip."""
    ent_coef: float = 0.0
    """PPO: entropy bonus."""
    vf_coef: float = 0.5
    """PPO: value loss weight."""
    max_grad_norm: float = 0.5
    """Gradient norm clip."""
    target_kl: float | None = None
    """PPO: stop an update early once the approximate KL exceeds this (None: never)."""
    policy: str = "slots"
    """Network: slots (training.policy.NeighbourhoodExtractor: small MLPs shared across the
    neighbour slots, summed into force-like vectors, then the action head) or mlp (SB3's
    plain MLP on the flat observation)."""
    action_head: str = LINEAR_HEAD
    """PPO with policy=slots: linear (SB3's: all features, x and y mixed, a bias) or equivariant
    (training.policy.EquivariantHead: one weight per force-like vector, no bias, so the action
    rotates with the world and a formation whose per-link weights vanish rests)."""
    slot_hidden: int = 32
    """slots: hidden width of the pair and slot MLPs."""
    slot_channels: int = 4
    """slots: weighted vector sums of each kind (along q_s, across R_ot q_s)."""
    slot_pooled: int = 16
    """slots: invariant features summed over slots (mostly for the critic)."""
    critic: str = "local"
    """PPO with policy=slots: local (each robot's value from its own observation, IPPO) or team
    (a centralised critic, MAPPO: the value MLP reads the robot's view of the team state,
    training.critic; the actor is unchanged and acts on its observation alone)."""
    net_arch: tuple[int, ...] = (64, 64)
    """Hidden layer widths of the value network, and of the policy for policy=mlp (each its own
    MLP; the slots policy reads its action linearly off the extractor's features)."""
    activation: str = "relu"
    """Hidden activation: relu or tanh (relu clones the scripted controllers' kinked, saturating
    velocity fields far better in our tests)."""
    log_std_init: float = -1.0
    """PPO: initial log standard deviation of the Gaussian actions (normalised units)."""
    deadband: float = 0.0
    """PPO: norm (normalised units) below which the mean action is shrunk to exactly zero
    (training.policy.SettlingPolicy), in training and evaluation alike; 0 is SB3's policy."""
    reach_guard: bool = False
    """Train through the scripted laws' reach guard (:func:`baselines.protocol.guard_actions`):
    the env steps each robot's action bent so that no robot link in its table outgrows its
    reach, and the validation episodes act the same way. Evaluate the policy as
    ``ppo:PATH+guard``."""
    buffer_size: int = 50_000
    """SAC: replay buffer size (samples); each holds two observations."""
    learning_starts: int = 5_000
    """SAC: timesteps of random actions before learning."""
    bc: bool = False
    """Warm-start the policy by behaviour cloning from bc_expert before RL (training.bc), on the
    first scenario and N of the first stage."""
    bc_expert: str = "sequential"
    """Scripted controller whose actions are cloned (a baselines.make_controller name)."""
    bc_samples: int = 40_000
    """Robot observations collected per behaviour-cloning round from each engine of the first
    stage (every scenario and N of it)."""
    bc_max_steps: int = 0
    """Episode horizon (env steps) of the behaviour-cloning engines (0: max_steps). The laws
    close their last triangles late (lattice needs 44-110 s, 880-2200 steps at dt = 0.05 s),
    so a clone of them must see episodes that long."""
    bc_rounds: int = 3
    """Training data rounds: the first follows the expert, later ones the cloned policy (DAgger),
    all labelled with the expert's action; one more clone-driven round then measures the clone's
    error and feeds the critic."""
    bc_stride: int = 2
    """Record every bc_stride-th env step (consecutive observations are nearly equal)."""
    bc_noise: float = 0.1
    """Std of the Gaussian noise added to the executed actions while collecting (normalised
    units), so the data covers states off the expert's path."""
    bc_epochs: int = 15
    """Passes over the aggregated data per round."""
    bc_learning_rate: float = 1e-3
    """Adam learning rate of behaviour cloning."""
    bc_small_action_scale: float = 0.0
    """Weight behaviour cloning's squared error by (1 + s) / (|expert action| + s) with this s
    (normalised units; training.bc.action_weights), so the clone is accurate where the expert
    barely moves and the formation settles; 0 is the plain squared error."""
    bc_value: bool = True
    """Also fit the critic to the discounted returns of the last round (PPO only)."""
    imitation_weight: float = 0.0
    """PPO: initial weight of the imitation term of RL fine-tuning (training.bc.ImitationTerm):
    after each rollout, the rollout's states are labelled with bc_expert's action and the policy
    takes imitation_batches steps on weight * squared action error; 0 turns it off."""
    imitation_timesteps: int = 0
    """Timesteps over which the imitation weight falls linearly to 0 (0: total_timesteps)."""
    imitation_samples: int = 8_192
    """Rollout observations labelled by the expert per rollout."""
    imitation_batches: int = 8
    """Minibatch steps of the imitation term per rollout."""
    eval_every: int = 500_000
    """Evaluate with the shared rollout loop every this many timesteps (0: only at the end), on
    validation seeds; the best-scoring weights are kept as best_model.zip."""
    eval_seeds: int = 8
    """Episodes per N of each periodic evaluation (the validation seeds)."""
    eval_seed_offset: int = 10_000
    """First validation seed: the periodic evaluations use eval_seed_offset .. eval_seed_offset +
    eval_seeds - 1, which must avoid the held-out report seeds (20000 .. 20019) and the training
    seeds (1e9 and up)."""
    eval_max_steps: int = 1_000
    """Step budget of each periodic evaluation episode."""
    eval_n_agents: tuple[int, ...] = ()
    """N of the periodic evaluations (empty: the training N values)."""
    checkpoint_every: int = 500_000
    """Save checkpoints/model_<timesteps>.zip every this many timesteps (0: final model only)."""
    resume: Path | None = None
    """Checkpoint .zip to continue from: its weights, optimiser state and timestep count go into
    the network these arguments build (pass the run's own arguments; a checkpoint of another
    network is refused). Only tensors and plain settings are read (training.checkpoint)."""
    trust_checkpoint: bool = False
    """resume: load the checkpoint with SB3's own loader instead, which unpickles its objects and
    so runs code from the file, and takes its saved hyper-parameters; only for a file you
    trust."""
    device: str = "cpu"
    """torch device (cpu, cuda, cuda:1, mps); a GPU device must be present."""
    torch_threads: int = 1
    """torch.set_num_threads. One, although the budget is two cores: the networks are small, so a
    second thread bought nothing on an idle 2-core machine (0.07 vs 0.08 s per 8 minibatches of
    1024), while with another busy process on the cores its busy-waiting made updates 30x slower
    and a whole run 5x slower."""
    progress_bar: bool = True
    """Show a tqdm progress bar."""
    tensorboard: bool = True
    """Write TensorBoard logs next to the CSV (needs the tensorboard package)."""
    verbose: int = 0
    """SB3 verbosity (1 also prints the logged table every update)."""
    backend: str = "sb3"
    """sb3 (Stable-Baselines3 on the batch engine) or rllib (RLlib's PPO on Ray, one shared
    policy through the ParallelEnv: training.rllib). rllib trains RLlib's MLP (net_arch,
    activation) and reads the reward, env, scenarios, n_agents, curriculum, max_steps and the PPO
    fields; it refuses sac, bc, resume, deadband and target_kl, and ignores policy, slot_*,
    log_std_init, n_envs and eval_every (SB3's)."""
    ray_address: str | None = None
    """rllib: Ray cluster to join, auto or HOST:PORT (None: start a local Ray)."""
    num_env_runners: int = 1
    """rllib: Ray actors sampling episodes (0: sample in the driver process)."""
    envs_per_env_runner: int = 1
    """rllib: environments stepped together by each env runner."""

    def __post_init__(self) -> None:
        self.out_dir = Path(self.out_dir)
        self.resume = None if self.resume in (None, "") else Path(self.resume)
        for name in ("scenarios", "n_agents", "curriculum", "net_arch", "eval_n_agents"):
            value = getattr(self, name)
            if isinstance(value, (str, int)):
                value = (value,)
            setattr(self, name, tuple(value))
        self.reward, self.env = dict(self.reward), dict(self.env)
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {self.policy!r}")
        if self.critic not in CRITICS:
            raise ValueError(f"critic must be one of {CRITICS}, got {self.critic!r}")
        if self.action_head not in ACTION_HEADS:
            raise ValueError(
                f"action_head must be one of {ACTION_HEADS}, got {self.action_head!r}"
            )
        if self.action_head == EQUIVARIANT_HEAD and (self.algo != "ppo" or self.policy != "slots"):
            raise ValueError(
                "action_head='equivariant' needs algo='ppo' and policy='slots' (it reads the slot "
                f"extractor's vectors), got algo={self.algo!r}, policy={self.policy!r}"
            )
        if self.critic == "team" and (self.algo != "ppo" or self.policy != "slots"):
            raise ValueError(
                f"critic='team' needs algo='ppo' and policy='slots', got algo={self.algo!r}, "
                f"policy={self.policy!r}"
            )
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {self.activation!r}")
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {ALGOS}, got {self.algo!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        _check_int("num_env_runners", self.num_env_runners, minimum=0)
        _check_int("envs_per_env_runner", self.envs_per_env_runner, minimum=1)
        if self.backend == "rllib":
            _check_rllib_fields(self)
        unknown = [s for s in self.scenarios if s not in SCENARIO_NAMES]
        if not self.scenarios or unknown:
            raise ValueError(
                f"scenarios must be names among {', '.join(SCENARIO_NAMES)}, got {self.scenarios}"
            )
        _check_int("total_timesteps", self.total_timesteps, minimum=0 if self.bc else 1)
        for name in ("n_envs", "max_steps", "n_steps", "batch_size",
                     "n_epochs", "buffer_size", "bc_samples", "bc_rounds", "bc_stride",
                     "bc_epochs", "imitation_samples", "imitation_batches", "eval_seeds",
                     "eval_max_steps", "torch_threads", "slot_hidden", "slot_channels",
                     "slot_pooled"):
            _check_int(name, getattr(self, name), minimum=1)
        for name in ("eval_every", "checkpoint_every", "learning_starts", "seed", "bc_max_steps",
                     "imitation_timesteps",
                     "eval_seed_offset", "verbose"):
            _check_int(name, getattr(self, name), minimum=0)
        for name in ("n_agents", "curriculum", "net_arch", "eval_n_agents"):
            for value in getattr(self, name):
                _check_int(f"{name} entry", value, minimum=1)
        if not self.n_agents:
            raise ValueError("n_agents must list at least one N")
        for name in ("learning_rate", "bc_learning_rate", "clip_range", "max_grad_norm"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("gamma", "gae_lambda"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in (0, 1], got {getattr(self, name)!r}")
        _check_validation_seeds(self.eval_seed_offset, self.eval_seeds)
        if not self.deadband >= 0:
            raise ValueError(f"deadband must be >= 0, got {self.deadband!r}")
        if not self.imitation_weight >= 0:
            raise ValueError(f"imitation_weight must be >= 0, got {self.imitation_weight!r}")
        if self.imitation_weight and self.algo != "ppo":
            raise ValueError("imitation_weight needs algo='ppo' (it acts after each rollout)")
        if self.bc_noise < 0:
            raise ValueError(f"bc_noise must be >= 0, got {self.bc_noise!r}")
        if not self.bc_small_action_scale >= 0:
            raise ValueError(
                f"bc_small_action_scale must be >= 0, got {self.bc_small_action_scale!r}"
            )
        if self.curriculum:
            robots = self.n_envs * self.curriculum[0]
            bad = [n for n in self.curriculum if robots % n]
            if bad:
                raise ValueError(
                    f"curriculum: every stage steps n_envs * curriculum[0] = {robots} robots, "
                    f"which N = {bad} do not divide; pick n_envs so that they do"
                )
        if self.resume is not None and not self.resume.is_file():
            raise FileNotFoundError(f"resume checkpoint {str(self.resume)!r} does not exist")
        if self.bc_expert not in controller_names():
            raise ValueError(
                f"bc_expert must be a scripted controller, one of {', '.join(controller_names())}"
                f"; got {self.bc_expert!r}"
            )
        _check_device(self.device)
        for engines, _ in self.stages():  # builds every config: named errors on bad fields
            for config, _ in engines:
                # Paper cases fix N: a mismatch surfaces only when a start is drawn.
                make_scenario(config.scenario, n_agents=config.n_agents,
                              rng=np.random.default_rng(0), d1=config.d1, d2=config.d2)

    # -- derived --------------------------------------------------------------------------------
    def env_config(self, scenario: str, n_agents: int | None, **overrides: Any) -> EnvConfig:
        """The environment configuration of one engine."""
        reward = make_reward_config(**self.reward)
        fields = {"max_steps": self.max_steps, **self.env, **overrides}
        return make_config(scenario=scenario, n_agents=n_agents, reward=reward, **fields)

    def stages(self) -> list[tuple[list[tuple[EnvConfig, int]], int]]:
        """Training stages: ``[(engines as (config, copies), timesteps), ...]``."""
        if not self.curriculum:
            engines = [
                (self.env_config(s, n), self.n_envs) for s in self.scenarios for n in self.n_agents
            ]
            return [(engines, self.total_timesteps)]
        robots = self.n_envs * self.curriculum[0]
        share = self.total_timesteps // len(self.curriculum)
        out = []
        for k, n in enumerate(self.curriculum):
            steps = share if k < len(self.curriculum) - 1 else self.total_timesteps - k * share
            out.append(([(self.env_config(s, n), robots // n) for s in self.scenarios], steps))
        return out

    def training_n_agents(self) -> tuple[int, ...]:
        """Every N trained on."""
        return tuple(dict.fromkeys(self.curriculum or self.n_agents))

    def to_json(self) -> dict[str, Any]:
        """A JSON-able dict (paths as strings)."""
        out = dataclasses.asdict(self)
        for key, value in out.items():
            if isinstance(value, Path):
                out[key] = str(value)
            elif isinstance(value, tuple):
                out[key] = list(value)
        return out

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> TrainArgs:
        """Inverse of :meth:`to_json`."""
        return cls(**data)

    def save(self, path: Path) -> None:
        """Write :meth:`to_json` to ``path``."""
        path.write_text(json.dumps(self.to_json(), indent=2) + "\n")


def _check_device(device: str) -> None:
    """Refuse a torch device string that torch cannot parse or a GPU this machine lacks."""
    if device == "cpu":
        return
    import torch

    try:
        parsed = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ValueError(f"device must be a torch device such as cpu or cuda, got {device!r} "
                         f"({exc})") from None
    if parsed.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise ValueError(
                f"device={device!r}, but torch sees no CUDA GPU here (torch "
                f"{torch.__version__}); train with --device cpu"
            )
        if parsed.index is not None and parsed.index >= count:
            raise ValueError(f"device={device!r}, but torch sees {count} CUDA GPU(s)")
    elif parsed.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError(f"device={device!r}, but MPS is not available here; use --device cpu")


def _check_rllib_fields(args: TrainArgs) -> None:
    """Refuse the SB3-only settings that would change a run, so none is silently dropped."""
    refused = {
        "algo": (args.algo != "ppo", "RLlib trains PPO only here"),
        "bc": (args.bc, "behaviour cloning warms up an SB3 policy"),
        "resume": (args.resume is not None, "resume loads an SB3 .zip"),
        "deadband": (args.deadband != 0.0, "the deadband is part of SB3's SettlingPolicy"),
        "target_kl": (args.target_kl is not None, "SB3's early stop has no RLlib twin here"),
        "critic": (args.critic != "local", "the team critic is an SB3 policy"),
        "action_head": (args.action_head != LINEAR_HEAD, "the equivariant head is an SB3 policy"),
        "imitation_weight": (args.imitation_weight != 0, "the imitation term acts on SB3"),
        "reach_guard": (args.reach_guard, "the guard is part of the SB3 adapter"),
    }
    bad = [f"{name} ({why})" for name, (hit, why) in refused.items() if hit]
    if bad:
        raise ValueError(
            f"backend=rllib does not take {', '.join(bad)}; leave them at their defaults or "
            "train with backend=sb3"
        )


def _check_validation_seeds(offset: int, count: int) -> None:
    """Validation seeds must not meet the held-out report seeds or the training seeds."""
    stop = offset + count
    if offset < REPORT_SEED_BASE + REPORT_SEED_COUNT and stop > REPORT_SEED_BASE:
        raise ValueError(
            f"validation seeds {offset} .. {stop - 1} (eval_seed_offset, eval_seeds) overlap the "
            f"held-out report seeds {REPORT_SEED_BASE} .. "
            f"{REPORT_SEED_BASE + REPORT_SEED_COUNT - 1}; pick an eval_seed_offset outside them "
            "(the default is 10000)"
        )
    if stop > TRAIN_SEED_BASE:
        raise ValueError(
            f"validation seeds {offset} .. {stop - 1} reach the training seeds ({TRAIN_SEED_BASE} "
            "and up); lower eval_seed_offset or eval_seeds"
        )


def parse_seeds(tokens: str | typing.Sequence[str]) -> list[int]:
    """Seeds from the ``--seeds`` syntax.

    A lone integer ``M`` is a count, seeds ``0 .. M-1`` (``"10"``); otherwise every item is a seed
    (``"3 5 7"``) or an inclusive range ``LO-HI`` (``"100-119"``), mixed freely
    (``"100-104 200"``); items are separated by spaces or commas. A lone seed is written as a
    range (``"10-10"``). Order is kept; a seed named twice is an error, since it would count one
    start twice in every mean.

    Raises:
        ValueError: naming the offending item.
    """
    raw = tokens.split() if isinstance(tokens, str) else list(tokens)
    items = [
        item.strip()
        for token in raw
        for item in str(token).split(SEED_LIST_SEPARATOR)
        if item.strip()
    ]
    if not items:
        raise ValueError("expected a count, seeds or ranges LO-HI, got nothing")
    if len(items) == 1 and _COUNT.fullmatch(items[0]):
        count = int(items[0])
        if count < 1:
            raise ValueError(
                f"a count of seeds must be >= 1, got {items[0]!r} (write 0-0 for seed 0 alone)"
            )
        return list(range(count))
    seeds: list[int] = []
    for item in items:
        match = _SEED_ITEM.fullmatch(item)
        if match is None:
            raise ValueError(
                f"{item!r} is not a seed or a range LO-HI of non-negative integers "
                "(e.g. 7, 100-119)"
            )
        lo, hi = match.group(1), match.group(2)
        if hi is None:
            seeds.append(int(lo))
        elif int(lo) > int(hi):
            raise ValueError(f"range {item!r} is empty: write LO-HI with LO <= HI")
        else:
            seeds.extend(range(int(lo), int(hi) + 1))
    twice = sorted(s for s, n in Counter(seeds).items() if n > 1)
    if twice:
        raise ValueError(f"seeds named more than once: {', '.join(map(str, twice))}")
    return seeds


class SeedsAction(argparse.Action):
    """argparse action for ``--seeds``: :func:`parse_seeds` on the tokens, errors named."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        """Store the parsed seeds; a bad token is an argparse error naming it."""
        try:
            seeds = parse_seeds(values if isinstance(values, list) else [values])
        except ValueError as err:
            raise argparse.ArgumentError(self, str(err)) from None
        setattr(namespace, self.dest, seeds)


def _check_int(name: str, value: Any, *, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an int, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")


# -- argparse from the dataclass ------------------------------------------------------------------
@cache
def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass, read from its source (``{}`` without it)."""
    try:
        tree = ast.parse(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs = {}
    for stmt, nxt in zip(body, body[1:], strict=False):
        if (
            isinstance(stmt, ast.AnnAssign)
            and isinstance(stmt.target, ast.Name)
            and isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        ):
            docs[stmt.target.id] = " ".join(nxt.value.value.split())
    return docs


def _strip_optional(hint: Any) -> tuple[Any, bool]:
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return rest[0], True
    return hint, False


def add_dataclass_arguments(parser: argparse.ArgumentParser, cls: type = TrainArgs) -> None:
    """One ``--field-name`` option per field of ``cls``, its docstring as help."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        help_text = f"{docs.get(f.name, '')} (default: {default!r})"
        hint, optional = _strip_optional(hints[f.name])
        origin = typing.get_origin(hint)
        if hint is bool:
            parser.add_argument(
                flag, dest=f.name, action=argparse.BooleanOptionalAction, default=default,
                help=help_text,
            )
        elif origin is tuple:
            item = typing.get_args(hint)[0]
            parser.add_argument(
                flag, dest=f.name, nargs="*", type=item, default=default, help=help_text,
                metavar=item.__name__.upper(),
            )
        elif origin is dict:
            parser.add_argument(
                flag, dest=f.name, nargs="*", default=[], help=help_text, metavar="KEY=VALUE"
            )
        else:
            kind = hint
            if optional:
                def kind(raw: str, base: Any = hint) -> Any:
                    return None if raw.lower() == "none" else base(raw)
            parser.add_argument(flag, dest=f.name, type=kind, default=default, help=help_text)


def from_namespace(ns: argparse.Namespace, cls: type = TrainArgs) -> Any:
    """Build ``cls`` from the options added by :func:`add_dataclass_arguments`."""
    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        value = getattr(ns, f.name)
        if typing.get_origin(_strip_optional(hints[f.name])[0]) is dict and isinstance(
            value, list
        ):
            value = parse_key_values(value, "--" + f.name.replace("_", "-"))
        values[f.name] = value
    return cls(**values)
