"""Tests of swarm_env.rewards: every raw term against the loop oracle, the blend and the total.

Hand cases check the per-robot split of the angle term (each member of a Connected Triplet is
charged its error once) and the spacing/collision/links terms on small formations.
"""

from __future__ import annotations

import math

import numpy as np
import oracle
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarm_env import rewards
from swarm_env.config import EnvConfig, RewardConfig, make_config
from swarm_env.geometry import central_triplets, neighbor_table
from swarm_env.metrics import lost_links
from swarm_env.rewards import (
    algebraic_connectivity_term,
    angle_term,
    blend,
    collision_term,
    complete_triplets_term,
    compute_rewards,
    effort_term,
    links_lost_term,
    links_term,
    spacing_term,
)

D1 = 1.0
D2 = 1.1
SQRT3_2 = math.sqrt(3.0) / 2.0
COLLISION_FRACTION = 0.3
"""Collision distance of the random scenes as a fraction of d2: crowded scenes do collide."""
ORACLE_SETTINGS = settings(max_examples=150, deadline=None)
TERM_NAMES = RewardConfig().term_names


def config_for(scene: oracle.Scene, **weights: float) -> EnvConfig:
    eta = 0.5 * (scene.d2 - scene.d1)
    return make_config(
        d1=scene.d1,
        d2=scene.d2,
        eta=eta,
        switch_tol=0.5 * eta,
        collision_distance=COLLISION_FRACTION * scene.d2,
        reward=weights,
    )


def inputs_of(scene: oracle.Scene, positions=None):
    """Tables after a random step from the scene, with the links lost and the actions."""
    rng = scene.rng()
    pos = scene.positions if positions is None else positions
    before = neighbor_table(pos, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k)
    after_pos = pos + rng.uniform(-0.3, 0.3, size=pos.shape)
    table = neighbor_table(after_pos, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k)
    trip = central_triplets(after_pos, table, scene.d2)
    lost, _ = lost_links(after_pos, before.ids, before.robot, scene.d2)
    actions = rng.uniform(-1.0, 1.0, size=pos.shape)
    return after_pos, table, trip, lost, actions


def raw_terms(scene, positions, table, trip, lost, actions, collision_distance):
    return {
        "links": links_term(table),
        "links_lost": links_lost_term(lost),
        "algebraic_connectivity": algebraic_connectivity_term(
            positions, scene.relay_positions, scene.relay_ranges, scene.d2
        ),
        "angle": angle_term(table, trip),
        "complete_triplets": complete_triplets_term(trip),
        "spacing": spacing_term(table, scene.d1),
        "collision": collision_term(table, collision_distance),
        "effort": effort_term(actions),
    }


def hand_terms(positions, d1=D1, d2=D2, collision_distance=0.05, k=8):
    pos = np.asarray([positions], float)
    table = neighbor_table(pos, np.zeros((1, 0, 2)), np.zeros(0), d2, k)
    trip = central_triplets(pos, table, d2)
    return (
        table,
        trip,
        {
            "angle": angle_term(table, trip)[0],
            "complete_triplets": complete_triplets_term(trip)[0],
            "spacing": spacing_term(table, d1)[0],
            "collision": collision_term(table, collision_distance)[0],
            "links": links_term(table)[0],
        },
    )


# ----------------------------------------------------------------------------------------------
# Hand cases
# ----------------------------------------------------------------------------------------------


def test_equilateral_triangle_is_the_ideal_cell() -> None:
    _, _, terms = hand_terms([(0.0, 0.0), (1.0, 0.0), (0.5, SQRT3_2)])
    np.testing.assert_allclose(terms["spacing"], 0.0, atol=1e-24)
    np.testing.assert_array_equal(terms["angle"], 0.0)  # no Connected Triplet
    np.testing.assert_array_equal(terms["complete_triplets"], [1.0, 1.0, 1.0])
    np.testing.assert_array_equal(terms["links"], [2.0, 2.0, 2.0])
    np.testing.assert_array_equal(terms["collision"], 0.0)


def test_right_angle_chain_charges_every_member_once() -> None:
    _, _, terms = hand_terms([(1.0, 0.0), (0.0, 0.0), (0.0, 1.0)])
    err = (math.pi / 2 - math.pi / 3) ** 2
    np.testing.assert_allclose(terms["angle"], [-err, -err, -err], rtol=1e-12)
    np.testing.assert_array_equal(terms["complete_triplets"], 0.0)


def test_star_charges_the_centre_for_every_triplet() -> None:
    # Centre 0 with leaves at 120 deg, 1 m out (leaves sqrt(3) apart): three Connected Triplets,
    # each 120 deg, error (pi/3)^2; the centre is in all three, each leaf in two.
    leaves = [(math.cos(a), math.sin(a)) for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)]
    _, _, terms = hand_terms([(0.0, 0.0), *leaves])
    err = (math.pi / 3) ** 2
    np.testing.assert_allclose(terms["angle"], [-3 * err, -2 * err, -2 * err, -2 * err])


def test_paper_case_3_spacing_and_angle() -> None:
    _, _, terms = hand_terms([(0.0, 0.35), (0.4, 0.9), (0.2, 1.7)])
    a, b = math.sqrt(0.4625), math.sqrt(0.68)  # links 1-2 and 2-3 (m)
    np.testing.assert_allclose(
        terms["spacing"], [-((a - D1) ** 2), -((a - D1) ** 2) - (b - D1) ** 2, -((b - D1) ** 2)]
    )
    err = (math.radians(129.9363831) - math.pi / 3) ** 2
    np.testing.assert_allclose(terms["angle"], [-err, -err, -err], rtol=1e-7)


def test_collision_counts_robots_closer_than_the_safety_distance() -> None:
    _, _, terms = hand_terms([(0.0, 0.0), (0.01, 0.0), (0.0, 0.04), (0.5, 0.0)])
    np.testing.assert_array_equal(terms["collision"], [-2.0, -2.0, -2.0, 0.0])
    # Exactly at the safety distance is not a collision (strict <).
    _, _, terms = hand_terms([(0.0, 0.0), (0.0625, 0.0)], collision_distance=0.0625)
    np.testing.assert_array_equal(terms["collision"], 0.0)


def test_effort_and_links_lost() -> None:
    actions = np.array([[[0.6, 0.8], [0.0, 0.0], [-1.0, 1.0]]])
    np.testing.assert_allclose(effort_term(actions), [[-1.0, 0.0, -2.0]])
    np.testing.assert_array_equal(links_lost_term(np.array([[0, 2, 1]])), [[0.0, -2.0, -1.0]])


def test_algebraic_connectivity_term_is_shared() -> None:
    # A path of three robots has lambda_2 = 1; a far relay disconnects it: 0.
    positions = np.array([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]])
    got = algebraic_connectivity_term(positions, np.zeros((1, 0, 2)), np.zeros(0), D2)
    np.testing.assert_allclose(got, [[1.0, 1.0, 1.0]])
    got = algebraic_connectivity_term(positions, np.array([[[9.0, 9.0]]]), np.array([1.0]), D2)
    np.testing.assert_array_equal(got, 0.0)


# ----------------------------------------------------------------------------------------------
# Against the oracle
# ----------------------------------------------------------------------------------------------


@given(oracle.scenes())
@ORACLE_SETTINGS
def test_raw_terms_match_oracle(scene: oracle.Scene) -> None:
    positions, table, trip, lost, actions = inputs_of(scene)
    cd = COLLISION_FRACTION * scene.d2
    got = raw_terms(scene, positions, table, trip, lost, actions, cd)
    moved = oracle.Scene(
        positions,
        scene.relay_positions,
        scene.relay_ranges,
        scene.d1,
        scene.d2,
        scene.switch_tol,
        scene.k,
        scene.seed,
    )
    otable = oracle.neighbour_table(
        positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    otrip = oracle.triplets(positions, otable, scene.d2)
    want = oracle.reward_terms(moved, otable, otrip, lost, actions, cd)
    assert set(got) == set(want) == set(TERM_NAMES)
    for name in TERM_NAMES:
        assert got[name].shape == (scene.batch, scene.n), name
        np.testing.assert_allclose(got[name], want[name], rtol=1e-9, atol=1e-9, err_msg=name)


@given(
    st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=12),
    st.floats(0.0, 1.0),
)
@settings(max_examples=50, deadline=None)
def test_blend_matches_oracle(values: list[float], ratio: float) -> None:
    x = np.array([values, values[::-1]])
    np.testing.assert_allclose(blend(x, ratio), oracle.blend(x, ratio), rtol=1e-12, atol=1e-12)


def test_blend_extremes() -> None:
    x = np.array([[1.0, 2.0, 6.0], [0.0, 0.0, 3.0]])
    np.testing.assert_array_equal(blend(x, 0.0), x)
    np.testing.assert_allclose(blend(x, 1.0), [[3.0, 3.0, 3.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose(blend(x, 0.5), [[2.0, 2.5, 4.5], [0.5, 0.5, 2.0]])


def test_single_robot_blend_is_itself() -> None:
    x = np.array([[4.0]])
    np.testing.assert_array_equal(blend(x, 0.7), x)


# ----------------------------------------------------------------------------------------------
# compute_rewards
# ----------------------------------------------------------------------------------------------

WEIGHTS = st.fixed_dictionaries(
    {name: st.sampled_from((0.0, 0.5, 1.0, -2.0)) for name in TERM_NAMES}
    | {"team_ratio": st.sampled_from((0.0, 0.25, 1.0))}
)


@given(oracle.scenes(max_batch=2), WEIGHTS)
@settings(max_examples=60, deadline=None)
def test_compute_rewards_weights_blends_and_sums(scene: oracle.Scene, weights: dict) -> None:
    config = config_for(scene, **weights)
    positions, table, trip, lost, actions = inputs_of(scene)
    total, terms = compute_rewards(
        config,
        positions=positions,
        relay_positions=scene.relay_positions,
        relay_ranges=scene.relay_ranges,
        table=table,
        triplets=trip,
        lost_per_robot=lost,
        actions=actions,
    )
    raw = raw_terms(scene, positions, table, trip, lost, actions, config.collision_distance)
    assert tuple(terms) == TERM_NAMES
    for name in TERM_NAMES:
        want = weights[name] * oracle.blend(raw[name], weights["team_ratio"])
        np.testing.assert_allclose(terms[name], want, rtol=1e-9, atol=1e-12, err_msg=name)
        assert terms[name].shape == (scene.batch, scene.n)
        if weights[name] == 0.0:
            np.testing.assert_array_equal(terms[name], 0.0)
    np.testing.assert_allclose(total, sum(terms.values()), rtol=1e-12, atol=1e-12)
    if weights["team_ratio"] == 1.0:
        np.testing.assert_allclose(total, total[:, :1].repeat(scene.n, axis=1), atol=1e-9)


def test_zero_weight_term_is_not_computed(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args, **kwargs):
        raise AssertionError("algebraic_connectivity computed despite a zero weight")

    monkeypatch.setattr(rewards, "algebraic_connectivity_term", boom)
    scene = oracle.continuous_scene(3, 5, 1, 4, 2, 0.6)
    positions, table, trip, lost, actions = inputs_of(scene)
    total, terms = compute_rewards(
        config_for(scene, algebraic_connectivity=0.0),
        positions=positions,
        relay_positions=scene.relay_positions,
        relay_ranges=scene.relay_ranges,
        table=table,
        triplets=trip,
        lost_per_robot=lost,
        actions=actions,
    )
    np.testing.assert_array_equal(terms["algebraic_connectivity"], 0.0)
    assert np.isfinite(total).all()


def test_all_zero_weights_give_zero_reward() -> None:
    scene = oracle.continuous_scene(4, 4, 0, 3, 1, 0.6)
    positions, table, trip, lost, actions = inputs_of(scene)
    total, terms = compute_rewards(
        config_for(scene, **{name: 0.0 for name in TERM_NAMES}),
        positions=positions,
        relay_positions=scene.relay_positions,
        relay_ranges=scene.relay_ranges,
        table=table,
        triplets=trip,
        lost_per_robot=lost,
        actions=actions,
    )
    np.testing.assert_array_equal(total, np.zeros((1, 4)))
    assert all(not value.any() for value in terms.values())


@given(oracle.scenes(lattice=False), st.randoms(use_true_random=False))
@settings(max_examples=60, deadline=None)
def test_relabelling_robots_permutes_rewards(scene: oracle.Scene, random) -> None:
    assume(oracle.well_conditioned(scene))
    perm = np.array(random.sample(range(scene.n), scene.n))
    config = config_for(scene, algebraic_connectivity=0.5)
    rng = scene.rng()
    actions = rng.uniform(-1.0, 1.0, size=scene.positions.shape)
    lost = rng.integers(0, 3, size=(scene.batch, scene.n))

    def rewards_at(positions, acts, lost_per_robot):
        table = neighbor_table(
            positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
        )
        return compute_rewards(
            config,
            positions=positions,
            relay_positions=scene.relay_positions,
            relay_ranges=scene.relay_ranges,
            table=table,
            triplets=central_triplets(positions, table, scene.d2),
            lost_per_robot=lost_per_robot,
            actions=acts,
        )

    def relabel(a):
        out = np.empty_like(a)
        out[:, perm] = a
        return out

    total, terms = rewards_at(scene.positions, actions, lost)
    total_p, terms_p = rewards_at(relabel(scene.positions), relabel(actions), relabel(lost))
    np.testing.assert_allclose(total_p[:, perm], total, rtol=1e-9, atol=1e-9)
    for name in TERM_NAMES:
        np.testing.assert_allclose(terms_p[name][:, perm], terms[name], rtol=1e-9, atol=1e-9)
