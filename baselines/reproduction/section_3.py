"""Section 3 of the paper: Theorem 3.2, dispersion from I(d1), on Case 1 and random clusters.

Claim functions take keyword arguments only: the seeds or budgets they sweep and ``runs`` (a
:class:`~baselines.reproduction.runs.Runs` memo shared by the claims of one report, so a rollout
used by two claims runs once). They return data and draw nothing.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from baselines.reproduction.measures import (
    all_in_band,
    barrier_kept,
    check_seeds,
    format_seeds,
    has_k4,
    lengths_in_band,
    links_text,
    robot_links,
    run_facts,
    span,
)
from baselines.reproduction.runs import Runs, memo
from baselines.reproduction.tolerances import (
    CLUSTER_AGENTS,
    CLUSTER_BUDGET,
    CLUSTER_SEEDS,
    D1,
    D2,
    ETA,
)
from baselines.reproduction.verdict import Checks, ClaimResult, failed, judge
from baselines.rollout import Rollout


def thm_3_2_case_1(*, runs: Runs | None = None) -> ClaimResult:
    """Thm 3.2 on Case 1: dispersion keeps every link and ends with every link at d1."""
    r = memo(runs).get("paper_case_1", "dispersion").result
    facts = run_facts(r)
    _, lengths = robot_links(r.final_positions)
    checks = {
        "converged": facts["converged"],
        "no protected link lost": facts["links_lost"] == 0,
        "confined links stay inside (d1-eta, d1+eta)": barrier_kept(facts),
        "every final link inside (d1-eta, d1+eta)": all_in_band(lengths),
    }
    max_error = float(np.abs(lengths - D1).max())
    return ClaimResult.from_checks(
        claim_id="thm-3.2-case-1",
        claim="Thm 3.2, Case 1: dispersion from I(d1)",
        paper_statement="Sec. 3.2: u1 (eq. 3.2) loses no link and every link ends in "
        "(d1 - eta, d1 + eta), at d1 at rest.",
        measured={**facts, "link_lengths": lengths.tolist(), "max_link_error": max_error},
        checks=checks,
        summary=f"{len(lengths)} links, max |length - d1| = {max_error:.1e} m; "
        f"{links_text(facts)}; confined links within "
        f"[{facts['confined_min']:.3f}, {facts['confined_max']:.3f}] m; "
        f"converged: {facts['converged']} ({facts['steps']} steps)",
    )


def thm_3_2_random_clusters(
    *,
    seeds: Iterable[int] = CLUSTER_SEEDS,
    n_agents: int = CLUSTER_AGENTS,
    max_steps: int = CLUSTER_BUDGET,
    runs: Runs | None = None,
) -> ClaimResult:
    """Thm 3.2 from random_cluster starts: no link lost, final links in F(d1, eta)?

    A seed that does not end in F (every final link in the band) is explained by one of the two
    failure modes measured when the suite was written, else counted as unexplained:
    ``parked`` (every link outside the band appeared during the run and sits in (d1 + eta, d2],
    where psi^h is flat and nothing pulls it in) or ``has_k4`` (the start holds four mutually
    linked robots, which no planar configuration keeps all at d1). A ``partial`` verdict with an
    unexplained seed is ``not reproduced``. "No link lost" is held on the env's protected count
    (links held since reset or CONFINED); NEW links that appear and break again are reported
    beside it (``new_links_dropped``).
    """
    seeds = check_seeds(seeds, "seeds")
    m = memo(runs)
    per_seed = [
        _cluster_seed(
            seed,
            m.get(
                "random_cluster", "dispersion", seed=seed, n_agents=n_agents, max_steps=max_steps
            ).result,
        )
        for seed in seeds
    ]
    in_f = [s["seed"] for s in per_seed if s["in_f"]]
    k4 = [s["seed"] for s in per_seed if not s["in_f"] and s["has_k4"]]
    parked_seeds = [s["seed"] for s in per_seed if not s["in_f"] and s["parked"]]
    checks = {
        "no protected link lost on any seed": all(s["links_lost"] == 0 for s in per_seed),
        "no confined link leaves its barrier": all(barrier_kept(s) for s in per_seed),
        "every seed ends in F(d1, eta)": len(in_f) == len(per_seed),
        "seeds in F converge": all(s["converged"] for s in per_seed if s["in_f"]),
    }
    explained = all(s["in_f"] or s["has_k4"] or s["parked"] for s in per_seed)
    verdict = judge(checks)
    if verdict == "partial" and not explained:
        verdict = "not reproduced"
    lost = sum(s["links_lost"] for s in per_seed)
    dropped = sum(s["new_links_dropped"] for s in per_seed)
    return ClaimResult.from_checks(
        claim_id="thm-3.2-random",
        claim=f"Thm 3.2 on random_cluster, N = {n_agents}, {format_seeds(seeds)} "
        "(beyond the paper)",
        paper_statement="Sec. 3.2: from I(d1), dispersion loses no link and ends in F(d1, eta).",
        measured={
            "seeds": list(seeds),
            "n_agents": n_agents,
            "per_seed": per_seed,
            "in_f": len(in_f),
            "explained": explained,
        },
        checks=checks,
        summary=f"protected links lost: {lost} in total; new links dropped: {dropped} in total; "
        "barrier kept on "
        f"{sum(barrier_kept(s) for s in per_seed)}/{len(per_seed)}; in F: "
        f"{len(in_f)}/{len(per_seed)}; parked new link: seeds {parked_seeds or 'none'}; "
        f"K4 start: seeds {k4 or 'none'}",
        verdict=verdict,
        why=lambda checks: _clusters_why(checks, per_seed, explained),
    )


def _cluster_seed(seed: int, r: Rollout) -> dict[str, Any]:
    """One random_cluster run of the Thm 3.2 claim: its facts, whether it ends in F, and why not.

    ``outside`` holds the final links outside the band (``"a-b"`` -> length, m); ``parked`` is
    True when every one of them appeared during the run and sits in (d1 + eta, d2].
    """
    pairs, lengths = robot_links(r.final_positions)
    start = {tuple(p) for p in robot_links(r.positions[0])[0].tolist()}
    outside = ~lengths_in_band(lengths)
    parked = all(
        D1 + ETA <= d <= D2 and tuple(p) not in start
        for p, d in zip(pairs[outside].tolist(), lengths[outside], strict=True)
    )
    return {
        "seed": seed,
        **run_facts(r),
        "in_f": not outside.any(),
        "outside": {
            f"{a}-{b}": float(d)
            for (a, b), d in zip(pairs[outside].tolist(), lengths[outside], strict=True)
        },
        "has_k4": has_k4(r.positions[0]),
        "parked": bool(outside.any() and parked),
    }


def _clusters_why(checks: Checks, per_seed: Sequence[dict[str, Any]], explained: bool) -> str:
    """The why note of the Thm 3.2 random-cluster claim: one sentence per seed outside F."""
    notes = [failed(checks)]
    for s in per_seed:
        if not s["in_f"] and s["parked"]:
            far = ", ".join(f"{d:.3f} m" for d in s["outside"].values())
            notes.append(
                f"Seed {s['seed']}: a link that formed during dispersion stays at {far}, in "
                f"(d1 + eta, d2] = ({D1 + ETA:g}, {D2:g}] m, where psi^h is constant: nothing "
                "pulls a new link in there (the proof confines the links that come within "
                "d1 + eta; one that first appears further out is under no potential's slope)."
            )
    for s in per_seed:
        if not s["in_f"] and s["has_k4"]:
            off = s["outside"].values()
            notes.append(
                f"Seed {s['seed']}: the start holds four mutually linked robots (K4), and "
                f"{len(off)} links end off d1 ({span(off)} m); no planar "
                "configuration keeps six links at d1, so the theorem's conclusion is impossible "
                "(its proof needs every potential's slope to vanish at rest, not only their sum)."
            )
    if not explained:
        notes.append("Some seeds end outside F for a reason not measured before.")
    return " ".join(n for n in notes if n)
