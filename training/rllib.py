"""RLlib training on Ray: one PPO policy shared by every robot, and its checkpoints as controllers.

``swarm-env train --backend rllib`` calls :func:`train_rllib`; ``swarm-env evaluate --controller
rllib:PATH`` loads :class:`RLlibController`, which the shared rollout loop scores like every other
controller. This module imports Ray and is imported only on those two paths: ``import swarm_env``,
``baselines`` and the Stable-Baselines3 path never load it (``tests/test_ray.py``).

The environment is :class:`SwarmMultiAgentEnv`, a small adapter rather than RLlib's own
``ParallelPettingZooEnv``. That wrapper works on one configuration (the tests run it), but it
fixes the agents and the spaces from a single env built at construction, while a run here trains
on a mixture of scenarios and swarm sizes and on a curriculum over N: robots ``robot_0 ..
robot_{N-1}`` come and go between episodes. The adapter holds one ParallelEnv per configuration,
declares every robot name of the largest N, draws each episode's configuration in turn and its
start seed from its own generator, and moves to the next curriculum stage when the driver says
so (:meth:`SwarmMultiAgentEnv.set_stage`). Each ParallelEnv is the env of ``swarm_env``: the same
reward, observation and termination as the SB3 path.

Run folder (``args.out_dir``): ``args.json``; ``checkpoint/`` (the final
``Algorithm.save_to_path`` checkpoint, which ``Algorithm.from_checkpoint`` restores, its policy
under ``checkpoint/learner_group/learner/rl_module/shared``); ``checkpoints/iter_<k>/`` every
``checkpoint_every`` timesteps; ``results.jsonl`` (one line per training iteration: timesteps,
curriculum stage, episode return and length, robots sampled, timings, losses) and
``summary.json`` (wall time, timesteps, the final evaluation with the shared rollout loop on the
validation seeds). Ray's own logs stay
in Ray's session folder on each node (``/tmp/ray/session_latest/logs``).

Seeding: ``args.seed`` seeds RLlib (torch and the env runners); each env runner's adapter seeds
its episode generator from the seed RLlib gives it and its worker index, and draws start seeds
from :data:`training.args.TRAIN_SEED_BASE` up, away from every evaluation seed.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import ray
import torch
from ray.rllib.algorithms.algorithm import Algorithm
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig
from ray.rllib.core.rl_module.rl_module import RLModule
from ray.rllib.env.multi_agent_env import MultiAgentEnv

import swarm_env
from baselines.protocol import ArrayController
from baselines.scoring import score, summarise, validation_score
from swarm_env.config import EnvConfig
from swarm_env.env import AGENT_PREFIX
from training.args import TRAIN_SEED_BASE, TrainArgs
from training.checkpoint import inference_threads, refuse_rllib_checkpoint
from training.threads import INFERENCE_THREADS, check_threads

POLICY_ID = "shared"
"""The one RLModule every robot maps to (parameter sharing)."""
CHECKPOINT_DIR = "checkpoint"
CHECKPOINTS_DIR = "checkpoints"
RESULTS_FILE = "results.jsonl"
SUMMARY_FILE = "summary.json"
MODULE_PATH = Path("learner_group") / "learner" / "rl_module" / POLICY_ID
"""Where an algorithm checkpoint keeps the shared policy's RLModule."""
SEED_UPPER: int = 2**63 - 1
"""Exclusive bound of the drawn episode start seeds."""
ACTION_DIM: int = 2
ACTIVATIONS: dict[str, str] = {"relu": "relu", "tanh": "tanh"}
"""TrainArgs.activation -> RLlib's fcnet_activation."""
METRIC_PREFIX = "metric/"


def _policy_mapping(agent_id: Any, episode: Any, **kwargs: Any) -> str:
    """Every robot acts with the shared policy."""
    return POLICY_ID


class SwarmMultiAgentEnv(MultiAgentEnv):
    """RLlib ``MultiAgentEnv`` over swarm_env ParallelEnvs of several configurations.

    Args:
        env_config: ``{"stages": [[EnvConfig, ...], ...], "stage": k}``: the configurations of
            each curriculum stage (one stage without a curriculum) and the stage to start in.
            An RLlib ``EnvContext`` also carries the env runner's ``worker_index``.
    """

    def __init__(self, env_config: Mapping[str, Any]) -> None:
        super().__init__()
        self.stages: list[list[EnvConfig]] = [list(s) for s in env_config["stages"]]
        if not self.stages or not all(self.stages):
            raise ValueError("env_config['stages'] must list at least one EnvConfig per stage")
        self.stage = int(env_config.get("stage", 0))
        self.worker_index = int(getattr(env_config, "worker_index", 0))
        configs = [c for stage in self.stages for c in stage]
        self._envs = {c: swarm_env.CompactFormationEnv(c) for c in dict.fromkeys(configs)}
        largest = max(env.n_agents for env in self._envs.values())
        self.possible_agents = [f"{AGENT_PREFIX}{i}" for i in range(largest)]
        self.agents = []
        boxes = [env.observation_space(env.possible_agents[0]) for env in self._envs.values()]
        if len({b.shape for b in boxes}) != 1:
            raise ValueError(
                "every configuration must share one observation layout (the same observation "
                f"kind and max_neighbors), got shapes {sorted({b.shape for b in boxes})}"
            )
        low = np.min([b.low for b in boxes], axis=0)
        high = np.max([b.high for b in boxes], axis=0)
        box = gymnasium.spaces.Box(low, high, dtype=np.float32)
        action = gymnasium.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self.observation_spaces = dict.fromkeys(self.possible_agents, box)
        self.action_spaces = dict.fromkeys(self.possible_agents, action)
        self.observation_space = gymnasium.spaces.Dict(self.observation_spaces)
        self.action_space = gymnasium.spaces.Dict(self.action_spaces)
        self._rng = np.random.default_rng(np.random.SeedSequence([0, self.worker_index]))
        self._episodes = 0
        self._env: swarm_env.CompactFormationEnv | None = None

    def set_stage(self, stage: int) -> None:
        """Draw the next episodes from curriculum stage ``stage`` (the running one finishes)."""
        if not 0 <= stage < len(self.stages):
            raise ValueError(f"stage must lie in 0 .. {len(self.stages) - 1}, got {stage}")
        self.stage = stage
        self._episodes = 0

    @property
    def current(self) -> swarm_env.CompactFormationEnv | None:
        """The ParallelEnv of the running episode."""
        return self._env

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start the next episode: the stage's configurations in turn, a fresh start seed."""
        if seed is not None:
            self._rng = np.random.default_rng(np.random.SeedSequence([seed, self.worker_index]))
        configs = self.stages[self.stage]
        config = configs[(self._episodes + self.worker_index) % len(configs)]
        self._episodes += 1
        self._env = self._envs[config]
        start = int(self._rng.integers(TRAIN_SEED_BASE, SEED_UPPER))
        obs, infos = self._env.reset(seed=start, options=options)
        self.agents = list(self._env.agents)
        return obs, infos

    def step(self, action_dict: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """One env step; ``__all__`` ends the episode when every robot is done."""
        if self._env is None:
            raise RuntimeError("call reset() before step()")
        obs, rewards, terminated, truncated, infos = self._env.step(dict(action_dict))
        terminated["__all__"] = all(terminated.values())
        truncated["__all__"] = all(truncated.values())
        self.agents = list(self._env.agents)
        return obs, rewards, terminated, truncated, infos


def env_stages(args: TrainArgs) -> list[list[EnvConfig]]:
    """The configurations of each training stage (the SB3 path's engines, without copy counts)."""
    return [[config for config, _ in engines] for engines, _ in args.stages()]


def ppo_config(args: TrainArgs) -> PPOConfig:
    """RLlib's PPO (new API stack) with the arguments' hyper-parameters and one shared policy.

    Per training iteration every env runner samples ``n_steps`` env steps from each of its
    ``envs_per_env_runner`` envs (the SB3 rollout: ``n_steps`` per sub-env); each env step gives
    one sample per robot. ``n_epochs`` passes over minibatches of ``batch_size`` samples, capped
    at the iteration's env steps (RLlib checks its minibatch against the train batch counted in
    env steps, though each env step holds N samples).
    """
    runners = max(args.num_env_runners, 1)
    batch = args.n_steps * runners * args.envs_per_env_runner
    return (
        PPOConfig()
        # The class itself, not a registered name: a checkpoint restored in another process
        # (Algorithm.from_checkpoint) finds it by its import path.
        .environment(SwarmMultiAgentEnv, env_config={"stages": env_stages(args), "stage": 0})
        .framework("torch")
        .env_runners(
            num_env_runners=args.num_env_runners,
            num_envs_per_env_runner=args.envs_per_env_runner,
            rollout_fragment_length=args.n_steps,
        )
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=_policy_mapping)
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=list(args.net_arch),
                fcnet_activation=ACTIVATIONS[args.activation],
            )
        )
        .training(
            train_batch_size_per_learner=batch,
            minibatch_size=min(args.batch_size, batch),
            num_epochs=args.n_epochs,
            lr=args.learning_rate,
            gamma=args.gamma,
            lambda_=args.gae_lambda,
            clip_param=args.clip_range,
            entropy_coeff=args.ent_coef,
            vf_loss_coeff=args.vf_coef,
            grad_clip=args.max_grad_norm,
            use_kl_loss=False,
        )
        .debugging(seed=args.seed)
    )


def init_ray(address: str | None, *, num_cpus: int | None = None) -> None:
    """Join ``address`` (``auto`` or ``HOST:PORT``), or start a local Ray when it is None."""
    if ray.is_initialized():
        return
    if address is None:
        # address="local": a new instance here, even where RAY_ADDRESS or a cluster file left by
        # `ray start` would make a bare ray.init() join that cluster instead.
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    else:
        ray.init(address=address, log_to_driver=False)


def robot_steps(result: Mapping[str, Any]) -> int:
    """Robot (agent) steps sampled since the start, from an ``Algorithm.train()`` result."""
    lifetime = result.get("env_runners", {}).get("num_module_steps_sampled_lifetime", {})
    return int(lifetime.get(POLICY_ID, 0))


def _result_record(result: Mapping[str, Any], timesteps: int, stage: int) -> dict[str, Any]:
    runners = result.get("env_runners", {})
    learner = result.get("learners", {}).get(POLICY_ID, {})
    record: dict[str, Any] = {
        "iteration": int(result.get("training_iteration", 0)),
        "timesteps": timesteps,
        "stage": stage,
        "env_steps": int(runners.get("num_env_steps_sampled_lifetime", 0)),
        "episode_return_mean": runners.get("episode_return_mean"),
        "episode_len_mean": runners.get("episode_len_mean"),
        # Distinct robot names sampled this iteration: the largest N the env runners stepped.
        "robots_sampled": len(runners.get("num_agent_steps_sampled", {})),
        "time_this_iter_s": result.get("time_this_iter_s"),
        "sample_s": result.get("timers", {}).get("env_runner_sampling_timer"),
        "learn_s": result.get("timers", {}).get("learner_update_timer"),
    }
    for key in ("policy_loss", "vf_loss", "entropy", "vf_explained_var"):
        if key in learner:
            record[f"learner/{key}"] = learner[key]
    return {k: _plain(v) for k, v in record.items()}


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return value


def train_rllib(args: TrainArgs) -> Path:
    """Train the shared policy with RLlib's PPO; returns the final checkpoint folder.

    Args:
        args: every setting (:class:`training.args.TrainArgs` with ``backend="rllib"``).
    """
    if args.backend != "rllib":
        raise ValueError(f"train_rllib needs backend='rllib', got {args.backend!r}")
    torch.set_num_threads(args.torch_threads)
    out_dir = args.out_dir.resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    args.save(out_dir / "args.json")
    started = time.perf_counter()
    init_ray(args.ray_address)
    algo = ppo_config(args).build_algo()
    stage_steps = [steps for _, steps in args.stages()]
    done, stage, stage_end = 0, 0, stage_steps[0]
    next_checkpoint = args.checkpoint_every or None
    bar = _progress(args)
    try:
        with (out_dir / RESULTS_FILE).open("w") as log:
            while done < args.total_timesteps:
                result = algo.train()
                now = robot_steps(result)
                if bar is not None:
                    bar.update(now - done)
                done = now
                log.write(json.dumps(_result_record(result, done, stage)) + "\n")
                log.flush()
                while next_checkpoint is not None and done >= next_checkpoint:
                    algo.save_to_path(str(out_dir / CHECKPOINTS_DIR / f"iter_{done}"))
                    next_checkpoint += args.checkpoint_every
                if done >= stage_end and stage + 1 < len(stage_steps):
                    stage += 1
                    stage_end += stage_steps[stage]
                    _set_stage(algo, stage)
        path = Path(algo.save_to_path(str(out_dir / CHECKPOINT_DIR)))
        env_steps = int(result["env_runners"].get("num_env_steps_sampled_lifetime", 0))
    finally:
        if bar is not None:
            bar.close()
        algo.stop()
    final_eval = final_evaluation(args, path)
    summary = {
        "checkpoint": str(path),
        "backend": "rllib",
        "timesteps": done,
        "env_steps": env_steps,
        "wall_s": time.perf_counter() - started,
        "num_env_runners": args.num_env_runners,
        "envs_per_env_runner": args.envs_per_env_runner,
        "ray_address": args.ray_address,
        "final_eval": final_eval,
        "final_score": validation_score(final_eval),
    }
    (out_dir / SUMMARY_FILE).write_text(json.dumps(summary, indent=2, default=str) + "\n")
    return path


def _set_stage(algo: Algorithm, stage: int) -> None:
    """Tell every env runner's envs (and the driver's, if it samples) to use ``stage``."""

    def move(runner: Any) -> None:
        env = getattr(runner, "env", None)
        for sub in getattr(env, "envs", ()):
            sub.unwrapped.set_stage(stage)

    algo.env_runner_group.foreach_env_runner(move, local_env_runner=True)


def _progress(args: TrainArgs) -> Any:
    if not args.progress_bar:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None
    return tqdm(total=args.total_timesteps, unit="step", dynamic_ncols=True)


def final_evaluation(args: TrainArgs, checkpoint: Path) -> dict[int, dict[str, dict[str, float]]]:
    """The checkpoint scored by the shared rollout loop on the validation seeds, per N."""
    # The checkpoint this process has just written: trusted.
    policy = RLlibController.load(checkpoint, trust=True)
    seeds = range(args.eval_seed_offset, args.eval_seed_offset + args.eval_seeds)
    return {
        n: summarise(
            score(
                lambda env: policy, n, seeds, scenario=args.scenarios[0],
                max_steps=args.eval_max_steps, env_overrides=args.env,
            )
        )
        for n in args.eval_n_agents or args.training_n_agents()
    }


class RLlibController(ArrayController):
    """Deterministic actions of a trained RLlib policy (the mean of its Gaussian), every robot in
    one batch; callable on the ParallelEnv's observation dict like the scripted controllers
    (:class:`baselines.protocol.ArrayController` stacks, checks the size and unstacks).

    Args:
        module: the shared policy's ``RLModule``.
        name: label for reports.
        threads: torch threads each call acts with, as :class:`training.policy.PolicyController`'s.
    """

    size_hint = "; was it trained with another observation kind or max_neighbors?"

    def __init__(
        self, module: RLModule, *, name: str = "rllib", threads: int | None = INFERENCE_THREADS
    ) -> None:
        self.module = module
        self.name = name
        self.threads = check_threads(threads)
        self.obs_dim = int(np.prod(module.observation_space.shape))
        self._dist = module.get_inference_action_dist_cls()

    @classmethod
    def load(cls, path: str | Path, *, trust: bool = False, **kwargs: Any) -> RLlibController:
        """Load the policy of a checkpoint written by :func:`train_rllib`.

        RLlib restores a module from pickled objects, so loading runs code from the folder: it
        is refused (:class:`training.checkpoint.CheckpointError`) unless ``trust``.

        Args:
            path: the algorithm checkpoint folder (``<run>/checkpoint``), a run folder holding
                one, or the RLModule folder itself.
            trust: the folder is trusted (one you trained): load it.
            **kwargs: passed to the constructor.
        """
        if not trust:
            refuse_rllib_checkpoint(path)
        path = Path(path)
        module_dir = resolve_module_path(path)
        kwargs.setdefault("name", f"rllib:{path.name}")
        return cls(RLModule.from_checkpoint(str(module_dir.resolve())), **kwargs)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """(M, 2) float32 actions in [-1, 1] for stacked observations (M, D)."""
        obs = np.asarray(obs, dtype=np.float32)
        self.check_obs(obs)
        if obs.shape[0] == 0:
            return np.zeros((0, ACTION_DIM), np.float32)
        with torch.no_grad(), inference_threads(self.threads):
            out = self.module.forward_inference({"obs": torch.from_numpy(obs)})
            actions = self._dist.from_logits(out["action_dist_inputs"]).to_deterministic()
            actions = actions.sample().numpy()
        return np.clip(actions.astype(np.float32), -1.0, 1.0)

    def __repr__(self) -> str:
        return f"RLlibController({self.name!r})"


def resolve_module_path(path: Path) -> Path:
    """The RLModule folder of ``path``: an algorithm checkpoint, a run folder or the module."""
    candidates: Sequence[Path] = (path / MODULE_PATH, path / CHECKPOINT_DIR / MODULE_PATH, path)
    for candidate in candidates:
        if (candidate / "module_state.pkl").is_file() or (
            candidate / "module_state.msgpack"
        ).is_file():
            return candidate
    raise FileNotFoundError(
        f"no RLlib policy at {str(path)!r}: expected an algorithm checkpoint (its "
        f"{MODULE_PATH} folder), a run folder with {CHECKPOINT_DIR}/, or an RLModule folder"
    )
