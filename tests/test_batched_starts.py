"""The batched start generator and the batch engine's observation pool."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env import scenarios
from swarm_env.vector import BatchEnv

D1, D2 = 1.0, 1.1


@pytest.mark.parametrize("n_agents", [1, 2, 7, 20])
def test_random_clusters_equal_per_copy_generation(n_agents: int) -> None:
    seeds = list(range(40))
    batched_rngs = [np.random.default_rng(s) for s in seeds]
    single_rngs = [np.random.default_rng(s) for s in seeds]
    batched = scenarios.random_clusters(n_agents, batched_rngs, d1=D1, d2=D2)
    for b, rng in enumerate(single_rngs):
        single = scenarios.random_cluster(n_agents, rng, d1=D1, d2=D2).positions
        np.testing.assert_array_equal(batched[b], single)
        # Both generators must end in the same state, so later draws agree too.
        assert batched_rngs[b].random() == rng.random()


def test_pool_never_rewrites_an_observation_the_caller_holds() -> None:
    env = BatchEnv(3, scenario="random_cluster", n_agents=5, max_steps=4)
    held, _ = env.reset(seed=0)
    snapshot = held.copy()
    view = held[1]
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, *_ = env.step(rng.uniform(-1, 1, (3, 5, 2)))
        assert obs is not held
    np.testing.assert_array_equal(held, snapshot)
    np.testing.assert_array_equal(view, snapshot[1])
