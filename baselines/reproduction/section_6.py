"""Section 6 of the paper: Table 1 / Fig. 9 (Cases 1 and 2) and Fig. 12 (Case 5 vs Bishop).

Cases 3 and 4 (Sec. 6.2) illustrate Theorems 4.2-4.4 and live with them in
:mod:`baselines.reproduction.section_4`. Claim functions take keyword arguments only and return
data (see :mod:`baselines.reproduction.section_3`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

import swarm_env
from baselines.reproduction.measures import (
    agents,
    all_in_band,
    angular_gaps_deg,
    case_number,
    dropped_links,
    link_history,
    robot_links,
    run_facts,
)
from baselines.reproduction.runs import Runs, memo
from baselines.reproduction.tolerances import (
    BISHOP_ANGLE_TOL_DEG,
    CASE_5_SCALE_CHECK,
    D1,
    D2,
    EQUILATERAL_DEG,
    PAPER_BISHOP_SCALE,
    TABLE_1_CASE_1_BUSY_AGENTS,
    TABLE_1_CASE_1_BUSY_NEIGHBOURS,
    TABLE_1_HOP_LIMIT,
    TABLE_1_MIN_NEIGHBOURS,
    TABLE_1_PAPER_START,
    TABLE_1_SCENARIOS,
    TABLE_1_WATCHED_LINKS,
    TRIANGLE_SIDE_TOL,
)
from baselines.reproduction.verdict import Checks, ClaimResult, failed, judge
from swarm_env import graph

# ---------------------------------------------------------------------------------------------
# Table 1 and Fig. 9: Cases 1 and 2 with the base station and the operator.


def table_1_row(env: swarm_env.CompactFormationEnv, positions: np.ndarray) -> dict[str, Any]:
    """Neighbours (robots; robots + relays) and hops from the base, as Table 1 and Fig. 9 count.

    Nodes are robots then relays; hops are -1 where unreachable.
    """
    relays = env.swarm_state.relay_positions[0]
    edges = graph.node_edges(positions, relays, env.relay_ranges, env.config.d2)
    n = env.n_agents + len(relays)
    robot_edges = edges[(edges < env.n_agents).all(axis=1)]
    base = env.n_agents + env.relay_names.index("base")
    return {
        "robot_neighbours": np.bincount(robot_edges.ravel(), minlength=env.n_agents).tolist(),
        "neighbours": np.bincount(edges.ravel(), minlength=n).tolist(),
        "hops": graph.hops_from(base, n, edges).tolist(),
    }


def _hops(h: int) -> str:
    return "unreachable" if h < 0 else str(h)


def _link_story(stage: str, h: dict[str, Any]) -> str:
    """One clause on a watched link's fate in one run."""
    if h["fate"] == "dropped":
        steps = ", ".join(map(str, h["dropped_steps"]))
        return f"{stage}: dropped (beyond d2) at step {steps}, ends {h['final_length']:.3f} m"
    if h["fate"] == "confined":
        return (
            f"{stage}: CONFINED at step {h['confined_step']} ({h['confined_length']:.3f} m), kept, "
            f"ends {h['final_length']:.3f} m"
        )
    return f"{stage}: kept {h['final_phase']} (never confined), ends {h['final_length']:.3f} m"


def _table_1_case(m: Runs, scenario: str) -> dict[str, Any]:
    disp_run = m.get(scenario, "dispersion")
    seq_run = m.get(scenario, "sequential")
    env = disp_run.env
    disp, seq = disp_run.result, seq_run.result
    n = env.n_agents
    operator = n + env.relay_names.index("operator")
    base = n + env.relay_names.index("base")
    relays = env.swarm_state.relay_positions[0]
    op_pos, op_range = relays[operator - n], float(env.relay_ranges[operator - n])
    start_dist = np.linalg.norm(disp.positions[0] - op_pos, axis=-1)
    final_dist = np.linalg.norm(seq.final_positions - op_pos, axis=-1)
    return {
        "start": table_1_row(env, disp.positions[0]),
        # After dispersion: the dispersion-only run's end (Fig. 9(c)-(d)); after compaction: the
        # sequential run's end (Fig. 9(e)-(f)).
        "after_dispersion": table_1_row(env, disp.final_positions),
        "after_compaction": table_1_row(env, seq.final_positions),
        "links": [
            int(disp.metrics["links"][0]),
            int(disp.final_metrics["links"]),
            int(seq.final_metrics["links"]),
        ],
        "dispersion_links_lost": int(disp.final_metrics["links_lost"]),
        "compaction_links_lost": int(seq.final_metrics["links_lost"]),
        "new_links_dropped": [
            int(disp.final_metrics["new_links_dropped"]),
            int(seq.final_metrics["new_links_dropped"]),
        ],
        "dropped_links": {"dispersion": dropped_links(disp), "compaction": dropped_links(seq)},
        "watched_links": [
            {"dispersion": link_history(disp, i, j), "compaction": link_history(seq, i, j)}
            for i, j in TABLE_1_WATCHED_LINKS.get(scenario, ())
        ],
        "complete_triplets": int(seq.final_metrics["complete_triplets"]),
        "band_triangles": int(seq.final_metrics["band_triangles"]),
        "compactness": float(seq.final_metrics["compactness"]),
        "in_G": bool(seq.final_metrics["in_G"]),
        "n_agents": n,
        "operator": operator,
        "operator_range": op_range,
        "operator_start_distances": start_dist.tolist(),
        "operator_final_distances": final_dist.tolist(),
        "base_operator_distance": float(np.linalg.norm(relays[base - n] - op_pos)),
        "base_range": float(env.relay_ranges[base - n]),
    }


def _table_1_links_text(m: dict[str, Any]) -> str:
    """The links part of a Table 1 case's summary: G, lost and dropped links, watched links."""
    lost = m["dispersion_links_lost"] + m["compaction_links_lost"]
    text = (
        f"; after compaction in G: {m['in_G']} (compactness {m['compactness']:.2f}); protected "
        f"links lost {lost}; new links dropped (dispersion, compaction) "
        + ", ".join(map(str, m["new_links_dropped"]))
    )
    dropped: dict[tuple[int, int], tuple[set[str], set[int]]] = {}
    for run in ("dispersion", "compaction"):
        for d in m["dropped_links"][run]:
            phases, steps = dropped.setdefault(tuple(d["pair"]), (set(), set()))
            phases.add(d["phase"])
            steps.add(d["step"])
    if dropped:
        text += (
            " ("
            + "; ".join(
                f"{'/'.join(sorted(phases))} link {agents(pair)} left d2 at "
                f"step{'s' if len(steps) > 1 else ''} "
                + ", ".join(map(str, sorted(steps)))
                + (", counted once" if len(steps) > 1 else "")
                for pair, (phases, steps) in dropped.items()
            )
            + ")"
        )
    for w in m["watched_links"]:
        first = w["dispersion"]
        protected = "held at reset, so protected" if first["held_at_reset"] else "not protected"
        text += (
            f"; the {agents(first['pair'])} link starts at {first['start_length']:.3f} m, "
            f"outside I(d1), {first['start_phase']} ({protected}): "
            + "; ".join(_link_story(run, w[run]) for run in ("dispersion", "compaction"))
        )
    return text


def _table_1_checks(scenario: str, m: dict[str, Any]) -> Checks:
    n, op = m["n_agents"], m["operator"]
    start, disp, after = m["start"], m["after_dispersion"], m["after_compaction"]
    paper = TABLE_1_PAPER_START[scenario]
    case = f"Case {case_number(scenario)}"
    as_paper = {k: start[k] for k in paper} == paper
    two_neighbours = min(after["robot_neighbours"]) >= TABLE_1_MIN_NEIGHBOURS
    agents_near = all(0 < h <= TABLE_1_HOP_LIMIT for h in after["hops"][:n])
    operator_near = 0 < after["hops"][op] <= TABLE_1_HOP_LIMIT
    checks = {
        f"{case}: start neighbours and hops as Table 1 / Fig. 9": as_paper,
        f"{case}: after compaction every agent has >= 2 robot neighbours": two_neighbours,
        f"{case}: after compaction the base reaches every agent within 2 hops": agents_near,
        f"{case}: after compaction the base reaches the operator within 2 hops": operator_near,
    }
    if scenario == "paper_case_1":
        checks[f"{case}: dispersion brings no connectivity gain"] = disp["hops"] == start["hops"]
        busy = [after["neighbours"][k] for k in TABLE_1_CASE_1_BUSY_AGENTS]
        checks[
            f"{case}: after compaction agents 1 and 3 have {TABLE_1_CASE_1_BUSY_NEIGHBOURS} "
            "neighbours (base and operator included)"
        ] = all(b == TABLE_1_CASE_1_BUSY_NEIGHBOURS for b in busy)
    else:
        checks[f"{case}: the operator stays isolated after dispersion"] = disp["hops"][op] < 0
        checks[f"{case}: compaction links the operator to the swarm"] = after["neighbours"][op] > 0
        checks[f"{case}: compaction links the operator to the base"] = after["hops"][op] == 1
    return checks


def _table_1_why(scenario: str, m: dict[str, Any], checks: Checks) -> str:
    fails = [c for c, ok in checks.items() if not ok]
    if not fails:
        return ""
    op = m["operator"]
    start_links = [
        k for k, d in enumerate(m["operator_start_distances"]) if d <= m["operator_range"]
    ]
    notes = [
        f"Case {case_number(scenario)} failed: "
        + "; ".join(c.split(": ", 1)[1] for c in fails)
        + "."
    ]
    after_hops, disp_hops = m["after_compaction"]["hops"][op], m["after_dispersion"]["hops"][op]
    if after_hops < 0 or after_hops > TABLE_1_HOP_LIMIT or disp_hops >= 0:
        names = (
            ", ".join(
                f"agent {k + 1} at {m['operator_start_distances'][k]:.2f} m" for k in start_links
            )
            or "no robot"
        )
        notes.append(
            f"Relay links are not governed by the control law: the operator (range "
            f"{m['operator_range']:g} m) starts linked to {names}; after dispersion it is "
            f"{_hops(disp_hops)} hops from the base, after compaction {_hops(after_hops)} "
            f"(nearest robot {min(m['operator_final_distances']):.2f} m away)."
        )
    if scenario != "paper_case_1" and after_hops != 1:
        notes.append(
            f"A base-operator link cannot appear: both are static, "
            f"{m['base_operator_distance']:.2f} m apart, with ranges {m['base_range']:g} and "
            f"{m['operator_range']:g} m."
        )
    return " ".join(notes)


def _table_1_summary(scenario: str, m: dict[str, Any]) -> str:
    """One case's part of the Table 1 summary: links, hops and neighbours at the three stages."""
    op, n = m["operator"], m["n_agents"]
    stages = (m["start"], m["after_dispersion"], m["after_compaction"])
    return (
        f"Case {case_number(scenario)}: links "
        + "→".join(map(str, m["links"]))
        + "; max hops base→agents "
        + "→".join(
            _hops(max(st["hops"][:n])) if min(st["hops"][:n]) >= 0 else "unreachable"
            for st in stages
        )
        + "; base→operator "
        + "→".join(_hops(st["hops"][op]) for st in stages)
        + f"; min robot neighbours after compaction {min(stages[2]['robot_neighbours'])}"
        + "; neighbours after compaction, relays included (agents 1-4) "
        + ", ".join(map(str, stages[2]["neighbours"][:n]))
        + _table_1_links_text(m)
    )


def table_1(
    *,
    scenarios: Sequence[str] = TABLE_1_SCENARIOS,
    runs: Runs | None = None,
) -> ClaimResult:
    """Cases 1 and 2 (Table 1, Fig. 9): links, neighbours and hops at the three stages.

    ``measured[scenario]`` holds the stages' neighbour counts and hops (robots then base, operator),
    the robot-robot links (start, after dispersion, after compaction) and the operator distances.
    """
    scenarios = tuple(scenarios)
    for s in scenarios:
        if s not in TABLE_1_PAPER_START:
            raise ValueError(f"scenarios must be among {tuple(TABLE_1_PAPER_START)}, got {s!r}")
    m = memo(runs)
    measured: dict[str, Any] = {s: _table_1_case(m, s) for s in scenarios}
    per_case = {s: _table_1_checks(s, measured[s]) for s in scenarios}
    return ClaimResult.from_checks(
        claim_id="table-1",
        claim="Cases 1 and 2 (Table 1, Fig. 9): links, neighbours, hops",
        paper_statement="Sec. 6.1: dispersion alone brings no connectivity gain (Case 1: 4 hops "
        "to the operator; Case 2: operator isolated); after compaction every agent has >= 2 "
        "neighbours and the base reaches all agents and the operator within 2 hops, Case 2's "
        "operator linked to the swarm and the base.",
        measured=measured,
        checks={name: ok for case in per_case.values() for name, ok in case.items()},
        summary="; ".join(_table_1_summary(s, measured[s]) for s in scenarios),
        why=lambda _: " ".join(
            _table_1_why(s, measured[s], per_case[s]) for s in scenarios
        ).strip(),
    )


# ---------------------------------------------------------------------------------------------
# Section 6.3 / Fig. 12: Case 5, sequential vs Bishop (2011a).


def case_5(*, runs: Runs | None = None) -> ClaimResult:
    """Case 5 (Fig. 12): sequential ends equilateral at d1; Bishop's law does not keep d1.

    The scale is the claim that distinguishes Case 5: when its check fails the verdict is
    ``not reproduced``, whatever the shared checks say.
    """
    m = memo(runs)
    seq = m.get("paper_case_5", "sequential").result
    bishop = m.get("paper_case_5", "bishop").result
    seq_facts = run_facts(seq)
    _, seq_lengths = robot_links(seq.final_positions)
    p = bishop.final_positions
    pairs = np.array(list(itertools.combinations(range(len(p)), 2)))
    sides = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=-1)
    angles = [float(angular_gaps_deg(p, j)[0]) for j in range(len(p))]
    start_sides = np.linalg.norm(
        bishop.positions[0][pairs[:, 0]] - bishop.positions[0][pairs[:, 1]], axis=-1
    ).tolist()
    measured = {
        "sequential": {**seq_facts, "link_lengths": seq_lengths.tolist()},
        "bishop": {
            "converged": bool(bishop.converged),
            "steps": int(bishop.n_steps),
            "angles_deg": angles,
            "sides": sides.tolist(),
            "side_over_d2": (sides / D2).tolist(),
            "start_sides": start_sides,
        },
    }
    checks = {
        "sequential converges to an equilateral triangle of side d1": seq_facts["converged"]
        and seq_facts["links_lost"] == 0
        and len(seq_lengths) == 3
        and bool(np.all(np.abs(seq_lengths - D1) <= TRIANGLE_SIDE_TOL)),
        "Bishop converges with every angle at pi/3": bool(bishop.converged)
        and all(abs(a - EQUILATERAL_DEG) < BISHOP_ANGLE_TOL_DEG for a in angles),
        "Bishop does not keep the d1 spacing": not all_in_band(sides),
        CASE_5_SCALE_CHECK: bool((sides > D2).all()),
    }

    def why(checks: Checks) -> str:
        return (
            f"{failed(checks)} The scale is the claim that distinguishes Case 5, so its failure "
            "makes the verdict 'not reproduced', not 'partial'. Our Bishop law "
            "(baselines/bishop.py, derived from Section 6.3's "
            "description; Bishop's paper and its unicycle model are not available to us) is "
            "scale-free: the triangle's final size is whatever its transient leaves, here "
            f"{sides.mean():.3f} m = {sides.mean() / D2:.2f} d2 from a start of "
            f"{min(start_sides):.2f}-{max(start_sides):.2f} m. In this env a law acting on "
            "observations cannot reach 15 d2 anyway: a robot beyond d2 leaves its neighbours' "
            "view and they stop. What both share, and what we reproduce, is that nothing fixes "
            "the scale."
        )

    return ClaimResult.from_checks(
        claim_id="case-5",
        claim="Case 5 (Fig. 12): sequential vs Bishop (2011a)",
        paper_statement="Sec. 6.3: the sequential law ends equilateral with side d1; Bishop's "
        "bearing-only law reaches pi/3 angles but not the spacing, sides about 15 d2.",
        measured=measured,
        checks=checks,
        summary="sequential sides "
        + ", ".join(f"{x:.4f}" for x in seq_lengths)
        + " m; Bishop angles "
        + ", ".join(f"{a:.2f}" for a in angles)
        + " deg, sides "
        + ", ".join(f"{x:.3f}" for x in sides)
        + f" m = {sides.mean() / D2:.2f} d2 "
        f"(paper: ~{PAPER_BISHOP_SCALE:g} d2)",
        verdict=judge(checks) if checks[CASE_5_SCALE_CHECK] else "not reproduced",
        why=why,
    )
