"""swarm_env in other MARL libraries: the lines users would otherwise write (README "Other MARL
libraries").

* :func:`make_torchrl_env`: the ParallelEnv in TorchRL's ``PettingZooWrapper``, with the global
  state (``return_state=True``) for centralised critics, one group ``"robot"`` holding every robot
  (stacked along the agent dimension, so one network serves them all) and, when failed robots
  leave ``env.agents``, TorchRL's agent mask. It passes ``torchrl.envs.utils.check_env_specs``.
* :mod:`training.benchmarl_task`: a BenchMARL task (``SwarmTask``) over that env, so BenchMARL's
  IPPO and MAPPO (or any of its continuous-action algorithms) train on the swarm.

skrl, AgileRL, SuperSuit and RLlib take the ParallelEnv as it is; the README shows how. This
module imports nothing heavy: each library is imported where it is used, through
:func:`require`, which names the extra that installs it. The Stable-Baselines3 path never
imports it (an import contract in ``pyproject.toml``).
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

import swarm_env
from swarm_env.config import MASKED_AGENTS
from swarm_env.env import AGENT_PREFIX

MARL_EXTRA = "marl"
"""The extra with TorchRL, skrl, AgileRL and SuperSuit (``pyproject.toml``)."""
BENCHMARL_EXTRA = "benchmarl"
"""BenchMARL's own extra: it needs an older TorchRL than the ``marl`` extra has."""
INSTALL_COMMAND = 'pip install "torch==2.13.0" -e ".[{extra}]"'
"""How to install an extra (torch pinned exactly: a looser request pulls a CUDA build)."""
GROUP = AGENT_PREFIX.rstrip("_")
"""TorchRL's group of every robot, ``"robot"``: the name prefix of ``robot_0 .. robot_{N-1}``,
the group TorchRL would infer itself."""
DEFAULT_DEVICE = "cpu"


def require(module: str, extra: str = MARL_EXTRA) -> ModuleType:
    """Import ``module``, or fail with the command that installs it.

    Args:
        module: the import name, e.g. ``"torchrl.envs.libs.pettingzoo"``.
        extra: the ``swarm-env`` extra that provides it.

    Raises:
        ImportError: ``module`` is not installed; the message gives the install command.
    """
    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise ImportError(
            f"{module} is not installed ({err}); install the {extra} extra: "
            + INSTALL_COMMAND.format(extra=extra)
        ) from err


def make_torchrl_env(
    seed: int | None = None,
    device: str = DEFAULT_DEVICE,
    extra: str = MARL_EXTRA,
    **config: Any,
) -> Any:
    """The swarm as a TorchRL environment (``torchrl.envs.PettingZooWrapper``).

    Args:
        seed: seeds the env's generator at the first reset (TorchRL's ``set_seed``).
        device: where TorchRL puts the tensors.
        extra: the extra named by the install hint when TorchRL is missing (BenchMARL's
            environment has its own TorchRL).
        **config: any :class:`swarm_env.EnvConfig` field, e.g. ``n_agents=7``,
            ``observation="local"``, ``infos="team"`` (fewer per-step info tensors: faster).

    Returns:
        The wrapped env: per-robot entries under ``("robot", "observation")``, ``("robot",
        "action")``, ``("robot", "reward")``, ``("robot", "info", ...)``; the global state under
        ``"state"``. With ``failure_rate > 0`` and ``failed_agents="leave"`` (the default) also
        ``("robot", "mask")``, False for the robots that have failed, whose rows repeat the last
        values they reported (TorchRL does not zero them: read the mask). With
        ``failed_agents="masked"`` every robot stays in the group, a failed one with zeros and
        ``("robot", "info", "active")`` 0.
    """
    pettingzoo = require("torchrl.envs.libs.pettingzoo", extra)
    env = swarm_env.parallel_env(**config)
    robots_leave = env.config.failure_rate > 0 and env.config.failed_agents != MASKED_AGENTS
    return pettingzoo.PettingZooWrapper(
        env,
        return_state=True,
        group_map={GROUP: list(env.possible_agents)},
        use_mask=robots_leave,
        # The swarm's episode ends for every robot at once (truncation, or the team's end); a
        # robot that fails ends alone, masked, and must not end the group's episode (TorchRL's
        # default for parallel envs, any(), would reset the swarm at the first failure).
        done_on_any=False,
        seed=seed,
        device=device,
    )
