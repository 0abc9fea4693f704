"""swarm_env: compact deployment of robot swarms as a PettingZoo ParallelEnv.

Implements Rodrigues de Campos, Dimarogonas, Seuret and Johansson, "Distributed control of compact
formations for multi-robot swarms" (IMA J. Math. Control & Information).
"""

from swarm_env.config import EnvConfig, RewardConfig, make_config
from swarm_env.env import CompactFormationEnv, env, parallel_env
from swarm_env.gym_views import OneRobotGymEnv, SwarmGymEnv, register
from swarm_env.observations import ObservationLayout
from swarm_env.scenarios import SCENARIO_NAMES, Relay

__all__ = [
    "SCENARIO_NAMES",
    "CompactFormationEnv",
    "EnvConfig",
    "ObservationLayout",
    "OneRobotGymEnv",
    "Relay",
    "RewardConfig",
    "SwarmGymEnv",
    "env",
    "make_config",
    "parallel_env",
]
__version__ = "0.1.0"

register()  # the single-agent views: gymnasium.make("swarm_env/Swarm-v0"), "swarm_env/OneRobot-v0"
