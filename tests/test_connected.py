"""Tests of baselines.connected: the lattice law for the connectivity task (``protect``).

The release rule, the relay hold and the rhombus pull are checked on hand-built observations
(three and four robots, a relay straight behind a robot, an open rhombus), the controller on a
frustrated start that the plain ``lattice`` law cannot unfold, and on Case 1, where ``lattice``
loses the operator.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import swarm_env
from baselines import make_controller
from baselines.connected import RELEASED, hold_relays, near_misses, release_mask
from baselines.protocol import read_view
from baselines.rollout import rollout
from swarm_env.links import CONFINED, DISPERSING

D1, ETA = 1.0, 0.08
DT = 0.05
FRUSTRATED_SEED = 20002
"""A random cluster of seven whose dispersing links ``lattice`` cannot lengthen (measured)."""
FRUSTRATED_STEPS = 600


def _view(positions: tuple, phases: dict[tuple[int, int], int]):
    """The decoded observation of a custom start with the given link phases forced."""
    env = swarm_env.parallel_env(positions=positions)
    obs, _ = env.reset(seed=0)
    view = read_view(env.layout, np.stack([obs[a] for a in env.agents]))
    ids = env.swarm_state.link_ids[0]
    phase = view.nbr_phase.copy()
    pair = view.pair_phase.copy()
    for (a, b), code in phases.items():
        for i, j in ((a, b), (b, a)):
            phase[i, ids[i] == j] = code
            # Robot i's report of its link to j, as every neighbour of i reads it.
            for m in range(len(positions)):
                s = np.flatnonzero(ids[m] == i)
                t = np.flatnonzero(ids[m] == j)
                if s.size and t.size:
                    pair[m, s[0], t[0]] = code
    return view.__class__(**{**view.__dict__, "nbr_phase": phase, "pair_phase": pair}), ids


def _released(positions, phases, **kw):
    view, ids = _view(positions, phases)
    mask = release_mask(view, d1=D1, eta=ETA, strained=kw.get("strained", 0.3),
                        calm=kw.get("calm", 0.2))
    return {(i, int(ids[i, s])) for i, s in zip(*np.nonzero(mask), strict=True)}


# A triangle 0-1-2 at 1.0 m whose side 0-1 is held 4 cm long (strained), 2 the witness.
STRAINED_TRIANGLE = ((0.0, 0.0), (1.04, 0.0), (0.52, 0.84))
ALL_CONFINED = {(0, 1): CONFINED, (0, 2): CONFINED, (1, 2): CONFINED}


def test_a_strained_link_with_a_calm_witness_is_released_by_both_ends() -> None:
    assert _released(STRAINED_TRIANGLE, ALL_CONFINED) == {(0, 1), (1, 0)}


def test_no_witness_no_release() -> None:
    # The same pair without robot 2: the link is a bridge, so it is held.
    assert _released(STRAINED_TRIANGLE[:2], {(0, 1): CONFINED}) == set()


def test_a_strained_witness_side_does_not_witness() -> None:
    # 0-1 and 1-2 both 4 cm long, 0-2 at d1: neither strained link may lean on the other.
    positions = ((0.0, 0.0), (1.04, 0.0), (1.0 / 2.08, float(np.sqrt(1.0 - (1.0 / 2.08) ** 2))))
    assert _released(positions, ALL_CONFINED) == set()


def test_a_dispersing_link_witnesses_and_is_never_released() -> None:
    positions = ((0.0, 0.0), (1.04, 0.0), (0.52, 0.3))
    phases = {(0, 1): CONFINED, (0, 2): DISPERSING, (1, 2): DISPERSING}
    assert _released(positions, phases) == {(0, 1), (1, 0)}


def test_a_calm_confined_link_is_kept() -> None:
    positions = ((0.0, 0.0), (1.0, 0.0), (0.5, 0.866))
    assert _released(positions, ALL_CONFINED) == set()


def test_hold_relays_never_moves_a_robot_away_from_a_relay() -> None:
    rel = np.array([[[1.0, 0.0]], [[1.0, 0.0]], [[0.0, 2.0]]])  # relay ahead (x) or above (y)
    relay = np.ones((3, 1), bool)
    velocity = np.array([[-0.2, 0.0], [0.0, 0.2], [0.1, 0.1]])
    held = hold_relays(velocity, rel, relay, DT)
    after = rel[:, 0] - held * DT
    assert (np.linalg.norm(after, axis=-1) <= np.linalg.norm(rel[:, 0], axis=-1)).all()
    assert (np.linalg.norm(held, axis=-1) <= np.linalg.norm(velocity, axis=-1) + 1e-15).all()
    np.testing.assert_array_equal(held[2], velocity[2])  # already moving towards it
    assert held[1, 1] == pytest.approx(0.2, rel=1e-3)  # tangential motion mostly kept


def test_hold_relays_ignores_robot_slots() -> None:
    velocity = np.array([[-0.2, 0.0]])
    held = hold_relays(velocity, np.array([[[1.0, 0.0]]]), np.zeros((1, 1), bool), DT)
    np.testing.assert_array_equal(held, velocity)


def test_the_controller_is_registered_and_checks_its_thresholds() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=5, protect="connectivity")
    controller = make_controller("lattice-connect", env)
    assert controller.params()["strained"] > controller.params()["calm"]
    with pytest.raises(ValueError, match="calm must be smaller than strained"):
        make_controller("lattice-connect", env, calm=0.5, strained=0.4)
    with pytest.raises(ValueError, match="strained must lie in"):
        make_controller("lattice-connect", env, strained=1.5)
    assert RELEASED not in (CONFINED, DISPERSING)


def _rhombus(diagonal: float, side: float = 0.97) -> tuple:
    """Robots 0 and 3 at ``diagonal`` apart on the x axis, 1 and 2 at ``side`` from both."""
    h = float(np.sqrt(side**2 - (diagonal / 2.0) ** 2))
    return ((0.0, 0.0), (diagonal / 2.0, h), (diagonal / 2.0, -h), (diagonal, 0.0))


def _pull(positions: tuple, reach: float = 1.18) -> np.ndarray:
    """(N, 2) sum of each robot's weighted near-miss positions (m)."""
    view, _ = _view(positions, {})
    position, weight = near_misses(view, reach=reach)
    return np.einsum("nst,nstd->nd", weight, position)


def test_an_open_rhombus_pulls_its_short_diagonal_together() -> None:
    positions = _rhombus(1.12)  # beyond d2 = 1.1; 1-2 are 1.58 m apart, unlinked
    pull = _pull(positions)
    # Robot 0 sees robot 3 once (two reports of weight 1/2), at its true relative position.
    np.testing.assert_allclose(pull[0], [1.12, 0.0], atol=1e-5)
    np.testing.assert_allclose(pull[3], [-1.12, 0.0], atol=1e-5)
    np.testing.assert_allclose(pull[1:3], 0.0)  # 1 and 2 are two hops apart, out of reach


def test_no_pull_beyond_the_window_nor_on_one_report() -> None:
    np.testing.assert_allclose(_pull(_rhombus(1.12), reach=1.11), 0.0)
    # Without robot 2, robot 3 is reported by robot 1 alone: a path, not a rhombus.
    np.testing.assert_allclose(_pull(_rhombus(1.12)[:2] + _rhombus(1.12)[3:]), 0.0)


def test_a_robot_in_a_triangle_is_not_pulled() -> None:
    # Robot 4 closes a triangle with 0 and 1; robot 0 is then in a triangle and stays put.
    positions = _rhombus(1.12) + ((-0.4, 0.7),)
    pull = _pull(positions)
    np.testing.assert_allclose(pull[0], 0.0)
    np.testing.assert_allclose(pull[3], [-1.12, 0.0], atol=1e-5)


@settings(max_examples=20, deadline=None)
@given(
    angle=st.floats(-np.pi, np.pi),
    shift=st.tuples(st.floats(-5.0, 5.0), st.floats(-5.0, 5.0)),
    order=st.permutations(range(4)),
)
def test_the_rhombus_pull_turns_with_the_swarm_and_follows_its_robots(
    angle: float, shift: tuple[float, float], order: list[int]
) -> None:
    # Rotating, translating and relabelling the robots rotates and relabels each robot's pull.
    base = np.array(_rhombus(1.12))
    c, s_ = np.cos(angle), np.sin(angle)
    moved = (base @ np.array([[c, s_], [-s_, c]]) + np.array(shift))[order]
    pull = _pull(tuple(map(tuple, moved)))
    expected = (_pull(tuple(map(tuple, base))) @ np.array([[c, s_], [-s_, c]]))[order]
    np.testing.assert_allclose(pull, expected, atol=1e-4)


def test_the_controller_steers_an_open_rhombus_shut() -> None:
    env = swarm_env.parallel_env(positions=_rhombus(1.12), protect="connectivity")
    obs, _ = env.reset(seed=0)
    stacked = np.stack([obs[a] for a in env.agents])
    on = make_controller("lattice-connect", env).velocities(stacked)
    off = make_controller("lattice-connect", env, close_rhombi=False).velocities(stacked)
    # Robots 0 and 3 close in along the diagonal faster with the pull than without it.
    assert on[0, 0] > off[0, 0] + 0.01 and on[3, 0] < off[3, 0] - 0.01
    with pytest.raises(ValueError, match="near_window"):
        make_controller("lattice-connect", env, near_window=0.0)


def _final(name: str, seed: int = FRUSTRATED_SEED, **config) -> dict:
    env = swarm_env.parallel_env(protect="connectivity", **config)
    run = rollout(env, make_controller(name, env), seed=seed, max_steps=env.config.max_steps)
    return run.final_metrics


def test_a_frustrated_cluster_unfolds_without_losing_connectivity() -> None:
    config = {"scenario": "random_cluster", "n_agents": 7, "max_steps": FRUSTRATED_STEPS}
    plain = _final("lattice", **config)
    connected = _final("lattice-connect", **config)
    assert plain["in_G"] == 0.0
    assert connected["in_G"] == 1.0
    assert connected["links_lost"] > 0
    assert connected["connectivity_lost"] == 0 and connected["components"] == 1


def test_case_1_keeps_the_operator() -> None:
    plain = _final("lattice", scenario="paper_case_1", max_steps=3000, seed=0)
    connected = _final("lattice-connect", scenario="paper_case_1", max_steps=3000, seed=0)
    assert plain["relays_reachable"] == 0.5  # the operator is lost (issue 20)
    assert connected["relays_reachable"] == 1.0 and connected["connectivity_lost"] == 0
    assert connected["in_G"] == 1.0
    assert max(connected["hops_from_base"][:4]) <= 2
