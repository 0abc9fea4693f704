"""The golden cases: each function runs one fixed-seed scenario and returns its values as JSON.

``tests/test_regression.py`` compares these functions' output with ``regression.json``, and
``regenerate.py`` writes that file from the same functions, so the two cannot drift.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

import swarm_env
from baselines import make_controller, rollout

CASE_2_STEPS: int = 50
CASE_3_STEPS: int = 300


def random_cluster_start() -> dict[str, Any]:
    """The start of a 7-robot random cluster drawn with seed 3."""
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
    env.reset(seed=3)
    return {"positions": env.swarm_state.positions[0].tolist()}


def case_2_random_actions() -> dict[str, Any]:
    """Case 2 under seeded uniform random actions: returns, positions, robot 0's observation and
    every metric after :data:`CASE_2_STEPS` steps."""
    env = swarm_env.parallel_env(scenario="paper_case_2")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    total = np.zeros(env.n_agents)
    for _ in range(CASE_2_STEPS):
        obs, rewards, _, _, _ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        total += [rewards[a] for a in env.possible_agents]
    return {
        "return": total.tolist(),
        "formation_value": env.formation_value(),
        "positions": env.swarm_state.positions[0].tolist(),
        "obs_robot_0": obs["robot_0"].astype(float).tolist(),
        "metrics": env.metrics(),
    }


def case_3_sequential() -> dict[str, Any]:
    """Case 3 under the paper's sequential law for :data:`CASE_3_STEPS` steps."""
    env = swarm_env.parallel_env(scenario="paper_case_3")
    run = rollout(
        env, make_controller("sequential", env), seed=0, max_steps=CASE_3_STEPS,
        stop_when_converged=False,
    )
    return {
        "positions": run.final_positions.tolist(),
        "dispersion_step": run.dispersion_step,
        "metrics": {k: float(v[-1]) for k, v in run.metrics.items()},
    }


CASES: dict[str, Callable[[], dict[str, Any]]] = {
    "random_cluster_7_seed_3_start": random_cluster_start,
    "case_2_random_actions": case_2_random_actions,
    "case_3_sequential_300": case_3_sequential,
}
