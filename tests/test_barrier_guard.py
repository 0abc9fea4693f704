"""The barrier guard in the env (``EnvConfig.barrier_guard``) on the closest paper case.

Under the faithful law (eq. 5.2) Case 2's confined 1-2 link comes within 1.4 mm of psi's inner
barrier at 0.92 m with the default step; a longer step carries it across. The guard keeps every
guarded link on its side by construction (:func:`swarm_env.dynamics.guard_step`); where no step
would cross, it does nothing.
"""

from __future__ import annotations

import numpy as np
import pytest

import swarm_env
from baselines.protocol import make_controller
from baselines.rollout import Rollout, rollout
from swarm_env import core
from swarm_env.links import CONFINED

CONFIG = swarm_env.EnvConfig()
INNER, OUTER = CONFIG.d1 - CONFIG.eta, CONFIG.d1 + CONFIG.eta
FAST = 4 * CONFIG.max_speed
"""Four times the default speed: 2 * max_speed * dt = 8 cm, beyond the step rule's 6 cm."""


def _case_2(**config: object) -> Rollout:
    env = swarm_env.parallel_env(scenario="paper_case_2", **config)
    return rollout(env, make_controller("sequential", env), seed=0, max_steps=1000)


def test_at_the_default_step_the_guard_never_acts() -> None:
    free, guarded = _case_2(), _case_2(barrier_guard=True)
    assert not guarded.metrics["guarded_robots"].any()
    np.testing.assert_array_equal(free.positions, guarded.positions)
    assert INNER < float(np.nanmin(guarded.confined_min)) < INNER + 0.002  # the 1.4 mm case


def test_a_longer_step_crosses_psi_s_barrier_unless_guarded() -> None:
    fast = {"max_speed": FAST, "enforce_step_rule": False}
    free = _case_2(**fast)
    assert float(np.nanmin(free.confined_min)) < INNER  # the sampled law jumps the barrier
    guarded = _case_2(barrier_guard=True, **fast)
    assert guarded.metrics["guarded_robots"].any()
    assert float(np.nanmin(guarded.confined_min)) > INNER
    assert float(np.nanmax(guarded.confined_max)) < OUTER
    final = guarded.final_metrics
    assert final["links_lost"] == 0 and final["in_G"] == 1.0


def test_the_guard_takes_the_numpy_path() -> None:
    on = core.make_spec(swarm_env.EnvConfig(barrier_guard=True))
    assert not core.compiled(on)


@pytest.mark.parametrize("observation", ["two_hop", "local"])
def test_random_actions_at_a_long_step_lose_no_protected_link(observation: str) -> None:
    """Full-speed random actions at 3 times the step rule's speed: unguarded, links are lost;
    guarded, none is, and no CONFINED link leaves psi's band."""
    losses = {}
    for guard in (False, True):
        env = swarm_env.parallel_env(
            scenario="random_cluster", n_agents=10, observation=observation, max_speed=0.9,
            enforce_step_rule=False, barrier_guard=guard, max_steps=200,
        )
        env.reset(seed=7)
        rng = np.random.default_rng(7)
        for _ in range(200):
            actions = {a: rng.choice([-1.0, 1.0], 2).astype(np.float32) for a in env.agents}
            _, _, _, _, infos = env.step(actions)
            state = env.swarm_state
            if guard:
                _assert_confined_in_band(state)
        losses[guard] = infos[env.possible_agents[0]]["metric/links_lost"]
    assert losses[False] > 0
    assert losses[True] == 0


def _assert_confined_in_band(state: core.SwarmState) -> None:
    ids, confined = state.link_ids[0], state.link_phase[0] == CONFINED
    q = state.positions[0]
    i, s = np.nonzero(confined & (ids >= 0) & (ids < q.shape[0]))
    length = np.linalg.norm(q[ids[i, s]] - q[i], axis=-1)
    assert ((length > INNER) & (length < OUTER)).all()
