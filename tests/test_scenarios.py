"""Tests of swarm_env.scenarios: the paper's cases (Tables 1 and 2) and the generators.

Oracles are naive double loops over pairs written here from the link rule of docs/architecture.md,
independent of the module's code. For N in the thousands a cKDTree replaces the double loop.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from swarm_env import scenarios
from swarm_env.scenarios import (
    BASE_RANGE,
    CHAIN_MIN_HALF_BEND,
    CLUSTER_GROWTH_MAX_AGENTS,
    MIN_SEPARATION_FRACTION,
    OPERATOR_RANGE,
    SCENARIO_NAMES,
    STAR_MAX_ANGLE_DEVIATION,
    STAR_MIN_ANGLE_GAP,
    Relay,
    Scenario,
    custom_scenario,
    make_scenario,
)

D1 = 1.0
"""The config's default dispersion radius (m)."""
D2 = 1.1
"""The config's default sensing radius (m)."""
SEED = 12345

# Table 1, "Number of neighbours (including BS and HO)": per agent (robots, relays), then the
# totals of BS and HO.
TABLE_1_COUNTS = {
    "paper_case_1": ([(1, 1), (2, 0), (2, 1), (1, 0)], [1, 1]),
    "paper_case_2": ([(1, 1), (2, 0), (2, 1), (1, 0)], [2, 0]),
}
PAPER_POSITIONS = {
    "paper_case_1": [(1.2, 0.8), (1.3, 1.4), (0.78, 1.91), (1.0, 2.7)],
    "paper_case_2": [(0.4, 1.5), (1.5, 1.2), (0.5, 1.5), (1.6, 1.3)],
    "paper_case_3": [(0.0, 0.35), (0.4, 0.9), (0.2, 1.7)],
    "paper_case_4": [(0.1, 2.1), (0.3, 0.9), (0.6, 1.4), (1.2, 1.8)],
    "paper_case_5": [(1.1, 1.4), (1.35, 1.5), (1.25, 1.5)],
}


def _rng(seed: int = SEED) -> np.random.Generator:
    return np.random.default_rng(seed)


def _make(name: str, n: int | None = None, seed: int = SEED, d1: float = D1, d2: float = D2):
    return make_scenario(name, n_agents=n, rng=_rng(seed), d1=d1, d2=d2)


def _dist(p, q) -> float:
    return math.hypot(p[0] - q[0], p[1] - q[1])


def _neighbor_counts(positions, relays, d2):
    """Per robot (robot neighbours, relay neighbours); per relay, all its neighbours."""
    n = len(positions)
    robots = []
    for i in range(n):
        n_robots = sum(1 for j in range(n) if j != i and _dist(positions[i], positions[j]) <= d2)
        n_relays = sum(1 for r in relays if _dist(positions[i], r.position) <= r.range)
        robots.append((n_robots, n_relays))
    per_relay = []
    for a in relays:
        count = sum(1 for i in range(n) if _dist(positions[i], a.position) <= a.range)
        count += sum(
            1
            for b in relays
            if b is not a and _dist(a.position, b.position) <= max(a.range, b.range)
        )
        per_relay.append(count)
    return robots, per_relay


def _edges(positions, d2) -> set[tuple[int, int]]:
    n = len(positions)
    return {
        (i, j) for i in range(n) for j in range(i + 1, n) if _dist(positions[i], positions[j]) <= d2
    }


def _in_feasible_set(positions, d1, d2) -> bool:
    """The paper's I(d1): 0 < beta_ij <= d1^2 for every d2-neighbour pair."""
    return all(0.0 < _dist(positions[i], positions[j]) <= d1 for i, j in _edges(positions, d2))


def _connected(n: int, edges: set[tuple[int, int]]) -> bool:
    adjacency = {i: [] for i in range(n)}
    for i, j in edges:
        adjacency[i].append(j)
        adjacency[j].append(i)
    seen, queue = {0}, deque([0])
    while queue:
        for j in adjacency[queue.popleft()]:
            if j not in seen:
                seen.add(j)
                queue.append(j)
    return len(seen) == n


def _angle(center, a, b) -> float:
    """Unsigned angle at ``center`` between the rays to ``a`` and ``b`` (rad)."""
    u = (a[0] - center[0], a[1] - center[1])
    v = (b[0] - center[0], b[1] - center[1])
    return abs(math.atan2(u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1]))


# ---------------------------------------------------------------------------------------------
# Paper cases.


@pytest.mark.parametrize("name", sorted(PAPER_POSITIONS))
def test_paper_positions_are_the_tables(name):
    scenario = _make(name)
    assert scenario.name == name
    assert scenario.positions.dtype == np.float64
    np.testing.assert_array_equal(scenario.positions, np.array(PAPER_POSITIONS[name]))


@pytest.mark.parametrize("name", ["paper_case_1", "paper_case_2"])
def test_cases_1_and_2_have_base_and_operator(name):
    base, operator = _make(name).relays
    assert (base.name, base.position, base.range) == ("base", (-4.0, 1.5), BASE_RANGE)
    assert (operator.name, operator.position, operator.range) == (
        "operator",
        (2.4, -0.4),
        OPERATOR_RANGE,
    )


@pytest.mark.parametrize("name", ["paper_case_3", "paper_case_4", "paper_case_5"])
def test_cases_3_to_5_have_no_relays(name):
    assert _make(name).relays == ()


@pytest.mark.parametrize("name", sorted(TABLE_1_COUNTS))
def test_table_1_neighbor_counts_exact(name):
    scenario = _make(name)
    robots, relays = _neighbor_counts(scenario.positions.tolist(), scenario.relays, D2)
    assert (robots, relays) == TABLE_1_COUNTS[name]


def _counts_hold(d2: float, base_range: float = BASE_RANGE, operator_range: float = OPERATOR_RANGE):
    """Whether both cases' Table 1 counts hold with these radii."""
    for name, expected in TABLE_1_COUNTS.items():
        scenario = _make(name)
        base, operator = scenario.relays
        relays = (
            dataclasses.replace(base, range=base_range),
            dataclasses.replace(operator, range=operator_range),
        )
        if _neighbor_counts(scenario.positions.tolist(), relays, d2) != expected:
            return False
    return True


def test_table_1_pins_d2_to_case_2_interval():
    case_2 = PAPER_POSITIONS["paper_case_2"]
    low = _dist(case_2[1], case_2[2])  # agents 2-3: must be linked
    high = _dist(case_2[2], case_2[3])  # agents 3-4: must not be
    assert low == pytest.approx(1.044, abs=5e-4) and high == pytest.approx(1.118, abs=5e-4)
    assert low <= D2 < high
    assert _counts_hold(low) and _counts_hold(np.nextafter(high, 0.0))
    assert not _counts_hold(np.nextafter(low, 0.0))
    assert not _counts_hold(high)


def test_table_1_pins_the_relay_ranges():
    case_1, case_2 = PAPER_POSITIONS["paper_case_1"], PAPER_POSITIONS["paper_case_2"]
    base, operator = (-4.0, 1.5), (2.4, -0.4)
    base_low, base_high = _dist(base, case_1[2]), _dist(base, case_1[3])
    op_low, op_high = _dist(operator, case_1[0]), _dist(operator, case_2[1])
    assert (base_low, base_high) == (pytest.approx(4.798, abs=5e-4), pytest.approx(5.142, abs=5e-4))
    assert (op_low, op_high) == (pytest.approx(1.697, abs=5e-4), pytest.approx(1.836, abs=5e-4))
    assert base_low <= BASE_RANGE < base_high
    assert op_low <= OPERATOR_RANGE < op_high
    for good in (base_low, np.nextafter(base_high, 0.0)):
        assert _counts_hold(D2, base_range=good)
    for bad in (np.nextafter(base_low, 0.0), base_high):
        assert not _counts_hold(D2, base_range=bad)
    for good in (op_low, np.nextafter(op_high, 0.0)):
        assert _counts_hold(D2, operator_range=good)
    for bad in (np.nextafter(op_low, 0.0), op_high):
        assert not _counts_hold(D2, operator_range=bad)


def test_case_1_starts_in_feasible_set_case_2_does_not():
    assert _in_feasible_set(_make("paper_case_1").positions.tolist(), D1, D2)
    case_2 = _make("paper_case_2").positions.tolist()
    assert not _in_feasible_set(case_2, D1, D2)
    offending = [(i, j) for i, j in _edges(case_2, D2) if _dist(case_2[i], case_2[j]) > D1]
    assert offending == [(1, 2)]
    assert _dist(case_2[1], case_2[2]) == pytest.approx(1.044, abs=5e-4)


def test_case_3_is_a_chain_in_i_double_prime():
    positions = _make("paper_case_3").positions.tolist()
    assert _edges(positions, D2) == {(0, 1), (1, 2)}
    assert _in_feasible_set(positions, D1, D2)
    for i in range(2):
        assert D2 / 2 < _dist(positions[i], positions[i + 1]) <= D1


def test_case_4_is_a_star_centred_on_agent_3():
    positions = _make("paper_case_4").positions.tolist()
    assert _edges(positions, D2) == {(0, 2), (1, 2), (2, 3)}


def test_case_5_is_a_complete_triplet():
    assert _edges(_make("paper_case_5").positions.tolist(), D2) == {(0, 1), (0, 2), (1, 2)}


@pytest.mark.parametrize("name", sorted(PAPER_POSITIONS))
def test_paper_case_accepts_none_or_its_own_n(name):
    n = len(PAPER_POSITIONS[name])
    assert _make(name, n).n_agents == n
    with pytest.raises(ValueError, match=rf"{name}.*exactly {n} robots.*n_agents={n + 1}"):
        _make(name, n + 1)


def test_paper_case_builder_equals_make_scenario_and_names_unknown_cases():
    for name in PAPER_POSITIONS:
        built = scenarios.paper_case(name)
        made = _make(name)
        np.testing.assert_array_equal(built.positions, made.positions)
        assert built.relays == made.relays
    with pytest.raises(ValueError, match="unknown paper case 'paper_case_9'.*paper_case_1"):
        scenarios.paper_case("paper_case_9")


# ---------------------------------------------------------------------------------------------
# make_scenario validation.


def test_scenario_names():
    assert SCENARIO_NAMES == (
        "paper_case_1",
        "paper_case_2",
        "paper_case_3",
        "paper_case_4",
        "paper_case_5",
        "random_cluster",
        "chain",
        "star",
    )


def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="unknown scenario 'ring'") as info:
        _make("ring")
    for name in SCENARIO_NAMES:
        assert name in str(info.value)


@pytest.mark.parametrize("name", ["random_cluster", "chain", "star", "paper_case_1"])
@pytest.mark.parametrize("n", [0, -3])
def test_n_below_one_rejected(name, n):
    with pytest.raises(ValueError, match=rf"n_agents must be >= 1, got n_agents={n}"):
        _make(name, n)


def test_bad_argument_types_rejected():
    with pytest.raises(TypeError, match="n_agents"):
        _make("chain", True)
    with pytest.raises(TypeError, match="n_agents"):
        _make("chain", 4.0)
    with pytest.raises(TypeError, match="rng"):
        make_scenario("chain", n_agents=4, rng=np.random.RandomState(0), d1=D1, d2=D2)


@pytest.mark.parametrize(
    ("d1", "d2", "message"),
    [(0.0, D2, "d1"), (D1, math.nan, "d2"), (1.2, 1.1, "d1 <= d2"), (-1.0, D2, "d1")],
)
def test_bad_radii_rejected(d1, d2, message):
    with pytest.raises(ValueError, match=message):
        _make("random_cluster", d1=d1, d2=d2)


@pytest.mark.parametrize(("name", "n"), [("random_cluster", 7), ("chain", 4), ("star", 4)])
def test_generator_default_sizes(name, n):
    scenario = _make(name)
    assert scenario.name == name
    assert scenario.n_agents == n
    assert scenario.relays == ()


def test_generators_leave_global_random_state_alone():
    # The legacy global state is exactly what must stay untouched.
    before = np.random.get_state()  # noqa: NPY002
    for name in ("random_cluster", "chain", "star"):
        _make(name, 12)
    after = np.random.get_state()  # noqa: NPY002
    assert before[0] == after[0] and np.array_equal(before[1], after[1]) and before[2:] == after[2:]


# ---------------------------------------------------------------------------------------------
# Generators: feasibility.


def _check_cluster(positions: list[list[float]], d1: float, d2: float) -> None:
    n = len(positions)
    min_sep = MIN_SEPARATION_FRACTION * d1
    for i in range(n):
        for j in range(i + 1, n):
            d = _dist(positions[i], positions[j])
            assert d >= min_sep, (i, j, d)
            assert not d1 < d <= d2, (i, j, d)
    assert _connected(n, _edges(positions, d2))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 60),
    ratio=st.sampled_from([1.0, 1.05, 1.1, 1.3, 1.6]),
)
def test_random_cluster_feasible(seed, n, ratio):
    scenario = _make("random_cluster", n, seed, d2=ratio * D1)
    assert scenario.positions.shape == (n, 2)
    _check_cluster(scenario.positions.tolist(), D1, ratio * D1)
    np.testing.assert_allclose(scenario.positions.mean(axis=0), 0.0, atol=1e-9)


@pytest.mark.parametrize("n", [CLUSTER_GROWTH_MAX_AGENTS, 10_000])
def test_random_cluster_large_feasible(n):
    """Both code paths (growth up to the threshold, lattice above), checked with a k-d tree."""
    positions = _make("random_cluster", n).positions
    tree = cKDTree(positions)
    pairs = tree.query_pairs(D2, output_type="ndarray")
    lengths = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
    assert lengths.max() <= D1
    assert not tree.query_pairs(MIN_SEPARATION_FRACTION * D1 * (1 - 1e-12))
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    assert connected_components(graph, directed=False)[0] == 1


def test_random_cluster_wide_band_falls_back_to_feasible_lattice():
    # At d2 = 1.7 d1 growth dead-ends on most seeds, so this exercises the lattice fallback.
    for seed in range(5):
        scenario = _make("random_cluster", 30, seed, d2=1.7 * D1)
        _check_cluster(scenario.positions.tolist(), D1, 1.7 * D1)


def test_random_cluster_lattice_needs_d2_below_sqrt3_d1():
    with pytest.raises(ValueError, match=r"sqrt\(3\)"):
        _make("random_cluster", CLUSTER_GROWTH_MAX_AGENTS + 1, d2=1.8 * D1)


def _check_chain(positions: list[list[float]], d1: float, d2: float) -> None:
    n = len(positions)
    assert _edges(positions, d2) == {(i, i + 1) for i in range(n - 1)}
    for i in range(n - 1):
        assert d2 / 2 < _dist(positions[i], positions[i + 1]) <= d1
    for i in range(1, n - 1):
        angle = _angle(positions[i], positions[i - 1], positions[i + 1])
        assert angle <= math.pi - 2 * CHAIN_MIN_HALF_BEND + 1e-12


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 60), d2=st.sampled_from([1.0, 1.1, 1.5]))
def test_chain_structure(seed, n, d2):
    scenario = _make("chain", n, seed, d2=d2)
    assert scenario.positions.shape == (n, 2)
    _check_chain(scenario.positions.tolist(), D1, d2)


def test_chain_rejects_d2_close_to_twice_d1():
    with pytest.raises(ValueError, match="chain needs d2 <"):
        _make("chain", d2=1.99 * D1)


def _star_arms(n: int) -> list[list[int]]:
    """Robot indices of each arm, tip first, as documented in scenarios.star."""
    extra = n - 4
    sizes = [extra // 3 + (arm < extra % 3) for arm in range(3)]
    arms, nxt = [], 4
    for arm, size in enumerate(sizes):
        arms.append([1 + arm, *range(nxt, nxt + size)])
        nxt += size
    return arms


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(4, 40))
def test_star_structure(seed, n):
    positions = _make("star", n, seed).positions.tolist()
    assert positions[0] == [0.0, 0.0]
    arms = _star_arms(n)
    expected = set()
    for arm in arms:
        path = [0, *arm]
        expected |= {tuple(sorted(pair)) for pair in zip(path[:-1], path[1:], strict=True)}
    edges = _edges(positions, D2)
    assert edges == expected
    for i, j in edges:  # E(d1): every link exactly d1
        assert _dist(positions[i], positions[j]) == pytest.approx(D1, rel=1e-12)
    for arm in arms:  # Assumption 2.1 along each arm
        path = [0, *arm]
        for k in range(1, len(path) - 1):
            angle = _angle(positions[path[k]], positions[path[k - 1]], positions[path[k + 1]])
            assert angle < math.pi - CHAIN_MIN_HALF_BEND + 1e-12


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_star_central_angles_unequal_near_120(seed):
    positions = _make("star", 4, seed).positions
    headings = np.sort(np.arctan2(positions[1:, 1], positions[1:, 0]))
    angles = np.diff(np.append(headings, headings[0] + 2 * math.pi))
    assert angles.sum() == pytest.approx(2 * math.pi)
    assert np.all(np.abs(angles - 2 * math.pi / 3) <= STAR_MAX_ANGLE_DEVIATION + 1e-12)
    gaps = [abs(angles[a] - angles[b]) for a in range(3) for b in range(a + 1, 3)]
    assert min(gaps) >= STAR_MIN_ANGLE_GAP - 1e-12


@pytest.mark.parametrize("n", [1, 2, 3])
def test_star_needs_four_robots(n):
    with pytest.raises(ValueError, match=f"star needs n_agents >= 4, got n_agents={n}"):
        _make("star", n)


def test_star_rejects_d2_where_arms_see_each_other():
    with pytest.raises(ValueError, match="star needs d2 <"):
        _make("star", d2=scenarios.star_max_d2(D1))


# ---------------------------------------------------------------------------------------------
# Generators: determinism.


@pytest.mark.parametrize(("name", "n"), [("random_cluster", 30), ("chain", 9), ("star", 10)])
def test_generators_deterministic(name, n):
    first, again, other = _make(name, n, 7), _make(name, n, 7), _make(name, n, 8)
    np.testing.assert_array_equal(first.positions, again.positions)
    assert not np.allclose(first.positions, other.positions)


def test_lattice_path_deterministic():
    n = CLUSTER_GROWTH_MAX_AGENTS + 1
    first, again, other = (_make("random_cluster", n, s).positions for s in (3, 3, 4))
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)


# ---------------------------------------------------------------------------------------------
# Custom scenarios and value types.


def test_custom_scenario_copies_and_freezes():
    points = np.array([[0.0, 0.0], [0.5, 0.0]])
    relay = Relay("base", (3.0, 0.0), BASE_RANGE)
    scenario = custom_scenario(points, [relay])
    assert scenario.name == "custom"
    assert scenario.relays == (relay,)
    points[0, 0] = 9.0
    assert scenario.positions[0, 0] == 0.0
    with pytest.raises(ValueError):
        scenario.positions[0, 0] = 1.0
    assert custom_scenario([[1, 2]]).positions.dtype == np.float64


@pytest.mark.parametrize(
    "bad", [[1.0, 2.0], np.zeros((2, 3)), np.zeros((0, 2)), [[1.0], [2.0, 3.0]]]
)
def test_custom_scenario_bad_shape(bad):
    with pytest.raises(ValueError, match=r"positions must (have shape|be an)"):
        custom_scenario(bad)


def test_custom_scenario_non_finite_names_robots():
    with pytest.raises(ValueError, match=r"positions must be finite; robots \[1, 3\]"):
        custom_scenario([[0, 0], [np.nan, 1], [2, 2], [3, np.inf]])


def test_custom_scenario_coincident_names_pairs():
    with pytest.raises(ValueError, match=r"positions must not contain coincident.*\(0, 2\)"):
        custom_scenario([[1.0, 1.0], [0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match=r"\(1, 3\).*\(2, 4\)|\(2, 4\).*\(1, 3\)"):
        custom_scenario([[0, 0], [5, 5], [6, 6], [5, 5], [6, 6]])


def test_custom_scenario_rejects_non_relay():
    with pytest.raises(TypeError, match=r"relays\[0\] must be a Relay"):
        custom_scenario([[0.0, 0.0]], [((1.0, 1.0), 2.0)])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"range": 0.0}, "range must be a finite distance > 0"),
        ({"range": math.inf}, "range must be a finite distance > 0"),
        ({"position": (math.nan, 0.0)}, "position must be finite"),
        ({"position": (1.0,)}, r"position must be a pair"),
        ({"name": ""}, "name must be a non-empty string"),
    ],
)
def test_relay_validation(kwargs, message):
    fields = {"name": "base", "position": (0.0, 0.0), "range": 1.0} | kwargs
    with pytest.raises(ValueError, match=message):
        Relay(**fields)


def test_scenario_is_frozen():
    scenario = Scenario("x", np.zeros((1, 2)))
    with pytest.raises(dataclasses.FrozenInstanceError):
        scenario.name = "y"
