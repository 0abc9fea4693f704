"""The batch engine equals B separate ParallelEnvs, bit for bit, across auto-resets."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import swarm_env
from swarm_env import Relay
from swarm_env.vector import BatchEnv

FINAL_KEYS = {
    "final_obs", "_final_obs", "final_info", "_final_info", "final_state", "_final_state"
}
# Short horizons so that every run crosses at least two auto-resets.
EQUALITY_CASES: dict[str, dict[str, Any]] = {
    "random_cluster": {"scenario": "random_cluster", "n_agents": 6, "max_steps": 4},
    "paper_case_1_relays": {"scenario": "paper_case_1", "max_steps": 5},
    "chain": {"scenario": "chain", "n_agents": 5, "max_steps": 3},
    "star_small_table": {"scenario": "star", "n_agents": 6, "max_steps": 4, "max_neighbors": 2},
    "custom_relays": {
        "positions": ((0.0, 0.0), (0.8, 0.0), (0.4, 0.6)),
        "relays": (Relay("base", (-1.5, 0.0), 1.6), Relay("operator", (2.0, 0.0), 1.3)),
        "max_steps": 4,
    },
    "collision_termination": {
        "scenario": "random_cluster",
        "n_agents": 5,
        "max_steps": 50,
        "terminate_on_collision": True,
        "collision_distance": 0.65,
    },
    "state_reward_local_observation": {
        "scenario": "random_cluster",
        "n_agents": 5,
        "max_steps": 3,
        "observation": "local",
        "reward": {"mode": "state"},
    },
    # Every fault but failures (tests/test_faults.py covers those: agents leave the dicts).
    "faults_two_hop": {
        "scenario": "random_cluster",
        "n_agents": 6,
        "max_steps": 4,
        "position_noise_std": 0.02,
        "d2_spread": 0.1,
        "message_loss": 0.3,
    },
    "faults_local": {
        "scenario": "random_cluster",
        "n_agents": 6,
        "max_steps": 4,
        "observation": "local",
        "position_noise_std": 0.02,
        "d2_spread": 0.1,
        "message_loss": 0.3,
    },
    # The barrier guard at three times the default speed, beyond the step rule's
    # 0.424 m/s, so that it acts.
    "barrier_guard": {
        "scenario": "random_cluster",
        "n_agents": 6,
        "max_steps": 5,
        "max_speed": 0.6,
        "enforce_step_rule": False,
        "barrier_guard": True,
    },
}
N_COPIES = 3
N_STEPS = 12
SEED = 123
# Actions beyond [-1, 1] exercise the clipping; the scale makes collisions likely.
ACTION_SCALE = 1.5


def _assert_row(
    obs: np.ndarray,
    infos: dict[str, np.ndarray],
    b: int,
    env: swarm_env.CompactFormationEnv,
    env_obs: dict[str, np.ndarray],
    env_infos: dict[str, dict[str, Any]],
) -> None:
    """Copy ``b`` of the batch outputs equals the ParallelEnv's dicts exactly."""
    assert set(env_obs) == set(env.possible_agents)
    for i, agent in enumerate(env.possible_agents):
        assert np.array_equal(obs[b, i], env_obs[agent])
        assert set(env_infos[agent]) == set(infos) - FINAL_KEYS
        for key, value in env_infos[agent].items():
            row = infos[key][b]
            mine = row if row.ndim == 0 else row[i]
            assert np.array_equal(mine, value), (key, b, i, mine, value)


@pytest.mark.parametrize("name", list(EQUALITY_CASES))
def test_batch_equals_separate_parallel_envs(name: str) -> None:
    config = EQUALITY_CASES[name]
    batch = BatchEnv(N_COPIES, **config)
    envs = [swarm_env.parallel_env(**config) for _ in range(N_COPIES)]
    obs, infos = batch.reset(seed=SEED)
    for b, env in enumerate(envs):
        _assert_row(obs, infos, b, env, *env.reset(seed=SEED + b))
    rng = np.random.default_rng(0)
    n = batch.n_agents
    resets, mixed = 0, False
    for _ in range(N_STEPS):
        actions = rng.uniform(-ACTION_SCALE, ACTION_SCALE, (N_COPIES, n, 2))
        obs, rewards, terminated, truncated, infos = batch.step(actions)
        assert obs.dtype == np.float32 and obs.shape == (N_COPIES, n, batch.layout.size)
        mixed |= 0 < (terminated | truncated).sum() < N_COPIES
        for b, env in enumerate(envs):
            env_actions = {a: actions[b, i] for i, a in enumerate(env.possible_agents)}
            env_obs, env_rew, env_term, env_trunc, env_infos = env.step(env_actions)
            assert rewards[b].tolist() == [env_rew[a] for a in env.possible_agents]
            assert terminated[b] == env_term[env.possible_agents[0]]
            assert truncated[b] == env_trunc[env.possible_agents[0]]
            if terminated[b] or truncated[b]:
                resets += 1
                assert infos["_final_obs"][b] and infos["_final_info"][b]
                final = {k: v[b : b + 1] for k, v in infos["final_info"].items()}
                _assert_row(infos["final_obs"][b][None], final, 0, env, env_obs, env_infos)
                assert infos["_final_state"][b]
                assert np.array_equal(infos["final_state"][b], env.state())
                env_obs, env_infos = env.reset()
            elif "_final_obs" in infos:
                assert not infos["_final_obs"][b] and infos["final_obs"][b] is None
                assert infos["final_state"][b] is None
            _assert_row(obs, infos, b, env, env_obs, env_infos)
        assert np.array_equal(batch.state(), np.stack([env.state() for env in envs]))
    assert resets >= N_COPIES, f"{name}: the run crossed only {resets} episode ends"
    if config.get("terminate_on_collision"):
        # Some copies end while others go on: the rows of the ended ones alone are replaced.
        assert mixed, f"{name}: no step ended some copies but not all"


def test_final_keys_only_on_steps_where_an_episode_ends() -> None:
    batch = BatchEnv(2, scenario="paper_case_1", max_steps=2)
    batch.reset(seed=0)
    zeros = np.zeros((2, batch.n_agents, 2))
    _, _, _, truncated, infos = batch.step(zeros)
    assert not truncated.any() and not FINAL_KEYS & set(infos)
    _, _, _, truncated, infos = batch.step(zeros)
    assert truncated.all() and set(infos) >= FINAL_KEYS
    assert infos["_final_obs"].tolist() == [True, True]
    # The clock restarted: the next step is the first of the new episodes.
    assert batch.swarm_state.steps.tolist() == [0, 0]


def test_seeds_int_list_and_none() -> None:
    config = {"scenario": "random_cluster", "n_agents": 5}
    a, b = BatchEnv(3, **config), BatchEnv(3, **config)
    obs_a, _ = a.reset(seed=7)
    obs_b, _ = b.reset(seed=[7, 8, 9])
    assert np.array_equal(obs_a, obs_b)
    assert not np.array_equal(obs_a[0], obs_a[1])
    # None keeps each copy's generator running: a second reset draws new starts.
    obs_c, _ = a.reset()
    assert not np.array_equal(obs_a, obs_c)
    # A None entry keeps that copy's generator only.
    obs_d, _ = b.reset(seed=[None, 8, 9])
    assert np.array_equal(obs_d[1:], obs_a[1:])
    assert np.array_equal(obs_d[0], obs_c[0])


def test_global_numpy_random_state_is_untouched() -> None:
    # The legacy global state is read on purpose: it must be left alone.
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    batch = BatchEnv(2, scenario="random_cluster", n_agents=4, max_steps=2)
    batch.reset(seed=1)
    for _ in range(3):
        batch.step(np.zeros((2, 4, 2)))
    assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002


def test_reset_options_positions_per_copy_and_shared() -> None:
    batch = BatchEnv(2, scenario="chain", n_agents=3)
    shared = np.array([[0.0, 0.0], [0.9, 0.0], [1.8, 0.0]])
    batch.reset(seed=0, options={"positions": shared})
    assert np.array_equal(batch.swarm_state.positions, np.stack([shared, shared]))
    per_copy = np.stack([shared, shared + 1.0])
    batch.reset(seed=0, options={"positions": per_copy})
    assert np.array_equal(batch.swarm_state.positions, per_copy)
    with pytest.raises(ValueError, match=r"options\['positions'\] has shape \(4, 2\)"):
        batch.reset(options={"positions": np.zeros((4, 2))})


def test_spaces_are_one_robots_spaces_of_the_parallel_env() -> None:
    batch = BatchEnv(2, scenario="paper_case_1")
    env = swarm_env.parallel_env(scenario="paper_case_1")
    agent = env.possible_agents[0]
    assert batch.single_observation_space == env.observation_space(agent)
    assert batch.single_action_space == env.action_space(agent)
    assert batch.relay_names == env.relay_names


@pytest.mark.parametrize(
    ("actions", "error", "match"),
    [
        (np.zeros((2, 4, 3)), ValueError, r"shape \(2, 4, 2\), got \(2, 4, 3\)"),
        (np.zeros((1, 4, 2)), ValueError, r"shape \(2, 4, 2\), got \(1, 4, 2\)"),
        (np.zeros((2, 4, 2), dtype=bool), TypeError, "real numeric array, got dtype bool"),
        (np.full((2, 4, 2), "a"), TypeError, "real numeric array"),
    ],
)
def test_bad_actions_raise_before_any_change(
    actions: np.ndarray, error: type[Exception], match: str
) -> None:
    batch = BatchEnv(2, scenario="paper_case_1")
    batch.reset(seed=0)
    before = batch.swarm_state.positions.copy()
    with pytest.raises(error, match=match):
        batch.step(actions)
    assert np.array_equal(batch.swarm_state.positions, before)


def test_non_finite_action_is_named_by_copy_and_robot() -> None:
    batch = BatchEnv(2, scenario="paper_case_1")
    batch.reset(seed=0)
    actions = np.zeros((2, 4, 2))
    actions[1, 3, 0] = np.nan
    with pytest.raises(ValueError, match="copy 1, robot 3"):
        batch.step(actions)


def test_integer_actions_match_float_actions() -> None:
    a, b = BatchEnv(2, scenario="paper_case_1"), BatchEnv(2, scenario="paper_case_1")
    a.reset(seed=0)
    b.reset(seed=0)
    ones = np.ones((2, 4, 2), dtype=np.int32)
    assert np.array_equal(a.step(ones)[0], b.step(ones.astype(float))[0])


@pytest.mark.parametrize(
    ("num_envs", "error"), [(0, ValueError), (-3, ValueError), (2.0, TypeError), (True, TypeError)]
)
def test_bad_num_envs(num_envs: Any, error: type[Exception]) -> None:
    with pytest.raises(error, match="num_envs"):
        BatchEnv(num_envs)


def test_bad_seeds() -> None:
    batch = BatchEnv(2)
    with pytest.raises(ValueError, match="one entry per copy"):
        batch.reset(seed=[1, 2, 3])
    with pytest.raises(TypeError, match="seed"):
        batch.reset(seed=1.5)
    with pytest.raises(TypeError, match="seed entries"):
        batch.reset(seed=[1, "x"])


def test_step_before_reset_and_unknown_config_key() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        BatchEnv(1).step(np.zeros((1, 4, 2)))
    with pytest.raises(TypeError, match="max_step"):
        BatchEnv(1, max_step=3)


def test_graph_metrics_of_a_copy_match_the_parallel_env() -> None:
    batch = BatchEnv(2, scenario="paper_case_1")
    env = swarm_env.parallel_env(scenario="paper_case_1")
    batch.reset(seed=0)
    env.reset(seed=1)
    mine = batch.graph_metrics(1)
    theirs = env.metrics()
    assert {k: theirs[k] for k in mine} == mine
    with pytest.raises(IndexError, match="copy"):
        batch.graph_metrics(2)


@pytest.mark.parametrize("failure_rate", [0.0, 1.0])
def test_infos_switch_keeps_the_auto_reset_keys(failure_rate: float) -> None:
    config = {"scenario": "paper_case_1", "max_steps": 2, "failure_rate": failure_rate}
    full, team, none = (BatchEnv(2, infos=mode, **config) for mode in ("full", "team", "none"))
    outs = [engine.reset(seed=0)[1] for engine in (full, team, none)]
    zeros = np.zeros((2, full.n_agents, 2))
    active = {"active"} if failure_rate else set()
    for step in range(3):  # reset, a step, the step that ends both episodes
        if step:
            outs = [engine.step(zeros)[-1] for engine in (full, team, none)]
        full_infos, team_infos, none_infos = outs
        metrics = {k for k in full_infos if k.startswith("metric/") and k != "metric/degree"}
        ended = FINAL_KEYS if step == 2 else set()
        assert set(team_infos) == metrics | active | ended
        for key in metrics:
            assert team_infos[key].shape == (2,)
            assert np.array_equal(team_infos[key], full_infos[key])
        assert set(none_infos) == active | ended
    assert set(team_infos["final_info"]) == metrics | active
    assert set(none_infos["final_info"]) == active
    assert np.array_equal(none_infos["final_state"][0], full_infos["final_state"][0])


# -- issue 22, item 5 ------------------------------------------------------------------------------
def test_a_refused_batch_reset_leaves_every_generator_and_names_seed() -> None:
    config = swarm_env.EnvConfig(scenario="random_cluster", n_agents=4)
    batch, twin = BatchEnv(2, config), BatchEnv(2, config)
    batch.reset(seed=1)
    twin.reset(seed=1)
    for kwargs, match in (
        ({"options": {"positions": np.zeros((3, 2))}}, "positions"),
        ({"seed": -1}, "seed must be a non-negative"),
        ({"seed": [0, -2]}, "seed entries must be non-negative"),
        ({"seed": 5, "options": {"positions": np.zeros((3, 2))}}, "positions"),
    ):
        with pytest.raises(ValueError, match=match):
            batch.reset(**kwargs)
    assert np.array_equal(batch.reset()[0], twin.reset()[0])


CONNECTIVITY_KEYS = ("metric/components", "metric/relays_reachable", "metric/connectivity_lost")


@pytest.mark.parametrize("infos", ["full", "team"])
def test_connectivity_metrics_are_info_arrays_and_restart_with_the_episode(infos: str) -> None:
    # Copy 0's robot 2 starts 1.05 m from robot 1 and is pushed away: one cut, then a reset.
    env = BatchEnv(
        2, positions=((0.0, 0.0), (1.0, 0.0), (2.05, 0.0)), max_steps=10, infos=infos
    )
    env.reset(seed=0)
    actions = np.zeros((2, 3, 2))
    actions[0, 2] = [1.0, 0.0]
    for _ in range(9):
        _, _, _, _, step_infos = env.step(actions)
    assert all(step_infos[key].shape == (2,) for key in CONNECTIVITY_KEYS)
    np.testing.assert_array_equal(step_infos["metric/components"], [2, 1])
    np.testing.assert_array_equal(step_infos["metric/connectivity_lost"], [1, 0])
    _, _, _, truncated, step_infos = env.step(actions)
    assert truncated.all()
    np.testing.assert_array_equal(step_infos["final_info"]["metric/connectivity_lost"], [1, 0])
    np.testing.assert_array_equal(step_infos["metric/connectivity_lost"], [0, 0])
    np.testing.assert_array_equal(env.swarm_state.connectivity_lost, [0, 0])
