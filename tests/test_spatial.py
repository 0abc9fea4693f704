"""k-d tree neighbour tables equal the dense ones exactly; large swarms stay linear in memory."""

from __future__ import annotations

import tracemalloc
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_env import core, geometry, kernels, spatial
from swarm_env.config import make_config
from swarm_env.geometry import EMPTY, NeighborTable, neighbor_table
from swarm_env.scenarios import make_scenario
from swarm_env.spatial import neighbor_table_auto, neighbor_table_kdtree

D2 = 1.0
# Grid spacing that puts many pairs at exactly d2 (2 steps) and at equal distances (ties).
GRID_STEP = 0.5
GRID_CELLS = 5


def assert_tables_equal(a: NeighborTable, b: NeighborTable) -> None:
    for f in fields(NeighborTable):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert x.dtype == y.dtype, f.name
        assert x.shape == y.shape, f.name
        assert np.array_equal(x, y), f.name


def both(positions, relay_positions, relay_ranges, d2=D2, k=8) -> NeighborTable:
    positions = np.asarray(positions, float)
    relay_positions = np.asarray(relay_positions, float).reshape(positions.shape[0], -1, 2)
    dense = neighbor_table(positions, relay_positions, np.asarray(relay_ranges, float), d2, k)
    tree = neighbor_table_kdtree(positions, relay_positions, np.asarray(relay_ranges, float), d2, k)
    assert_tables_equal(dense, tree)
    return tree


@st.composite
def configurations(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, int]:
    batch = draw(st.integers(1, 3))
    n = draw(st.integers(1, 30))
    r = draw(st.integers(0, 2))
    k = draw(st.integers(1, 10))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    if draw(st.booleans()):
        positions = rng.integers(0, GRID_CELLS, (batch, n, 2)) * GRID_STEP
    else:
        positions = rng.uniform(0.0, draw(st.floats(0.3, 8.0)), (batch, n, 2))
    relay_positions = rng.uniform(-1.0, 3.0, (batch, r, 2))
    relay_ranges = rng.uniform(0.5, 3.0, r)
    d2 = draw(st.sampled_from([D2, 1.1, 0.7]))
    return positions, relay_positions, relay_ranges, d2, k


@settings(max_examples=300, deadline=None)
@given(configurations())
def test_kdtree_equals_dense_on_random_configurations(config) -> None:
    both(*config[:3], d2=config[3], k=config[4])


def test_single_robot_has_an_empty_table_and_infinite_nearest() -> None:
    table = both([[[0.0, 0.0]]], np.zeros((1, 0, 2)), [])
    assert table.ids.tolist() == [[[EMPTY] * 8]]
    assert table.nearest.tolist() == [[np.inf]]


def test_two_robots_at_exactly_d2_are_linked_and_just_beyond_are_not() -> None:
    table = both([[[0.0, 0.0], [D2, 0.0]]], np.zeros((1, 0, 2)), [], k=2)
    assert table.ids[0].tolist() == [[1, EMPTY], [0, EMPTY]]
    assert table.beta[0, 0, 0] == D2 * D2
    far = np.nextafter(D2, 2.0)
    table = both([[[0.0, 0.0], [far, 0.0]]], np.zeros((1, 0, 2)), [], k=2)
    assert table.degree.tolist() == [[0, 0]]
    # The nearest robot is measured beyond d2 too.
    assert table.nearest.tolist() == [[far, far]]


def test_ties_are_broken_by_node_id_and_overflow_is_counted() -> None:
    # Robot 0 at the centre, four robots at the same distance, one relay at that distance too.
    ring = [[0.0, 0.0], [0.5, 0.0], [0.0, 0.5], [-0.5, 0.0], [0.0, -0.5]]
    table = both([ring], [[[0.0, 0.5]]], [0.5], k=3)
    # Node 5 is the relay: it would be last among equals, so it overflows with robot 4.
    assert table.ids[0, 0].tolist() == [1, 2, 3]
    assert table.n_in_range[0, 0] == 5
    assert table.overflow[0, 0] == 2


def test_relays_out_of_range_and_relays_filling_slots() -> None:
    positions = [[[0.0, 0.0], [0.9, 0.0]]]
    relays = [[[0.0, 0.2], [10.0, 10.0]]]
    table = both(positions, relays, [0.25, 1.0], k=3)
    assert table.ids[0, 0].tolist() == [2, 1, EMPTY]
    assert table.is_relay[0, 0].tolist() == [True, False, False]
    assert table.degree[0].tolist() == [1, 1]


def test_isolated_robots_in_a_large_swarm_get_their_exact_nearest_distance() -> None:
    rng = np.random.default_rng(5)
    # Sparse enough that many robots have no neighbour within d2.
    positions = rng.uniform(0.0, 60.0, (2, 400, 2))
    table = both(positions, np.zeros((2, 0, 2)), [])
    assert (table.degree == 0).sum() > 50


def test_auto_picks_dense_below_the_cross_over_and_the_tree_above(monkeypatch) -> None:
    rng = np.random.default_rng(0)
    calls: list[str] = []
    real_dense, real_tree = spatial.neighbor_table, spatial.neighbor_table_kdtree

    def dense(*args):
        calls.append("dense")
        return real_dense(*args)

    def tree(*args):
        calls.append("tree")
        return real_tree(*args)

    monkeypatch.setattr(spatial, "neighbor_table", dense)
    monkeypatch.setattr(spatial, "neighbor_table_kdtree", tree)
    for batch in (1, 3, 64):
        edge = spatial.kdtree_min_robots(batch)
        none = np.zeros((batch, 0, 2))
        for n in (edge - 1, edge):
            neighbor_table_auto(rng.uniform(0, 10, (batch, n, 2)), none, np.zeros(0), D2, 8)
    assert calls == ["dense", "tree"] * 3


def test_the_cross_over_falls_with_the_batch_size() -> None:
    edges = [spatial.kdtree_min_robots(b) for b in (1, 2, 3, 4, 16, 32, 8192)]
    assert edges == sorted(edges, reverse=True)
    assert edges[0] == spatial.KDTREE_MIN_ROBOTS_BY_BATCH[0][1]


def _peak_step_bytes(n_agents: int) -> int:
    config = make_config(scenario="random_cluster", n_agents=n_agents)
    scenario = make_scenario("random_cluster", n_agents=n_agents, rng=np.random.default_rng(0),
                             d1=config.d1, d2=config.d2)
    spec = core.make_spec(config)
    actions = np.random.default_rng(1).uniform(-1, 1, (1, n_agents, 2))
    # An untraced first step: the compiled path's first call at a size compiles (or loads) its
    # kernel, whose allocations are not the step's.
    state, _ = core.reset(spec, scenario.positions[None], np.zeros((1, 0, 2)))
    core.step(spec, state, actions)
    tracemalloc.start()
    try:
        state, _ = core.reset(spec, scenario.positions[None], np.zeros((1, 0, 2)))
        core.step(spec, state, actions)
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("compiled", [True, False], ids=["kernel", "numpy"])
def test_memory_of_a_step_grows_linearly_in_n(compiled: bool, monkeypatch) -> None:
    monkeypatch.setattr(kernels, "enabled", lambda: compiled)
    # From 2 500 to 10 000 robots: x4 when linear, x16 with any (N, N) array.
    small, large = _peak_step_bytes(2_500), _peak_step_bytes(10_000)
    assert large / small < 5.0, (small, large)
    # An (N, N) float64 array alone would take 800 MB.
    assert large < 10_000 * 10_000 * 8 / 2


@pytest.mark.parametrize("n", [spatial.kdtree_min_robots(1), 500])
def test_pipeline_outputs_do_not_depend_on_the_path(n: int, monkeypatch) -> None:
    config = make_config(scenario="random_cluster", n_agents=n)
    positions = make_scenario("random_cluster", n_agents=n, rng=np.random.default_rng(3),
                              d1=config.d1, d2=config.d2).positions[None]
    spec = core.make_spec(config)
    none = np.zeros((1, 0, 2))
    monkeypatch.setattr(kernels, "enabled", lambda: False)  # the numpy stages pick the path
    _, tree_out = core.reset(spec, positions, none)
    monkeypatch.setattr(core, "neighbor_table_auto", neighbor_table)
    _, dense_out = core.reset(spec, positions, none)
    assert np.array_equal(tree_out.obs, dense_out.obs)
    for name, value in tree_out.metrics.items():
        assert np.array_equal(value, dense_out.metrics[name]), name


def _naive_slot_of(table: NeighborTable, rows: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    batch, n, k = table.ids.shape
    ids = np.concatenate([table.ids.reshape(batch * n, k), np.full((1, k), EMPTY)])
    rows, nodes = np.broadcast_arrays(rows, nodes)
    out = np.zeros(rows.shape, int)
    for index in np.ndindex(rows.shape):
        hit = np.flatnonzero(ids[rows[index]] == nodes[index])
        out[index] = hit[0] + 1 if hit.size else 0
    return out


@settings(max_examples=100, deadline=None)
@given(configurations())
def test_slot_of_paths_agree_with_a_naive_search(config) -> None:
    positions, relay_positions, relay_ranges, d2, k = config
    table = neighbor_table(positions, relay_positions, relay_ranges, d2, k)
    batch, n = positions.shape[:2]
    rng = np.random.default_rng(k)
    rows = rng.integers(0, batch * n + 1, (batch, n, 3, 1))  # B * N is the sentinel row
    nodes = rng.integers(0, n + relay_positions.shape[1], (batch, n, 1, 4))
    want = _naive_slot_of(table, rows, nodes)
    for dense in (True, False):
        assert np.array_equal(geometry.slot_of(table, rows, nodes, dense=dense), want)


@settings(max_examples=60, deadline=None)
@given(configurations())
def test_two_hop_tables_do_not_depend_on_the_slot_lookup_path(config) -> None:
    positions, relay_positions, relay_ranges, d2, k = config
    table = neighbor_table(positions, relay_positions, relay_ranges, d2, k)
    phase = (np.random.default_rng(k).integers(0, 4, table.ids.shape) * table.robot)
    phase = phase.astype(np.int8)
    args = (positions, relay_positions, relay_ranges, table, phase, d2)
    _, dense_hop = geometry.two_hop(*args)
    dense_trip = geometry.central_triplets(positions, table, d2)
    real = geometry.slot_of
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(geometry, "slot_of", lambda *a, **_: real(*a, dense=False))
        _, loop_hop = geometry.two_hop(*args)
        loop_trip = geometry.central_triplets(positions, table, d2)
    for a, b in ((dense_hop, loop_hop), (dense_trip, loop_trip)):
        for f in fields(a):
            assert np.array_equal(getattr(a, f.name), getattr(b, f.name)), f.name
