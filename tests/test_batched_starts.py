"""The batched start generator and the batch engine's caller-owned observation buffers."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env import scenarios
from swarm_env.vector import BatchEnv

D1, D2 = 1.0, 1.1


@pytest.mark.parametrize(
    ("n_agents", "d2"),
    # 1.5 m: some growths dead-end and restart together; 1.7 m: most fall back to the lattice.
    [(1, D2), (2, D2), (7, D2), (20, D2), (20, 1.5), (30, 1.7)],
)
def test_random_clusters_equal_per_copy_generation(n_agents: int, d2: float) -> None:
    seeds = list(range(40))
    batched_rngs = [np.random.default_rng(s) for s in seeds]
    single_rngs = [np.random.default_rng(s) for s in seeds]
    batched = scenarios.random_clusters(n_agents, batched_rngs, d1=D1, d2=d2)
    for b, rng in enumerate(single_rngs):
        single = scenarios.random_cluster(n_agents, rng, d1=D1, d2=d2).positions
        np.testing.assert_array_equal(batched[b], single)
        # Both generators must end in the same state, so later draws agree too.
        assert batched_rngs[b].random() == rng.random()


def test_caller_owned_buffer_gets_exactly_the_fresh_observations() -> None:
    fresh_env = BatchEnv(3, scenario="random_cluster", n_agents=5, max_steps=4)
    buffer_env = BatchEnv(3, scenario="random_cluster", n_agents=5, max_steps=4)
    fresh_obs, _ = fresh_env.reset(seed=0)
    buffer = np.full_like(fresh_obs, np.nan)
    buffer_env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(10):  # two auto-resets on the way
        actions = rng.uniform(-1, 1, (3, 5, 2))
        fresh_obs, *_ = fresh_env.step(actions)
        obs, *_ = buffer_env.step(actions, out=buffer)
        assert obs is buffer
        np.testing.assert_array_equal(buffer, fresh_obs)


def test_fresh_observations_are_never_rewritten_by_later_steps() -> None:
    env = BatchEnv(3, scenario="random_cluster", n_agents=5, max_steps=4)
    held, _ = env.reset(seed=0)
    snapshot = held.copy()
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, *_ = env.step(rng.uniform(-1, 1, (3, 5, 2)))
        assert obs is not held
    np.testing.assert_array_equal(held, snapshot)


def test_a_wrong_buffer_is_rejected_by_name() -> None:
    env = BatchEnv(2, scenario="random_cluster", n_agents=4)
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="out must be"):
        env.step(np.zeros((2, 4, 2)), out=np.zeros(obs.shape, np.float64))
