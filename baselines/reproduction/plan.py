"""What one report runs: the claims in report order, the extended table's cells, the parameters.

:data:`FULL_PLAN` is the reported one; :data:`QUICK_PLAN` a reduced pipeline check (fewer
seeds, N = 5, short budgets), labelled as such in the report.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import swarm_env
from baselines.protocol import make_controller
from baselines.reproduction import beyond, section_3, section_4, section_6
from baselines.reproduction.tolerances import CLUSTER_SEEDS, DRIFT_BUDGET, INVARIANCE_CASES
from baselines.reproduction.verdict import ClaimResult

EXTENDED_CONTROLLERS: tuple[str, str] = ("sequential", "lattice")
"""Faithful eq. (5.2) and the any-N law of :mod:`baselines.lattice` (the "beyond the paper"
table; the ``extended`` law of :mod:`baselines.extended` is measured by claim 11)."""
HELD_OUT_SEEDS: tuple[int, ...] = tuple(range(5000, 5020))
"""Seeds of the "beyond the paper" table, disjoint from the tuning seeds of ``lattice``
(1000-1039, recorded in ``benchmarks/beyond_the_paper.py``)."""
REPORTED_CONFIG: tuple[str, ...] = (
    "d1",
    "d2",
    "eta",
    "switch_tol",
    "dt",
    "max_speed",
    "max_neighbors",
    "max_steps",
    "convergence_speed",
)
"""EnvConfig fields the report lists (the ones the controllers and the loop depend on)."""
REPORTED_CONTROLLERS: tuple[str, ...] = (
    "dispersion",
    "sequential",
    "sequential-variable",
    "extended",
    "lattice",
    "bishop",
)


@dataclass(frozen=True)
class Plan:
    """Seeds, sizes and budgets of one report.

    Attributes:
        label: ``full`` or ``quick``.
        cluster_seeds: random_cluster seeds of the Thm 3.2 robustness claim.
        chain_seeds: seeds of the four-robot chain claim (Thm 4.1 / 5.1).
        star_seeds: seeds of the random star claim.
        invariance_cases: (scenario, controller) pairs of the invariance claim.
        drift_steps: step budget of the drift claim.
        ext_scenarios: scenarios of the extended-vs-faithful table.
        ext_agents: swarm sizes N of that table.
        ext_seeds: seeds per cell of that table.
        ext_max_steps: step budget of each run of that table; ``None``: ``EnvConfig.max_steps``.
    """

    label: str
    cluster_seeds: tuple[int, ...]
    chain_seeds: tuple[int, ...]
    star_seeds: tuple[int, ...]
    invariance_cases: tuple[tuple[str, str], ...]
    drift_steps: int
    ext_scenarios: tuple[str, ...]
    ext_agents: tuple[int, ...]
    ext_seeds: tuple[int, ...]
    ext_max_steps: int | None


FULL_PLAN = Plan(
    label="full",
    cluster_seeds=CLUSTER_SEEDS,
    chain_seeds=tuple(range(5)),
    star_seeds=tuple(range(5)),
    invariance_cases=INVARIANCE_CASES,
    drift_steps=DRIFT_BUDGET,
    ext_scenarios=("random_cluster",),
    ext_agents=(7, 10, 20, 50, 100),
    ext_seeds=HELD_OUT_SEEDS,
    ext_max_steps=None,
)
QUICK_PLAN = Plan(
    label="quick",
    # Seeds 8 and 9 end outside F for the two documented reasons: the quick report exercises the
    # "why" notes too.
    cluster_seeds=(8, 9),
    chain_seeds=(0,),
    star_seeds=(1,),
    invariance_cases=INVARIANCE_CASES[:1],
    drift_steps=400,
    ext_scenarios=("random_cluster", "chain"),
    ext_agents=(5,),
    ext_seeds=(0,),
    ext_max_steps=400,
)

ClaimTask = tuple[str, Callable[..., ClaimResult], dict[str, Any]]
"""(progress label, claim function, keyword arguments)."""
RunTask = tuple[str, str, int, int, int | None]
"""(scenario, controller, N, seed, budget) of one run of the extended table."""


def claim_tasks(plan: Plan) -> list[ClaimTask]:
    """(label, claim function, keyword arguments) of every claim, in report order."""
    return [
        ("Thm 3.2, Case 1", section_3.thm_3_2_case_1, {}),
        (
            "Thm 3.2, random clusters",
            section_3.thm_3_2_random_clusters,
            {"seeds": plan.cluster_seeds},
        ),
        ("Thm 4.3, Case 3", section_4.thm_4_3_case_3, {}),
        ("Thm 4.2, Case 4 constant gain", section_4.thm_4_2_case_4_constant, {}),
        ("Thm 4.4, Case 4 variable gain", section_4.thm_4_4_case_4_variable, {}),
        (
            "Thm 4.1 / 5.1, chains of four",
            section_4.thm_4_1_chain_of_four,
            {"seeds": plan.chain_seeds},
        ),
        ("Table 1, Cases 1 and 2", section_6.table_1, {}),
        ("Case 5, sequential vs Bishop", section_6.case_5, {}),
        ("random stars", beyond.star_robustness, {"seeds": plan.star_seeds}),
        ("invariance", beyond.invariance, {"cases": plan.invariance_cases}),
        ("extended vs faithful drift", beyond.extended_no_drift, {"max_steps": plan.drift_steps}),
        ("sampled barrier", beyond.sampled_barrier, {}),
    ]


def extended_tasks(plan: Plan) -> list[RunTask]:
    """(scenario, controller, N, seed, budget) of every run of the extended-vs-faithful table."""
    return [
        (scenario, name, n, seed, plan.ext_max_steps)
        for scenario in plan.ext_scenarios
        for n in plan.ext_agents
        for name in EXTENDED_CONTROLLERS
        for seed in plan.ext_seeds
    ]


def parameters() -> dict[str, Any]:
    """The env defaults and every reported controller's parameters, as the runs used them."""
    env = swarm_env.parallel_env()
    config = {name: getattr(env.config, name) for name in REPORTED_CONFIG}
    controllers = {
        name: {
            k: repr(v) if not isinstance(v, (int, float)) else v
            for k, v in make_controller(name, env).params().items()
        }
        for name in REPORTED_CONTROLLERS
    }
    return {"env": config, "controllers": controllers}
