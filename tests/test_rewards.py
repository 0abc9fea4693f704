"""Tests of swarm_env.rewards: the potentials, the formation value and the per-step rewards.

Each potential is checked on small formations whose value is worked by hand (a straight chain, a
right angle, the hexagon's centre, a link squeezed to the band's edge), then against the loop
oracle on random scenes, and for invariance under rigid motion and relabelling. The rewards are
checked against the oracle in both modes, and the shaped reward's promise is checked on env
rollouts: summed over steps and robots it telescopes to Phi(final) - Phi(start) plus the effort
spent, to 1e-9.
"""

from __future__ import annotations

import math

import numpy as np
import oracle
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env import formations
from swarm_env.config import RewardConfig
from swarm_env.geometry import neighbor_table
from swarm_env.metrics import band_of, lost_links
from swarm_env.rewards import (
    EVENT_TERMS,
    POTENTIAL_TERMS,
    TERM_NAMES,
    adjacent_gaps,
    angle_potential,
    band_links_potential,
    blend,
    compute_rewards,
    connectivity_lost_term,
    effort_term,
    formation_value,
    links_lost_term,
    potentials,
    spacing_potential,
    weights,
)

D1 = 1.0
D2 = 1.1
ETA = 0.08
"""The env's default radii (m)."""
DYADIC_ETA = 0.25
"""A half-width (m) that makes d1 -+ eta and their deviations exact in float64."""
SQRT3_2 = math.sqrt(3.0) / 2.0
THIRD_TURN = 2.0 * math.pi / 3.0
SIXTH_TURN = math.pi / 3.0
ORACLE_SETTINGS = settings(max_examples=120, deadline=None)
ROLLOUT_ATOL = 1e-9


def table_of(positions, relays=None, ranges=None, d2=D2, k=8):
    pos = np.asarray([positions], float)
    rel = np.zeros((1, 0, 2)) if relays is None else np.asarray([relays], float)
    rng_arr = np.zeros(0) if ranges is None else np.asarray(ranges, float)
    return neighbor_table(pos, rel, rng_arr, d2, k)


def potentials_of(positions, protected=False, d1=D1, eta=ETA, **table_kw) -> dict:
    """Raw per-robot potentials (N,) of one hand-built formation; every link protected or not."""
    table = table_of(positions, **table_kw)
    flags = table.robot & protected
    got = potentials(table, band_of(table, d1, eta), flags, d1, eta)
    assert got.shape == (1, len(POTENTIAL_TERMS), len(positions))
    return {name: got[0, t] for t, name in enumerate(POTENTIAL_TERMS)}


def kept_gaps(positions) -> list[np.ndarray]:
    """Each robot's fully charged adjacent gaps (rad), sorted (weights 0 or 1 in these cases)."""
    gaps, weight = adjacent_gaps(table_of(positions))
    assert np.isin(weight, (0.0, 1.0)).all()
    return [np.sort(gaps[0, i][weight[0, i] == 1.0]) for i in range(len(positions))]


def eta_of(scene: oracle.Scene) -> float:
    return 0.5 * (scene.d2 - scene.d1)


def symmetric_coin(rng: np.random.Generator, batch: int, n: int) -> np.ndarray:
    """(B, N, N) a random protected flag per undirected robot pair."""
    coin = rng.random((batch, n, n)) < 0.5
    return coin | coin.transpose(0, 2, 1)


def slot_flags(table, coin: np.ndarray) -> np.ndarray:
    """(B, N, K) the pair flag of each robot slot."""
    b, i = np.indices(table.ids.shape[:2])
    return table.robot & coin[b[..., None], i[..., None], np.where(table.robot, table.ids, 0)]


# ----------------------------------------------------------------------------------------------
# Potentials by hand
# ----------------------------------------------------------------------------------------------


def test_straight_chain_of_three() -> None:
    # The middle robot's neighbours lie at 0 and pi: two gaps of pi, one reflex (dropped), so it
    # keeps pi: -(pi - pi/3)^2 = -(2 pi/3)^2. The ends have one neighbour: no gap.
    pot = potentials_of(formations.chain(3))
    np.testing.assert_allclose(pot["angle"], [0.0, -(THIRD_TURN**2), 0.0], rtol=1e-12)
    np.testing.assert_array_equal(pot["band_links"], [0.5, 1.0, 0.5])
    np.testing.assert_allclose(pot["spacing"], 0.0, atol=1e-24)  # every link at d1
    np.testing.assert_allclose(kept_gaps(formations.chain(3))[1], [math.pi], rtol=1e-15)


def test_right_angle_keeps_its_quarter_turn() -> None:
    # Neighbours at 0 and 90 deg (1.414 m apart, not linked): gaps pi/2 and 3 pi/2 (reflex).
    positions = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)]
    gaps = kept_gaps(positions)
    np.testing.assert_allclose(gaps[0], [math.pi / 2], rtol=1e-15)
    assert gaps[1].size == gaps[2].size == 0
    pot = potentials_of(positions)
    np.testing.assert_allclose(pot["angle"], [-((math.pi / 6) ** 2), 0.0, 0.0], rtol=1e-12)


def test_hexagon_with_centre_has_no_angle_cost() -> None:
    # The centre's six gaps are all pi/3; a rim robot's neighbours (centre and two rim robots)
    # span 120 deg: two gaps of pi/3 kept, the 240 deg outside dropped.
    lattice = formations.lattice(7)
    centre = int(np.argmin(np.hypot(*lattice.T)))
    gaps = kept_gaps(lattice)
    for i, kept in enumerate(gaps):
        np.testing.assert_allclose(kept, [SIXTH_TURN] * (6 if i == centre else 2), rtol=1e-12)
    pot = potentials_of(lattice)
    np.testing.assert_allclose(pot["angle"], 0.0, atol=1e-24)
    # 12 band links: 6 spokes to the centre (3.0), 3 links for each rim robot halved (1.5).
    np.testing.assert_array_equal(pot["band_links"], np.where(np.arange(7) == centre, 3.0, 1.5))
    assert pot["band_links"].sum() == 12


def test_star_and_cross_centres() -> None:
    # Three arms at 120 deg: three gaps of 2 pi/3, none reflex: -3 (pi/3)^2.
    star = potentials_of(formations.star(4))
    np.testing.assert_allclose(star["angle"], [-3 * SIXTH_TURN**2, 0.0, 0.0, 0.0], rtol=1e-12)
    # Four arms at 90 deg: four gaps of pi/2: -4 (pi/6)^2.
    cross = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)]
    got = potentials_of(cross)["angle"]
    np.testing.assert_allclose(got, [-4 * (math.pi / 6) ** 2, 0.0, 0.0, 0.0, 0.0], rtol=1e-12)


@pytest.mark.parametrize("phi", np.linspace(0.0, 2.0 * math.pi, 13))
def test_a_straight_edge_is_the_outside_whatever_the_rounding(phi: float) -> None:
    # A strip's inner robots see neighbours at 0, 60, 120 and 180 deg: the 180 deg gap is the
    # outside and costs nothing, at every rotation (a rounding of pi - 1 ulp is still reflex).
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    pot = potentials_of(formations.strip(7) @ rot.T + 3.3)
    np.testing.assert_allclose(pot["angle"], 0.0, atol=1e-20)


def test_spacing_at_the_band_edges() -> None:
    # d1 = 1, eta = 1/4 (exact): a link at d1 - eta costs ((d1 - r) / eta)^2 = 1, half per end.
    pot = potentials_of([(0.0, 0.0), (0.75, 0.0)], eta=DYADIC_ETA)
    np.testing.assert_array_equal(pot["spacing"], [-0.5, -0.5])
    # Squeezed to d1 - 2 eta: 4, half per end.
    pot = potentials_of([(0.0, 0.0), (0.5, 0.0)], eta=DYADIC_ETA)
    np.testing.assert_array_equal(pot["spacing"], [-2.0, -2.0])
    # Exactly at d1: nothing.
    pot = potentials_of([(0.0, 0.0), (1.0, 0.0)], eta=DYADIC_ETA, protected=True)
    np.testing.assert_array_equal(pot["spacing"], [0.0, 0.0])


def test_a_link_longer_than_d1_costs_only_when_protected() -> None:
    # 1.25 m = d1 + eta (within d2 = 1.5 m): a NEW link pays nothing there (psi^h is flat), a
    # protected one pays like psi, 1 for the link, half per end.
    positions = [(0.0, 0.0), (1.25, 0.0)]
    free = potentials_of(positions, eta=DYADIC_ETA, d2=1.5)
    np.testing.assert_array_equal(free["spacing"], [0.0, 0.0])
    held = potentials_of(positions, eta=DYADIC_ETA, d2=1.5, protected=True)
    np.testing.assert_array_equal(held["spacing"], [-0.5, -0.5])
    # The flag is read per slot: only the end whose memory protects it pays.
    table = table_of(positions, d2=1.5)
    flags = table.robot & np.array([[[True], [False]]])
    got = spacing_potential(table, flags, D1, DYADIC_ETA)
    np.testing.assert_array_equal(got, [[-0.5, 0.0]])


def test_band_links_potential_is_half_a_link_per_end() -> None:
    # Sides 1.0 (band), 1.09 (beyond the band) and 0.5 + 0.5 (squeezed pair).
    table = table_of([(0.0, 0.0), (1.0, 0.0), (2.09, 0.0)])
    got = band_links_potential(band_of(table, D1, ETA))
    np.testing.assert_array_equal(got, [[0.5, 0.5, 0.0]])


def test_relays_earn_and_cost_nothing() -> None:
    # A relay 1 m from a robot, or squeezed against it, or making a right angle with its
    # robot neighbour, changes none of its potentials.
    robots = [(0.0, 0.0), (1.0, 0.0)]
    alone = potentials_of(robots, protected=True)
    for relay in [(0.0, 1.0), (0.1, 0.0), (0.5, SQRT3_2)]:
        got = potentials_of(robots, relays=[relay], ranges=[2.0], protected=True)
        for name in POTENTIAL_TERMS:
            np.testing.assert_array_equal(got[name], alone[name], err_msg=f"{name} {relay}")


def test_one_robot_has_no_potential() -> None:
    pot = potentials_of([(0.0, 0.0)])
    for name in POTENTIAL_TERMS:
        np.testing.assert_array_equal(pot[name], [0.0])


def test_angle_potential_keeps_every_gap_of_an_interior_robot() -> None:
    # Five neighbours at 0, 60, 120, 180 and 240 deg: gaps 60 x 4 and 120, none reflex.
    bearings = np.radians([0.0, 60.0, 120.0, 180.0, 240.0])
    positions = [(0.0, 0.0)] + [(math.cos(a), math.sin(a)) for a in bearings]
    got = angle_potential(table_of(positions))[0, 0]
    assert got == pytest.approx(-(SIXTH_TURN**2), rel=1e-12)


def test_effort_and_links_lost_terms() -> None:
    actions = np.array([[[0.6, 0.8], [0.0, 0.0], [-1.0, 1.0]]])
    np.testing.assert_allclose(effort_term(actions), [[-1.0, 0.0, -2.0]])
    np.testing.assert_array_equal(links_lost_term(np.array([[0, 2, 1]])), [[0.0, -1.0, -0.5]])


def test_connectivity_lost_term_splits_each_event_over_the_team() -> None:
    np.testing.assert_allclose(
        connectivity_lost_term(np.array([0, 2]), 4), [[0.0] * 4, [-0.5] * 4]
    )


def test_compute_rewards_charges_events_instead_of_links_when_given() -> None:
    # Two copies of three robots at rest: copy 0 lost a protected link (robots 0 and 1), copy 1
    # nothing. Under protect="connectivity" copy 1 had one cut-off event instead.
    config = RewardConfig()
    zeros = np.zeros((2, len(POTENTIAL_TERMS), 3))
    lost = np.array([[1, 1, 0], [0, 0, 0]])
    actions = np.zeros((2, 3, 2))
    _, by_links = compute_rewards(
        config, potential_before=zeros, potential_after=zeros,
        protected_lost_per_robot=lost, actions=actions,
    )
    _, by_cuts = compute_rewards(
        config, potential_before=zeros, potential_after=zeros,
        protected_lost_per_robot=lost, actions=actions, connectivity_lost=np.array([0, 1]),
    )
    np.testing.assert_allclose(by_links["links_lost"].sum(axis=-1), [-config.links_lost, 0.0])
    np.testing.assert_allclose(by_cuts["links_lost"].sum(axis=-1), [0.0, -config.links_lost])
    np.testing.assert_allclose(by_cuts["links_lost"][1], [-config.links_lost / 3] * 3)


def test_term_names_and_weights_follow_the_config() -> None:
    config = RewardConfig()
    assert TERM_NAMES == POTENTIAL_TERMS + EVENT_TERMS == config.term_names
    np.testing.assert_array_equal(weights(config), [getattr(config, t) for t in TERM_NAMES])


# ----------------------------------------------------------------------------------------------
# Potentials against the oracle, and invariance
# ----------------------------------------------------------------------------------------------


def code_potentials(scene: oracle.Scene, positions, protected_coin: np.ndarray):
    table = neighbor_table(positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k)
    flags = slot_flags(table, protected_coin)
    eta = eta_of(scene)
    return potentials(table, band_of(table, scene.d1, eta), flags, scene.d1, eta), table, flags


@given(oracle.scenes())
@ORACLE_SETTINGS
def test_potentials_match_oracle(scene: oracle.Scene) -> None:
    coin = scene.rng().random((scene.batch, scene.n, scene.n)) < 0.5  # one-sided flags too
    got, table, flags = code_potentials(scene, scene.positions, coin)
    otable = oracle.neighbour_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    want = oracle.potentials(otable, flags, scene.d1, eta_of(scene))
    assert got.shape == (scene.batch, len(POTENTIAL_TERMS), scene.n)
    for t, name in enumerate(POTENTIAL_TERMS):
        np.testing.assert_allclose(got[:, t], want[name], rtol=1e-9, atol=1e-9, err_msg=name)
    np.testing.assert_array_equal(
        band_links_potential(band_of(table, scene.d1, eta_of(scene))), want["band_links"]
    )


def conditioned(scene: oracle.Scene) -> bool:
    eta = eta_of(scene)
    return oracle.well_conditioned(scene, radii=(scene.d1 - eta, scene.d1 + eta))


@given(oracle.scenes(lattice=False), st.randoms(use_true_random=False))
@settings(max_examples=60, deadline=None)
def test_potentials_are_unchanged_by_relabelling(scene: oracle.Scene, random) -> None:
    assume(conditioned(scene))
    perm = np.array(random.sample(range(scene.n), scene.n))
    coin = symmetric_coin(scene.rng(), scene.batch, scene.n)
    # Robot i is renamed perm[i]; its pair flags go with it.
    positions = np.empty_like(scene.positions)
    positions[:, perm] = scene.positions
    coin_p = np.empty_like(coin)
    coin_p[:, perm[:, None], perm[None, :]] = coin
    base, _, _ = code_potentials(scene, scene.positions, coin)
    relabelled, _, _ = code_potentials(scene, positions, coin_p)
    np.testing.assert_allclose(relabelled[..., perm], base, rtol=1e-9, atol=1e-9)


@given(oracle.scenes(lattice=False), st.floats(-math.pi, math.pi), st.floats(-20.0, 20.0))
@settings(max_examples=60, deadline=None)
def test_potentials_are_unchanged_by_rigid_motion(scene: oracle.Scene, phi, dx) -> None:
    assume(conditioned(scene))
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    shift = np.array([dx, -dx])
    moved = oracle.Scene(
        scene.positions @ rot.T + shift,
        scene.relay_positions @ rot.T + shift,
        scene.relay_ranges,
        scene.d1,
        scene.d2,
        scene.switch_tol,
        scene.k,
        scene.seed,
    )
    coin = symmetric_coin(scene.rng(), scene.batch, scene.n)
    base, _, _ = code_potentials(scene, scene.positions, coin)
    got, _, _ = code_potentials(moved, moved.positions, coin)
    np.testing.assert_allclose(got, base, rtol=1e-7, atol=1e-7)


# ----------------------------------------------------------------------------------------------
# Blend
# ----------------------------------------------------------------------------------------------


@given(
    st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=12),
    st.floats(0.0, 1.0),
)
@settings(max_examples=50, deadline=None)
def test_blend_matches_oracle_and_keeps_the_team_sum(values: list[float], ratio: float) -> None:
    x = np.array([values, values[::-1]])
    got = blend(x, ratio)
    np.testing.assert_allclose(got, oracle.blend(x, ratio), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got.sum(axis=-1), x.sum(axis=-1), rtol=1e-12, atol=1e-9)


def test_blend_extremes() -> None:
    x = np.array([[1.0, 2.0, 6.0], [0.0, 0.0, 3.0]])
    np.testing.assert_array_equal(blend(x, 0.0), x)
    np.testing.assert_allclose(blend(x, 1.0), [[3.0, 3.0, 3.0], [1.0, 1.0, 1.0]])
    np.testing.assert_allclose(blend(x, 0.5), [[2.0, 2.5, 4.5], [0.5, 0.5, 2.0]])


def test_single_robot_blend_is_itself() -> None:
    x = np.array([[4.0]])
    np.testing.assert_array_equal(blend(x, 0.7), x)


def test_blend_works_on_any_leading_axes() -> None:
    x = np.arange(24.0).reshape(2, 3, 4)
    np.testing.assert_allclose(blend(x, 1.0), np.broadcast_to(x.mean(-1, keepdims=True), x.shape))


# ----------------------------------------------------------------------------------------------
# compute_rewards and formation_value
# ----------------------------------------------------------------------------------------------

WEIGHTS = st.fixed_dictionaries(
    {name: st.sampled_from((0.0, 0.5, 1.0, -2.0)) for name in TERM_NAMES}
    | {
        "team_ratio": st.sampled_from((0.0, 0.25, 1.0)),
        "mode": st.sampled_from(("shaped", "state")),
    }
)


def step_inputs(scene: oracle.Scene):
    """Potentials before and after a random move, the protected links lost and the actions."""
    rng = scene.rng()
    eta = eta_of(scene)
    coin = symmetric_coin(rng, scene.batch, scene.n)
    relays, ranges = scene.relay_positions, scene.relay_ranges

    def tables(positions):
        table = neighbor_table(positions, relays, ranges, scene.d2, scene.k)
        flags = slot_flags(table, coin)
        pot = potentials(table, band_of(table, scene.d1, eta), flags, scene.d1, eta)
        return table, flags, pot

    before, flags, pot_before = tables(scene.positions)
    after_pos = scene.positions + rng.uniform(-0.3, 0.3, size=scene.positions.shape)
    _, _, pot_after = tables(after_pos)
    lost = lost_links(after_pos, before.ids, before.robot, flags, scene.d2)
    actions = rng.uniform(-1.0, 1.0, size=scene.positions.shape)
    return pot_before, pot_after, lost, actions


def as_dict(potential: np.ndarray) -> dict[str, np.ndarray]:
    return {name: potential[:, t] for t, name in enumerate(POTENTIAL_TERMS)}


@given(oracle.scenes(max_batch=2), WEIGHTS)
@settings(max_examples=80, deadline=None)
def test_compute_rewards_match_oracle(scene: oracle.Scene, config: dict) -> None:
    reward = RewardConfig(**config)
    pot_before, pot_after, lost, actions = step_inputs(scene)
    total, terms = compute_rewards(
        reward,
        potential_before=pot_before,
        potential_after=pot_after,
        protected_lost_per_robot=lost.protected_per_robot,
        actions=actions,
    )
    want_total, want_terms = oracle.rewards(
        config,
        reward.mode,
        reward.team_ratio,
        as_dict(pot_before),
        as_dict(pot_after),
        lost.protected_per_robot,
        actions,
    )
    assert tuple(terms) == TERM_NAMES
    for name in TERM_NAMES:
        assert terms[name].shape == (scene.batch, scene.n), name
        np.testing.assert_allclose(
            terms[name], want_terms[name], rtol=1e-9, atol=1e-9, err_msg=name
        )
        if config[name] == 0.0:
            np.testing.assert_array_equal(terms[name], 0.0)
    np.testing.assert_allclose(total, want_total, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(total, sum(terms.values()), rtol=1e-12, atol=1e-12)
    if reward.team_ratio == 1.0:
        np.testing.assert_allclose(total, total[:, :1].repeat(scene.n, axis=1), atol=1e-9)


@given(oracle.scenes(max_batch=2), WEIGHTS, st.integers(0, 9))
@settings(max_examples=60, deadline=None)
def test_formation_value_matches_oracle(scene: oracle.Scene, config: dict, lost: int) -> None:
    reward = RewardConfig(**config)
    _, potential, _, _ = step_inputs(scene)
    links_lost = np.full(scene.batch, lost, np.int64)
    got = formation_value(reward, potential, links_lost)
    want = oracle.formation_value(config, reward.mode, as_dict(potential), links_lost)
    assert got.shape == (scene.batch,)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_formation_value_by_hand() -> None:
    # Lattice of 7 at d1: 12 band links, no spacing or angle cost. With weights 1, 1, 0.5 the
    # value is 12; shaped mode takes links_lost (5) per protected link lost since reset.
    table = table_of(formations.lattice(7))
    potential = potentials(table, band_of(table, D1, ETA), table.robot, D1, ETA)
    shaped = RewardConfig()
    assert formation_value(shaped, potential, np.array([0]))[0] == pytest.approx(12.0)
    assert formation_value(shaped, potential, np.array([2]))[0] == pytest.approx(12.0 - 10.0)
    state = RewardConfig(mode="state")
    assert formation_value(state, potential, np.array([2]))[0] == pytest.approx(12.0)
    # A straight chain of 3: 2 band links less 0.5 (2 pi/3)^2 for the middle robot's angle.
    table = table_of(formations.chain(3))
    potential = potentials(table, band_of(table, D1, ETA), table.robot, D1, ETA)
    want = 2.0 - 0.5 * THIRD_TURN**2
    assert formation_value(shaped, potential, np.array([0]))[0] == pytest.approx(want)


def test_shaped_reward_at_rest_is_zero_and_state_reward_is_the_value() -> None:
    table = table_of(formations.strip(5))
    potential = potentials(table, band_of(table, D1, ETA), table.robot, D1, ETA)
    zeros = np.zeros((1, 5))
    still = np.zeros((1, 5, 2))
    total, _ = compute_rewards(
        RewardConfig(),
        potential_before=potential,
        potential_after=potential,
        protected_lost_per_robot=zeros,
        actions=still,
    )
    np.testing.assert_array_equal(total, 0.0)
    state = RewardConfig(mode="state")
    total, _ = compute_rewards(
        state,
        potential_before=potential,
        potential_after=potential,
        protected_lost_per_robot=zeros,
        actions=still,
    )
    assert total.sum() == pytest.approx(formation_value(state, potential, np.array([0]))[0])


def test_all_zero_weights_give_zero_reward() -> None:
    scene = oracle.continuous_scene(4, 4, 0, 3, 1, 0.6)
    pot_before, pot_after, lost, actions = step_inputs(scene)
    zero = RewardConfig(**{name: 0.0 for name in TERM_NAMES})
    total, terms = compute_rewards(
        zero,
        potential_before=pot_before,
        potential_after=pot_after,
        protected_lost_per_robot=lost.protected_per_robot,
        actions=actions,
    )
    np.testing.assert_array_equal(total, np.zeros((1, 4)))
    assert all(not value.any() for value in terms.values())


# ----------------------------------------------------------------------------------------------
# Env rollouts: the shaped return telescopes
# ----------------------------------------------------------------------------------------------


def rollout(positions, steps: int, seed: int, **config):
    """Random actions from ``positions``; per step the team's reward and its terms' sums."""
    env = swarm_env.parallel_env(positions=positions, **config)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    values = [env.formation_value()]
    potentials_only = [float(env.swarm_state.potential.sum(axis=-1)[0] @ potential_weights(env))]
    rewards, terms = [], {name: [] for name in TERM_NAMES}
    for _ in range(steps):
        actions = {a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents}
        _, reward, _, _, infos = env.step(actions)
        rewards.append(sum(reward.values()))
        for name in TERM_NAMES:
            terms[name].append(sum(info[f"reward/{name}"] for info in infos.values()))
        values.append(env.formation_value())
        potentials_only.append(
            float(env.swarm_state.potential.sum(axis=-1)[0] @ potential_weights(env))
        )
    return (
        env,
        np.array(rewards),
        {k: np.array(v) for k, v in terms.items()},
        values,
        potentials_only,
    )


def potential_weights(env) -> np.ndarray:
    return weights(env.config.reward)[: len(POTENTIAL_TERMS)]


# Steps of 0.1 m, beyond the step rule on purpose: they break protected links quickly.
FAST = {"max_speed": 1.0, "enforce_step_rule": False}


@pytest.mark.parametrize(
    ("start", "team_ratio", "seed"),
    [("lattice", 0.25, 0), ("strip", 0.0, 1), ("chain", 1.0, 2), ("random", 0.6, 3)],
)
def test_shaped_return_telescopes(start: str, team_ratio: float, seed: int) -> None:
    # Fast random moves (0.05 m a step) break protected and NEW links alike.
    if start == "random":
        positions = np.random.default_rng(seed).uniform(0.0, 2.5, size=(8, 2))
    else:
        positions = formations.FORMATIONS[start](7)
    env, rewards, terms, values, phi = rollout(
        positions, 120, seed, **FAST, reward={"team_ratio": team_ratio}
    )
    assert env.metrics()["links_lost"] > 0, "the rollout should lose protected links"
    effort = terms["effort"].sum()
    lost = terms["links_lost"].sum()
    # With the loss inside Phi (formation_value), the return is Phi(final) - Phi(start) + effort.
    assert rewards.sum() == pytest.approx(values[-1] - values[0] + effort, abs=ROLLOUT_ATOL)
    # With the potentials alone, the loss is paid on the way: links_lost per protected link.
    assert rewards.sum() == pytest.approx(phi[-1] - phi[0] + effort + lost, abs=ROLLOUT_ATOL)
    weight = env.config.reward.links_lost
    assert lost == pytest.approx(-weight * env.metrics()["links_lost"], abs=ROLLOUT_ATOL)
    # Step by step too: each step pays the change of the value, plus its effort.
    np.testing.assert_allclose(rewards, np.diff(values) + terms["effort"], atol=ROLLOUT_ATOL)
    np.testing.assert_allclose(rewards, sum(terms.values()), atol=ROLLOUT_ATOL)


def test_shaped_return_telescopes_under_the_connectivity_task() -> None:
    # Under protect="connectivity" the loss charged (in the rewards and in Phi) is the cuts.
    positions = np.random.default_rng(4).uniform(0.0, 2.5, size=(8, 2))
    env, rewards, terms, values, phi = rollout(positions, 120, 4, **FAST, protect="connectivity")
    metrics = env.metrics()
    assert metrics["connectivity_lost"] > 0, "the rollout should cut the network"
    assert metrics["links_lost"] != metrics["connectivity_lost"]
    effort, lost = terms["effort"].sum(), terms["links_lost"].sum()
    assert rewards.sum() == pytest.approx(values[-1] - values[0] + effort, abs=ROLLOUT_ATOL)
    weight = env.config.reward.links_lost
    assert lost == pytest.approx(-weight * metrics["connectivity_lost"], abs=ROLLOUT_ATOL)
    np.testing.assert_allclose(rewards, np.diff(values) + terms["effort"], atol=ROLLOUT_ATOL)


def test_state_reward_pays_the_value_every_step() -> None:
    env, rewards, terms, values, _ = rollout(
        formations.lattice(7), 60, 4, **FAST, reward={"mode": "state"}
    )
    assert env.metrics()["links_lost"] > 0
    events = terms["effort"] + terms["links_lost"]
    np.testing.assert_allclose(rewards, np.array(values[1:]) + events, atol=ROLLOUT_ATOL)


def test_a_formation_at_rest_earns_nothing_when_shaped() -> None:
    env = swarm_env.parallel_env(positions=formations.lattice(7))
    env.reset(seed=0)
    still = {a: np.zeros(2, np.float32) for a in env.agents}
    _, reward, _, _, infos = env.step(still)
    assert all(r == 0.0 for r in reward.values())
    assert env.formation_value() == pytest.approx(12.0)


def test_shaped_return_telescopes_when_a_table_overflows() -> None:
    # K = 1 on a line 0 - 1 m - 1.5 m: robot 1's single slot holds robot 2, so only robot 0
    # holds the protected link 0-1. Robot 0 backs off until it breaks (after 11 steps).
    env = swarm_env.parallel_env(positions=[(0.0, 0.0), (1.0, 0.0), (1.5, 0.0)], max_neighbors=1)
    env.reset(seed=0)
    start = env.formation_value()
    away = {"robot_0": np.array([-1.0, 0.0], np.float32)}
    total = effort = 0.0
    for _ in range(12):
        _, reward, _, _, infos = env.step(away)
        total += sum(reward.values())
        effort += sum(info["reward/effort"] for info in infos.values())
    assert env.metrics()["links_lost"] == 1
    assert total == pytest.approx(env.formation_value() - start + effort, abs=ROLLOUT_ATOL)


def test_angle_potential_is_continuous_when_an_edge_robot_moves_inward() -> None:
    # Robot 2 of a strip sits on the straight lower edge: its widest gap is exactly pi. Moving
    # it inward by a hair must change its angle potential by a hair, not by (2 pi / 3)^2.
    strip = formations.strip(7)
    base = potentials_of(strip)["angle"]
    for shift in (1e-6, -1e-6):
        moved = strip.copy()
        moved[2, 1] += shift
        assert np.abs(potentials_of(moved)["angle"] - base).max() < 1e-4, shift


def test_widest_gap_fades_between_two_thirds_and_one_half_turn() -> None:
    # Three neighbours at 0, a and -a (a in [pi/3, 2 pi/3]): gaps a, a, 2 pi - 2a (the widest).
    for a, weight in ((2 * math.pi / 3, 1.0), (math.pi / 2, 0.0)):
        positions = [(0.0, 0.0), (1.0, 0.0), (math.cos(a), math.sin(a)),
                     (math.cos(a), -math.sin(a))]
        gaps, w = adjacent_gaps(table_of(positions))
        widest = int(np.argmax(gaps[0, 0]))
        assert w[0, 0, widest] == pytest.approx(weight, abs=1e-12)
    a = 7 * math.pi / 12  # widest gap 5 pi / 6: half-way, smoothstep 1/2
    positions = [(0.0, 0.0), (1.0, 0.0), (math.cos(a), math.sin(a)), (math.cos(a), -math.sin(a))]
    gaps, w = adjacent_gaps(table_of(positions))
    assert w[0, 0, int(np.argmax(gaps[0, 0]))] == pytest.approx(0.5, abs=1e-12)
