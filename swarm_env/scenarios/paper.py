"""The paper's cases: Tables 1 and 2's start positions, Section 6.1's relays, and their builder.

Agents 1..N of the tables are robots 0..N-1 here.
"""

from __future__ import annotations

import numpy as np

from swarm_env.scenarios.types import Relay, Scenario

# Table 1's neighbour counts pin the relay ranges (d2 = 1.1 m). Case 1: the base station reaches
# agent 3 at 4.798 m but not agent 4 at 5.142 m; the operator reaches agent 1 at 1.697 m. Case 2:
# the operator must not reach agent 2 at 1.836 m. So base range in [4.798, 5.142) m and operator
# range in [1.697, 1.836) m; we take round values inside both intervals. Likewise Case 2's robot
# counts hold only for d2 in [1.044, 1.118) m (its 2-3 link must exist, its 3-4 link must not).
BASE_RANGE: float = 5.0
"""Communication range of the base station (m), inside Table 1's interval [4.798, 5.142)."""
OPERATOR_RANGE: float = 1.75
"""Communication range of the human operator (m), inside Table 1's interval [1.697, 1.836)."""

BASE_POSITION: tuple[float, float] = (-4.0, 1.5)
"""Position of the base station (m) in Cases 1 and 2 (Table 1)."""
OPERATOR_POSITION: tuple[float, float] = (2.4, -0.4)
"""Position of the human operator (m) in Cases 1 and 2 (Table 1)."""

PAPER_POSITIONS: dict[str, tuple[tuple[float, float], ...]] = {
    "paper_case_1": ((1.2, 0.8), (1.3, 1.4), (0.78, 1.91), (1.0, 2.7)),
    "paper_case_2": ((0.4, 1.5), (1.5, 1.2), (0.5, 1.5), (1.6, 1.3)),
    "paper_case_3": ((0.0, 0.35), (0.4, 0.9), (0.2, 1.7)),
    "paper_case_4": ((0.1, 2.1), (0.3, 0.9), (0.6, 1.4), (1.2, 1.8)),
    "paper_case_5": ((1.1, 1.4), (1.35, 1.5), (1.25, 1.5)),
}
"""Robot start positions (m) of each case, agent 1 first (Tables 1 and 2)."""
PAPER_WITH_RELAYS: tuple[str, ...] = ("paper_case_1", "paper_case_2")
"""The cases with the base station and the human operator (Section 6.1)."""
PAPER_CASE_NAMES: tuple[str, ...] = tuple(PAPER_POSITIONS)


def paper_relays() -> tuple[Relay, ...]:
    """The base station and the human operator of Cases 1 and 2, in this node order."""
    return (
        Relay("base", BASE_POSITION, BASE_RANGE),
        Relay("operator", OPERATOR_POSITION, OPERATOR_RANGE),
    )


def paper_case(name: str, n_agents: int | None = None) -> Scenario:
    """The named case of Tables 1 and 2.

    Args:
        name: one of :data:`PAPER_CASE_NAMES`.
        n_agents: ``None`` or the case's own N (a case fixes its N).

    Raises:
        ValueError: on an unknown name or another N.
    """
    if name not in PAPER_POSITIONS:
        raise ValueError(f"unknown paper case {name!r}; valid names: {', '.join(PAPER_CASE_NAMES)}")
    positions = PAPER_POSITIONS[name]
    if n_agents is not None and n_agents != len(positions):
        raise ValueError(
            f"{name} has exactly {len(positions)} robots (Tables 1 and 2), got "
            f"n_agents={n_agents}; pass n_agents=None, or use a generated scenario for other sizes"
        )
    relays = paper_relays() if name in PAPER_WITH_RELAYS else ()
    return Scenario(name=name, positions=np.array(positions), relays=relays)
