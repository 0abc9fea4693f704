"""The single-agent Gymnasium views pass Gymnasium's and SB3's checkers and keep the env's rules."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import swarm_env
from swarm_env.gym_views import ONE_ROBOT_ID, SWARM_ID, OneRobotGymEnv, SwarmGymEnv

SMALL = {"scenario": "random_cluster", "n_agents": 5, "max_steps": 20}


@pytest.mark.parametrize("make", [SwarmGymEnv, OneRobotGymEnv], ids=["swarm", "one_robot"])
def test_gymnasium_check_env(make: type) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings are failures here
        check_env(make(**SMALL), skip_render_check=True)


@pytest.mark.parametrize("make", [SwarmGymEnv, OneRobotGymEnv], ids=["swarm", "one_robot"])
def test_sb3_check_env(make: type) -> None:
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_checker.check_env(make(**SMALL), warn=True)


def test_registered_with_gymnasium() -> None:
    env = gymnasium.make(SWARM_ID, scenario="paper_case_1")
    obs, _ = env.reset(seed=0)
    par = env.unwrapped.parallel
    assert obs.shape == (par.n_agents * par.layout.size,)
    env = gymnasium.make(ONE_ROBOT_ID, agent="robot_2", scenario="paper_case_1")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (env.unwrapped.parallel.layout.size,)


def test_swarm_view_is_the_parallel_env_in_one_array() -> None:
    view = SwarmGymEnv(**SMALL)
    par = swarm_env.parallel_env(**SMALL)
    obs, info = view.reset(seed=3)
    par_obs, par_infos = par.reset(seed=3)
    assert np.array_equal(obs, np.concatenate([par_obs[a] for a in par.possible_agents]))
    rng = np.random.default_rng(0)
    total = effort = 0.0
    start = view.parallel.formation_value()
    for _ in range(SMALL["max_steps"]):
        action = rng.uniform(-1, 1, (5, 2)).astype(np.float32)
        obs, reward, terminated, truncated, info = view.step(action)
        par_obs, rewards, _, truncs, par_infos = par.step(
            {a: action[i] for i, a in enumerate(par.possible_agents)}
        )
        assert np.array_equal(obs, np.concatenate([par_obs[a] for a in par.possible_agents]))
        assert reward == pytest.approx(sum(rewards.values()), abs=1e-12)
        assert info["metric/compactness"] == par_infos["robot_0"]["metric/compactness"]
        total += reward
        effort += info["reward/effort"]
    assert truncated and not terminated
    # The shaped team return telescopes: Phi(final) - Phi(start) less the effort paid.
    assert total == pytest.approx(view.parallel.formation_value() - start + effort, abs=1e-9)


def test_one_robot_view_drives_the_others_with_the_controller() -> None:
    calls = []

    def others(observations):
        calls.append(sorted(observations))
        return {a: np.array([0.5, 0.0]) for a in observations}

    view = OneRobotGymEnv("robot_1", controller=others, **SMALL)
    view.reset(seed=1)
    before = view.parallel.swarm_state.positions[0].copy()
    view.step(np.array([0.0, 0.0], np.float32))
    moved = view.parallel.swarm_state.positions[0] - before
    c = view.parallel.config
    assert calls == [["robot_0", "robot_2", "robot_3", "robot_4"]]
    assert np.allclose(moved[1], 0.0)  # the agent's own action, not the controller's
    assert np.allclose(moved[[0, 2, 3, 4], 0], 0.5 * c.max_speed * c.dt)


def test_one_robot_view_ends_when_its_robot_fails() -> None:
    view = OneRobotGymEnv("robot_0", scenario="chain", n_agents=4, failure_rate=20.0)
    view.reset(seed=0)
    for _ in range(200):
        _, _, terminated, truncated, _ = view.step(np.zeros(2, np.float32))
        if terminated or truncated:
            break
    assert terminated and "robot_0" not in view.parallel.agents


def test_bad_arguments_are_named() -> None:
    with pytest.raises(KeyError, match="unknown agent 'robot_9'"):
        OneRobotGymEnv("robot_9", **SMALL)
    view = SwarmGymEnv(**SMALL)
    view.reset(seed=0)
    with pytest.raises(ValueError, match=r"action must have shape \(5, 2\)"):
        view.step(np.zeros(2))
    with pytest.raises(ValueError, match="not both"):
        OneRobotGymEnv(controller=dict, controller_factory=lambda env: dict, **SMALL)


def test_one_robot_view_with_a_scripted_controller_factory() -> None:
    from baselines import make_controller

    view = OneRobotGymEnv(
        "robot_0", scenario="paper_case_1",
        controller_factory=lambda env: make_controller("sequential", env),
    )
    view.reset(seed=0)
    start = view.parallel.swarm_state.positions[0].copy()
    for _ in range(5):
        view.step(np.zeros(2, np.float32))
    moved = np.linalg.norm(view.parallel.swarm_state.positions[0] - start, axis=-1)
    assert moved[0] == 0.0 and moved[1:].max() > 0.0  # the others disperse under eq. 3.2
