"""Tests of swarm_env.env: the ParallelEnv's contract beyond PettingZoo's own checks.

Multi-step determinism, observations in the space at every step, untouched global RNGs, cached
spaces, episode end, bad actions (each rejected before any state changes), clipping, and Table 1's
neighbour counts read through the env.
"""

from __future__ import annotations

import dataclasses
import random
import re
import subprocess
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest

import swarm_env
from swarm_env import Relay, graph
from swarm_env.env import CompactFormationEnv
from swarm_env.metrics import TEAM_METRICS

REPO_ROOT = Path(__file__).resolve().parents[1]
DETERMINISM_STEPS = 60
IN_SPACE_STEPS = 300
STRESS_ACTION_BOUND = 4.0
"""Random actions are drawn in [-bound, bound] to exercise the clipping to [-1, 1]."""
SUBPROCESS_TIMEOUT_S = 120

GENERATED: dict[str, dict[str, Any]] = {
    "random_cluster": {"scenario": "random_cluster", "n_agents": 7},
    "chain": {"scenario": "chain", "n_agents": 5},
    "star": {"scenario": "star", "n_agents": 6},
}
SCENARIOS: dict[str, dict[str, Any]] = {
    "paper_case_1": {"scenario": "paper_case_1"},
    "paper_case_2": {"scenario": "paper_case_2"},
    **GENERATED,
    "custom_with_relays": {
        "positions": ((0.0, 0.0), (0.8, 0.0), (0.4, 0.6)),
        "relays": (Relay("base", (-1.5, 0.0), 1.6), Relay("operator", (2.0, 0.0), 1.3)),
    },
}


def _random_actions(
    env: CompactFormationEnv, rng: np.random.Generator, bound: float = 1.0
) -> dict[str, np.ndarray]:
    return {a: rng.uniform(-bound, bound, 2) for a in env.agents}


def _snapshot(env: CompactFormationEnv) -> dict[str, np.ndarray]:
    s = env.swarm_state
    return {f.name: np.array(getattr(s, f.name), copy=True) for f in dataclasses.fields(s)}


def _assert_same_state(before: dict[str, np.ndarray], env: CompactFormationEnv) -> None:
    after = _snapshot(env)
    assert before.keys() == after.keys()
    for name, value in before.items():
        np.testing.assert_array_equal(after[name], value, err_msg=name)
        assert after[name].dtype == value.dtype, name


def _raises(exc: type[Exception], *fragments: str):
    """pytest.raises whose message must contain every fragment (literally)."""
    return pytest.raises(exc, match="".join(f"(?=.*{re.escape(f)})" for f in fragments))


# -- determinism ------------------------------------------------------------------------------
def _rollout(make: Callable[[], CompactFormationEnv], seed: int, steps: int) -> list[Any]:
    env = make()
    obs, infos = env.reset(seed=seed)
    record: list[Any] = [(obs, infos, env.state(), _snapshot(env))]
    rng = np.random.default_rng(seed + 1000)
    for _ in range(steps):
        if not env.agents:
            obs, infos = env.reset()
            record.append(("reset", obs, infos, env.state()))
        out = env.step(_random_actions(env, rng, bound=STRESS_ACTION_BOUND))
        record.append((out, env.state(), _snapshot(env)))
    return record


def _assert_equal_nested(a: Any, b: Any, path: str = "") -> None:
    assert type(a) is type(b), path
    if isinstance(a, dict):
        assert list(a) == list(b), path
        for k in a:
            _assert_equal_nested(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _assert_equal_nested(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype, path
        np.testing.assert_array_equal(a, b, err_msg=path)
    else:
        assert a == b, path


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_same_seed_same_trajectory(name: str) -> None:
    # max_steps short enough that an auto-reset (reset() without seed) happens mid-run too.
    def make() -> CompactFormationEnv:
        return swarm_env.parallel_env(max_steps=DETERMINISM_STEPS // 2 - 3, **SCENARIOS[name])

    first = _rollout(make, seed=7, steps=DETERMINISM_STEPS)
    second = _rollout(make, seed=7, steps=DETERMINISM_STEPS)
    _assert_equal_nested(first, second)


@pytest.mark.parametrize("name", list(GENERATED))
def test_different_seed_different_start(name: str) -> None:
    env = swarm_env.parallel_env(**GENERATED[name])
    env.reset(seed=0)
    start_0 = env.swarm_state.positions.copy()
    env.reset(seed=1)
    assert not np.allclose(env.swarm_state.positions, start_0)
    env.reset(seed=0)
    np.testing.assert_array_equal(env.swarm_state.positions, start_0)


@pytest.mark.parametrize("name", list(GENERATED))
def test_unseeded_reset_continues_the_seeded_stream(name: str) -> None:
    env_a = swarm_env.parallel_env(**GENERATED[name])
    env_b = swarm_env.parallel_env(**GENERATED[name])
    env_a.reset(seed=3)
    env_b.reset(seed=3)
    env_a.reset()
    env_b.reset()
    np.testing.assert_array_equal(env_a.swarm_state.positions, env_b.swarm_state.positions)


def test_paper_case_start_ignores_the_seed() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    env.reset(seed=0)
    start = env.state()
    env.reset(seed=12345)
    np.testing.assert_array_equal(env.state(), start)


# -- observations in the space ----------------------------------------------------------------
@pytest.mark.parametrize("bound", [1.0, STRESS_ACTION_BOUND])
@pytest.mark.parametrize("name", ["paper_case_1", "random_cluster", "custom_with_relays"])
def test_observations_stay_in_space(name: str, bound: float) -> None:
    env = swarm_env.parallel_env(**SCENARIOS[name])
    space = env.observation_space(env.possible_agents[0])
    rng = np.random.default_rng(11)
    obs, _ = env.reset(seed=5)
    for step in range(IN_SPACE_STEPS + 1):
        for agent, ob in obs.items():
            assert ob.dtype == np.float32, (step, agent)
            assert ob.shape == space.shape, (step, agent)
            if not space.contains(ob):
                bad = np.flatnonzero((ob < space.low) | (ob > space.high))
                pytest.fail(f"step {step}, {agent}: entries {bad[:8].tolist()} out of bounds")
        obs, *_ = env.step(_random_actions(env, rng, bound=bound))


# -- global RNG hygiene -----------------------------------------------------------------------
# The legacy global generator is used on purpose here: these tests watch it, so NPY002 is muted.
def _seed_global_rngs(seed: int) -> tuple[tuple, tuple]:
    """Seed the global numpy and Python generators and return their states."""
    np.random.seed(seed)  # noqa: NPY002
    random.seed(seed)
    return _global_rng_states()


def _global_rng_states() -> tuple[tuple, tuple]:
    return np.random.get_state(), random.getstate()  # noqa: NPY002


def _assert_global_rngs_unchanged(before: tuple[tuple, tuple]) -> None:
    (np_before, py_before), (np_after, py_after) = before, _global_rng_states()
    assert np_before[0] == np_after[0]
    np.testing.assert_array_equal(np_before[1], np_after[1])
    assert np_before[2:] == np_after[2:]
    assert py_before == py_after


@pytest.mark.parametrize("name", ["paper_case_1", "random_cluster", "star"])
def test_global_rngs_untouched(name: str) -> None:
    before = _seed_global_rngs(1234)
    env = swarm_env.parallel_env(render_mode=None, **SCENARIOS[name])
    env.reset(seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        env.step(_random_actions(env, rng))
    env.metrics()
    with pytest.warns(UserWarning, match="render"):
        assert env.render() is None
    env.close()
    _assert_global_rngs_unchanged(before)


def test_render_rgb_array_leaves_global_rngs_untouched() -> None:
    render = _render_module()
    before = _seed_global_rngs(99)
    env = swarm_env.parallel_env(render_mode="rgb_array", scenario="paper_case_1")
    env.reset(seed=0)
    frame = env.render()
    assert render is not None and frame is not None
    env.close()
    _assert_global_rngs_unchanged(before)


# -- spaces, names, state ---------------------------------------------------------------------
def test_metadata_and_agents() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    assert env.metadata["name"] == "compact_formation_v0"
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2", "robot_3"]
    assert env.agents == []
    env.reset(seed=0)
    assert env.agents == env.possible_agents
    assert env.agents is not env.possible_agents


def test_agent_count_follows_n_agents() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=11)
    assert env.possible_agents == [f"robot_{i}" for i in range(11)]


def test_spaces_are_cached() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_2")
    first_obs = env.observation_space("robot_0")
    first_act = env.action_space("robot_0")
    for agent in env.possible_agents:
        assert env.observation_space(agent) is first_obs
        assert env.action_space(agent) is first_act
    env.reset(seed=0)
    assert env.observation_space("robot_0") is first_obs
    assert env.action_space("robot_3") is first_act


def test_space_dicts_hold_the_methods_objects() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_2")
    assert list(env.observation_spaces) == list(env.action_spaces) == env.possible_agents
    for agent in env.possible_agents:
        assert env.observation_spaces[agent] is env.observation_space(agent)
        assert env.action_spaces[agent] is env.action_space(agent)


def test_aec_space_dicts_are_the_parallel_envs_without_a_warning() -> None:
    aec = swarm_env.env(scenario="paper_case_1")
    par = aec.unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert aec.observation_spaces is par.observation_spaces
        assert aec.action_spaces is par.action_spaces
        aec.reset(seed=0)
        for agent in aec.possible_agents:
            assert aec.observation_spaces[agent] is aec.observation_space(agent)
            assert aec.action_spaces[agent] is aec.action_space(agent)


def test_action_space_is_unit_box() -> None:
    space = swarm_env.parallel_env().action_space("robot_0")
    assert isinstance(space, gymnasium.spaces.Box)
    assert space.shape == (2,)
    assert space.dtype == np.float32
    np.testing.assert_array_equal(space.low, [-1.0, -1.0])
    np.testing.assert_array_equal(space.high, [1.0, 1.0])


def test_observation_space_matches_layout() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    assert env.observation_space("robot_0").shape == (env.layout.size,)
    assert env.observation_space("robot_0").dtype == np.float32


def test_space_of_unknown_agent_is_rejected() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    with _raises(KeyError, "'robot_4'", "robot_0", "robot_3"):
        env.observation_space("robot_4")
    with _raises(KeyError, "'pilot'"):
        env.action_space("pilot")


@pytest.mark.parametrize("name", ["paper_case_1", "random_cluster", "custom_with_relays"])
def test_state_matches_state_space(name: str) -> None:
    env = swarm_env.parallel_env(**SCENARIOS[name])
    env.reset(seed=0)
    state = env.state()
    assert state.shape == env.state_space.shape
    assert state.dtype == env.state_space.dtype == np.float32
    assert env.state_space.contains(state)
    s = env.swarm_state
    layout = env.state_layout
    np.testing.assert_array_equal(layout.get(state, "robot_pos"), s.positions[0].astype(np.float32))
    np.testing.assert_array_equal(
        layout.get(state, "relay_pos"), s.relay_positions[0].astype(np.float32)
    )


def test_calls_before_reset_are_rejected() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    with _raises(RuntimeError, "reset"):
        env.step({})
    with _raises(RuntimeError, "reset"):
        env.state()
    with _raises(RuntimeError, "reset"):
        env.metrics()


def test_bad_render_mode_is_rejected() -> None:
    with _raises(ValueError, "render_mode", "'ascii'", "rgb_array"):
        swarm_env.parallel_env(render_mode="ascii")


def test_unknown_config_key_is_rejected_by_the_env() -> None:
    with _raises(TypeError, "'max_step'", "did you mean 'max_steps'"):
        swarm_env.parallel_env(max_step=3)


def test_config_object_and_overrides() -> None:
    base = swarm_env.make_config(scenario="chain", n_agents=6, max_steps=9)
    env = CompactFormationEnv(base, max_steps=4)
    assert env.config.max_steps == 4
    assert env.config.n_agents == 6
    assert CompactFormationEnv(base).config is base


def test_reset_options_positions_override_the_start() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    start = np.array([[0.0, 0.0], [0.9, 0.0], [0.0, 0.9], [0.9, 0.9]])
    env.reset(seed=0, options={"positions": start})
    np.testing.assert_array_equal(env.swarm_state.positions[0], start)
    with _raises(ValueError, "positions", "(3, 2)", "(4, 2)"):
        env.reset(options={"positions": start[:3]})


# -- episode end ------------------------------------------------------------------------------
def test_truncation_at_max_steps() -> None:
    max_steps = 5
    env = swarm_env.parallel_env(scenario="paper_case_1", max_steps=max_steps)
    env.reset(seed=0)
    zero = {a: np.zeros(2) for a in env.possible_agents}
    for _ in range(max_steps - 1):
        _, _, terminations, truncations, _ = env.step(zero)
        assert not any(truncations.values())
        assert not any(terminations.values())
        assert env.agents == env.possible_agents
    obs, rewards, terminations, truncations, infos = env.step(zero)
    assert truncations == dict.fromkeys(env.possible_agents, True)
    assert terminations == dict.fromkeys(env.possible_agents, False)
    assert set(obs) == set(rewards) == set(infos) == set(env.possible_agents)
    assert env.agents == []
    assert int(env.swarm_state.steps[0]) == max_steps
    with _raises(RuntimeError, "reset"):
        env.step(zero)
    env.reset()
    assert env.agents == env.possible_agents
    assert int(env.swarm_state.steps[0]) == 0


COLLISION_DISTANCE_M = 0.05
# Two robots 8 cm apart closing at 2 * max_speed * dt = 2 cm per step: 6 cm after one step (no
# collision), 4 cm after two (collision).
COLLIDING_START = ((0.0, 0.0), (0.08, 0.0))
CLOSING = {"robot_0": np.array([1.0, 0.0]), "robot_1": np.array([-1.0, 0.0])}


def test_termination_on_collision() -> None:
    env = swarm_env.parallel_env(
        positions=COLLIDING_START,
        terminate_on_collision=True,
        collision_distance=COLLISION_DISTANCE_M,
    )
    env.reset(seed=0)
    _, _, terminations, _, infos = env.step(CLOSING)
    assert infos["robot_0"]["metric/min_distance"] == pytest.approx(0.06)
    assert not any(terminations.values())
    _, _, terminations, truncations, infos = env.step(CLOSING)
    assert infos["robot_0"]["metric/min_distance"] == pytest.approx(0.04)
    assert terminations == {"robot_0": True, "robot_1": True}
    assert not any(truncations.values())
    assert env.agents == []


def test_collision_does_not_terminate_by_default() -> None:
    env = swarm_env.parallel_env(positions=COLLIDING_START, collision_distance=COLLISION_DISTANCE_M)
    env.reset(seed=0)
    env.step(CLOSING)
    _, _, terminations, _, infos = env.step(CLOSING)
    assert infos["robot_0"]["metric/min_distance"] < COLLISION_DISTANCE_M
    assert not any(terminations.values())
    assert env.agents == env.possible_agents


CONVERGENCE_SPEED = 1e-3  # m/s
MAX_SPEED = 0.2  # m/s


@pytest.mark.parametrize(
    ("action_scale", "converged"),
    [
        (0.0, True),
        (0.5 * CONVERGENCE_SPEED / MAX_SPEED, True),
        (2 * CONVERGENCE_SPEED / MAX_SPEED, False),
    ],
)
def test_termination_on_convergence(action_scale: float, converged: bool) -> None:
    env = swarm_env.parallel_env(
        scenario="paper_case_1",
        terminate_on_convergence=True,
        convergence_speed=CONVERGENCE_SPEED,
        max_speed=MAX_SPEED,
    )
    env.reset(seed=0)
    actions = {a: np.array([action_scale, 0.0]) for a in env.agents}
    _, _, terminations, truncations, _ = env.step(actions)
    assert terminations == dict.fromkeys(env.possible_agents, converged)
    assert not any(truncations.values())
    assert (env.agents == []) is converged


def test_one_moving_robot_prevents_convergence() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1", terminate_on_convergence=True)
    env.reset(seed=0)
    _, _, terminations, _, _ = env.step({"robot_2": np.array([0.0, 1.0])})
    assert not any(terminations.values())


def test_convergence_does_not_terminate_by_default() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    assert env.config.terminate_on_convergence is False
    assert env.config.terminate_on_collision is False
    env.reset(seed=0)
    _, _, terminations, _, _ = env.step({})
    assert not any(terminations.values())


# -- actions: accepted forms, clipping, missing agents ----------------------------------------
@pytest.mark.parametrize(
    "action",
    [
        np.array([0.5, -0.25], dtype=np.float64),
        np.array([0.5, -0.25], dtype=np.float32),
        [0.5, -0.25],
        (0.5, -0.25),
    ],
    ids=["float64", "float32", "list", "tuple"],
)
def test_float_actions_move_by_max_speed_dt(action: Any) -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    env.reset(seed=0)
    before = env.swarm_state.positions[0].copy()
    env.step({"robot_1": action})
    c = env.config
    expected = before.copy()
    expected[1] += c.max_speed * c.dt * np.asarray(action, dtype=np.float64)
    np.testing.assert_allclose(env.swarm_state.positions[0], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.uint8, np.float16])
def test_integer_and_half_actions_are_accepted(dtype: type) -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    env.reset(seed=0)
    before = env.swarm_state.positions[0].copy()
    env.step({"robot_0": np.array([1, 0], dtype=dtype)})
    c = env.config
    np.testing.assert_allclose(
        env.swarm_state.positions[0, 0] - before[0], [c.max_speed * c.dt, 0.0], rtol=0, atol=1e-12
    )


@pytest.mark.parametrize(
    "action", [[3.0, -0.5], [-7.0, 2.0], [1e6, -1e6], [5, -5]], ids=["x", "xy", "huge", "int"]
)
def test_out_of_range_actions_are_clipped(action: list[float]) -> None:
    # A non-default speed and step inside the step rule: 2 sqrt(2) 0.25 * 0.08 = 5.7 cm < 6 cm.
    env = swarm_env.parallel_env(scenario="paper_case_2", max_speed=0.25, dt=0.08)
    env.reset(seed=0)
    before = env.swarm_state.positions[0].copy()
    env.step({"robot_2": np.asarray(action)})
    displacement = env.swarm_state.positions[0] - before
    expected = 0.25 * 0.08 * np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    np.testing.assert_allclose(displacement[2], expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(np.delete(displacement, 2, axis=0), 0.0)


def test_missing_agents_stay_still() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
    env.reset(seed=2)
    before = env.swarm_state.positions[0].copy()
    env.step({"robot_0": np.array([1.0, 1.0]), "robot_4": np.array([-1.0, 0.5])})
    moved = np.any(env.swarm_state.positions[0] != before, axis=1)
    np.testing.assert_array_equal(moved, [True, False, False, False, True, False, False])
    env.step({})
    np.testing.assert_array_equal(env.swarm_state.steps, [2])


def test_every_form_and_order_of_an_action_dict_moves_the_robots_alike() -> None:
    # The block read at once (arrays of one dtype, every agent in order), a reordered dict, a
    # subset and mixed forms (the per-agent checks) must store the same float64 actions.
    values = np.random.default_rng(5).uniform(-1.2, 1.2, (4, 2)).astype(np.float32)
    agents = [f"robot_{i}" for i in range(4)]
    forms = {
        "block": {a: values[i] for i, a in enumerate(agents)},
        "reversed": {a: values[i] for i, a in reversed(list(enumerate(agents)))},
        "lists": {a: values[i].tolist() for i, a in enumerate(agents)},
        "mixed": {a: values[i] if i % 2 else values[i].astype(np.float64)
                  for i, a in enumerate(agents)},
        "subset": {a: values[i] for i, a in enumerate(agents) if i != 2},
    }
    moved = {}
    for name, actions in forms.items():
        env = swarm_env.parallel_env(scenario="paper_case_1")
        env.reset(seed=0)
        before = env.swarm_state.positions[0].copy()
        env.step(actions)
        moved[name] = env.swarm_state.positions[0] - before
    for name in ("reversed", "lists", "mixed"):
        np.testing.assert_array_equal(moved[name], moved["block"], err_msg=name)
    np.testing.assert_array_equal(moved["subset"][[0, 1, 3]], moved["block"][[0, 1, 3]])
    np.testing.assert_array_equal(moved["subset"][2], 0.0)


# -- bad actions: clear error, state untouched ------------------------------------------------
BAD_ACTIONS: list[tuple[str, Any, type[Exception], tuple[str, ...]]] = [
    ("shape_3", np.zeros(3), ValueError, ("actions['robot_1']", "(2,)", "(3,)")),
    ("shape_1x2", np.zeros((1, 2)), ValueError, ("actions['robot_1']", "(2,)", "(1, 2)")),
    ("scalar", 0.5, ValueError, ("actions['robot_1']", "(2,)", "shape ()", "0.5")),
    ("empty", [], ValueError, ("actions['robot_1']", "(2,)", "(0,)")),
    ("string", np.array(["a", "b"]), TypeError, ("actions['robot_1']", "numeric", "<U1")),
    ("str_scalar", "up", TypeError, ("actions['robot_1']", "numeric", "'up'")),
    (
        "object",
        np.array([object(), 1.0], dtype=object),
        TypeError,
        ("actions['robot_1']", "object"),
    ),
    ("none", None, TypeError, ("actions['robot_1']", "numeric", "None")),
    ("bool", np.array([True, False]), TypeError, ("actions['robot_1']", "numeric", "bool")),
    ("complex", np.array([1j, 0.0]), TypeError, ("actions['robot_1']", "real", "complex")),
    ("nan", np.array([np.nan, 0.0]), ValueError, ("actions['robot_1']", "finite", "nan")),
    ("inf", np.array([0.0, np.inf]), ValueError, ("actions['robot_1']", "finite", "inf")),
    ("neg_inf", np.array([-np.inf, 0.0]), ValueError, ("actions['robot_1']", "finite", "-inf")),
]


@pytest.mark.parametrize(
    ("action", "exc", "fragments"),
    [case[1:] for case in BAD_ACTIONS],
    ids=[case[0] for case in BAD_ACTIONS],
)
def test_bad_action_is_rejected_without_side_effects(
    action: Any, exc: type[Exception], fragments: tuple[str, ...]
) -> None:
    env = swarm_env.parallel_env(scenario="paper_case_2")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    env.step(_random_actions(env, rng))  # non-trivial link phases and step counter
    before = _snapshot(env)
    # A valid action for robot 0 listed first must not be applied either.
    with _raises(exc, *fragments):
        env.step({"robot_0": np.array([1.0, 1.0]), "robot_1": action})
    _assert_same_state(before, env)
    assert env.agents == env.possible_agents


@pytest.mark.parametrize("key", ["robot_9", "robot_-1", "agent_0", 0, None])
def test_unknown_agent_key_is_rejected_without_side_effects(key: Any) -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    env.reset(seed=0)
    before = _snapshot(env)
    with _raises(ValueError, "actions", "unknown agent", repr(key), "robot_0", "robot_3"):
        env.step({"robot_0": np.array([1.0, 0.0]), key: np.array([0.0, 1.0])})
    _assert_same_state(before, env)


@pytest.mark.parametrize(
    "actions",
    [[np.zeros(2)] * 4, np.zeros((4, 2)), None, "robot_0", (("robot_0", np.zeros(2)),)],
    ids=["list", "array", "none", "str", "pairs"],
)
def test_non_dict_actions_are_rejected_without_side_effects(actions: Any) -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    env.reset(seed=0)
    before = _snapshot(env)
    with _raises(TypeError, "actions", "dict", type(actions).__name__):
        env.step(actions)
    _assert_same_state(before, env)


def test_env_runs_on_identically_after_a_rejected_action() -> None:
    clean = swarm_env.parallel_env(scenario="paper_case_2")
    dirty = swarm_env.parallel_env(scenario="paper_case_2")
    clean.reset(seed=0)
    dirty.reset(seed=0)
    with pytest.raises(ValueError):
        dirty.step({"robot_0": np.array([np.nan, 0.0])})
    actions = {a: np.array([0.3, -0.2]) for a in clean.agents}
    out_clean, out_dirty = clean.step(actions), dirty.step(actions)
    _assert_equal_nested(out_clean, out_dirty)
    _assert_same_state(_snapshot(clean), dirty)


# -- Table 1 through the env ------------------------------------------------------------------
# "Number of neighbours (including BS and HO)": per robot (robot neighbours, relay neighbours);
# per relay, its neighbours in the graph.
TABLE_1 = {
    "paper_case_1": {"robots": [(1, 1), (2, 0), (2, 1), (1, 0)], "base": 1, "operator": 1},
    "paper_case_2": {"robots": [(1, 1), (2, 0), (2, 1), (1, 0)], "base": 2, "operator": 0},
}


@pytest.mark.paper
@pytest.mark.parametrize("case", list(TABLE_1))
def test_table_1_neighbour_counts(case: str) -> None:
    env = swarm_env.parallel_env(scenario=case)
    obs, infos = env.reset(seed=0)
    valid = env.layout.get(np.stack([obs[a] for a in env.agents]), "nbr_valid") > 0
    is_relay = env.layout.get(np.stack([obs[a] for a in env.agents]), "nbr_is_relay") > 0
    robot_counts = [infos[a]["metric/degree"] for a in env.agents]
    relay_counts = (valid & is_relay).sum(axis=1).tolist()
    assert list(zip(robot_counts, relay_counts, strict=True)) == TABLE_1[case]["robots"]
    # Robot neighbours seen in the observation agree with the reported degree.
    assert (valid & ~is_relay).sum(axis=1).tolist() == robot_counts

    s = env.swarm_state
    edges = graph.node_edges(s.positions[0], s.relay_positions[0], env.relay_ranges, env.config.d2)
    n = env.n_agents
    for r, name in enumerate(env.relay_names):
        assert int(np.count_nonzero(edges == n + r)) == TABLE_1[case][name], name


@pytest.mark.paper
def test_table_1_relay_neighbours_are_the_right_relays() -> None:
    # Case 1: agent 1 (robot 0) hears the operator, agent 3 (robot 2) the base station.
    env = swarm_env.parallel_env(scenario="paper_case_1")
    obs, _ = env.reset(seed=0)
    s = env.swarm_state
    seen = {}
    for i, agent in enumerate(env.agents):
        valid = env.layout.get(obs[agent], "nbr_valid") > 0
        is_relay = env.layout.get(obs[agent], "nbr_is_relay") > 0
        rel = env.layout.get(obs[agent], "nbr_rel_pos")[valid & is_relay]
        seen[i] = [
            env.relay_names[int(np.argmin(np.linalg.norm(s.relay_positions[0] - p, axis=1)))]
            for p in s.positions[0, i] + rel
        ]
    assert seen == {0: ["operator"], 1: [], 2: ["base"], 3: []}


@pytest.mark.paper
def test_case_1_hops_from_base() -> None:
    # Section 6.1: agent 3 talks to the base directly, agents 2 and 4 need two hops, agent 1
    # three and the operator four. Nodes: robots 0..3 (agents 1..4), base, operator.
    env = swarm_env.parallel_env(scenario="paper_case_1")
    env.reset(seed=0)
    metrics = env.metrics()
    assert env.relay_names == ("base", "operator")
    assert metrics["hops_from_base"] == [3, 2, 1, 2, 0, 4]
    assert metrics["connected"] is True


@pytest.mark.paper
def test_case_2_operator_is_isolated() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_2")
    env.reset(seed=0)
    metrics = env.metrics()
    assert metrics["hops_from_base"][-1] == -1
    assert metrics["connected"] is False
    assert metrics["robots_connected"] is True


# -- infos ------------------------------------------------------------------------------------
def test_infos_carry_reward_terms_and_metrics() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    env.reset(seed=0)
    _, rewards, _, _, infos = env.step({a: np.array([0.1, 0.2]) for a in env.agents})
    terms = env.config.reward.term_names
    for agent in env.possible_agents:
        info = infos[agent]
        assert {f"reward/{t}" for t in terms} <= info.keys()
        assert "metric/degree" in info
        total = sum(info[f"reward/{t}"] for t in terms)
        assert rewards[agent] == pytest.approx(total, rel=1e-12, abs=1e-12)


def _step_infos(**config: Any) -> tuple[CompactFormationEnv, dict[str, dict[str, Any]]]:
    env = swarm_env.parallel_env(scenario="paper_case_1", **config)
    env.reset(seed=0)
    infos = env.step({a: np.array([0.1, 0.2]) for a in env.agents})[-1]
    return env, infos


def test_team_infos_are_one_shared_dict_of_the_team_metrics() -> None:
    _, full = _step_infos()
    env, team = _step_infos(infos="team")
    assert set(team) == set(env.possible_agents)
    shared = team["robot_0"]
    assert all(info is shared for info in team.values())
    assert list(shared) == [f"metric/{name}" for name in TEAM_METRICS]
    assert shared == {key: full["robot_0"][key] for key in shared}
    assert all(type(value) is float or type(value) is int for value in shared.values())
    _, reset_infos = env.reset(seed=0)
    assert all(info is reset_infos["robot_0"] for info in reset_infos.values())


def test_no_infos_are_an_empty_dict_per_agent() -> None:
    env, infos = _step_infos(infos="none")
    assert infos == {agent: {} for agent in env.possible_agents}
    # Separate dicts: a wrapper that writes into one agent's info leaves the others alone.
    assert len({id(info) for info in infos.values()}) == env.n_agents
    assert env.reset(seed=0)[1] == {agent: {} for agent in env.possible_agents}


@pytest.mark.parametrize("mode", ["team", "none"])
def test_the_infos_switch_leaves_the_trajectory_alone(mode: str) -> None:
    # Same observations, rewards, ends and metrics as the default: only the dicts change.
    config = {"scenario": "random_cluster", "n_agents": 6, "max_steps": 20, "failure_rate": 1.0}
    runs = []
    for infos in ("full", mode):
        env = swarm_env.parallel_env(infos=infos, **config)
        env.reset(seed=4)
        rng = np.random.default_rng(4)
        trace = []
        while env.agents:
            obs, rew, term, trunc, _ = env.step(_random_actions(env, rng))
            trace.append((obs, rew, term, trunc, env.metrics()))
        runs.append(trace)
    _assert_equal_nested(runs[0], runs[1])


def test_full_infos_are_fresh_dicts_of_the_steps_values_in_a_fixed_order() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    kept = env.step(_random_actions(env, rng))[-1]
    frozen = {agent: dict(info) for agent, info in kept.items()}
    out = env._outcome
    terms = env.config.reward.term_names
    for i, agent in enumerate(env.possible_agents):
        info = kept[agent]
        assert list(info) == (
            [f"reward/{t}" for t in terms] + [f"metric/{m}" for m in TEAM_METRICS]
            + ["metric/degree"]
        )
        for t in terms:
            assert info[f"reward/{t}"] == out.terms[t][0, i].item()
            assert type(info[f"reward/{t}"]) is float
        for m in TEAM_METRICS:
            assert info[f"metric/{m}"] == out.metrics[m][0].item()
            assert type(info[f"metric/{m}"]) is type(out.metrics[m][0].item())
        assert info["metric/degree"] == out.table.degree[0, i].item()
    assert len({id(info) for info in kept.values()}) == env.n_agents
    later = env.step(_random_actions(env, rng))[-1]
    # A later step builds new dicts: what a caller kept (a replay buffer, a Monitor) stays.
    assert all(later[agent] is not kept[agent] for agent in kept)
    assert kept == frozen


# -- imports and rendering --------------------------------------------------------------------
def test_import_does_not_load_heavy_modules() -> None:
    code = (
        "import sys, swarm_env\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in "
        "('torch', 'matplotlib', 'baselines', 'training', 'stable_baselines3')]\n"
        "print(','.join(sorted(heavy)))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=SUBPROCESS_TIMEOUT_S,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ""


def _render_module() -> Any:
    pytest.importorskip("matplotlib")
    from swarm_env import render

    return render


def test_render_rgb_array_frame() -> None:
    render = _render_module()
    from swarm_env.render.style import DEFAULT_HEIGHT_PX, DEFAULT_WIDTH_PX

    env = swarm_env.parallel_env(render_mode="rgb_array", scenario="paper_case_2")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.dtype == np.uint8
    assert frame.shape == (DEFAULT_HEIGHT_PX, DEFAULT_WIDTH_PX, 3)
    # Drawn from the state alone: the same picture as a frame built from the state arrays.
    st = env.swarm_state
    expected = render.frame_from_state(
        st.positions[0],
        st.relay_positions[0],
        env.relay_ranges,
        env.relay_names,
        env.config.d1,
        env.config.d2,
        title=f"step {int(st.steps[0])}",
    )
    np.testing.assert_array_equal(frame, render.render_rgb(expected))
    env.step({agent: np.ones(2, np.float32) for agent in env.agents})
    assert not np.array_equal(env.render(), frame)  # the robots moved
    env.close()


def test_unknown_reset_options_are_named_in_a_warning() -> None:
    from swarm_env.vector import BatchEnv

    envs = (swarm_env.parallel_env(scenario="paper_case_3"), BatchEnv(2, scenario="paper_case_3"))
    for env in envs:
        with pytest.warns(UserWarning, match="'positons' \\(did you mean 'positions'\\?\\)"):
            env.reset(seed=0, options={"positons": [[0, 0]]})


def test_reset_options_must_be_a_dict() -> None:
    from swarm_env.vector import BatchEnv

    envs = (swarm_env.parallel_env(scenario="paper_case_3"), BatchEnv(2, scenario="paper_case_3"))
    for env in envs:
        with pytest.raises(TypeError, match="options must be a dict or None, got list"):
            env.reset(seed=0, options=[("positions", [[0, 0]])])


@pytest.mark.parametrize("seed", [-1, 1.5, True, "3"])
def test_a_bad_seed_is_named(seed) -> None:
    env = swarm_env.parallel_env(scenario="paper_case_3")
    with pytest.raises(ValueError, match="seed must be a non-negative int or None"):
        env.reset(seed=seed)


def test_a_ragged_action_is_named() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_3")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions\['robot_0'\] must be a real numeric array"):
        env.step({"robot_0": [[1, 2], [3]]})


@pytest.mark.parametrize("positions", [5, [1.0, 2.0], [[0, 0, 0]], [[0, 0], [1]]])
def test_bad_positions_are_named(positions) -> None:
    with pytest.raises(ValueError, match="positions must be an \\(N, 2\\) array"):
        swarm_env.parallel_env(positions=positions)


def test_human_mode_frees_its_window_with_the_env() -> None:
    import gc

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    before = len(plt.get_fignums())
    for _ in range(5):
        env = swarm_env.parallel_env(scenario="paper_case_3", render_mode="human")
        env.reset(seed=0)
        env.step({a: np.zeros(2) for a in env.agents})  # human mode draws every step
        env.step({a: np.zeros(2) for a in env.agents})
        assert len(plt.get_fignums()) == before + 1  # one window per env, reused
        del env
        gc.collect()
        assert len(plt.get_fignums()) == before
    env = swarm_env.parallel_env(scenario="paper_case_3", render_mode="human")
    env.reset(seed=0)
    env.render()
    env.close()
    assert len(plt.get_fignums()) == before
    env.close()  # twice is fine


def test_aec_refuses_a_bad_action_at_once_and_accepts_the_retry() -> None:
    aec = swarm_env.env(scenario="paper_case_3")
    aec.reset(seed=0)
    first = aec.agent_selection
    with pytest.raises(ValueError, match=f"actions\\['{first}'\\] must be finite"):
        aec.step(np.array([np.nan, 0.0]))
    assert aec.agent_selection == first  # nothing was stored: the same agent acts again
    for _ in range(len(aec.agents)):
        aec.step(np.zeros(2, np.float32))
    assert aec.agent_selection == first  # a whole cycle went through
    reference = swarm_env.parallel_env(scenario="paper_case_3")
    reference.reset(seed=0)
    reference.step({a: np.zeros(2) for a in reference.agents})
    np.testing.assert_array_equal(aec.unwrapped.swarm_state.positions,
                                  reference.swarm_state.positions)


@pytest.mark.parametrize("kind", ["bfloat16", "requires_grad"])
def test_a_tensor_numpy_cannot_read_is_named(kind: str) -> None:
    import torch

    if kind == "bfloat16":
        action = torch.zeros(2, dtype=torch.bfloat16)
    else:
        action = torch.zeros(2, requires_grad=True)
    env = swarm_env.parallel_env(scenario="paper_case_3")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions\['robot_0'\] must be a real numeric array"):
        env.step({"robot_0": action})
    # A plain tensor is read like any array.
    env.step({"robot_0": torch.zeros(2)})


# -- issue 22, item 5 ------------------------------------------------------------------------------
def test_a_refused_reset_leaves_the_generator_where_it_was() -> None:
    bad = {"positions": np.zeros((3, 2))}
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
    twin = swarm_env.parallel_env(scenario="random_cluster", n_agents=4)
    env.reset(seed=3)
    twin.reset(seed=3)
    for kwargs in ({"options": bad}, {"seed": 9, "options": bad}):
        with pytest.raises(ValueError, match="positions"):
            env.reset(**kwargs)
    assert np.array_equal(env.reset()[0]["robot_0"], twin.reset()[0]["robot_0"])


def test_the_aec_env_pickles_and_goes_on_identically() -> None:
    import pickle

    aec = swarm_env.env(scenario="random_cluster", n_agents=4)
    aec.reset(seed=2)
    for _ in range(5):
        aec.step(np.array([0.2, -0.1], np.float32))
    copy = pickle.loads(pickle.dumps(aec))
    for env in (aec, copy):
        for _ in range(6):
            env.step(np.array([-0.3, 0.4], np.float32))
    assert copy.agent_selection == aec.agent_selection
    assert np.array_equal(copy.observe(copy.agent_selection), aec.observe(aec.agent_selection))
    with pytest.raises(ValueError, match="finite"):  # the copy still checks each action
        copy.step(np.array([np.nan, 0.0], np.float32))


# -- connectivity and the two tasks (EnvConfig.protect) ---------------------------------------
# Robots 0 and 1 are pulled apart along x; robot 2, above their midpoint, stays linked to both,
# so the 0-1 link breaks (a protected loss) while the network stays one piece.
TRIANGLE = ((0.0, 0.0), (1.0, 0.0), (0.5, 0.3))
PULL_APART = {"robot_0": np.array([-1.0, 0.0]), "robot_1": np.array([1.0, 0.0])}
PULL_STEPS = 8
"""Steps after which the 1.0 m link has grown past d2 = 1.1 m (2 cm per step)."""


def _pull(protect: str, positions: tuple = TRIANGLE) -> tuple[CompactFormationEnv, list[dict]]:
    env = swarm_env.parallel_env(positions=positions, protect=protect)
    env.reset(seed=0)
    infos = [env.step(PULL_APART)[-1] for _ in range(PULL_STEPS)]
    return env, infos


def _team_sum(info: dict, key: str) -> float:
    return sum(agent_info[key] for agent_info in info.values())


def test_connectivity_metrics_are_in_infos_and_metrics() -> None:
    env, infos = _pull("links")
    last = infos[-1]["robot_0"]
    assert (last["metric/links_lost"], last["metric/components"]) == (1, 1)
    assert (last["metric/relays_reachable"], last["metric/connectivity_lost"]) == (1.0, 0)
    metrics = env.metrics()
    assert {name: metrics[name] for name in ("components", "relays_reachable",
                                             "connectivity_lost")} == {
        "components": 1, "relays_reachable": 1.0, "connectivity_lost": 0}


def test_a_robot_cut_off_is_one_connectivity_loss_under_both_tasks() -> None:
    pair = ((0.0, 0.0), (1.0, 0.0), (5.0, 5.0))  # robot 2 starts alone: not an event
    for protect in ("links", "connectivity"):
        env, infos = _pull(protect, pair)
        metrics = env.metrics()
        assert (metrics["components"], metrics["connectivity_lost"]) == (3, 1), protect
        assert metrics["links_lost"] == 1


def test_the_links_task_charges_the_protected_link_the_connectivity_task_does_not() -> None:
    _, links_infos = _pull("links")
    _, conn_infos = _pull("connectivity")
    weight = swarm_env.RewardConfig().links_lost
    charged = [_team_sum(info, "reward/links_lost") for info in links_infos]
    assert sum(charged) == pytest.approx(-weight)
    assert all(_team_sum(info, "reward/links_lost") == 0.0 for info in conn_infos)
    assert conn_infos[-1]["robot_0"]["metric/links_lost"] == 1


def test_the_connectivity_task_charges_each_cut_over_the_team() -> None:
    pair = ((0.0, 0.0), (1.0, 0.0), (0.5, 0.3))
    env = swarm_env.parallel_env(positions=pair, protect="connectivity")
    env.reset(seed=0)
    weight = swarm_env.RewardConfig().links_lost
    away = {"robot_2": np.array([0.0, 1.0])}  # robot 2 leaves both of its links
    infos = [env.step(away)[-1] for _ in range(100)]  # 0.7 m up: both links past d2
    lost = [info["robot_0"]["metric/connectivity_lost"] for info in infos]
    assert lost[-1] == 1
    cut_step = lost.index(1)
    assert _team_sum(infos[cut_step], "reward/links_lost") == pytest.approx(-weight)
    assert [info["reward/links_lost"] for info in infos[cut_step].values()] == pytest.approx(
        [-weight / 3] * 3
    )
    assert env.metrics()["links_lost"] == 2


def test_formation_value_charges_what_the_task_protects() -> None:
    env_links, _ = _pull("links")
    env_conn, _ = _pull("connectivity")
    weight = swarm_env.RewardConfig().links_lost
    # Same positions, same potentials: the values differ by the lost link's charge alone.
    assert env_conn.formation_value() - env_links.formation_value() == pytest.approx(weight)


def test_protect_connectivity_runs_the_numpy_stages() -> None:
    from swarm_env import core

    assert not core.compiled(swarm_env.parallel_env(protect="connectivity").spec)


def test_unknown_protect_is_named() -> None:
    with pytest.raises(ValueError, match=r"protect must be one of \('links', 'connectivity'\)"):
        swarm_env.parallel_env(protect="link")
