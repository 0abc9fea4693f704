"""A Stable-Baselines3 ``VecEnv`` over the batch engine: every robot of every copy is a sub-env.

Parameter sharing falls out of the layout: SB3 sees ``num_envs = sum_e B_e * N_e`` independent
single-agent environments (engine ``e`` holding ``B_e`` swarm copies of ``N_e`` robots), steps
them with one policy, and never learns that the robots of one copy share a world. Sub-env ``i``
is robot ``n`` of copy ``b`` of engine ``e`` with ``i = offset_e + b * N_e + n`` (copy-major).

The adapter honours the contract of SB3's ``DummyVecEnv`` exactly (the tests compare the two):

* ``seed(s)`` stores ``s + i`` for sub-env ``i`` and applies it at the next ``reset()`` only. A
  copy is one world, so it takes the seed of its first robot, ``s + offset_e + b * N_e``; the
  seeds of its other robots are unused.
* Auto-reset: when a copy's episode ends, all its robots report ``done``, their ``infos`` carry
  ``"terminal_observation"`` (the last observation of the ended episode) and every info carries
  ``"TimeLimit.truncated"`` (truncated and not terminated), and the returned observation is
  already the first of the next episode.
* Returned arrays are fresh: nothing the adapter returns is written to later. Each step allocates
  one (num_envs, D) observation array and every engine writes its block straight into it
  (``BatchEnv.step(actions, out=view)``), so no observation is copied on the way.

Both observation kinds work (``EnvConfig.observation``: ``"two_hop"`` or ``"local"``); the
engines of one adapter must share the kind and ``max_neighbors``, hence one layout.

What is kept out of the hot path: by default the per-robot ``reward/*`` and ``metric/*`` infos
are *not* copied into the ``num_envs`` info dicts (building ``B * N`` dicts of ~17 keys per step
would cost more than the physics); they are accumulated as running means instead and read by the
training logger through :meth:`SwarmVecEnv.pop_log_terms`. ``full_infos=True`` puts them in every
info dict, exactly as a ``DummyVecEnv`` over single-robot views of ParallelEnvs would.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

from baselines.protocol import guard_actions
from swarm_env.env import AGENT_PREFIX
from swarm_env.vector import FINAL_INFO_KEY, FINAL_OBS_KEY, FINAL_STATE_KEY, BatchEnv
from training.critic import critic_size, team_view

TERMINAL_OBS_KEY = "terminal_observation"
"""SB3's info key for the last observation of an episode that ended at this step."""
TIME_LIMIT_KEY = "TimeLimit.truncated"
"""SB3's info key: the episode ended by truncation, not termination (value bootstrapping)."""
REWARD_PREFIX = "reward/"
METRIC_PREFIX = "metric/"
EPISODE_END_PREFIX = "episode_end/"
"""Prefix of the logged means over the last step of the episodes that ended."""
SEED_UPPER: int = 2**32
"""Exclusive bound of a seed drawn from fresh entropy (SB3's uint32 convention)."""
ACTION_DIM: int = 2


class RobotView:
    """What SB3's ``get_attr`` / ``env_method`` / ``set_attr`` see as one sub-environment.

    Robot ``robot`` of copy ``copy`` of ``engine``. Attributes set here stay on the view (like
    ``DummyVecEnv.set_attr`` on an outer wrapper); unknown attributes are read from the shared
    engine (``config``, ``layout``, ``n_agents``, ...).
    """

    render_mode: str | None = None

    def __init__(self, engine: BatchEnv, copy: int, robot: int) -> None:
        self.engine = engine
        self.copy = copy
        self.robot = robot

    @property
    def agent(self) -> str:
        """The ParallelEnv's name of this robot."""
        return f"{AGENT_PREFIX}{self.robot}"

    @property
    def observation_space(self) -> gymnasium.spaces.Box:
        """One robot's observation space."""
        return self.engine.single_observation_space

    @property
    def action_space(self) -> gymnasium.spaces.Box:
        """One robot's action space."""
        return self.engine.single_action_space

    def graph_metrics(self) -> dict[str, Any]:
        """The on-demand graph metrics of this robot's copy."""
        return self.engine.graph_metrics(self.copy)

    def __getattr__(self, name: str) -> Any:
        # Only reached when normal lookup fails; `engine` itself must not recurse.
        if name == "engine":
            raise AttributeError(name)
        return getattr(self.engine, name)


class SwarmVecEnv(VecEnv):
    """SB3 ``VecEnv`` with one sub-env per robot over one or more batch engines.

    Args:
        engines: a :class:`swarm_env.vector.BatchEnv` or several (a scenario / N mixture).
            Their observations must have the same layout (the same ``observation`` kind and
            ``max_neighbors``); the observation space is the union of their boxes.
        full_infos: copy every ``reward/*`` and ``metric/*`` term into each robot's info dict
            (the ParallelEnv's per-agent infos); off by default for speed.
        track_terms: accumulate the terms for :meth:`pop_log_terms`.
        critic_state: append to every robot's observation its view of the team state
            (:func:`training.critic.team_view`, for a centralised critic); terminal
            observations carry the view of the ended episode's last state.
        reach_guard: step each robot's action through the scripted laws' reach guard
            (:func:`baselines.protocol.guard_actions`, on the observation it answers), so that
            no robot link in its table outgrows its reach; the policy trains with the safety
            layer it will act with (``ppo:PATH+guard``). The buffer keeps the policy's own
            action: the guard is part of the environment the policy sees.
    """

    def __init__(
        self,
        engines: BatchEnv | Sequence[BatchEnv],
        *,
        full_infos: bool = False,
        track_terms: bool = True,
        critic_state: bool = False,
        reach_guard: bool = False,
    ) -> None:
        self.engines: tuple[BatchEnv, ...] = (
            (engines,) if isinstance(engines, BatchEnv) else tuple(engines)
        )
        if not self.engines:
            raise ValueError("engines must hold at least one BatchEnv, got none")
        for k, e in enumerate(self.engines):
            if not isinstance(e, BatchEnv):
                raise TypeError(f"engines[{k}] must be a BatchEnv, got {type(e).__name__}")
        layouts = {(e.layout.kind, e.layout.max_neighbors) for e in self.engines}
        if len(layouts) != 1:
            raise ValueError(
                "every engine must share one observation layout (the same observation kind and "
                f"max_neighbors), got (kind, max_neighbors) {sorted(layouts)}"
            )
        self.full_infos = bool(full_infos)
        self.track_terms = bool(track_terms)
        sizes = [e.num_envs * e.n_agents for e in self.engines]
        self._offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self._views = [
            RobotView(e, b, n)
            for e in self.engines
            for b in range(e.num_envs)
            for n in range(e.n_agents)
        ]
        low = np.min([e.single_observation_space.low for e in self.engines], axis=0)
        high = np.max([e.single_observation_space.high for e in self.engines], axis=0)
        # A robot's own observation; the critic block, if any, follows it.
        self.robot_obs_size = int(low.shape[0])
        self.critic_state = bool(critic_state)
        self.n_max = max(e.n_agents for e in self.engines)
        if self.critic_state:
            extra = critic_size(self.n_max)
            low = np.concatenate([low, np.full(extra, -np.inf, np.float32)])
            high = np.concatenate([high, np.full(extra, np.inf, np.float32)])
        observation_space = gymnasium.spaces.Box(low, high, dtype=np.float32)
        action_space = gymnasium.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        super().__init__(int(self._offsets[-1]), observation_space, action_space)
        self._actions: np.ndarray | None = None
        self._obs_dim = int(observation_space.shape[0])
        self.reach_guard = bool(reach_guard)
        # Each robot's last observation (its own part), which the guard bends its action by.
        self._last_robot_obs: np.ndarray | None = None
        self._sums: dict[str, float] = {}
        self._counts: dict[str, int] = {}

    # -- layout ---------------------------------------------------------------------------------
    def sub_env_index(self, engine: int, copy: int, robot: int) -> int:
        """Sub-env index of robot ``robot`` of copy ``copy`` of engine ``engine``."""
        return int(self._offsets[engine]) + copy * self.engines[engine].n_agents + robot

    # -- SB3 VecEnv API -------------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """SB3's rule (sub-env ``i`` gets ``seed + i``), applied at the next reset; see the module
        docstring for how a copy picks its seed. ``None`` draws one from fresh OS entropy (never
        from the global ``np.random``)."""
        if seed is None:
            seed = int(np.random.SeedSequence().entropy % SEED_UPPER)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an int or None, got {seed!r}")
        return super().seed(int(seed))

    def reset(self) -> VecEnvObs:
        """Reset every copy with the pending seeds and options, then forget them (SB3's rule)."""
        obs = np.empty((self.num_envs, self._obs_dim), np.float32)
        for k, engine in enumerate(self.engines):
            start, n = int(self._offsets[k]), engine.n_agents
            firsts = range(start, start + engine.num_envs * n, n)
            seeds = [self._seeds[i] for i in firsts]
            options = self._engine_options(k, firsts)
            block, infos = engine.reset(seed=seeds, options=options)
            stop = start + engine.num_envs * n
            obs[start:stop, : self.robot_obs_size] = block.reshape(-1, self.robot_obs_size)
            if self.critic_state:
                obs[start:stop, self.robot_obs_size :] = self._team_view(engine, engine.state())
            self._store_reset_infos(k, infos, np.ones(engine.num_envs, bool))
        self._reset_seeds()
        self._reset_options()
        self._remember(obs)
        return obs

    def _remember(self, obs: np.ndarray) -> None:
        """Keep a copy of what the guard reads (the returned array is the caller's)."""
        if self.reach_guard:
            self._last_robot_obs = obs[:, : self.robot_obs_size].copy()

    def _guarded(self, k: int, block: np.ndarray, start: int, stop: int) -> np.ndarray:
        """Engine ``k``'s (B, N, 2) actions through the reach guard, from the last observation."""
        if not self.reach_guard:
            return block
        if self._last_robot_obs is None:
            raise RuntimeError("reset() before step(): the reach guard needs an observation")
        engine = self.engines[k]
        guarded = guard_actions(
            block.reshape(-1, ACTION_DIM), engine.layout, self._last_robot_obs[start:stop],
            engine.config,
        )
        return guarded.reshape(block.shape)

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions, (num_envs, 2), for :meth:`step_wait`."""
        a = np.asarray(actions)
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(
                f"actions must have shape ({self.num_envs}, {ACTION_DIM}) (one row per robot "
                f"sub-env), got {a.shape}"
            )
        self._actions = a

    def step_wait(self) -> VecEnvStepReturn:
        """Step every engine; see the module docstring for the auto-reset contract."""
        if self._actions is None:
            raise RuntimeError("call step_async(actions) before step_wait()")
        actions, self._actions = self._actions, None
        obs = np.empty((self.num_envs, self._obs_dim), np.float32)
        rewards = np.empty(self.num_envs, np.float32)
        dones = np.empty(self.num_envs, bool)
        infos: list[dict[str, Any]] = []
        for k, engine in enumerate(self.engines):
            start, n = int(self._offsets[k]), engine.n_agents
            stop = start + engine.num_envs * n
            block = self._guarded(
                k, actions[start:stop].reshape(engine.num_envs, n, ACTION_DIM), start, stop
            )
            if self.critic_state:
                robot_obs, b_rew, term, trunc, b_infos = engine.step(block)
                obs[start:stop, : self.robot_obs_size] = robot_obs.reshape(-1, self.robot_obs_size)
                obs[start:stop, self.robot_obs_size :] = self._team_view(engine, engine.state())
            else:
                # A C-contiguous view of this step's fresh array: the engine writes into it,
                # auto-reset rows included, and keeps no reference to it afterwards.
                out = obs[start:stop].reshape(engine.num_envs, n, self._obs_dim)
                _, b_rew, term, trunc, b_infos = engine.step(block, out=out)
            rewards[start:stop] = b_rew.reshape(-1)
            done = term | trunc
            dones[start:stop] = np.repeat(done, n)
            step_infos = b_infos[FINAL_INFO_KEY] if done.any() else b_infos
            limits = np.repeat(trunc & ~term, n).tolist()
            if self.full_infos:
                block_infos = _robot_infos(step_infos, engine.num_envs, n)
                for info, limit in zip(block_infos, limits, strict=True):
                    info[TIME_LIMIT_KEY] = limit
            else:
                # One small dict per robot is what SB3's API asks for; nothing else goes in.
                block_infos = [{TIME_LIMIT_KEY: limit} for limit in limits]
            for b in np.flatnonzero(done):
                # The engine's final observations live apart from `out` (overwritten by the
                # reset); the copy gives each robot its own array, as DummyVecEnv does.
                final = b_infos[FINAL_OBS_KEY][b]
                if self.critic_state:
                    view = self._team_view(engine, b_infos[FINAL_STATE_KEY][b][None])
                    final = np.concatenate([final, view], axis=1)
                for m in range(n):
                    block_infos[b * n + m][TERMINAL_OBS_KEY] = final[m].copy()
            infos.extend(block_infos)
            if done.any():
                self._store_reset_infos(k, b_infos, done)
            if self.track_terms:
                self._accumulate(step_infos, done)
        self._remember(obs)
        return obs, rewards, dones, infos

    def close(self) -> None:
        """Nothing to release: the engines hold arrays only."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """``attr_name`` of each sub-env's :class:`RobotView` (engine attributes fall through)."""
        return [getattr(v, attr_name) for v in self._target_views(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set ``attr_name`` on each sub-env's :class:`RobotView` (never on the shared engine)."""
        for v in self._target_views(indices):
            setattr(v, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call ``method_name`` on each sub-env's :class:`RobotView`."""
        return [
            getattr(v, method_name)(*method_args, **method_kwargs)
            for v in self._target_views(indices)
        ]

    def env_is_wrapped(
        self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None
    ) -> list[bool]:
        """Sub-envs are robots of a batch engine, never gymnasium wrappers."""
        return [False for _ in self._target_views(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No frames: render a :class:`swarm_env.CompactFormationEnv` instead."""
        return [None for _ in range(self.num_envs)]

    # -- logging --------------------------------------------------------------------------------
    def pop_log_terms(self) -> dict[str, float]:
        """Means since the last call, then reset them.

        Returns:
            ``reward/<term>`` per robot and step; ``metric/<name>`` per copy and step (``degree``
            per robot and step); ``episode_end/metric/<name>`` over the last steps of the episodes
            that ended. Empty when nothing was stepped.
        """
        out = {k: self._sums[k] / self._counts[k] for k in self._sums if self._counts[k]}
        self._sums, self._counts = {}, {}
        return out

    # -- helpers --------------------------------------------------------------------------------
    def _team_view(self, engine: BatchEnv, states: np.ndarray) -> np.ndarray:
        """(B * N, critic block) views of ``states`` (B, S) of ``engine``'s copies."""
        view = team_view(engine.state_layout, states, self.n_max)
        return view.reshape(-1, view.shape[-1])

    def _accumulate(self, infos: dict[str, np.ndarray], done: np.ndarray) -> None:
        ended = int(done.sum())
        for key, value in infos.items():
            if not key.startswith((REWARD_PREFIX, METRIC_PREFIX)):
                continue
            self._sums[key] = self._sums.get(key, 0.0) + float(value.sum())
            self._counts[key] = self._counts.get(key, 0) + value.size
            if ended and key.startswith(METRIC_PREFIX):
                rows = value[done]
                name = EPISODE_END_PREFIX + key
                self._sums[name] = self._sums.get(name, 0.0) + float(rows.sum())
                self._counts[name] = self._counts.get(name, 0) + rows.size

    def _store_reset_infos(self, k: int, infos: dict[str, np.ndarray], rows: np.ndarray) -> None:
        """``reset_infos`` of the sub-envs of engine ``k``'s copies ``rows`` (as DummyVecEnv)."""
        engine = self.engines[k]
        start, n = int(self._offsets[k]), engine.n_agents
        fresh = _robot_infos(infos, engine.num_envs, n) if self.full_infos else None
        for b in np.flatnonzero(rows):
            for m in range(n):
                self.reset_infos[start + b * n + m] = {} if fresh is None else fresh[b * n + m]

    def _engine_options(self, k: int, firsts: Iterable[int]) -> dict[str, Any] | None:
        """BatchEnv reset options from the pending per-sub-env options of engine ``k``."""
        per_copy = [self._options[i] for i in firsts]
        if not any(per_copy):
            return None
        if not all(o and "positions" in o and len(o) == 1 for o in per_copy):
            raise ValueError(
                "set_options: the batch engine resets all its copies together, so every copy of "
                f"engine {k} needs {{'positions': (N, 2)}} (and nothing else) at its first robot's "
                f"sub-env, got {per_copy}"
            )
        return {"positions": np.stack([np.asarray(o["positions"], float) for o in per_copy])}

    def _target_views(self, indices: VecEnvIndices) -> list[RobotView]:
        out = []
        for i in self._get_indices(indices):
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
                raise TypeError(f"indices must be ints, got {i!r}")
            if not 0 <= i < self.num_envs:
                raise IndexError(f"sub-env index {i} outside [0, {self.num_envs})")
            out.append(self._views[int(i)])
        return out


def _robot_infos(infos: dict[str, np.ndarray], batch: int, n: int) -> list[dict[str, Any]]:
    """Per-robot info dicts of ``batch`` copies of ``n`` robots, copy-major, with the
    ParallelEnv's keys, order and Python types (empty under ``EnvConfig.infos="none"``)."""
    per_robot, team = {}, {}
    for key, value in infos.items():
        if not key.startswith((REWARD_PREFIX, METRIC_PREFIX)):
            continue
        if value.ndim == 1:
            team[key] = value.tolist()
        else:
            per_robot[key] = value.reshape(-1).tolist()
    out = []
    for b in range(batch):
        team_b = {key: values[b] for key, values in team.items()}
        for m in range(n):
            i = b * n + m
            info = {k: v[i] for k, v in per_robot.items() if k.startswith(REWARD_PREFIX)}
            info.update(team_b)
            info.update({k: v[i] for k, v in per_robot.items() if k.startswith(METRIC_PREFIX)})
            out.append(info)
    return out
