"""Tests of swarm_env.core: the named stages, the shared spec, auto-reset splicing, drop records."""

from __future__ import annotations

import numpy as np
import pytest

from swarm_env import core, links
from swarm_env.config import make_config
from swarm_env.formations import lattice

D1, D2 = 1.0, 1.1


def _spec(**fields):
    return core.make_spec(make_config(**fields))


def test_spec_probes_agents_relays_and_layout() -> None:
    spec = _spec(scenario="paper_case_2")
    assert spec.n_agents == 4
    assert spec.relay_names == ("base", "operator")
    np.testing.assert_array_equal(spec.relay_ranges, [5.0, 1.75])
    assert not spec.relay_ranges.flags.writeable
    assert spec.layout.kind == "two_hop" and spec.layout.size == 1144
    assert _spec(scenario="chain", n_agents=6, observation="local").layout.size == 96


def test_transition_is_q_dot_u_held_for_dt() -> None:
    config = make_config(dt=0.05)
    positions = np.array([[[0.0, 0.0], [1.0, 2.0]]])
    velocities = np.array([[[0.2, 0.0], [0.0, -0.1]]])
    np.testing.assert_allclose(
        core.transition(config, positions, velocities), [[[0.01, 0.0], [1.0, 1.995]]]
    )


def test_sense_marks_every_link_at_reset_initial_and_none_later() -> None:
    config = make_config()
    positions = np.array([[[0.0, 0.0], [0.9, 0.0]]])
    none = np.zeros((1, 0, 2))
    first = core.sense(config, positions, none, np.zeros(0), None)
    assert first.initial[0, :, 0].all()
    state, _ = core.reset(core.make_spec(make_config(positions=positions[0])), positions, none)
    # Move robot 1 out of range and back: the link that comes back is new, not initial.
    far = np.array([[[0.0, 0.0], [1.2, 0.0]]])
    gone = core.sense(config, far, none, np.zeros(0), state)
    assert not gone.table.valid.any()
    state = core.SwarmState(**{**state.__dict__, "link_ids": gone.table.ids,
                               "link_phase": gone.phase, "link_initial": gone.initial})
    back = core.sense(config, np.array([[[0.0, 0.0], [1.05, 0.0]]]), none, np.zeros(0), state)
    assert back.table.robot[0, :, 0].all() and not back.initial.any()
    assert (back.phase[0, :, 0] == links.NEW).all()
    assert not back.protected.any()


def test_the_lattice_start_has_its_potentials_and_no_reward() -> None:
    spec = _spec(positions=lattice(7, D1))
    state, outcome = core.reset(spec, lattice(7, D1)[None], np.zeros((1, 0, 2)))
    assert outcome.metrics["band_links"][0] == 12
    np.testing.assert_allclose(core.team_value(spec, state), [12.0], atol=1e-9)
    assert not outcome.rewards.any()
    assert set(outcome.terms) == set(spec.config.reward.term_names)


def test_a_step_pays_the_change_of_the_potential() -> None:
    positions = np.array([[0.0, 0.0], [0.9, 0.0]])
    spec = _spec(positions=positions, reward={"effort": 0.0, "team_ratio": 0.0})
    state, _ = core.reset(spec, positions[None], np.zeros((1, 0, 2)))
    before = core.team_value(spec, state)
    actions = np.array([[[-1.0, 0.0], [1.0, 0.0]]])  # both apart at full speed
    new, outcome = core.step(spec, state, actions)
    np.testing.assert_allclose(outcome.rewards.sum(), core.team_value(spec, new) - before)
    assert core.team_value(spec, new)[0] > before[0]


def test_splice_replaces_the_reset_copies_and_their_drop_records() -> None:
    spec = _spec(scenario="random_cluster", n_agents=3)
    rng = np.random.default_rng(0)
    starts = rng.uniform(0, 1, (3, 3, 2))
    state, _ = core.reset(spec, starts, np.zeros((3, 0, 2)))
    state = core.SwarmState(**{
        **state.__dict__,
        "new_links_dropped": np.array([1, 2, 0]),
        "dropped_pairs": np.array([[0, 0, 1], [1, 0, 2], [1, 1, 2]]),
        "steps": np.array([5, 6, 7]),
    })
    fresh, _ = core.reset(spec, starts[[1]], np.zeros((1, 0, 2)))
    spliced = core.splice(state, fresh, np.array([1]))
    np.testing.assert_array_equal(spliced.steps, [5, 0, 7])
    np.testing.assert_array_equal(spliced.new_links_dropped, [1, 0, 0])
    np.testing.assert_array_equal(spliced.dropped_pairs, [[0, 0, 1]])
    np.testing.assert_array_equal(spliced.positions[1], starts[1])


def test_a_dropped_pair_counts_once_per_episode() -> None:
    spec = _spec(scenario="random_cluster", n_agents=3)
    state, _ = core.reset(spec, np.zeros((2, 3, 2)) + np.arange(3)[:, None], np.zeros((2, 0, 2)))
    once = core._record_drops(state, np.array([[1, 0, 2]]))
    state = core.SwarmState(**{**state.__dict__, "new_links_dropped": once[0],
                               "dropped_pairs": once[1]})
    twice = core._record_drops(state, np.array([[1, 0, 2], [0, 1, 2]]))
    np.testing.assert_array_equal(twice[0], [1, 1])
    np.testing.assert_array_equal(twice[1], [[0, 1, 2], [1, 0, 2]])


@pytest.mark.parametrize(("collision", "convergence"), [(True, False), (False, True)])
def test_terminal_conditions(collision: bool, convergence: bool) -> None:
    config = make_config(terminate_on_collision=collision, terminate_on_convergence=convergence,
                         max_steps=10)
    metrics = {"min_distance": np.array([0.01, 1.0])}
    speeds = np.array([[0.0, 0.0], [0.1, 0.0]])
    terminated, truncated = core.terminal(config, metrics, speeds, np.array([3, 10]))
    np.testing.assert_array_equal(terminated, [True, False])
    np.testing.assert_array_equal(truncated, [False, True])


@pytest.mark.parametrize(
    "fields",
    [
        {"scenario": "paper_case_1"},
        {"scenario": "random_cluster", "n_agents": 10},
        {"scenario": "star", "n_agents": 7, "max_neighbors": 3},
    ],
)
def test_connectivity_is_the_same_on_the_compiled_and_the_numpy_step(fields) -> None:
    from swarm_env import kernels
    from swarm_env.metrics import CONNECTIVITY_METRICS

    spec = _spec(**fields, max_speed=1.0, enforce_step_rule=False)
    if not core.compiled(spec):
        pytest.skip("the compiled step is not available")
    rng = np.random.default_rng(0)
    starts, relays = core.start_batch(spec.config, [np.random.default_rng(s) for s in range(3)])
    relay_positions = np.repeat(
        np.array([r.position for r in relays], float).reshape(1, -1, 2), 3, axis=0
    )
    actions = rng.uniform(-1.0, 1.0, (80, 3, spec.n_agents, 2))
    runs = []
    for enabled in (True, False):
        kernels.set_enabled(enabled)
        try:
            state, outcome = core.reset(spec, starts, relay_positions)
            rows = [[outcome.metrics[name] for name in CONNECTIVITY_METRICS]]
            for a in actions:
                state, outcome = core.step(spec, state, a)
                rows.append([outcome.metrics[name] for name in CONNECTIVITY_METRICS])
        finally:
            kernels.set_enabled(None)
        runs.append((rows, state.component_labels))
    (compiled_rows, compiled_labels), (numpy_rows, numpy_labels) = runs
    for got, want in zip(compiled_rows, numpy_rows, strict=True):
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(compiled_labels, numpy_labels)
    assert numpy_rows[-1][2].sum() > 0, "the fast random moves should cut the network"
