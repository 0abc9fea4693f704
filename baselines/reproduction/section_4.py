"""Section 4 of the paper: compactness (Theorems 4.1-4.4) through the sequential controller.

Cases 3 and 4 (Figs. 10 and 11) and the four-robot chain of Theorems 4.1 / 5.1. Claim functions
take keyword arguments only and return data (see :mod:`baselines.reproduction.section_3`).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from baselines.reproduction.measures import (
    all_in_band,
    angular_gaps_deg,
    at_star,
    barrier_kept,
    check_seeds,
    format_seeds,
    in_band_triangle,
    links_text,
    robot_links,
    run_facts,
    star_facts,
)
from baselines.reproduction.runs import Runs, memo
from baselines.reproduction.tolerances import (
    CASE_4_CENTRE,
    D1,
    EQUILATERAL_DEG,
    TRIANGLE_ANGLE_TOL_DEG,
    TRIANGLE_SIDE_TOL,
)
from baselines.reproduction.verdict import ClaimResult


def thm_4_3_case_3(*, runs: Runs | None = None) -> ClaimResult:
    """Thm 4.3 / Case 3: the three-robot chain ends as an equilateral Complete Triplet (Fig. 10)."""
    r = memo(runs).get("paper_case_3", "sequential").result
    facts = run_facts(r)
    p = r.final_positions
    _, lengths = robot_links(p)
    angles = [float(angular_gaps_deg(p, j)[0]) for j in range(len(p))]
    checks = {
        "converged": facts["converged"],
        "no protected link lost": facts["links_lost"] == 0,
        "confined links stay inside (d1-eta, d1+eta)": barrier_kept(facts),
        "three sides at d1": len(lengths) == 3
        and bool(np.all(np.abs(lengths - D1) <= TRIANGLE_SIDE_TOL)),
        "three angles at 60 deg": all(
            abs(a - EQUILATERAL_DEG) < TRIANGLE_ANGLE_TOL_DEG for a in angles
        ),
    }
    return ClaimResult.from_checks(
        claim_id="thm-4.3",
        claim="Thm 4.3, Case 3: three-robot chain",
        paper_statement="Sec. 4 / 6.2, Fig. 10: the chain ends as an equilateral Complete "
        "Triplet, sides d1, angles pi/3.",
        measured={**facts, "link_lengths": lengths.tolist(), "angles_deg": angles},
        checks=checks,
        summary="sides "
        + ", ".join(f"{x:.4f}" for x in lengths)
        + " m; angles "
        + ", ".join(f"{a:.2f}" for a in angles)
        + f" deg; in G: {facts['in_G']}; {links_text(facts)}",
    )


def thm_4_2_case_4_constant(*, runs: Runs | None = None) -> ClaimResult:
    """Thm 4.2 / Case 4, constant gain: the star ends at the singular 2 pi/3 equilibrium."""
    facts = star_facts(memo(runs).get("paper_case_4", "sequential").result, CASE_4_CENTRE)
    checks = {
        "converged": facts["converged"],
        "no protected link lost": facts["links_lost"] == 0,
        "confined links stay inside (d1-eta, d1+eta)": barrier_kept(facts),
        "three centre angles at 120 deg": at_star(facts),
        "no Complete Triplet": facts["complete_triplets"] == 0,
    }
    return ClaimResult.from_checks(
        claim_id="thm-4.2",
        claim="Thm 4.2, Case 4, constant gain (eq. 4.2)",
        paper_statement="Sec. 4, Fig. 11(b): the four-robot star ends at a singular equilibrium "
        "with the three angles at 2 pi/3.",
        measured=facts,
        checks=checks,
        summary="centre angles "
        + ", ".join(f"{g:.2f}" for g in facts["centre_gaps_deg"])
        + f" deg; Complete Triplets: {facts['complete_triplets']}; {links_text(facts)}",
    )


def thm_4_4_case_4_variable(*, runs: Runs | None = None) -> ClaimResult:
    """Thm 4.4 / Case 4, variable gain: escapes the star to G(d1, d2) (Fig. 11 with Thm 4.2)."""
    r = memo(runs).get("paper_case_4", "sequential-variable").result
    facts = run_facts(r)
    p = r.final_positions
    in_triangle = in_band_triangle(p)
    _, lengths = robot_links(p)
    checks = {
        "converged": facts["converged"],
        "no protected link lost": facts["links_lost"] == 0,
        "confined links stay inside (d1-eta, d1+eta)": barrier_kept(facts),
        "in G(d1, d2): every robot in an in-band triangle": facts["in_G"],
        "every final link inside (d1-eta, d1+eta)": all_in_band(lengths),
    }
    measured = {
        **facts,
        "in_band_triangle": in_triangle.tolist(),
        "link_lengths": lengths.tolist(),
        "band_triangles": int(r.final_metrics["band_triangles"]),
        "complete_triplets": int(r.final_metrics["complete_triplets"]),
        "triangle_angle_error_deg": float(r.final_metrics["triangle_angle_error_deg"]),
    }
    return ClaimResult.from_checks(
        claim_id="thm-4.4",
        claim="Thm 4.4, Case 4, variable gain K(theta) (eqs. 4.4-4.5)",
        paper_statement="Sec. 4, Fig. 11(c): the variable gain avoids the singular star and "
        "reaches a compact formation.",
        measured=measured,
        checks=checks,
        summary=f"{measured['band_triangles']} in-band triangles, robots in one: "
        f"{int(in_triangle.sum())}/{len(p)} (in G: {facts['in_G']}), compactness "
        f"{facts['compactness']:.2f}; links {lengths.min():.3f}-{lengths.max():.3f} m; "
        f"{links_text(facts)}",
    )


def thm_4_1_chain_of_four(*, seeds: Iterable[int] = (0,), runs: Runs | None = None) -> ClaimResult:
    """Thm 4.1 / 5.1: a four-robot chain from I''(d1, d2) ends in G(d1, d2)."""
    seeds = check_seeds(seeds, "seeds")
    m = memo(runs)
    per_seed = []
    for seed in seeds:
        r = m.get("chain", "sequential", seed=seed, n_agents=4).result
        _, lengths = robot_links(r.final_positions)
        per_seed.append({"seed": seed, **run_facts(r), "link_lengths": lengths.tolist()})
    checks = {
        "every run converged": all(s["converged"] for s in per_seed),
        "no protected link lost": all(s["links_lost"] == 0 for s in per_seed),
        "confined links stay inside (d1-eta, d1+eta)": all(barrier_kept(s) for s in per_seed),
        "every run ends in G(d1, d2)": all(s["in_G"] for s in per_seed),
        "every final link inside (d1-eta, d1+eta)": all(
            all_in_band(s["link_lengths"]) for s in per_seed
        ),
    }
    all_lengths = np.concatenate([s["link_lengths"] for s in per_seed])
    in_g = sum(s["in_G"] for s in per_seed)
    return ClaimResult.from_checks(
        claim_id="thm-4.1",
        claim=f"Thm 4.1 / 5.1: four-robot chain, {format_seeds(seeds)}",
        paper_statement="Sec. 4-5: from I''(d1, d2) the sequential controller (eq. 5.2) reaches "
        "G(d1, d2): every robot a vertex of a Complete Triplet with sides d1 (here: in the band).",
        measured={"seeds": list(seeds), "per_seed": per_seed},
        checks=checks,
        summary=f"in G: {in_g}/{len(per_seed)}; links {all_lengths.min():.3f}-"
        f"{all_lengths.max():.3f} m; protected links lost: "
        f"{sum(s['links_lost'] for s in per_seed)}; new links dropped: "
        f"{sum(s['new_links_dropped'] for s in per_seed)}",
    )
