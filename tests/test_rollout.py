"""Tests of baselines.rollout: the one loop that scores scripted and learned controllers."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pytest

import swarm_env
from baselines import Rollout, make_controller, rollout
from baselines.rollout import link_matrix
from swarm_env.links import CONFINED, NEW, NONE
from swarm_env.metrics import TEAM_METRICS

PAPER_CASES = ("paper_case_1", "paper_case_2", "paper_case_3", "paper_case_4", "paper_case_5")
WINDOW = 5


def test_zero_controller_converges_at_once_and_records_everything() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_3")
    run = rollout(env, make_controller("zero", env), seed=0, convergence_window=WINDOW)
    assert isinstance(run, Rollout)
    assert run.converged_step == 0 and run.converged
    assert run.n_steps == WINDOW
    assert run.positions.shape == (WINDOW + 1, 3, 2)
    np.testing.assert_array_equal(run.steps, np.arange(WINDOW + 1))
    np.testing.assert_array_equal(
        run.positions, np.broadcast_to(run.positions[0], run.positions.shape)
    )
    assert set(run.metrics) == set(TEAM_METRICS)
    assert all(v.shape == (WINDOW + 1,) for v in run.metrics.values())
    assert run.degrees.shape == (WINDOW + 1, 3) and run.rewards.shape == (WINDOW + 1, 3)
    assert run.speeds.shape == (WINDOW, 3) and not run.speeds.any()
    assert run.confined_min.shape == (WINDOW + 1,)
    assert run.final_metrics == env.metrics()
    # Case 3 starts with both links DISPERSING, and the zero controller never disperses them.
    assert run.dispersion_step is None and run.dispersion_positions is None


def test_budget_and_record_every() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1")
    run = rollout(env, make_controller("sequential", env), seed=0, max_steps=23, record_every=5)
    assert run.n_steps == 23 and not run.converged
    np.testing.assert_array_equal(run.steps, [0, 5, 10, 15, 20, 23])
    assert run.speeds.shape == (23, 4) and run.confined_max.shape == (24,)
    np.testing.assert_array_equal(run.final_positions, env.swarm_state.positions[0])


def test_no_stop_runs_the_whole_budget_and_keeps_the_converged_step() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_5")
    run = rollout(
        env, make_controller("zero", env), seed=0, stop_when_converged=False, max_steps=40
    )
    assert run.n_steps == 40 and run.converged_step == 0


def test_truncation_ends_the_run() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_1", max_steps=12)
    run = rollout(env, make_controller("random", env), seed=0)
    assert run.n_steps == 12 and run.truncated and not run.terminated


def test_a_budget_past_the_env_horizon_is_refused() -> None:
    # The env would truncate at its own horizon, so the run would end there without a word.
    env = swarm_env.parallel_env(scenario="paper_case_1", max_steps=12)
    with pytest.raises(ValueError, match=r"max_steps=13 exceeds the env's horizon"):
        rollout(env, make_controller("zero", env), seed=0, max_steps=13)


def test_reproduction_runs_take_their_budget_as_the_env_horizon() -> None:
    from baselines.reproduction.runs import Runs

    run = Runs().get("chain", "zero", n_agents=3, max_steps=3500)
    assert run.env.config.max_steps == 3500


def test_plain_callable_policy_without_reset() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_5")

    def policy(obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {agent: np.array([1.0, 0.0], np.float32) for agent in obs}

    run = rollout(env, policy, seed=0, max_steps=10)
    # Every robot moves at max_speed along +x: 10 steps of dt.
    shift = 10 * env.config.max_speed * env.config.dt
    np.testing.assert_allclose(run.final_positions - run.positions[0], [[shift, 0.0]] * 3)
    np.testing.assert_allclose(run.speeds, env.config.max_speed)


def test_convergence_threshold_is_respected() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_3")
    run = rollout(env, make_controller("sequential", env), seed=0, convergence_window=WINDOW)
    assert run.converged
    quiet = run.speeds[run.converged_step : run.converged_step + WINDOW]
    assert quiet.shape[0] == WINDOW and (quiet < env.config.convergence_speed).all()
    assert (run.speeds[run.converged_step - 1] >= env.config.convergence_speed).any()
    assert run.n_steps == run.converged_step + WINDOW


def test_dispersion_step_is_read_from_the_observed_phases() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_3")
    run = rollout(env, make_controller("dispersion", env), seed=0)
    step = run.dispersion_step
    assert step is not None and 0 < step <= run.n_steps
    np.testing.assert_array_equal(run.dispersion_positions, run.positions[step])
    # At that step every link is CONFINED, so within switch_tol of d1 or pulled inside psi's band;
    # one step earlier a link was still DISPERSING: shorter than d1 - switch_tol.
    c = env.config
    lengths = [
        np.linalg.norm(run.positions[t][[0, 2]] - run.positions[t][1], axis=1)
        for t in (step - 1, step)
    ]
    assert lengths[0].min() < c.d1 - c.switch_tol <= lengths[1].min()


def test_star_starts_dispersed() -> None:
    env = swarm_env.parallel_env(scenario="star")
    run = rollout(env, make_controller("zero", env), seed=0, convergence_window=1)
    assert run.dispersion_step == 0
    np.testing.assert_array_equal(run.dispersion_positions, run.positions[0])


def test_same_seed_same_rollout() -> None:
    runs = []
    for _ in range(2):
        env = swarm_env.parallel_env(scenario="random_cluster", n_agents=6)
        runs.append(rollout(env, make_controller("random", env), seed=5, max_steps=30))
    np.testing.assert_array_equal(runs[0].positions, runs[1].positions)
    np.testing.assert_array_equal(runs[0].rewards, runs[1].rewards)


@pytest.mark.parametrize("scenario", PAPER_CASES)
def test_no_confined_link_leaves_its_barrier(scenario: str) -> None:
    # The defaults must keep every CONFINED link strictly inside psi's band at every env step,
    # despite the zero-order hold and the saturation (the continuous law's barrier guarantee).
    env = swarm_env.parallel_env(scenario=scenario)
    c = env.config
    for name in ("dispersion", "sequential", "sequential-variable"):
        run = rollout(env, make_controller(name, env), seed=0)
        assert np.nanmin(run.confined_min) > c.d1 - c.eta, (name, np.nanmin(run.confined_min))
        assert np.nanmax(run.confined_max) < c.d1 + c.eta, (name, np.nanmax(run.confined_max))


def test_links_are_recorded_only_on_request() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_2")
    assert rollout(env, make_controller("zero", env), seed=0, max_steps=3).link_phases is None
    run = rollout(
        env,
        make_controller("dispersion", env),
        seed=0,
        max_steps=30,
        record_every=10,
        record_links=True,
    )
    assert run.link_phases is not None and run.link_phases.dtype == np.int8
    assert run.link_phases.shape == (len(run.steps), 4, 4)
    np.testing.assert_array_equal(run.link_phases[-1], link_matrix(env.swarm_state, 4))
    assert (np.diagonal(run.link_phases, axis1=1, axis2=2) == NONE).all()
    # Case 2's A2-A3 link (robots 1 and 2) starts at 1.044 m, beyond d1 + switch_tol: NEW, in
    # both tables; psi^h pulls it in and it is CONFINED by step 10.
    assert run.link_phases[0, 1, 2] == run.link_phases[0, 2, 1] == NEW
    assert run.link_phases[1, 1, 2] == run.link_phases[1, 2, 1] == CONFINED


def test_link_matrix_by_hand() -> None:
    env = swarm_env.parallel_env(positions=((0.0, 0.0), (1.0, 0.0), (5.0, 0.0)))
    env.reset(seed=0)
    m = link_matrix(env.swarm_state, 3)
    assert m.tolist() == [[NONE, CONFINED, NONE], [CONFINED, NONE, NONE], [NONE, NONE, NONE]]


def test_rollout_runs_on_the_local_layout() -> None:
    # The loop reads only nbr_* fields, which every observation kind carries.
    env = swarm_env.parallel_env(scenario="paper_case_3", observation="local")
    run = rollout(env, make_controller("dispersion", env), seed=0)
    assert run.dispersion_step is not None and run.converged
    assert set(run.metrics) == set(TEAM_METRICS)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"convergence_window": 0}, "convergence_window"),
        ({"record_every": 1.5}, "record_every"),
        ({"max_steps": -1}, "max_steps"),
        ({"convergence_speed": 0.0}, "convergence_speed"),
    ],
)
def test_bad_arguments(kwargs: dict, match: str) -> None:
    env = swarm_env.parallel_env()
    with pytest.raises(ValueError, match=match):
        rollout(env, make_controller("zero", env), **kwargs)


def test_bad_policy_output_gets_the_envs_error() -> None:
    env = swarm_env.parallel_env(scenario="paper_case_5")

    def policy(obs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {agent: np.zeros(3, np.float32) for agent in obs}

    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        rollout(env, policy, max_steps=3)
