"""Regression: golden values on fixed seeds (tests/golden/regression.json).

The golden file was produced by ``tests/golden/regenerate.py`` from this code base; a failure
here means a behaviour change, intended or not. Tolerances are at round-off level (1e-9), so any
change of the dynamics, the scenarios, the observations or the rewards shows.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import swarm_env
from baselines import make_controller, rollout

GOLDEN = json.loads((Path(__file__).parent / "golden" / "regression.json").read_text())
ROUND_OFF = 1e-9
"""Absolute tolerance (m, or reward units): a few ulps of the accumulated float64 arithmetic."""


def test_random_cluster_start_is_stable() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
    env.reset(seed=3)
    np.testing.assert_allclose(
        env.swarm_state.positions[0], GOLDEN["random_cluster_7_seed_3_start"], atol=ROUND_OFF
    )


def test_case_2_under_seeded_random_actions() -> None:
    golden = GOLDEN["case_2_random_actions"]
    env = swarm_env.parallel_env(scenario="paper_case_2")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    total = np.zeros(env.n_agents)
    for _ in range(50):
        obs, rewards, _, _, _ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
        total += [rewards[a] for a in env.possible_agents]
    np.testing.assert_allclose(total, golden["return"], atol=ROUND_OFF)
    np.testing.assert_allclose(env.swarm_state.positions[0], golden["positions"], atol=ROUND_OFF)
    assert float(np.sum(obs["robot_0"], dtype=np.float64)) == pytest.approx(
        golden["obs_robot_0_sum"], abs=1e-4
    )
    metrics = env.metrics()
    for key, value in golden["metrics"].items():
        if isinstance(value, float):
            assert metrics[key] == pytest.approx(value, abs=ROUND_OFF), key
        else:
            assert metrics[key] == value, key


def test_case_3_sequential_trajectory() -> None:
    golden = GOLDEN["case_3_sequential_300"]
    env = swarm_env.parallel_env(scenario="paper_case_3")
    result = rollout(
        env, make_controller("sequential", env), seed=0, max_steps=300, stop_when_converged=False
    )
    assert result.dispersion_step == golden["dispersion_step"]
    np.testing.assert_allclose(result.final_positions, golden["positions"], atol=ROUND_OFF)
