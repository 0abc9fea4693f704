"""PettingZoo conformance of the ParallelEnv and its AEC conversion.

PettingZoo's own checks are weaker than their names suggest: ``parallel_seed_test`` compares only
the first step and ``parallel_api_test`` never checks that observations lie in the space. Our
multi-step determinism and obs-in-space tests live in ``tests/test_env.py``.
"""

from __future__ import annotations

from typing import Any

import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test

import swarm_env
from swarm_env import Relay

API_CYCLES = 100
AEC_CYCLES = 50
# A custom start: a triangle with a base station reaching robot 0 and an operator reaching
# robot 1 only, and the two relays out of each other's range.
CUSTOM_WITH_RELAYS: dict[str, Any] = {
    "positions": ((0.0, 0.0), (0.8, 0.0), (0.4, 0.6)),
    "relays": (Relay("base", (-1.5, 0.0), 1.6), Relay("operator", (2.0, 0.0), 1.3)),
}
SCENARIOS: dict[str, dict[str, Any]] = {
    "paper_case_1": {"scenario": "paper_case_1"},
    "paper_case_2": {"scenario": "paper_case_2"},
    "paper_case_4": {"scenario": "paper_case_4"},
    "random_cluster_7": {"scenario": "random_cluster", "n_agents": 7},
    "chain": {"scenario": "chain", "n_agents": 5},
    "star": {"scenario": "star", "n_agents": 6},
    "custom_with_relays": CUSTOM_WITH_RELAYS,
    "single_robot": {"positions": ((0.0, 0.0),)},
}
GENERATED = ("random_cluster_7", "chain", "star")

# PettingZoo's api tests reset with an arbitrary option, {"options": 1}, which the env accepts
# with a warning naming it.
pytestmark = pytest.mark.filterwarnings("ignore:ignoring unknown reset option:UserWarning")


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_parallel_api(name: str) -> None:
    parallel_api_test(swarm_env.parallel_env(**SCENARIOS[name]), num_cycles=API_CYCLES)


def test_parallel_api_with_a_short_horizon() -> None:
    # Episodes end inside the test's cycles, so the agents list must empty and reset restore it.
    parallel_api_test(
        swarm_env.parallel_env(scenario="paper_case_1", max_steps=7), num_cycles=API_CYCLES
    )


def test_parallel_api_with_termination_enabled() -> None:
    config = {"terminate_on_collision": True, "terminate_on_convergence": True, "max_steps": 30}
    parallel_api_test(
        swarm_env.parallel_env(scenario="random_cluster", **config), num_cycles=API_CYCLES
    )


def test_parallel_api_and_seed_with_the_barrier_guard_acting() -> None:
    # Three times the default speed, beyond the step rule's 0.424 m/s, so that random actions
    # make the guard shorten steps.
    config = {"barrier_guard": True, "max_speed": 0.6, "enforce_step_rule": False}
    parallel_api_test(
        swarm_env.parallel_env(scenario="random_cluster", **config), num_cycles=API_CYCLES
    )
    parallel_seed_test(lambda: swarm_env.parallel_env(scenario="random_cluster", **config))


@pytest.mark.parametrize("name", ["paper_case_1", "random_cluster_7", "custom_with_relays"])
def test_aec_api(name: str) -> None:
    api_test(swarm_env.env(**SCENARIOS[name]), num_cycles=AEC_CYCLES)


@pytest.mark.parametrize("name", [*GENERATED, "paper_case_2"])
def test_parallel_seed(name: str) -> None:
    parallel_seed_test(lambda: swarm_env.parallel_env(**SCENARIOS[name]))


def test_aec_conversion_keeps_the_metadata() -> None:
    aec = swarm_env.env(scenario="paper_case_1")
    assert aec.metadata["name"] == "compact_formation_v0"
    assert aec.possible_agents == [f"robot_{i}" for i in range(4)]


def test_pettingzoo_max_cycles_test() -> None:
    # PettingZoo's max_cycles is accepted as the alias of max_steps, for the ParallelEnv and AEC.
    max_cycles_test(swarm_env)


def test_max_cycles_and_max_steps_must_agree() -> None:
    assert swarm_env.parallel_env(max_cycles=7).config.max_steps == 7
    assert swarm_env.parallel_env(max_cycles=7, max_steps=7).config.max_steps == 7
    with pytest.raises(ValueError, match="max_cycles=7.*max_steps=8"):
        swarm_env.parallel_env(max_cycles=7, max_steps=8)



# Robots fail and leave inside the test's cycles, and episodes end and restart.
INFOS_CONFIG: dict[str, Any] = {
    "scenario": "random_cluster", "n_agents": 6, "failure_rate": 2.0, "max_steps": 40
}


@pytest.mark.parametrize("mode", ["team", "none"])
def test_parallel_api_under_each_infos_mode(mode: str) -> None:
    parallel_api_test(swarm_env.parallel_env(infos=mode, **INFOS_CONFIG), num_cycles=API_CYCLES)
    parallel_seed_test(lambda: swarm_env.parallel_env(infos=mode, **INFOS_CONFIG))


@pytest.mark.parametrize("mode", ["team", "none"])
def test_aec_api_under_each_infos_mode(mode: str) -> None:
    env = swarm_env.env(infos=mode, **INFOS_CONFIG)
    api_test(env, num_cycles=AEC_CYCLES)
    env.reset(seed=0)
    infos = [env.last()[-1], *(env.infos[a] for a in env.agents)]
    if mode == "none":
        assert all(info == {} for info in infos)
    else:
        assert all(info is infos[0] and "metric/compactness" in info for info in infos)


# A failed robot's observation is zeros by design; PettingZoo's api_test warns on it.
@pytest.mark.filterwarnings("ignore:Observation numpy array is all zeros:UserWarning")
@pytest.mark.parametrize("mode", ["full", "team", "none"])
def test_api_with_masked_failed_agents(mode: str) -> None:
    config = {**INFOS_CONFIG, "failed_agents": "masked", "infos": mode}
    parallel_api_test(swarm_env.parallel_env(**config), num_cycles=API_CYCLES)
    api_test(swarm_env.env(**config), num_cycles=AEC_CYCLES)
