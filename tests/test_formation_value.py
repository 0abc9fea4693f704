"""The default reward's best formation is the compact lattice G(d1, d2) (issue 8's ranking test).

Canonical formations are built with ``positions=`` at N = 4, 7 and 10; each also squeezed below
the band (to 0.9 d1, just under d1 - eta, and to 0.12 m). ``env.formation_value()`` must rank a
formation with a higher compactness score above one with a lower score, and every squeezed
formation below every spaced one.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import swarm_env
from swarm_env.formations import FORMATIONS
from swarm_env.metrics import max_unit_pairs

D1 = 1.0
SQUEEZES = (0.9, 0.12)
"""Spacings (m) below the band (d1 - eta = 0.92 m): just under it, and the issue's blob."""
SIZES = (4, 7, 10)


def _value_and_metrics(positions: np.ndarray, **config) -> tuple[float, dict]:
    env = swarm_env.parallel_env(positions=positions, **config)
    env.reset(seed=0)
    return env.formation_value(), env.metrics()


def _table(n: int, **config) -> list[tuple[str, float, float, float]]:
    rows = []
    for name, build in FORMATIONS.items():
        for spacing in (D1, *SQUEEZES):
            value, m = _value_and_metrics(build(n, spacing), **config)
            rows.append((name, spacing, value, m["compactness"]))
    return rows


@pytest.mark.parametrize("n", SIZES)
def test_higher_compactness_ranks_higher(n: int) -> None:
    spaced = [r for r in _table(n) if r[1] == D1]
    for (a, _, va, ca), (b, _, vb, cb) in itertools.permutations(spaced, 2):
        if ca > cb:
            assert va > vb, f"N={n}: {a} (compactness {ca:.3f}, value {va:.3f}) should rank " \
                f"above {b} ({cb:.3f}, {vb:.3f})"


@pytest.mark.parametrize("n", SIZES)
def test_every_squeezed_formation_ranks_below_every_spaced_one(n: int) -> None:
    rows = _table(n)
    worst_spaced = min(r for r in rows if r[1] == D1)
    best_squeezed = max((r for r in rows if r[1] != D1), key=lambda r: r[2])
    assert best_squeezed[2] < min(r[2] for r in rows if r[1] == D1), (best_squeezed, worst_spaced)


@pytest.mark.parametrize("n", SIZES)
def test_the_lattice_is_the_best_formation_and_is_compact(n: int) -> None:
    rows = _table(n)
    best = max(rows, key=lambda r: r[2])
    assert best[0] in ("lattice", "strip") and best[1] == D1
    value, m = _value_and_metrics(FORMATIONS["lattice"](n, D1))
    assert m["band_links"] == max_unit_pairs(n)
    assert m["compactness"] == 1.0 and m["in_G"] == 1.0
    assert value == pytest.approx(max(r[2] for r in rows))


@pytest.mark.parametrize("n", SIZES)
def test_the_state_reward_ranks_formations_the_same_way(n: int) -> None:
    shaped = sorted(_table(n), key=lambda r: r[2])
    state = sorted(_table(n, reward={"mode": "state"}), key=lambda r: r[2])
    assert [r[:2] for r in shaped] == [r[:2] for r in state]


def test_the_ranking_holds_under_rotation_and_translation() -> None:
    rng = np.random.default_rng(0)
    for name, build in FORMATIONS.items():
        positions = build(7, D1)
        phi = rng.uniform(-np.pi, np.pi)
        rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        moved = positions @ rot.T + rng.uniform(-5, 5, 2)
        base, _ = _value_and_metrics(positions)
        turned, _ = _value_and_metrics(moved)
        assert turned == pytest.approx(base, abs=1e-9), name
