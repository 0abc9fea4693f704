"""Tests of the global state for centralised critics: ``core.global_state``, ``env.state()``,
``BatchEnv.state()`` and their layout (:class:`swarm_env.core.StateLayout`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import swarm_env
from swarm_env import Relay, core
from swarm_env.vector import BatchEnv

STATE_FIELDS = (
    "robot_pos", "relay_pos", "link_phase", "link_protected", "alive", "radius", "step_fraction"
)
DISPERSING, CONFINED, NEW = np.eye(3, dtype=np.float32)
"""The one-hot rows of ``link_phase`` (the observations' phase order)."""
NO_LINK = np.zeros(3, np.float32)
# Robots 0-1 start 0.5 m apart (DISPERSING, held since reset), 0-2 at d1 (CONFINED); 2 is 1.1006 m
# from 1, out of range, and one step of robot 2 along +x (max_speed * dt = 1 cm) brings it to
# 1.0966 m: a NEW link, neither held since reset nor CONFINED, so not protected.
TRIANGLE = ((0.0, 0.0), (0.5, 0.0), (0.04, 1.0))
TRIANGLE_MAX_STEPS = 10
FAULTY: dict[str, Any] = {
    "scenario": "random_cluster",
    "n_agents": 7,
    "max_steps": 120,
    "failure_rate": 1.0,
    "d2_spread": 0.2,
    "position_noise_std": 0.02,
    "message_loss": 0.2,
}
WITH_RELAYS: dict[str, Any] = {
    "positions": ((0.0, 0.0), (0.8, 0.0), (0.4, 0.6)),
    "relays": (Relay("base", (-1.5, 0.0), 1.6), Relay("operator", (2.0, 0.0), 1.3)),
    "failure_rate": 2.0,
    "max_steps": 60,
}
EPISODE_STEPS = 150
ACTION_BOUND = 1.5


def test_hand_checked_state_of_a_three_robot_formation() -> None:
    env = swarm_env.parallel_env(positions=TRIANGLE, max_steps=TRIANGLE_MAX_STEPS)
    env.reset(seed=0)
    layout = env.state_layout
    start = env.state()
    expected_phase = np.stack(
        [
            [NO_LINK, DISPERSING, CONFINED],
            [DISPERSING, NO_LINK, NO_LINK],
            [CONFINED, NO_LINK, NO_LINK],
        ]
    )
    np.testing.assert_array_equal(layout.get(start, "link_phase"), expected_phase)
    held = np.array([[0, 1, 1], [1, 0, 0], [1, 0, 0]], np.float32)
    np.testing.assert_array_equal(layout.get(start, "link_protected"), held)
    assert layout.get(start, "step_fraction").tolist() == [0.0]

    env.step({"robot_2": np.array([1.0, 0.0])})
    state = env.state()
    assert state.dtype == np.float32 and state.shape == (layout.size,) == (4 * 9 + 4 * 3 + 1,)
    np.testing.assert_allclose(
        layout.get(state, "robot_pos"), [[0.0, 0.0], [0.5, 0.0], [0.05, 1.0]], atol=1e-7
    )
    assert layout.get(state, "relay_pos").shape == (0, 2)
    expected_phase[1, 2] = expected_phase[2, 1] = NEW
    np.testing.assert_array_equal(layout.get(state, "link_phase"), expected_phase)
    # The NEW link is not protected; the two links held since reset still are.
    np.testing.assert_array_equal(layout.get(state, "link_protected"), held)
    assert layout.get(state, "alive").tolist() == [1.0, 1.0, 1.0]
    np.testing.assert_array_equal(layout.get(state, "radius"), np.float32([1.1, 1.1, 1.1]))
    assert layout.get(state, "step_fraction").tolist() == [np.float32(1 / TRIANGLE_MAX_STEPS)]
    assert env.state_space.contains(state)


def test_a_confined_link_stays_protected_after_it_was_new() -> None:
    # Robot 2 keeps closing on robot 1 until their NEW link reaches d1 + switch_tol: CONFINED.
    env = swarm_env.parallel_env(positions=TRIANGLE, max_steps=TRIANGLE_MAX_STEPS)
    env.reset(seed=0)
    layout = env.state_layout
    for _ in range(TRIANGLE_MAX_STEPS - 1):
        env.step({"robot_2": np.array([1.0, -1.0])})
        state = env.state()
        phase = layout.get(state, "link_phase")[1, 2]
        protected = layout.get(state, "link_protected")[1, 2]
        assert protected == (phase == CONFINED).all()
    assert (layout.get(state, "link_phase")[1, 2] == CONFINED).all()


def test_layout_fields_sizes_and_errors() -> None:
    four = swarm_env.parallel_env(positions=((0, 0), (1, 0), (0, 1), (1, 1)))
    seven = swarm_env.parallel_env(scenario="random_cluster", n_agents=7)
    case_1 = swarm_env.parallel_env(scenario="paper_case_1")
    assert tuple(f.name for f in four.state_layout.fields) == STATE_FIELDS
    assert (four.state_layout.size, seven.state_layout.size, case_1.state_layout.size) == (
        81, 225, 85
    )
    assert four.state_space.shape == (81,) and four.state_space.dtype == np.float32
    assert seven.state_layout.shapes["link_phase"] == (7, 7, 3)
    with pytest.raises(KeyError, match="unknown state field 'positions'; fields: robot_pos"):
        four.state_layout.get(np.zeros(81), "positions")
    with pytest.raises(ValueError, match="last dimension 80, expected 81"):
        four.state_layout.get(np.zeros(80), "alive")
    assert "| `link_phase` | (4, 4, 3) | 8 |" in four.state_layout.describe()


def test_state_space_is_built_at_first_access() -> None:
    # Its bounds grow as N^2 (112 GiB at N = 100 000): construction must not pay for them.
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=2_000)
    batch = BatchEnv(2, scenario="random_cluster", n_agents=2_000)
    assert "state_space" not in vars(env) and "single_state_space" not in vars(batch)
    assert env.state_space is env.state_space
    assert env.state_space.shape == (env.state_layout.size,) == (4 * 2_000**2 + 4 * 2_000 + 1,)
    assert batch.single_state_space == env.state_space


def test_state_space_bounds() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=5, d2_spread=0.2)
    layout, space = env.state_layout, env.state_space
    assert np.isinf(layout.get(space.low, "robot_pos")).all()
    for name in ("link_phase", "link_protected", "alive", "step_fraction"):
        assert (layout.get(space.low, name) == 0).all()
        assert (layout.get(space.high, name) == 1).all()
    np.testing.assert_array_equal(layout.get(space.high, "radius"), np.float32(1.1 * 1.2))


def test_calls_before_reset_are_rejected() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        swarm_env.parallel_env().state()
    with pytest.raises(RuntimeError, match="reset"):
        BatchEnv(2).state()


def _random_actions(env: swarm_env.CompactFormationEnv, rng: np.random.Generator) -> dict:
    return {a: rng.uniform(-ACTION_BOUND, ACTION_BOUND, 2) for a in env.agents}


@pytest.mark.parametrize("config", [FAULTY, WITH_RELAYS], ids=["faulty", "relays"])
def test_state_stays_in_space_over_faulty_episodes(config: dict[str, Any]) -> None:
    env = swarm_env.parallel_env(**config)
    layout = env.state_layout
    rng = np.random.default_rng(3)
    env.reset(seed=3)
    failures = 0
    for _ in range(EPISODE_STEPS):
        if not env.agents:
            env.reset()
        env.step(_random_actions(env, rng))
        state = env.state()
        assert state.dtype == np.float32 and env.state_space.contains(state)
        alive = layout.get(state, "alive")
        failures += int((alive == 0).sum())
        if env.agents:
            assert alive.tolist() == [float(a in env.agents) for a in env.possible_agents]
        steps = int(env.swarm_state.steps[0])
        assert layout.get(state, "step_fraction")[0] == np.float32(steps / env.config.max_steps)
        np.testing.assert_array_equal(
            layout.get(state, "radius"), env.swarm_state.radii[0].astype(np.float32)
        )
        np.testing.assert_array_equal(
            layout.get(state, "relay_pos"), env.swarm_state.relay_positions[0].astype(np.float32)
        )
        # No self links, and every link recorded has exactly one phase.
        phase = layout.get(state, "link_phase")
        assert not np.diagonal(phase.sum(-1)).any()
        assert set(np.unique(phase.sum(-1))) <= {0.0, 1.0}
        assert (layout.get(state, "link_protected") <= phase.sum(-1)).all()
    assert failures > 0, "no robot failed: the test did not exercise the alive field"


def test_state_follows_a_relabelling_of_the_robots() -> None:
    positions = np.array([[0.0, 0.0], [0.9, 0.1], [0.4, 0.8], [1.3, 0.9], [-0.3, 1.0]])
    perm = np.array([3, 0, 4, 1, 2])  # robot k of the relabelled env is robot perm[k]
    envs = [
        swarm_env.parallel_env(positions=tuple(map(tuple, p)), max_steps=50)
        for p in (positions, positions[perm])
    ]
    for env in envs:
        env.reset(seed=0)
    layout = envs[0].state_layout
    rng = np.random.default_rng(1)
    for _ in range(20):
        actions = rng.uniform(-1, 1, (5, 2))
        envs[0].step(dict(zip(envs[0].possible_agents, actions, strict=True)))
        envs[1].step(dict(zip(envs[1].possible_agents, actions[perm], strict=True)))
        base, relabelled = (env.state() for env in envs)
        for name in ("robot_pos", "alive", "radius"):
            assert np.array_equal(layout.get(relabelled, name), layout.get(base, name)[perm])
        for name in ("link_phase", "link_protected"):
            expected = layout.get(base, name)[perm][:, perm]
            assert np.array_equal(layout.get(relabelled, name), expected), name
        assert np.array_equal(
            layout.get(relabelled, "step_fraction"), layout.get(base, "step_fraction")
        )
    assert layout.get(base, "link_phase").any()


def test_global_state_of_a_batch_is_its_rows() -> None:
    config = swarm_env.EnvConfig(scenario="random_cluster", n_agents=6)
    spec = core.make_spec(config)
    batch = BatchEnv(3, config=config)
    batch.reset(seed=5)
    whole = core.global_state(spec, batch.swarm_state)
    assert whole.shape == (3, spec.state_layout.size) and whole.dtype == np.float32
    for b in range(3):
        one = core.take(batch.swarm_state, np.array([b]))
        assert np.array_equal(core.global_state(spec, one)[0], whole[b])


def test_batch_state_equals_stacked_parallel_states_with_faults() -> None:
    config = {**FAULTY, "max_steps": 25}
    batch = BatchEnv(3, **config)
    envs = [swarm_env.parallel_env(**config) for _ in range(3)]
    batch.reset(seed=11)
    for b, env in enumerate(envs):
        env.reset(seed=11 + b)
    assert np.array_equal(batch.state(), np.stack([env.state() for env in envs]))
    assert batch.single_state_space == envs[0].state_space
    assert batch.state_layout == envs[0].state_layout
    rng = np.random.default_rng(2)
    ended = 0
    for _ in range(60):
        actions = rng.uniform(-1, 1, (3, batch.n_agents, 2))
        _, _, terminated, truncated, infos = batch.step(actions)
        for b, env in enumerate(envs):
            env.step({a: actions[b, env.possible_agents.index(a)] for a in env.agents})
            if terminated[b] or truncated[b]:
                ended += 1
                assert np.array_equal(infos["final_state"][b], env.state())
                env.reset()
        assert np.array_equal(batch.state(), np.stack([env.state() for env in envs]))
    assert ended >= 3
