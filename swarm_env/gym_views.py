"""Single-agent Gymnasium views of the ParallelEnv, for single-agent tools (Gymnasium's and SB3's
``check_env``, single-agent RL libraries).

* :class:`SwarmGymEnv`: the whole swarm as one agent (a centralised controller): it observes every
  robot's observation and sets every robot's velocity; it earns the team's reward.
* :class:`OneRobotGymEnv`: one robot acts; the others are driven by a given controller (any
  ``actions = controller(observations)`` callable, e.g. a scripted baseline) or stay still.

Both registered with Gymnasium at ``import swarm_env``: ``gymnasium.make("swarm_env/Swarm-v0",
scenario="paper_case_1")`` and ``gymnasium.make("swarm_env/OneRobot-v0", agent="robot_0")``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium
import numpy as np

from swarm_env.config import EnvConfig
from swarm_env.env import CompactFormationEnv

Controller = Callable[[Mapping[str, np.ndarray]], Mapping[str, Any]]
"""``actions = controller(observations)`` on the ParallelEnv's dicts (live agents only)."""

SWARM_ID = "swarm_env/Swarm-v0"
ONE_ROBOT_ID = "swarm_env/OneRobot-v0"


def _team_infos(infos: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """One info dict for the team: the team metrics once, each reward term summed over robots."""
    rows = list(infos.values())
    if not rows:
        return {}
    out = {k: v for k, v in rows[0].items() if k.startswith("metric/") and k != "metric/degree"}
    for key in rows[0]:
        if key.startswith("reward/"):
            out[key] = float(sum(row[key] for row in rows))
    return out


class SwarmGymEnv(gymnasium.Env):
    """The swarm as one agent.

    Observation (N * D,) float32: the robots' observations one after the other
    (``obs.reshape(N, D)[i]`` is robot i's; a failed robot's reads zeros). Action (N, 2) in
    [-1, 1], one velocity per robot (a failed robot's is ignored). Reward: the sum of the robots'
    rewards (the shaped team return is then Phi(final) - Phi(start) less the effort). ``info``:
    the team metrics and each reward term summed. Terminated / truncated as the ParallelEnv's
    episode.

    ``SwarmGymEnv(config=None, render_mode=None, **config_fields)``, as the ParallelEnv.
    """

    def __init__(
        self, config: EnvConfig | None = None, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        self.parallel = CompactFormationEnv(config, render_mode=render_mode, **kwargs)
        self.metadata = dict(self.parallel.metadata)
        self.render_mode = render_mode
        n, size = self.parallel.n_agents, self.parallel.layout.size
        single = self.parallel.layout.space()
        # Flat, as SB3's policies and checker expect: robot i's observation is row i of
        # obs.reshape(N, D).
        self.observation_space = gymnasium.spaces.Box(
            np.tile(single.low, n), np.tile(single.high, n), (n * size,), np.float32
        )
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (n, 2), np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the ParallelEnv; the robots' observations stacked flat, the team infos."""
        super().reset(seed=seed)
        obs, infos = self.parallel.reset(seed=seed, options=options)
        return self._stack(obs), _team_infos(infos)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step of every robot from an (N, 2) action; the team reward is the sum."""
        a = np.asarray(action)
        if a.shape != self.action_space.shape:
            raise ValueError(
                f"action must have shape {self.action_space.shape}, got shape {a.shape}"
            )
        par = self.parallel
        actions = {agent: a[par._index[agent]] for agent in par.agents}
        obs, rewards, terminations, truncations, infos = par.step(actions)
        ended = not par.agents
        terminated = ended and any(terminations.values())
        truncated = ended and not terminated and any(truncations.values())
        return (
            self._stack(obs),
            float(sum(rewards.values())),
            bool(terminated),
            bool(truncated),
            _team_infos(infos),
        )

    def render(self) -> np.ndarray | None:
        """The ParallelEnv's frame."""
        return self.parallel.render()

    def close(self) -> None:
        """Close the ParallelEnv."""
        self.parallel.close()

    def _stack(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        out = np.zeros((self.parallel.n_agents, self.parallel.layout.size), np.float32)
        for agent, row in obs.items():
            out[self.parallel._index[agent]] = row
        return out.reshape(-1)


class OneRobotGymEnv(gymnasium.Env):
    """One robot as the agent, the rest driven by ``controller`` (still when None).

    Observation and action are that robot's (the ParallelEnv's spaces); the reward is its own;
    the episode ends when the swarm's does or when the robot fails (terminated). The controller
    sees the other live robots' observations only and must return their actions.

    ``OneRobotGymEnv(agent="robot_0", controller=None, config=None, render_mode=None, *,
    controller_factory=None, **config_fields)``; ``controller_factory(parallel_env)`` builds the
    controller on the wrapped ParallelEnv, e.g.
    ``controller_factory=lambda env: baselines.make_controller("sequential", env)``.
    """

    def __init__(
        self,
        agent: str = "robot_0",
        controller: Controller | None = None,
        config: EnvConfig | None = None,
        render_mode: str | None = None,
        *,
        controller_factory: Callable[[CompactFormationEnv], Controller] | None = None,
        **kwargs: Any,
    ) -> None:
        self.parallel = CompactFormationEnv(config, render_mode=render_mode, **kwargs)
        self.parallel.observation_space(agent)  # a named error for an unknown agent
        self.agent = agent
        if controller is not None and controller_factory is not None:
            raise ValueError("give controller or controller_factory, not both")
        if controller_factory is not None:
            # Scripted controllers are built on the env they drive (its layout and config).
            controller = controller_factory(self.parallel)
        self.controller = controller
        self.metadata = dict(self.parallel.metadata)
        self.render_mode = render_mode
        self.observation_space = self.parallel.layout.space()
        self.action_space = self.parallel.action_space(agent)
        self._obs: dict[str, np.ndarray] = {}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the ParallelEnv; this robot's observation and infos."""
        super().reset(seed=seed)
        self._obs, infos = self.parallel.reset(seed=seed, options=options)
        return self._obs[self.agent], infos[self.agent]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Step with this robot's action, the others' from the controller."""
        par = self.parallel
        actions: dict[str, Any] = {}
        others = {a: o for a, o in self._obs.items() if a != self.agent}
        if self.controller is not None and others:
            actions.update(self.controller(others))
            actions.pop(self.agent, None)
        actions[self.agent] = action
        self._obs, rewards, terminations, truncations, infos = par.step(actions)
        gone = self.agent not in par.agents
        terminated = bool(terminations[self.agent])
        truncated = bool(truncations[self.agent]) and not terminated
        if gone and not (terminated or truncated):
            terminated = True
        return self._obs[self.agent], float(rewards[self.agent]), terminated, truncated, dict(
            infos[self.agent]
        )

    def render(self) -> np.ndarray | None:
        """The ParallelEnv's frame."""
        return self.parallel.render()

    def close(self) -> None:
        """Close the ParallelEnv."""
        self.parallel.close()


def register() -> None:
    """Register both views with Gymnasium (once)."""
    for env_id, entry in ((SWARM_ID, "SwarmGymEnv"), (ONE_ROBOT_ID, "OneRobotGymEnv")):
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=f"swarm_env.gym_views:{entry}")
