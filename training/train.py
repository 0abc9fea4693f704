"""``train(args) -> Path``: shared-parameter PPO (or SAC) over the batch engine.

One policy drives every robot (parameter sharing through :class:`training.vec_env.SwarmVecEnv`).
The run folder gets ``logs/progress.csv`` and TensorBoard events with SB3's own keys plus every
``reward/*``, ``metric/*`` and ``episode_end/metric/*`` term of the adapter, ``eval/N<n>/*``
from periodic evaluations with the shared rollout loop (:func:`baselines.scoring.score`),
``checkpoints/``, the final ``model.zip``, ``best_model.zip`` (the best periodic evaluation on
the validation seeds, by :func:`validation_score`), ``bc_model.zip`` (the clone before RL, with
``bc``), ``args.json``, ``summary.json`` (wall time, timesteps)
and ``learning_curve.png``.

Seeding: ``args.seed`` seeds torch, SB3 and the behaviour-cloning noise; the environments are
seeded from :data:`training.args.TRAIN_SEED_BASE` up, away from every evaluation seed. Two runs
with the same arguments on the same machine and thread count give the same curves. A resumed run
continues the checkpoint's weights, optimiser and timestep count with environments reseeded from
that count: deterministic given the checkpoint, though not bit-identical to an uninterrupted run
(the episodes in flight are restarted).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

from baselines.protocol import ArrayController, ReachGuarded
from baselines.scoring import EPISODE_METRICS, score, summarise, validation_score
from swarm_env.vector import BatchEnv
from training.args import LINEAR_HEAD, SEED_STRIDE, TRAIN_SEED_BASE, TrainArgs
from training.checkpoint import load_training_state
from training.critic import ActorCriticExtractor, CentralCriticPolicy
from training.evaluate import plot_learning_curves
from training.policy import (
    ALGORITHMS,
    LocalNeighbourhoodExtractor,
    NeighbourhoodExtractor,
    PolicyController,
    SettlingPolicy,
)
from training.vec_env import SwarmVecEnv

MODEL_FILE = "model.zip"
BEST_MODEL_FILE = "best_model.zip"
"""The weights with the best :func:`validation_score` among the periodic evaluations."""
BC_MODEL_FILE = "bc_model.zip"
"""The behaviour-cloned policy before any RL update (with ``bc``), to score what RL adds."""
BC_SEED_OFFSET: int = 7_919
"""Offset of the behaviour-cloning seeds from the training environments' (a prime)."""
IMITATION_SEED_OFFSET: int = 104_729
"""Offset of the imitation term's sample choice from ``args.seed`` (a prime)."""


ROLLOUT_STATE: tuple[str, ...] = (
    "_last_obs",
    "_last_episode_starts",
    "_last_original_obs",
    "ep_info_buffer",
    "ep_success_buffer",
)
"""SB3 attributes left out of saved models: the last rollout's observations of every sub-env
(2 MB at 336 sub-envs of 1144 floats) and episode buffers. A resumed run restarts its episodes
anyway (see the module docstring), and a policy needs none of them to act."""


def save_model(model: BaseAlgorithm, path: Path) -> None:
    """Save ``model`` (weights, optimiser, hyper-parameters) without :data:`ROLLOUT_STATE`."""
    model.save(path, exclude=list(ROLLOUT_STATE))


def _env_seed(args: TrainArgs, stage: int, timesteps: int) -> int:
    return TRAIN_SEED_BASE + SEED_STRIDE * (args.seed + stage) + timesteps


def make_vec_env(args: TrainArgs, stage: int = 0) -> VecEnv:
    """The monitored adapter over the engines of one training stage."""
    engines, _ = args.stages()[stage]
    return VecMonitor(
        SwarmVecEnv(
            [BatchEnv(copies, config) for config, copies in engines],
            critic_state=args.critic == "team",
            reach_guard=args.reach_guard,
        )
    )


def bc_engines(args: TrainArgs) -> list[BatchEnv]:
    """Behaviour cloning's engines: those of the first stage, with episodes of bc_max_steps."""
    engines, _ = args.stages()[0]
    out = []
    for config, copies in engines:
        horizon = args.bc_max_steps or config.max_steps
        out.append(BatchEnv(copies, dataclasses.replace(config, max_steps=horizon)))
    return out


def policy_kwargs(args: TrainArgs, obs_size: int | None = None) -> dict[str, Any]:
    """SB3 ``policy_kwargs`` of the configured network.

    Args:
        args: the run's arguments.
        obs_size: a robot's observation length (needed with ``critic="team"``, where the
            adapter appends the critic block after it).
    """
    activation = {"relu": torch.nn.ReLU, "tanh": torch.nn.Tanh}[args.activation]
    net_arch = list(args.net_arch)
    out: dict[str, Any] = {"activation_fn": activation}
    if args.policy == "slots":
        local = args.env.get("observation", "two_hop") == "local"
        out["features_extractor_class"] = (
            LocalNeighbourhoodExtractor if local else NeighbourhoodExtractor
        )
        out["features_extractor_kwargs"] = {
            "hidden": args.slot_hidden,
            "channels": args.slot_channels,
            "pooled": args.slot_pooled,
        }
        # Separate extractors: value gradients must not reshape the cloned policy's features.
        out["share_features_extractor"] = False
        critic = "vf" if args.algo == "ppo" else "qf"
        out["net_arch"] = {"pi": [], critic: net_arch}
        if args.critic == "team":
            if obs_size is None:
                raise ValueError("critic='team' needs the robot observation size (obs_size)")
            out["features_extractor_class"] = ActorCriticExtractor
            out["features_extractor_kwargs"] |= {"obs_size": obs_size, "local": local}
            # One extractor computes both parts; the value MLP reads only the critic block.
            out["share_features_extractor"] = True
    elif args.algo == "ppo":
        out["net_arch"] = {"pi": net_arch, "vf": net_arch}
    else:
        out["net_arch"] = net_arch
    if args.algo == "ppo":
        out["log_std_init"] = args.log_std_init
        out["deadband"] = args.deadband
        if args.action_head != LINEAR_HEAD:
            # Only when set: a linear-head run's policy_kwargs stay those of earlier checkpoints.
            out["action_head"] = args.action_head
    return out


def build_model(args: TrainArgs, venv: VecEnv) -> BaseAlgorithm:
    """A fresh PPO or SAC model with the arguments' hyper-parameters."""
    common: dict[str, Any] = {
        "learning_rate": args.learning_rate,
        "batch_size": args.batch_size,
        "gamma": args.gamma,
        "seed": args.seed,
        "device": args.device,
        "verbose": args.verbose,
        "policy_kwargs": policy_kwargs(args, getattr(venv.unwrapped, "robot_obs_size", None)),
    }
    if args.algo == "ppo":
        return ALGORITHMS["ppo"](
            CentralCriticPolicy if args.critic == "team" else SettlingPolicy,
            venv,
            n_steps=args.n_steps,
            n_epochs=args.n_epochs,
            gae_lambda=args.gae_lambda,
            clip_range=args.clip_range,
            ent_coef=args.ent_coef,
            vf_coef=args.vf_coef,
            max_grad_norm=args.max_grad_norm,
            target_kl=args.target_kl,
            **common,
        )
    return ALGORITHMS["sac"](
        "MlpPolicy",
        venv,
        buffer_size=args.buffer_size,
        learning_starts=args.learning_starts,
        **common,
    )


class _ProgressBar(BaseCallback):
    """A tqdm bar over the run's timesteps."""

    def __init__(self, total: int) -> None:
        super().__init__()
        self.total = total
        self.bar: Any = None

    def _on_training_start(self) -> None:
        if self.bar is None:
            from tqdm.auto import tqdm

            self.bar = tqdm(
                total=self.total, initial=self.num_timesteps, unit="step", dynamic_ncols=True
            )

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _TermLogger(BaseCallback):
    """Records the adapter's ``reward/*`` / ``metric/*`` means once per ``every`` timesteps."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self.last = 0

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.num_timesteps - self.last < self.every:
            return
        self.last = self.num_timesteps
        adapter = self.training_env.unwrapped
        for key, value in adapter.pop_log_terms().items():
            self.logger.record(key, value)


class _Imitation(BaseCallback):
    """Applies :class:`training.bc.ImitationTerm` to each rollout before the PPO update."""

    def __init__(self, term: Any) -> None:
        super().__init__()
        self.term = term

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer
        obs = buffer.observations.reshape(-1, buffer.observations.shape[-1])
        for key, value in self.term.apply(self.model.policy, obs, self.num_timesteps).items():
            self.logger.record(key, value)


def imitation_callback(args: TrainArgs, venv: VecEnv) -> BaseCallback | None:
    """The imitation term's callback, or None when ``imitation_weight`` is 0."""
    if not args.imitation_weight:
        return None
    from baselines import make_controller
    from training.bc import ImitationTerm

    adapter = venv.unwrapped
    return _Imitation(
        ImitationTerm(
            make_controller(args.bc_expert, adapter.engines[0]),
            obs_size=adapter.robot_obs_size,
            initial_weight=args.imitation_weight,
            decay_timesteps=args.imitation_timesteps or args.total_timesteps or 1,
            samples=args.imitation_samples,
            batches=args.imitation_batches,
            rng=np.random.default_rng(args.seed + IMITATION_SEED_OFFSET),
        )
    )


class _PeriodicEval(BaseCallback):
    """Every ``every`` timesteps, score the deterministic policy with the shared rollout loop on
    the validation seeds; keep the best-scoring weights as ``best_model.zip``."""

    def __init__(self, args: TrainArgs, out_dir: Path) -> None:
        super().__init__()
        self.args = args
        self.path = out_dir / "eval_during_training.jsonl"
        self.best_path = out_dir / BEST_MODEL_FILE
        self.next: int | None = None
        self.best: dict[str, float] | None = None

    def _on_training_start(self) -> None:
        self.next = _next_multiple(self.num_timesteps, self.args.eval_every)

    def _on_step(self) -> bool:
        if self.next is not None and self.num_timesteps >= self.next:
            self.run()
            while self.next <= self.num_timesteps:
                self.next += self.args.eval_every
        return True

    def run(self) -> dict[int, dict[str, dict[str, float]]]:
        a = self.args
        policy = PolicyController(self.model, name="training")

        def factory(env: Any) -> ArrayController:
            return ReachGuarded(policy, env.layout, env.config) if a.reach_guard else policy

        seeds = range(a.eval_seed_offset, a.eval_seed_offset + a.eval_seeds)
        out = {}
        for n in a.eval_n_agents or a.training_n_agents():
            summary = summarise(
                score(
                    factory, n, seeds, scenario=a.scenarios[0],
                    max_steps=a.eval_max_steps, env_overrides=a.env,
                )
            )
            out[n] = summary
            for metric in EPISODE_METRICS:
                self.logger.record(f"eval/N{n}/{metric}", summary[metric]["mean"])
        value = validation_score(out)
        self.logger.record("eval/score", value)
        # Strictly better only: on a tie the earlier (closer to the warm start) weights stay.
        if self.best is None or value > self.best["score"]:
            self.best = {"score": value, "timesteps": self.num_timesteps}
            save_model(self.model, self.best_path)
        with self.path.open("a") as fh:
            record = {"timesteps": self.num_timesteps, "score": value, "summary": out}
            fh.write(json.dumps(record, default=str) + "\n")
        return out


class _Checkpoints(BaseCallback):
    """Saves ``checkpoints/model_<timesteps>.zip`` every ``every`` timesteps."""

    def __init__(self, every: int, folder: Path) -> None:
        super().__init__()
        self.every = every
        self.folder = folder
        self.next: int | None = None

    def _on_training_start(self) -> None:
        self.next = _next_multiple(self.num_timesteps, self.every)

    def _on_step(self) -> bool:
        if self.next is not None and self.num_timesteps >= self.next:
            self.folder.mkdir(parents=True, exist_ok=True)
            save_model(self.model, self.folder / f"model_{self.num_timesteps}.zip")
            while self.next <= self.num_timesteps:
                self.next += self.every
        return True


def _logger(args: TrainArgs, out_dir: Path, resumed_at: int | None) -> Any:
    formats = ["csv"]
    if args.verbose:
        formats.append("stdout")
    if args.tensorboard:
        try:
            import tensorboard  # noqa: F401

            formats.append("tensorboard")
        except ImportError:
            import warnings

            warnings.warn("tensorboard is missing: CSV logs only (pip install tensorboard)",
                          stacklevel=3)
    folder = out_dir / ("logs" if resumed_at is None else f"logs_resumed_{resumed_at}")
    return configure(str(folder), formats)


def train(args: TrainArgs) -> Path:
    """Train a shared policy; returns the path of the final ``model.zip``.

    Args:
        args: every setting (see :class:`training.args.TrainArgs`).
    """
    torch.set_num_threads(args.torch_threads)
    out_dir = args.out_dir
    out_dir.mkdir(parents=True, exist_ok=True)
    args.save(out_dir / ("args.json" if args.resume is None else "args_resumed.json"))
    started = time.perf_counter()
    stages = args.stages()
    algo = ALGORITHMS[args.algo]

    venv = make_vec_env(args, 0)
    bc_stats: dict[str, float] = {}
    if args.resume is None:
        model = build_model(args, venv)
        resumed_at = None
    elif args.trust_checkpoint:
        model = algo.load(args.resume, env=venv, device=args.device)
        resumed_at = int(model.num_timesteps)
        set_random_seed(args.seed + resumed_at)
    else:
        # Weights, optimiser state and counters only, into the network these arguments build.
        model = build_model(args, venv)
        resumed_at = load_training_state(model, args.resume, args.algo)
        set_random_seed(args.seed + resumed_at)
    model.set_logger(_logger(args, out_dir, resumed_at))
    done = int(model.num_timesteps)
    stage, stage_start = _stage_at(stages, done)
    if stage != 0:
        venv = make_vec_env(args, stage)
        model.set_env(venv)
    venv.seed(_env_seed(args, stage, done))

    if args.bc and args.resume is None:
        from training.bc import warm_start

        bc_started = time.perf_counter()
        bc_stats = warm_start(
            model,
            bc_engines(args),
            expert_name=args.bc_expert,
            n_samples=args.bc_samples,
            rounds=args.bc_rounds,
            stride=args.bc_stride,
            noise=args.bc_noise,
            epochs=args.bc_epochs,
            learning_rate=args.bc_learning_rate,
            fit_value=args.bc_value and args.algo == "ppo",
            gamma=args.gamma,
            seed=_env_seed(args, 0, 0) + BC_SEED_OFFSET,
            logger=model.logger,
            critic_n_max=venv.unwrapped.n_max if args.critic == "team" else None,
            small_action_scale=args.bc_small_action_scale,
        )
        bc_stats["bc/wall_s"] = time.perf_counter() - bc_started
        if args.algo == "ppo":
            # Cloning fitted the mean; exploration restarts from the configured spread.
            with torch.no_grad():
                model.policy.log_std.fill_(args.log_std_init)
        save_model(model, out_dir / BC_MODEL_FILE)

    progress = _ProgressBar(args.total_timesteps) if args.progress_bar else None
    evaluator = _PeriodicEval(args, out_dir)
    callbacks: list[BaseCallback] = [
        _TermLogger(args.n_steps * venv.num_envs if args.algo == "ppo" else venv.num_envs * 100),
        evaluator,
        _Checkpoints(args.checkpoint_every, out_dir / "checkpoints"),
    ]
    if progress is not None:
        callbacks.append(progress)
    imitation = imitation_callback(args, venv)
    if imitation is not None:
        callbacks.insert(0, imitation)
    callback = CallbackList(callbacks)
    reached: dict[int, int] = {}
    try:
        for k in range(stage, len(stages)):
            if k != stage:
                venv = make_vec_env(args, k)
                venv.seed(_env_seed(args, k, int(model.num_timesteps)))
                model.set_env(venv)
            stage_end = stage_start + stages[k][1]
            remaining = stage_end - int(model.num_timesteps)
            if remaining > 0:
                reached[k] = _warn_short_stage(
                    k, remaining, venv.num_envs,
                    args.n_steps if args.algo == "ppo" else None, args.max_steps,
                )
                model.learn(
                    remaining,
                    callback=callback,
                    reset_num_timesteps=False,
                    log_interval=1,
                    progress_bar=False,
                )
            stage_start = stage_end
    finally:
        if progress is not None:
            progress.close()
    path = out_dir / MODEL_FILE
    save_model(model, path)
    if getattr(evaluator, "model", None) is None:
        # No RL update ran (a clone only), so learn() never bound the evaluator.
        evaluator.init_callback(model)
    final_eval = evaluator.run()
    model.logger.dump(int(model.num_timesteps))
    wall = time.perf_counter() - started
    summary = {
        "model": str(path),
        "timesteps": int(model.num_timesteps),
        "env_steps": int(model.num_timesteps) // venv.num_envs,
        "wall_s": wall,
        "resumed_at": resumed_at,
        "bc": bc_stats,
        "episode_steps_reached": reached,
        "final_eval": final_eval,
        "best": evaluator.best,
        "torch_threads": torch.get_num_threads(),
        "checkpoint_bytes": path.stat().st_size,
    }
    (out_dir / ("summary.json" if resumed_at is None else "summary_resumed.json")).write_text(
        json.dumps(summary, indent=2, default=str) + "\n"
    )
    if resumed_at is None and (out_dir / "logs" / "progress.csv").is_file():
        plot_learning_curves({out_dir.name: out_dir}, out_dir / "learning_curve.png")
    return path


def episode_steps_reached(timesteps: int, robots: int, n_steps: int | None) -> int:
    """Env steps each sub-env takes in a stage of ``timesteps`` that starts fresh episodes.

    Every stage (and every resumed run) starts its episodes together and the copies step in
    lockstep, so a stage whose budget is below ``robots * max_steps`` never trains on the states
    of an episode's later steps: at 735 robot sub-envs and 1500-step episodes a 0.5 M PPO
    stage of 128-step rollouts stops at step 768.

    Args:
        timesteps: the stage's robot timesteps in this call.
        robots: its robot sub-envs (``VecEnv.num_envs``).
        n_steps: PPO's rollout length (learn() runs whole rollouts); None for off-policy.
    """
    steps = math.ceil(timesteps / robots)
    if n_steps:
        steps = math.ceil(steps / n_steps) * n_steps
    return steps


def _warn_short_stage(stage: int, timesteps: int, robots: int, n_steps: int | None,
                      max_steps: int) -> int:
    """:func:`episode_steps_reached`, with a warning when it ends before the episodes do."""
    reached = episode_steps_reached(timesteps, robots, n_steps)
    if reached < max_steps:
        warnings.warn(
            f"stage {stage}: {timesteps} timesteps over {robots} robot sub-envs reach step "
            f"{reached} of {max_steps}-step episodes, so no state after step {reached} is "
            f"trained on; give at least {robots * max_steps} timesteps, fewer --n-envs or a "
            "shorter --max-steps",
            stacklevel=3,
        )
    return reached


def _next_multiple(timesteps: int, every: int) -> int | None:
    """The first multiple of ``every`` after ``timesteps`` (None when ``every`` is 0: never)."""
    return (timesteps // every + 1) * every if every else None


def _stage_at(stages: list[tuple[Any, int]], timesteps: int) -> tuple[int, int]:
    """(stage index, its first timestep) for a run that has done ``timesteps``."""
    start = 0
    for k, (_, steps) in enumerate(stages):
        if timesteps < start + steps or k == len(stages) - 1:
            return k, start
        start += steps
    return len(stages) - 1, start

