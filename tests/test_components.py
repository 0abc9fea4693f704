"""Tests of the fast paths of swarm_env.components and swarm_env.metrics.connectivity.

A single env's step solves a network of a few nodes, where numpy's fixed cost per call is most
of the work, so the step takes shortcuts: a union-find over Python lists for small tables, counts
over lists for few labels, and, when no copy's tables changed, the previous step's labels without
the per-copy check. Each shortcut is checked here against the whole-array path it replaces (the
one the hand cases of tests/test_graph.py and tests/test_metrics.py pin down), on random graphs
and random walks with failures, relays and overflowing tables.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from swarm_env import components, metrics
from swarm_env.geometry import EMPTY, neighbor_table

D2 = 1.1
"""The env's default sensing radius (m)."""
RANDOM_GRAPHS = 300
WALKS = 40
WALK_STEPS = 30


@contextmanager
def _array_paths() -> Iterator[None]:
    """Every shortcut off: the whole-array solver and counts, the per-copy check each step."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(components, "SMALL_SLOTS", -1)
        patch.setattr(components, "SMALL_LABELS", -1)
        patch.setattr(metrics, "_unchanged", lambda *args: False)
        yield


def _random_graph(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    """Neighbour slots, working robots, relay links and extra edges of a few random copies."""
    batch, n, k, r = (int(rng.integers(lo, hi)) for lo, hi in ((1, 5), (1, 9), (1, 7), (0, 4)))
    m = n + r
    valid = rng.random((batch, n, k)) < 0.4
    ids = np.where(valid, rng.integers(0, m, (batch, n, k)), EMPTY)
    working = rng.random((batch, n)) < 0.8
    upper = np.triu(rng.random((batch, r, r)) < 0.4, 1)
    relay_linked = upper | upper.transpose(0, 2, 1)
    extra = None
    if rng.random() < 0.5:
        rows = int(rng.integers(0, 6))
        extra = np.column_stack(
            [rng.integers(0, batch, rows), rng.integers(0, m, rows), rng.integers(0, m, rows)]
        )
    return ids, valid, working, relay_linked, extra


def test_the_small_solver_gives_the_array_solvers_labels() -> None:
    rng = np.random.default_rng(0)
    for _ in range(RANDOM_GRAPHS):
        graph = _random_graph(rng)
        assert graph[0].size <= components.SMALL_SLOTS
        small = components.batch_component_labels(*graph)
        with _array_paths():
            whole = components.batch_component_labels(*graph)
        assert small.dtype == whole.dtype == np.int64
        np.testing.assert_array_equal(small, whole)


def test_the_small_solver_names_an_id_out_of_range_as_the_array_solver_does() -> None:
    ids = np.array([[[1, EMPTY], [7, 0]]])
    args = (ids, ids >= 0, np.ones((1, 2), bool), np.zeros((1, 0, 0), bool))
    with pytest.raises(ValueError) as small:
        components.batch_component_labels(*args)
    with _array_paths(), pytest.raises(ValueError) as whole:
        components.batch_component_labels(*args)
    assert str(small.value) == str(whole.value)
    assert "[0, 2)" in str(small.value) and "[1, 7, 0]" in str(small.value)


def test_the_small_counts_are_the_array_counts() -> None:
    rng = np.random.default_rng(1)
    for _ in range(RANDOM_GRAPHS):
        graph = _random_graph(rng)
        labels = components.batch_component_labels(*graph)
        n = graph[0].shape[1]
        got = (components.component_count(labels), components.relays_reachable(labels, n))
        with _array_paths():
            want = (components.component_count(labels), components.relays_reachable(labels, n))
        for mine, ref in zip(got, want, strict=True):
            assert mine.dtype == ref.dtype and mine.shape == ref.shape
            np.testing.assert_array_equal(mine, ref)
    empty = np.zeros((0, 3), np.int64)
    assert components.component_count(empty).shape == (0,)
    assert components.relays_reachable(empty, 2).shape == (0,)


def _walk(rng: np.random.Generator) -> Iterator[tuple[np.ndarray, ...]]:
    """Steps of a random walk of a few copies: (positions, relays, ranges, radius, alive, k)."""
    batch, n, r = int(rng.integers(1, 4)), int(rng.integers(2, 8)), int(rng.integers(0, 3))
    k = int(rng.choice([2, 3, 8]))  # two or three slots overflow in a crowd
    positions = rng.uniform(0.0, 0.9 * np.sqrt(n), (batch, n, 2))
    relays = rng.uniform(-1.0, 3.0, (batch, r, 2))
    ranges = rng.uniform(1.0, 2.5, r)
    radius = rng.uniform(0.9, 1.3, (batch, n)) if rng.random() < 0.3 else D2
    alive = np.ones((batch, n), bool)
    for _ in range(WALK_STEPS):
        # Most steps nudge the robots too little to change a table; some move one robot far.
        positions = positions + rng.normal(0.0, 0.002, positions.shape)
        if rng.random() < 0.15:
            positions[rng.integers(batch), rng.integers(n)] += rng.normal(0.0, 0.5, 2)
        if rng.random() < 0.05:
            alive = alive & (rng.random((batch, n)) > 0.2)
        yield positions, relays, ranges, radius, alive.copy(), k


def test_connectivity_with_its_shortcuts_is_the_array_path_step_by_step() -> None:
    rng = np.random.default_rng(2)
    shortcuts = 0
    real_unchanged = metrics._unchanged

    def counting(*args: object) -> bool:
        nonlocal shortcuts
        taken = real_unchanged(*args)
        shortcuts += taken
        return taken

    for _ in range(WALKS):
        fast_prev = slow_prev = None
        for positions, relays, ranges, radius, alive, k in _walk(rng):
            table = neighbor_table(positions, relays, ranges, radius, k)
            with pytest.MonkeyPatch.context() as patch:
                patch.setattr(metrics, "_unchanged", counting)
                fast = metrics.connectivity(
                    table, positions, relays, ranges, radius, alive, *(fast_prev or ())
                )
            with _array_paths():
                slow = metrics.connectivity(
                    table, positions, relays, ranges, radius, alive, *(slow_prev or ())
                )
            for name in ("labels", "components", "relays_reachable", "cut"):
                mine, ref = getattr(fast, name), getattr(slow, name)
                assert mine.dtype == ref.dtype, name
                np.testing.assert_array_equal(mine, ref, err_msg=name)
            fast_prev = (fast.labels, table.ids, alive)
            slow_prev = (slow.labels, table.ids, alive)
    # The walks exercise the shortcut and the solve alike.
    assert 0.3 * WALKS * WALK_STEPS < shortcuts < WALKS * WALK_STEPS - WALKS


def test_an_unchanged_step_returns_the_previous_labels_themselves() -> None:
    positions = np.array([[[0.0, 0.0], [1.0, 0.0], [5.0, 5.0]]])
    # Robots 0-1 with relay 3 between them; robot 2 and relay 4 each alone: three components.
    relays, ranges = np.array([[[0.5, 0.5], [9.0, 9.0]]]), np.array([1.0, 1.0])
    alive = np.ones((1, 3), bool)
    table = neighbor_table(positions, relays, ranges, D2, 8)
    first = metrics.connectivity(table, positions, relays, ranges, D2, alive)
    again = metrics.connectivity(
        table, positions, relays, ranges, D2, alive.copy(), first.labels, table.ids.copy(), alive
    )
    assert again.labels is first.labels
    assert (again.components[0], again.relays_reachable[0], again.cut[0]) == (3, 0.5, 0)
    # A robot that fails is a change, even with the same tables.
    failed = np.array([[True, False, True]])
    after = metrics.connectivity(
        table, positions, relays, ranges, D2, failed, first.labels, table.ids, alive
    )
    np.testing.assert_array_equal(after.labels, [[0, components.NOT_IN_NETWORK, 2, 0, 4]])
    assert after.cut[0] == 0
