"""Scenarios by name: the paper's cases and the generators behind one :func:`make_scenario`."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from swarm_env.scenarios.generators import (
    DEFAULT_CHAIN_AGENTS,
    DEFAULT_CLUSTER_AGENTS,
    DEFAULT_STAR_AGENTS,
    chain,
    random_cluster,
    random_clusters,
    star,
)
from swarm_env.scenarios.paper import PAPER_CASE_NAMES, paper_case
from swarm_env.scenarios.types import Relay, Scenario, check_n_agents, check_radii, check_rng

_Generator = Callable[..., Scenario]
_GENERATORS: dict[str, tuple[_Generator, int]] = {
    "random_cluster": (random_cluster, DEFAULT_CLUSTER_AGENTS),
    "chain": (chain, DEFAULT_CHAIN_AGENTS),
    "star": (star, DEFAULT_STAR_AGENTS),
}
SCENARIO_NAMES: tuple[str, ...] = (*PAPER_CASE_NAMES, *_GENERATORS)
"""Valid names for :func:`make_scenario`."""


def make_scenario(
    name: str,
    *,
    n_agents: int | None,
    rng: np.random.Generator,
    d1: float,
    d2: float,
) -> Scenario:
    """Build the named scenario.

    Args:
        name: one of :data:`SCENARIO_NAMES`.
        n_agents: N, or ``None`` for the scenario's default. Paper cases fix N and accept only
            ``None`` or their own N.
        rng: source of randomness of the generated scenarios (unused by the paper cases).
        d1: dispersion radius (m).
        d2: sensing radius (m), ``>= d1``.

    Raises:
        ValueError: unknown name, N < 1, an N the case does not have, or radii the generator
            cannot honour.
    """
    if name not in SCENARIO_NAMES:
        raise ValueError(f"unknown scenario {name!r}; valid names: {', '.join(SCENARIO_NAMES)}")
    if n_agents is not None:
        check_n_agents(n_agents)
        n_agents = int(n_agents)
    check_rng(rng)
    check_radii(d1, d2)
    if name in PAPER_CASE_NAMES:
        return paper_case(name, n_agents)
    generator, default_n = _GENERATORS[name]
    return generator(default_n if n_agents is None else n_agents, rng, d1=d1, d2=d2)


def make_scenarios(
    name: str,
    *,
    n_agents: int | None,
    rngs: Sequence[np.random.Generator],
    d1: float,
    d2: float,
) -> tuple[np.ndarray, tuple[Relay, ...]]:
    """:func:`make_scenario` for many generators: their start positions, stacked.

    Copy b equals ``make_scenario(name, ..., rng=rngs[b])`` and leaves ``rngs[b]`` in the same
    state; ``random_cluster`` grows every copy at once (:func:`random_clusters`).

    Args:
        name, n_agents, d1, d2: as :func:`make_scenario`.
        rngs: one generator per copy (at least one).

    Returns:
        (B, N, 2) robot positions and the relays, which a named scenario fixes for every copy.
    """
    if name != "random_cluster":
        scenarios = [make_scenario(name, n_agents=n_agents, rng=rng, d1=d1, d2=d2) for rng in rngs]
        return np.stack([s.positions for s in scenarios]), scenarios[0].relays
    if n_agents is not None:
        check_n_agents(n_agents)
    n = DEFAULT_CLUSTER_AGENTS if n_agents is None else int(n_agents)
    return random_clusters(n, rngs, d1=d1, d2=d2), ()
