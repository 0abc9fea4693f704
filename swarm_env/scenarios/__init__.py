"""Initial conditions: the paper's cases (Tables 1 and 2) and random feasible generators.

A scenario is a pure value: the robots' start positions and the static relays (Section 6.1's base
station and human operator). Nothing here knows about the environment; every generator takes an
explicit ``np.random.Generator`` and is deterministic given it.

Modules, lowest first:

* :mod:`~swarm_env.scenarios.types`: :class:`Relay`, :class:`Scenario`, the link rule and the
  argument checks.
* :mod:`~swarm_env.scenarios.paper`: the paper's cases, their data and builder.
* :mod:`~swarm_env.scenarios.generators`: ``random_cluster`` (one grower, batched over
  generators), ``chain``, ``star`` and a user's own start; the paper's sets ``I(d1)``,
  ``D(d2, Delta)``, ``E(d1)`` and ``I''(d1, d2)`` are defined there.
* :mod:`~swarm_env.scenarios.registry`: :func:`make_scenario` and :func:`make_scenarios` by name.

Every public name stays importable from ``swarm_env.scenarios``.
"""

from swarm_env.scenarios.generators import (
    CHAIN_MAX_HALF_BEND,
    CHAIN_MIN_HALF_BEND,
    CLUSTER_ATTEMPTS_PER_ANCHOR,
    CLUSTER_BATCH,
    CLUSTER_GROWTH_MAX_AGENTS,
    CLUSTER_MAX_RESTARTS,
    DEFAULT_CHAIN_AGENTS,
    DEFAULT_CLUSTER_AGENTS,
    DEFAULT_STAR_AGENTS,
    LATTICE_JITTER_FRACTION,
    MIN_SEPARATION_FRACTION,
    STAR_ARMS,
    STAR_MAX_ANGLE_DEVIATION,
    STAR_MAX_TRIES,
    STAR_MIN_AGENTS,
    STAR_MIN_ANGLE_GAP,
    chain,
    chain_min_spacing,
    custom_scenario,
    random_cluster,
    random_clusters,
    star,
    star_max_d2,
)
from swarm_env.scenarios.paper import (
    BASE_POSITION,
    BASE_RANGE,
    OPERATOR_POSITION,
    OPERATOR_RANGE,
    PAPER_CASE_NAMES,
    PAPER_POSITIONS,
    paper_case,
    paper_relays,
)
from swarm_env.scenarios.registry import SCENARIO_NAMES, make_scenario, make_scenarios
from swarm_env.scenarios.types import Relay, Scenario

__all__ = [
    "BASE_POSITION",
    "BASE_RANGE",
    "CHAIN_MAX_HALF_BEND",
    "CHAIN_MIN_HALF_BEND",
    "CLUSTER_ATTEMPTS_PER_ANCHOR",
    "CLUSTER_BATCH",
    "CLUSTER_GROWTH_MAX_AGENTS",
    "CLUSTER_MAX_RESTARTS",
    "DEFAULT_CHAIN_AGENTS",
    "DEFAULT_CLUSTER_AGENTS",
    "DEFAULT_STAR_AGENTS",
    "LATTICE_JITTER_FRACTION",
    "MIN_SEPARATION_FRACTION",
    "OPERATOR_POSITION",
    "OPERATOR_RANGE",
    "PAPER_CASE_NAMES",
    "PAPER_POSITIONS",
    "SCENARIO_NAMES",
    "STAR_ARMS",
    "STAR_MAX_ANGLE_DEVIATION",
    "STAR_MAX_TRIES",
    "STAR_MIN_AGENTS",
    "STAR_MIN_ANGLE_GAP",
    "Relay",
    "Scenario",
    "chain",
    "chain_min_spacing",
    "custom_scenario",
    "make_scenario",
    "make_scenarios",
    "paper_case",
    "paper_relays",
    "random_cluster",
    "random_clusters",
    "star",
    "star_max_d2",
]
