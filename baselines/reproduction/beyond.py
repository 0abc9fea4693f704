"""Beyond the paper: robustness of the claims, the sampled loop, and the any-N comparison.

Random stars, invariance under rotation and translation, Theorem 3.2 in the sampled loop with and
without the env's barrier guard, and the faithful law's drift against the extended law's; and
:func:`formation_outcome`, one run of the extended-vs-faithful table. Claim functions take
keyword arguments only and return data (see :mod:`baselines.reproduction.section_3`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from baselines.reproduction.measures import (
    all_in_band,
    at_star,
    barrier_kept,
    barrier_margin_mm,
    centroid_drift,
    check_seeds,
    extreme,
    format_seeds,
    has_k4,
    links_text,
    robot_links,
    run_facts,
    star_facts,
)
from baselines.reproduction.runs import Runs, memo
from baselines.reproduction.tolerances import (
    CONFIG,
    DRIFT_AGENTS,
    DRIFT_BUDGET,
    EXTENDED_DRIFT_MAX_M,
    FAITHFUL_DRIFT_MIN_M,
    INVARIANCE_CASES,
    INVARIANCE_TOL,
    ROBUST_SEEDS,
    ROTATION_DEG,
    SAMPLED_SCENARIO,
    SAMPLED_SPEEDS,
    TRANSLATION,
)
from baselines.reproduction.verdict import Checks, ClaimResult, failed, unexpected


def star_robustness(
    *, seeds: Iterable[int] = ROBUST_SEEDS, runs: Runs | None = None
) -> ClaimResult:
    """Random ``star`` starts: constant gain stays at the star, variable gain escapes to G."""
    seeds = check_seeds(seeds, "seeds")
    m = memo(runs)
    per_seed = []
    for seed in seeds:
        constant = star_facts(m.get("star", "sequential", seed=seed).result, centre=0)
        r = m.get("star", "sequential-variable", seed=seed).result
        variable = {**run_facts(r), "link_lengths": robot_links(r.final_positions)[1].tolist()}
        per_seed.append({"seed": seed, "constant": constant, "variable": variable})
    checks = {
        "constant gain: converged, no protected link lost, barrier kept": all(
            s["constant"]["converged"]
            and s["constant"]["links_lost"] == 0
            and barrier_kept(s["constant"])
            for s in per_seed
        ),
        "constant gain ends at the 120-degree star": all(at_star(s["constant"]) for s in per_seed),
        "variable gain: converged, no protected link lost": all(
            s["variable"]["converged"] and s["variable"]["links_lost"] == 0 for s in per_seed
        ),
        "variable gain ends in G(d1, d2)": all(s["variable"]["in_G"] for s in per_seed),
        "variable gain: every final link inside (d1-eta, d1+eta)": all(
            all_in_band(s["variable"]["link_lengths"]) for s in per_seed
        ),
    }
    flat = np.concatenate([s["constant"]["centre_gaps_deg"] for s in per_seed])
    escaped = sum(s["variable"]["in_G"] for s in per_seed)
    both = [s[gain] for s in per_seed for gain in ("constant", "variable")]
    lost, dropped = (sum(f[key] for f in both) for key in ("links_lost", "new_links_dropped"))
    return ClaimResult.from_checks(
        claim_id="robust-star",
        claim=f"Thm 4.2 / 4.4 on random stars, {format_seeds(seeds)} (beyond the paper)",
        paper_statement="Sec. 4: the constant gain keeps the star at 2 pi/3; the variable gain "
        "escapes it to G(d1, d2).",
        measured={"seeds": list(seeds), "per_seed": per_seed},
        checks=checks,
        summary=f"constant: centre angles {flat.min():.2f}-{flat.max():.2f} deg; variable: in G "
        f"{escaped}/{len(per_seed)}; protected links lost: {lost}, new links dropped: {dropped}",
    )


def invariance(
    *, cases: Sequence[tuple[str, str]] = INVARIANCE_CASES, runs: Runs | None = None
) -> ClaimResult:
    """Rotating and translating the start rotates and translates the outcome, step for step."""
    if not cases:
        raise ValueError(f"cases must hold at least one (scenario, controller), got {cases!r}")
    m = memo(runs)
    phi = math.radians(ROTATION_DEG)
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    shift = np.array(TRANSLATION)
    per_case = []
    for scenario, name in cases:
        base = m.get(scenario, name).result
        moved_start = base.positions[0] @ rot.T + shift
        moved = m.get(None, name, positions=tuple(map(tuple, moved_start.tolist()))).result
        expected = base.final_positions @ rot.T + shift
        per_case.append(
            {
                "scenario": scenario,
                "controller": name,
                "steps": int(base.n_steps),
                "moved_steps": int(moved.n_steps),
                "final_positions": moved.final_positions.tolist(),
                "expected_positions": expected.tolist(),
                "max_deviation": float(np.abs(moved.final_positions - expected).max()),
            }
        )
    checks = {
        "same number of steps": all(c["steps"] == c["moved_steps"] for c in per_case),
        f"final positions agree within {INVARIANCE_TOL:g} m": all(
            c["max_deviation"] <= INVARIANCE_TOL for c in per_case
        ),
    }
    return ClaimResult.from_checks(
        claim_id="robust-invariance",
        claim=f"Invariance under rotation ({ROTATION_DEG:g} deg) and translation "
        f"{TRANSLATION} m (beyond the paper)",
        paper_statement="Implicit in Sec. 2-5: the laws use relative positions only, so the "
        "outcome moves with the start.",
        measured={"per_case": per_case},
        checks=checks,
        summary="; ".join(
            f"{c['scenario']}/{c['controller']}: steps {c['steps']} vs {c['moved_steps']}, max "
            f"deviation {c['max_deviation']:.1e} m"
            for c in per_case
        ),
    )


def sampled_barrier(
    *, speeds: Sequence[float] = SAMPLED_SPEEDS, runs: Runs | None = None
) -> ClaimResult:
    """Beyond the paper: Theorem 3.2 in the sampled loop, Case 2 with and without the env's
    barrier guard (``EnvConfig.barrier_guard``), at the default step and at longer ones."""
    if not speeds:
        raise ValueError(f"speeds must hold at least one max_speed, got {speeds!r}")
    m = memo(runs)
    rows = []
    for speed in speeds:
        extra = (
            {} if speed == CONFIG.max_speed else {"max_speed": speed, "enforce_step_rule": False}
        )
        free = m.get(SAMPLED_SCENARIO, "sequential", **extra).result
        guarded = m.get(SAMPLED_SCENARIO, "sequential", barrier_guard=True, **extra).result
        rows.append(
            {
                "max_speed": speed,
                **run_facts(guarded),
                "guarded_steps": int((guarded.metrics["guarded_robots"] > 0).sum()),
                "same_run_as_unguarded": bool(
                    free.positions.shape == guarded.positions.shape
                    and np.array_equal(free.positions, guarded.positions)
                ),
                "unguarded_margin_mm": barrier_margin_mm(
                    extreme(free.confined_min, np.min), extreme(free.confined_max, np.max)
                ),
                "unguarded_links_lost": int(free.final_metrics["links_lost"]),
                "unguarded_in_G": bool(free.final_metrics["in_G"]),
            }
        )
    default = [r for r in rows if r["max_speed"] == CONFIG.max_speed]
    checks = {
        "guarded: no CONFINED link crosses psi's barrier at any step": all(
            barrier_kept(r) for r in rows
        ),
        "guarded: no protected link lost": all(r["links_lost"] == 0 for r in rows),
        "guarded: ends in G(d1, d2)": all(r["in_G"] for r in rows),
        "default step: the guard never acts (the run is the unguarded one)": all(
            r["guarded_steps"] == 0 and r["same_run_as_unguarded"] for r in default
        ),
    }
    return ClaimResult.from_checks(
        claim_id="sampled-barrier",
        claim="Thm 3.2 in the sampled loop, Case 2, max_speed "
        + ", ".join(f"{v:g}" for v in speeds)
        + " m/s, with and without the barrier guard (beyond the paper)",
        paper_statement="Sec. 3.2: psi's barrier keeps every CONFINED link in (d1 - eta, "
        "d1 + eta) and no link is lost (continuous time); the env's explicit step must keep it.",
        measured={"per_speed": rows},
        checks=checks,
        summary="; ".join(
            f"{r['max_speed']:g} m/s: unguarded barrier {r['unguarded_margin_mm']:.1f} mm"
            f" ({r['unguarded_links_lost']} lost, in G {r['unguarded_in_G']}), guarded "
            f"{barrier_margin_mm(r['confined_min'], r['confined_max']):.1f} mm "
            f"({r['guarded_steps']} steps shortened, {r['links_lost']} lost, in G {r['in_G']})"
            for r in rows
        ),
    )


def formation_outcome(
    scenario: str,
    controller: str,
    n_agents: int,
    seed: int,
    max_steps: int | None = None,
    barrier_guard: bool = True,
) -> dict[str, Any]:
    """One run's outcome for the extended-vs-faithful table (a top-level function: picklable).

    The env integrates with its barrier guard (``EnvConfig.barrier_guard``) unless
    ``barrier_guard`` is False, so Theorem 3.2's invariant holds in every sampled step whatever
    the law commands; ``guarded_steps`` says in how many steps the guard shortened a robot's step.

    Returns the final compactness, ``in_G`` (every robot in an in-band triangle), the fraction
    of robots in an in-band triangle, the largest angle error inside in-band triangles (deg), mean
    degree, protected links lost, new links dropped, centroid drift (m) and time to converge (s;
    ``None`` when the run did not converge within its budget).
    """
    guard = {"barrier_guard": True} if barrier_guard else {}
    run = Runs().get(
        scenario, controller, seed=seed, max_steps=max_steps, n_agents=n_agents, **guard
    )
    r, dt = run.result, run.env.config.dt
    m = r.final_metrics
    return {
        "scenario": scenario,
        "controller": controller,
        "n_agents": n_agents,
        "seed": seed,
        "budget": run.env.config.max_steps if max_steps is None else int(max_steps),
        "barrier_guard": bool(barrier_guard),
        "guarded_steps": int((r.metrics["guarded_robots"] > 0).sum()),
        "steps": int(r.n_steps),
        "compactness": float(m["compactness"]),
        "in_G": float(m["in_G"]),
        "fraction_in_band_triangle": float(m["fraction_in_band_triangle"]),
        "triangle_angle_error_deg": float(m["triangle_angle_error_deg"]),
        "mean_degree": float(m["mean_degree"]),
        "links_lost": int(m["links_lost"]),
        "new_links_dropped": int(m["new_links_dropped"]),
        "centroid_drift": centroid_drift(r),
        "converge_time_s": None if r.converged_step is None else r.converged_step * dt,
        "confined_min_m": _nan_to_none(np.nanmin(r.confined_min, initial=np.inf)),
        "confined_max_m": _nan_to_none(np.nanmax(r.confined_max, initial=-np.inf)),
        "start_clique_of_four": has_k4(r.positions[0]),
        "final_positions": r.final_positions.tolist(),
    }


def _nan_to_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def extended_no_drift(
    *, n_agents: int = DRIFT_AGENTS, max_steps: int = DRIFT_BUDGET, runs: Runs | None = None
) -> ClaimResult:
    """Beyond the paper: the faithful law drifts on a chain of N = 7; the extended law does not."""
    m = memo(runs)
    out: dict[str, Any] = {"n_agents": n_agents, "max_steps": max_steps}
    for name in ("sequential", "extended"):
        r = m.get("chain", name, n_agents=n_agents, max_steps=max_steps).result
        out[name] = {
            **run_facts(r),
            "drift": centroid_drift(r),
            "fraction_in_band_triangle": float(r.final_metrics["fraction_in_band_triangle"]),
        }
    seq, ext = out["sequential"], out["extended"]
    checks = {
        f"faithful law's centroid drifts > {FAITHFUL_DRIFT_MIN_M:g} m": seq["drift"]
        > FAITHFUL_DRIFT_MIN_M,
        "extended law converges": ext["converged"],
        "extended law ends in G(d1, d2): every robot in an in-band triangle": ext["in_G"],
        f"extended law's centroid drifts < {EXTENDED_DRIFT_MAX_M:g} m": ext["drift"]
        < EXTENDED_DRIFT_MAX_M,
    }
    return ClaimResult.from_checks(
        claim_id="extended-drift",
        claim=f"Extended law vs faithful on a chain of N = {n_agents}, {max_steps} steps "
        "(beyond the paper)",
        paper_statement="Not in the paper (theory stops at N = 4). Issue: the faithful triplet "
        "force has a non-zero resultant, so unbalanced formations translate; the extended law "
        "adds a reaction on the central agent.",
        measured=out,
        checks=checks,
        summary=f"drift: faithful {seq['drift']:.3f} m (converged: {seq['converged']}), extended "
        f"{ext['drift']:.4f} m (converged: {ext['converged']}, in G: {ext['in_G']}, in an "
        f"in-band triangle {ext['fraction_in_band_triangle']:.2f}, compactness "
        f"{ext['compactness']:.2f}, {links_text(ext)})",
        why=lambda checks: _drift_why(checks, max_steps),
    )


def _drift_why(checks: Checks, max_steps: int) -> str:
    if max_steps < DRIFT_BUDGET:
        return (
            f"{failed(checks)} The budget of {max_steps} steps is shorter than the "
            f"{DRIFT_BUDGET} steps this claim is stated for: the faithful formation has not "
            "translated far yet and the extended law has not settled."
        )
    return unexpected(checks)
