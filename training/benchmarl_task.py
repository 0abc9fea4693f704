"""swarm_env as a BenchMARL task: ``SwarmTask.RANDOM_CLUSTER.get_task()`` for any BenchMARL
experiment (README "Other MARL libraries").

Importing this module imports BenchMARL (the ``benchmarl`` extra, in its own environment: it
needs ``torchrl<0.12``); without it the import fails with the install command. The env is
:func:`training.marl.make_torchrl_env`: one group ``"robot"``, continuous actions in [-1, 1]^2,
the global state for MAPPO's centralised critic, the per-step ``infos`` as ``("robot", "info")``.

One task per scenario (``swarm_env.SCENARIO_NAMES`` upper-cased); the task's config is any
:class:`swarm_env.EnvConfig` fields and defaults to :data:`DEFAULT_CONFIG`, so no YAML file is
needed (BenchMARL's ``get_from_yaml`` reads its own package's ``conf/task`` folder, which has no
swarm_env entry; pass ``config=...`` to :meth:`SwarmTask.get_task` instead).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from swarm_env.config import EnvConfig
from training.marl import BENCHMARL_EXTRA, make_torchrl_env, require

_common = require("benchmarl.environments.common", BENCHMARL_EXTRA)
_data = require("torchrl.data", BENCHMARL_EXTRA)

ENV_NAME = "swarm_env"
"""BenchMARL's name of the environment (its logs and run folders carry it)."""
DEFAULT_CONFIG: dict[str, Any] = {"n_agents": 7, "observation": "local", "max_steps": 500}
"""A task's EnvConfig fields when none are given: the learners' observation and a 25 s episode
(500 steps of dt = 0.05 s), as the shipped SB3 run trains."""
OBSERVATION_KEY = "observation"
INFO_KEY = "info"
STATE_KEY = "state"


class SwarmTaskClass(_common.TaskClass):
    """How BenchMARL builds a swarm_env task: TorchRL's PettingZooWrapper over the ParallelEnv."""

    def get_env_fun(
        self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any
    ) -> Callable[[], Any]:
        """A factory of one TorchRL env of the task (BenchMARL makes the ``num_envs`` copies)."""
        # Not vectorised: BenchMARL wraps the env in a SerialEnv of num_envs copies itself.
        config = {"scenario": self.name.lower(), **self.config}
        return lambda: make_torchrl_env(seed=seed, device=device, extra=BENCHMARL_EXTRA, **config)

    def supports_continuous_actions(self) -> bool:
        """Actions are continuous velocities."""
        return True

    def supports_discrete_actions(self) -> bool:
        """No discrete actions."""
        return False

    def max_steps(self, env: Any) -> int:
        """The episode horizon of the task's config."""
        return int(self.config.get("max_steps", EnvConfig.max_steps))

    def has_render(self, env: Any) -> bool:
        """No frames: BenchMARL asks for them only for its video logs."""
        # Frames come from matplotlib (the render extra); BenchMARL asks only for video logs.
        return False

    def group_map(self, env: Any) -> dict[str, list[str]]:
        """One group of every robot (parameter sharing)."""
        return env.group_map

    def observation_spec(self, env: Any) -> Any:
        """The robots' observation entries."""
        return self._group_entries(env, OBSERVATION_KEY)

    def info_spec(self, env: Any) -> Any:
        """The robots' info entries."""
        return self._group_entries(env, INFO_KEY)

    def action_mask_spec(self, env: Any) -> Any:
        """No action mask."""
        return None

    def state_spec(self, env: Any) -> Any:
        """The team state (for a centralised critic)."""
        return _data.Composite({STATE_KEY: env.observation_spec[STATE_KEY].clone()})

    def action_spec(self, env: Any) -> Any:
        """The env's full action spec."""
        return env.full_action_spec

    @staticmethod
    def env_name() -> str:
        """The task's name in BenchMARL."""
        return ENV_NAME

    def _group_entries(self, env: Any, key: str) -> Any:
        """The observation spec cut down to ``(group, key)`` for each group (empty groups go)."""
        spec = env.observation_spec.clone()
        for group in self.group_map(env):
            entries = spec[group]
            for name in list(entries.keys()):
                if name != key:
                    del entries[name]
            if entries.is_empty():
                del spec[group]
        del spec[STATE_KEY]
        return spec


class SwarmTask(_common.Task):
    """The swarm_env tasks: one per scenario, ``get_task(config)`` takes EnvConfig fields."""

    RANDOM_CLUSTER = None
    CHAIN = None
    STAR = None
    PAPER_CASE_1 = None
    PAPER_CASE_2 = None
    PAPER_CASE_3 = None
    PAPER_CASE_4 = None
    PAPER_CASE_5 = None

    @staticmethod
    def associated_class() -> type:
        """The task class BenchMARL builds."""
        return SwarmTaskClass

    def get_task(self, config: dict[str, Any] | None = None) -> Any:
        """This task with ``config`` (EnvConfig fields), :data:`DEFAULT_CONFIG` when None."""
        return self.associated_class()(name=self.name, config=dict(config or DEFAULT_CONFIG))
