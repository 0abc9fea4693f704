"""Tests of swarm_env.observations: the named layout, the space and the observation builder.

Field values are compared with the loop oracle's tables; the space is checked at its bounds (a
neighbour exactly at d2, a straight-line triplet with theta = pi).
"""

from __future__ import annotations

import math

import numpy as np
import oracle
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import swarm_env
from swarm_env.config import EnvConfig, make_config
from swarm_env.geometry import central_triplets, neighbor_table, slot_reach, two_hop
from swarm_env.links import CONFINED, DISPERSING, NEW, NONE
from swarm_env.observations import (
    PHASES,
    REACH_FIELD,
    ObservationLayout,
    build_observations,
    one_hot_phase,
)
from swarm_env.spec import make_layout

D2 = 1.1
ORACLE_SETTINGS = settings(max_examples=150, deadline=None)
FLOAT32_ATOL = 1e-6
"""float32 storage of metres and radians of order 1."""
ROTATED_FIELDS = ("nbr_rel_pos", "hop_rel_pos")


def layout_for(scene: oracle.Scene) -> ObservationLayout:
    bound = max([scene.d2, *scene.relay_ranges.tolist()])
    return ObservationLayout(max_neighbors=scene.k, position_bound=bound)


def observe(scene: oracle.Scene, positions=None, relay_positions=None, phase=None):
    pos = scene.positions if positions is None else positions
    rel = scene.relay_positions if relay_positions is None else relay_positions
    table = neighbor_table(pos, rel, scene.relay_ranges, scene.d2, scene.k)
    if phase is None:
        phase = oracle.random_phases(table.robot, scene.rng())
    trip = central_triplets(pos, table, scene.d2)
    _, hop = two_hop(pos, rel, scene.relay_ranges, table, phase, scene.d2)
    return build_observations(layout_for(scene), table, phase, trip, hop), phase


# ----------------------------------------------------------------------------------------------
# Layout
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("k", range(1, 9))
def test_slices_are_contiguous_and_cover_the_vector(k: int) -> None:
    layout = ObservationLayout(max_neighbors=k, position_bound=D2)
    names = [f.name for f in layout.fields]
    assert len(set(names)) == len(names)
    assert list(layout.slices) == names
    stop = 0
    for field in layout.fields:
        sl = layout.slices[field.name]
        assert sl.start == stop and sl.step is None
        assert sl.stop - sl.start == math.prod(field.shape) == field.size
        assert layout.shapes[field.name] == field.shape
        stop = sl.stop
    assert stop == layout.size


def test_field_shapes_for_k_slots() -> None:
    k = 5
    shapes = ObservationLayout(max_neighbors=k, position_bound=D2).shapes
    assert shapes["nbr_rel_pos"] == (k, 2)
    assert shapes["nbr_phase"] == (k, len(PHASES))
    assert shapes["hop_rel_pos"] == (k, k, 2)
    assert shapes["hop_theta"] == (k, k)
    assert shapes["nbr_pair_phase"] == (k, k, len(PHASES))


def test_get_round_trips_every_field() -> None:
    layout = ObservationLayout(max_neighbors=3, position_bound=D2)
    obs = np.arange(2 * 4 * layout.size, dtype=np.float32).reshape(2, 4, layout.size)
    parts = []
    for field in layout.fields:
        value = layout.get(obs, field.name)
        assert value.shape == (2, 4) + field.shape
        parts.append(value.reshape(2, 4, -1))
    np.testing.assert_array_equal(np.concatenate(parts, axis=-1), obs)
    # A single observation (no leading dimensions) works too.
    single = layout.get(obs[1, 2], "hop_theta")
    np.testing.assert_array_equal(single.ravel(), obs[1, 2, layout.slices["hop_theta"]])


def test_get_rejects_bad_input() -> None:
    layout = ObservationLayout(max_neighbors=2, position_bound=D2)
    with pytest.raises(KeyError, match="nbr_rel_posx"):
        layout.get(np.zeros(layout.size), "nbr_rel_posx")
    with pytest.raises(ValueError, match=str(layout.size + 1)):
        layout.get(np.zeros((3, layout.size + 1)), "nbr_valid")


def test_space_bounds_follow_the_fields() -> None:
    layout = ObservationLayout(max_neighbors=4, position_bound=2.5)
    space = layout.space()
    assert space.shape == (layout.size,) and space.dtype == np.float32
    for field in layout.fields:
        sl = layout.slices[field.name]
        np.testing.assert_array_equal(space.low[sl], np.float32(field.low))
        np.testing.assert_array_equal(space.high[sl], np.float32(field.high))
    assert layout.get(space.high, "nbr_rel_pos").max() == np.float32(2.5)
    assert layout.get(space.low, "hop_theta").min() == np.float32(-math.pi)


def test_describe_lists_every_field_with_its_offset() -> None:
    layout = ObservationLayout(max_neighbors=2, position_bound=D2)
    text = layout.describe()
    for field in layout.fields:
        assert f"| `{field.name}` | {field.shape} | {layout.slices[field.name].start} |" in text


def test_one_hot_phase() -> None:
    phase = np.array([NONE, DISPERSING, CONFINED, NEW], np.int8)
    got = one_hot_phase(phase)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert PHASES == (DISPERSING, CONFINED, NEW)


# ----------------------------------------------------------------------------------------------
# Builder
# ----------------------------------------------------------------------------------------------


@given(oracle.scenes())
@ORACLE_SETTINGS
def test_fields_match_oracle(scene: oracle.Scene) -> None:
    obs, phase = observe(scene)
    layout = layout_for(scene)
    assert obs.shape == (scene.batch, scene.n, layout.size) and obs.dtype == np.float32
    table = oracle.neighbour_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    trip = oracle.triplets(scene.positions, table, scene.d2)
    hop = oracle.hop_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, table, phase, scene.d2
    )
    want = oracle.observation_fields(table, phase, trip, hop)
    assert set(want) == set(layout.slices)
    for name, value in want.items():
        np.testing.assert_allclose(
            layout.get(obs, name), value, rtol=0, atol=FLOAT32_ATOL, err_msg=name
        )


@given(oracle.scenes())
@ORACLE_SETTINGS
def test_observations_lie_in_the_space(scene: oracle.Scene) -> None:
    obs, _ = observe(scene)
    space = layout_for(scene).space()
    for b in range(scene.batch):
        for i in range(scene.n):
            assert space.contains(obs[b, i]), (b, i)


def test_observation_at_the_bounds_is_in_the_space() -> None:
    # A straight chain 0 - 1 - 2 with links exactly d2 long: rel positions hit the bound and
    # robot 0 hears of theta_{0,1,2} = pi through robot 1.
    positions = np.array([[[0.0, 0.0], [D2, 0.0], [2 * D2, 0.0]]])
    relays, ranges = np.zeros((1, 0, 2)), np.zeros(0)
    layout = ObservationLayout(max_neighbors=2, position_bound=D2)
    table = neighbor_table(positions, relays, ranges, D2, 2)
    phase = np.where(table.robot, CONFINED, NONE).astype(np.int8)
    trip = central_triplets(positions, table, D2)
    _, hop = two_hop(positions, relays, ranges, table, phase, D2)
    obs = build_observations(layout, table, phase, trip, hop)
    assert layout.get(obs, "nbr_rel_pos")[0, 0, 0, 0] == np.float32(D2)
    assert layout.get(obs, "nbr_rel_pos")[0, 2, 0, 0] == np.float32(-D2)
    theta = layout.get(obs, "hop_theta")[0, 0, 0]
    assert theta[1] == np.float32(math.pi)
    space = layout.space()
    for i in range(3):
        assert space.contains(obs[0, i]), i


def test_relay_neighbour_fields() -> None:
    # Robot 0 with robot 1 at 0.5 m and a relay (node 2, range 3 m) 2 m away: the relay bound
    # governs the position bound, the relay slot has no phase and reports nothing.
    positions = np.array([[[0.0, 0.0], [0.5, 0.0]]])
    relays, ranges = np.array([[[0.0, 2.0]]]), np.array([3.0])
    layout = ObservationLayout(max_neighbors=3, position_bound=3.0)
    table = neighbor_table(positions, relays, ranges, D2, 3)
    phase = np.where(table.robot, DISPERSING, NONE).astype(np.int8)
    trip = central_triplets(positions, table, D2)
    _, hop = two_hop(positions, relays, ranges, table, phase, D2)
    obs = build_observations(layout, table, phase, trip, hop)
    np.testing.assert_array_equal(layout.get(obs, "nbr_valid")[0, 0], [1, 1, 0])
    np.testing.assert_array_equal(layout.get(obs, "nbr_is_relay")[0, 0], [0, 1, 0])
    np.testing.assert_array_equal(
        layout.get(obs, "nbr_phase")[0, 0], [[1, 0, 0], [0, 0, 0], [0, 0, 0]]
    )
    np.testing.assert_allclose(layout.get(obs, "nbr_rel_pos")[0, 0, 1], [0.0, 2.0])
    assert not layout.get(obs, "hop_valid")[0, 0, 1].any()
    # Robot 1 hears through robot 0 of itself and of the relay, which is its own neighbour too.
    np.testing.assert_array_equal(layout.get(obs, "hop_is_self")[0, 1, 0], [1, 0, 0])
    np.testing.assert_array_equal(layout.get(obs, "hop_is_relay")[0, 1, 0], [0, 1, 0])
    np.testing.assert_array_equal(layout.get(obs, "hop_is_my_neighbor")[0, 1, 0], [0, 1, 0])
    assert layout.space().contains(obs[0, 0]) and layout.space().contains(obs[0, 1])


@given(oracle.scenes())
@ORACLE_SETTINGS
def test_phase_fields_are_one_hot(scene: oracle.Scene) -> None:
    obs, _ = observe(scene)
    layout = layout_for(scene)
    table = neighbor_table(
        scene.positions, scene.relay_positions, scene.relay_ranges, scene.d2, scene.k
    )
    np.testing.assert_array_equal(layout.get(obs, "nbr_phase").sum(axis=-1), table.robot)
    for name in ("nbr_pair_phase", "hop_phase", "hop_my_phase"):
        hot = layout.get(obs, name)
        assert set(np.unique(hot)) <= {0.0, 1.0}
        assert hot.sum(axis=-1).max(initial=0.0) <= 1.0


# ----------------------------------------------------------------------------------------------
# Invariances
# ----------------------------------------------------------------------------------------------


@given(oracle.scenes(lattice=True), st.integers(-400, 400), st.integers(-400, 400))
@settings(max_examples=60, deadline=None)
def test_translation_leaves_observations_unchanged(scene: oracle.Scene, mx: int, my: int) -> None:
    shift = np.array([mx, my]) * 0.25  # dyadic: exact
    base, phase = observe(scene)
    moved, _ = observe(scene, scene.positions + shift, scene.relay_positions + shift, phase)
    np.testing.assert_array_equal(moved, base)


@given(oracle.scenes(lattice=False), st.floats(-math.pi, math.pi))
@settings(max_examples=60, deadline=None)
def test_rotation_rotates_only_the_position_fields(scene: oracle.Scene, phi: float) -> None:
    assume(oracle.well_conditioned(scene))
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    layout = layout_for(scene)
    base, phase = observe(scene)
    turned, _ = observe(scene, scene.positions @ rot.T, scene.relay_positions @ rot.T, phase)
    for name in layout.slices:
        want = layout.get(base, name)
        if name in ROTATED_FIELDS:
            want = want @ rot.T.astype(np.float32)
        got = layout.get(turned, name)
        if name == "hop_theta":
            got = (got - want + math.pi) % (2 * math.pi) - math.pi
            want = np.zeros_like(got)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-5, err_msg=name)


@given(oracle.scenes(lattice=False), st.randoms(use_true_random=False))
@settings(max_examples=60, deadline=None)
def test_relabelling_robots_permutes_observations(scene: oracle.Scene, random) -> None:
    """Observations carry no ids: robot perm[i] of the relabelled swarm sees what i saw."""
    assume(oracle.well_conditioned(scene))
    perm = np.array(random.sample(range(scene.n), scene.n))
    positions = np.empty_like(scene.positions)
    positions[:, perm] = scene.positions
    base, phase = observe(scene)
    new_phase = np.empty_like(phase)
    new_phase[:, perm] = phase
    relabelled, _ = observe(scene, positions=positions, phase=new_phase)
    np.testing.assert_array_equal(relabelled[:, perm], base)


# ----------------------------------------------------------------------------------------------
# Per-robot reach (EnvConfig.d2_spread)
# ----------------------------------------------------------------------------------------------


def test_default_layouts_have_no_reach_field_and_keep_their_size() -> None:
    for kind, size in (("two_hop", 1144), ("local", 96)):
        layout = make_layout(make_config(observation=kind), np.zeros(0))
        assert REACH_FIELD not in layout.slices
        assert layout.size == size
        spread = make_layout(make_config(observation=kind, d2_spread=0.1), np.zeros(0))
        # The field is laid out last: every other field keeps its offset.
        assert list(spread.slices)[-1] == REACH_FIELD
        assert spread.size == size + EnvConfig().max_neighbors
        for name, sl in layout.slices.items():
            assert spread.slices[name] == sl


def test_reach_is_the_weaker_radius_for_robots_and_the_range_for_relays() -> None:
    # Robots 0 (r = 1.15), 1 (r = 1.05) and 2 (r = 1.2) in a row 0.9 m apart; a relay of range
    # 5 m at (0, 1). Link 0-2 (1.8 m) is out of reach.
    positions = np.array([[[0.0, 0.0], [0.9, 0.0], [1.8, 0.0]]])
    relays = np.array([[[0.0, 1.0]]])
    ranges = np.array([5.0])
    radii = np.array([[1.15, 1.05, 1.2]])
    table = neighbor_table(positions, relays, ranges, radii, 4)
    reach = slot_reach(table.ids, table.valid, radii, ranges)
    by_node = [dict(zip(table.ids[0, i][table.valid[0, i]].tolist(),
                        reach[0, i][table.valid[0, i]].tolist(), strict=True)) for i in range(3)]
    assert by_node[0] == pytest.approx({1: 1.05, 3: 5.0})
    assert by_node[1] == pytest.approx({0: 1.05, 2: 1.05, 3: 5.0})
    assert by_node[2] == pytest.approx({1: 1.05, 3: 5.0})
    assert (reach[~table.valid] == 0).all()
    # A shared radius gives d2 in every robot slot.
    assert slot_reach(table.ids, table.valid, 1.1, ranges)[0, 1, :2] == pytest.approx([1.1, 1.1])
    # The builder writes it into the field, and refuses a layout/reach mismatch.
    phase = oracle.random_phases(table.robot, np.random.default_rng(0))
    trip = central_triplets(positions, table, radii)
    _, hop = two_hop(positions, relays, ranges, table, phase, radii)
    layout = ObservationLayout(max_neighbors=4, position_bound=5.0, per_robot_reach=True)
    obs = build_observations(layout, table, phase, trip, hop, reach=reach)
    assert np.array_equal(layout.get(obs, REACH_FIELD), reach.astype(np.float32))
    with pytest.raises(ValueError, match="nbr_reach"):
        build_observations(layout, table, phase, trip, hop)
    with pytest.raises(ValueError, match="per_robot_reach"):
        build_observations(ObservationLayout(4, 5.0), table, phase, trip, hop, reach=reach)


def test_env_reports_each_pairs_reach() -> None:
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=7, d2_spread=0.1)
    obs, _ = env.reset(seed=5)
    radii = env.swarm_state.radii[0]
    ids = env.swarm_state.link_ids[0]
    for i, agent in enumerate(env.agents):
        reach = env.layout.get(obs[agent], REACH_FIELD)
        for s, j in enumerate(ids[i]):
            want = min(radii[i], radii[j]) if j >= 0 else 0.0
            assert reach[s] == pytest.approx(want, abs=FLOAT32_ATOL)
        assert env.observation_space(agent).contains(obs[agent])
