"""``swarm-env reproduce``: every claim of the paper measured, judged and written up in one report.

:func:`reproduce` runs every claim of :mod:`baselines.claims` (the single source of the claim
logic, shared with ``tests/test_paper_claims.py``) with the env's and the controllers' defaults,
draws each claim's figure with :mod:`baselines.figures` from the same runs, then runs the
extended-vs-faithful comparison beyond the paper, and writes into ``out_dir``:

* ``REPRODUCTION.md``: the claim table (claim, the paper's statement, our measured numbers,
  verdict), a "why" note for each claim that did not fully reproduce, the extended-vs-faithful
  table, the parameters, and the figures;
* ``fig09_cases_1_2.png``, ``fig10_case_3.png``, ``fig11_case_4.png``, ``fig12_case_5.png``:
  the paper-style figures (Cases 1-2: initial / after dispersion / after compaction with
  trajectories; Case 3; Case 4 constant vs variable gain; Case 5 sequential vs Bishop);
* ``claims.json``: every claim's measured values, for scripts.

The full plan takes several minutes on one core (the 60 runs of the extended table dominate;
``workers`` spreads them over a process pool). ``quick=True`` runs a reduced plan in well under
a minute, for tests; the report says so in its first lines.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

import swarm_env
from baselines import claims, figures
from baselines.protocol import make_controller
from baselines.tasks import Progress, run_tasks

__all__ = ["Progress", "reproduce"]

REPORT_NAME = "REPRODUCTION.md"
JSON_NAME = "claims.json"
FIGURES: dict[str, str] = {
    "table-1": "fig09_cases_1_2.png",
    "thm-4.3": "fig10_case_3.png",
    "thm-4.4": "fig11_case_4.png",
    "case-5": "fig12_case_5.png",
}
"""Claim id -> file name of its figure (drawn by :data:`baselines.figures.DRAWERS`)."""
FIGURE_CAPTIONS: dict[str, str] = {
    "table-1": "Fig. 9: Cases 1 (left) and 2 (right): initial, after dispersion (u1 alone), after "
    "compaction (sequential, with trajectories).",
    "thm-4.3": "Fig. 10: Case 3, the three-robot chain under the sequential controller.",
    "thm-4.4": "Fig. 11: Case 4, initial; constant gain (eq. 4.2) stuck at the 120-degree star; "
    "variable gain (eqs. 4.4-4.5) reaching two triangles.",
    "case-5": "Fig. 12: Case 5, initial; sequential (side d1); Bishop (2011a)-style bearing-only "
    "law (pi/3 angles at an uncontrolled scale). Same axes in all panels.",
}
EXTENDED_CONTROLLERS: tuple[str, str] = ("sequential", "lattice")
"""Faithful eq. (5.2) and the any-N law of :mod:`baselines.lattice` (the "beyond the paper"
table; the ``extended`` law of :mod:`baselines.extended` is measured by claim 11)."""
HELD_OUT_SEEDS: tuple[int, ...] = tuple(range(5000, 5020))
"""Seeds of the "beyond the paper" table, disjoint from the tuning seeds of ``lattice``
(1000-1019, recorded in ``benchmarks/beyond_the_paper.py``)."""
BEYOND_FIGURE = "fig_beyond_final_formations.png"
"""Final formations at N = 20 and 100 beside the densest lattice."""
BEYOND_FIGURE_AGENTS: tuple[int, ...] = (20, 100)
Z_95 = 1.959963984540054
"""Two-sided 95 % normal quantile (Wilson interval of a share)."""
EXTENDED_COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("compactness", "compactness", ".2f"),
    ("in_G", "in G", ".2f"),
    ("fraction_in_band_triangle", "in band triangle", ".2f"),
    ("triangle_angle_error_deg", "triangle angle error (deg)", ".1f"),
    ("mean_degree", "mean degree", ".2f"),
    ("links_lost", "links lost (protected)", ".1f"),
    ("new_links_dropped", "new links dropped", ".1f"),
    ("centroid_drift", "centroid drift (m)", ".3f"),
)
"""Per-run outcomes the extended table averages over the seeds: key, header, format."""
MEAN_COLUMNS: tuple[str, ...] = tuple(key for key, _, _ in EXTENDED_COLUMNS)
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
    cluster_seeds=claims.CLUSTER_SEEDS,
    chain_seeds=tuple(range(5)),
    star_seeds=tuple(range(5)),
    invariance_cases=claims.INVARIANCE_CASES,
    drift_steps=claims.DRIFT_BUDGET,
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
    invariance_cases=claims.INVARIANCE_CASES[:1],
    drift_steps=400,
    ext_scenarios=("random_cluster", "chain"),
    ext_agents=(5,),
    ext_seeds=(0,),
    ext_max_steps=400,
)


def claim_tasks(plan: Plan) -> list[tuple[str, Callable[..., claims.ClaimResult], dict]]:
    """(label, claim function, keyword arguments) of every claim, in report order."""
    return [
        ("Thm 3.2, Case 1", claims.thm_3_2_case_1, {}),
        ("Thm 3.2, random clusters", claims.thm_3_2_random_clusters, {"seeds": plan.cluster_seeds}),
        ("Thm 4.3, Case 3", claims.thm_4_3_case_3, {}),
        ("Thm 4.2, Case 4 constant gain", claims.thm_4_2_case_4_constant, {}),
        ("Thm 4.4, Case 4 variable gain", claims.thm_4_4_case_4_variable, {}),
        (
            "Thm 4.1 / 5.1, chains of four",
            claims.thm_4_1_chain_of_four,
            {"seeds": plan.chain_seeds},
        ),
        ("Table 1, Cases 1 and 2", claims.table_1, {}),
        ("Case 5, sequential vs Bishop", claims.case_5, {}),
        ("random stars", claims.star_robustness, {"seeds": plan.star_seeds}),
        ("invariance", claims.invariance, {"cases": plan.invariance_cases}),
        ("extended vs faithful drift", claims.extended_no_drift, {"max_steps": plan.drift_steps}),
        ("sampled barrier", claims.sampled_barrier, {}),
    ]


def extended_tasks(plan: Plan) -> list[tuple[str, str, int, int, int | None]]:
    """(scenario, controller, N, seed, budget) of every run of the extended-vs-faithful table."""
    return [
        (scenario, name, n, seed, plan.ext_max_steps)
        for scenario in plan.ext_scenarios
        for n in plan.ext_agents
        for name in EXTENDED_CONTROLLERS
        for seed in plan.ext_seeds
    ]


def _outcome(task: tuple[str, str, int, int, int | None]) -> dict[str, Any]:
    return claims.formation_outcome(*task)


def aggregate(outcomes: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (scenario, N, controller), in first-seen order: means over the seeds.

    ``in_G`` is the share of runs that end in G(d1, d2); ``converge_time_s`` is the mean over the
    runs that converged (``None`` when none did).
    """
    groups: dict[tuple[str, int, str, int | None, bool, str | None], list[dict[str, Any]]] = {}
    for o in outcomes:
        key = (
            o["scenario"], o["n_agents"], o["controller"], o.get("budget"),
            bool(o.get("barrier_guard", False)), o.get("start_filter"),
        )
        groups.setdefault(key, []).append(o)
    rows = []
    for (scenario, n, name, budget, guard, start_filter), runs in groups.items():
        times = [o["converge_time_s"] for o in runs if o["converge_time_s"] is not None]
        compact = np.array([o["compactness"] for o in runs], dtype=np.float64)
        margins = [m for m in (_margin_mm(o) for o in runs) if m is not None]
        rows.append(
            {
                "scenario": scenario,
                "n_agents": n,
                "controller": name,
                "start_filter": start_filter,
                "budget": budget,
                "barrier_guard": guard,
                "guarded_runs": int(sum(o.get("guarded_steps", 0) > 0 for o in runs)),
                "seeds": len(runs),
                **{key: float(np.mean([o[key] for o in runs])) for key in MEAN_COLUMNS},
                "converged": len(times),
                "converge_time_s": float(np.mean(times)) if times else None,
                "in_G_ci": wilson(int(sum(o["in_G"] > 0.5 for o in runs)), len(runs)),
                "compactness_ci": mean_ci(compact),
                "links_lost_total": int(sum(o["links_lost"] for o in runs)),
                "k4_starts": int(sum(bool(o.get("start_clique_of_four")) for o in runs)),
                "barrier_margin_mm": min(margins) if margins else None,
                "seed_list": sorted(int(o["seed"]) for o in runs),
            }
        )
    return rows


def wilson(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson score interval of a share ``successes / n`` (``n >= 1``)."""
    p, z2 = successes / n, Z_95**2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z_95 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_ci(values: np.ndarray) -> float:
    """Half-width of the 95 % Student-t interval of the mean of ``values`` (0 for one value)."""
    n = len(values)
    if n < 2:
        return 0.0
    from scipy.stats import t

    return float(t.ppf(0.975, n - 1) * np.std(values, ddof=1) / math.sqrt(n))


def _margin_mm(o: dict[str, Any]) -> float | None:
    """Smallest distance (mm) of a run's CONFINED links to psi's barriers (negative: crossed)."""
    lo, hi = o.get("confined_min_m"), o.get("confined_max_m")
    if lo is None or hi is None:
        return None
    c = swarm_env.EnvConfig()
    return 1000.0 * min(lo - (c.d1 - c.eta), (c.d1 + c.eta) - hi)


def beyond_table(rows: Sequence[dict[str, Any]]) -> str:
    """The held-out table with 95 % intervals (:func:`aggregate`'s rows)."""
    header = [
        "scenario",
        "N",
        "controller",
        "budget (steps)",
        "runs",
        "in G (95 % CI)",
        "compactness (mean ± 95 % CI)",
        "protected links lost (total)",
        "smallest barrier margin (mm)",
        "starts with 4 mutually linked robots",
        "converged",
        "time to converge (s)",
        "runs the barrier guard acted in",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        lo, hi = r["in_G_ci"]
        cells = [
            *_cell_key(r),
            f"{r['in_G']:.2f} [{lo:.2f}, {hi:.2f}]",
            f"{r['compactness']:.3f} ± {r['compactness_ci']:.3f}",
            r["links_lost_total"],
            _fmt(r["barrier_margin_mm"], ".1f"),
            f"{r['k4_starts']}/{r['seeds']}",
            f"{r['converged']}/{r['seeds']}",
            _fmt(r["converge_time_s"], ".0f"),
            f"{r['guarded_runs']}/{r['seeds']}" if r.get("barrier_guard") else "guard off",
        ]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


START_FILTERS: dict[str, str] = {"no_k4": "no 4 mutually linked robots at the start"}
"""Labels of the start filters a recorded cell may carry (``benchmarks/beyond_the_paper.py``)."""


def _cell_key(row: dict[str, Any]) -> list[Any]:
    """The leading cells of an :func:`aggregate` row: scenario, N, controller, budget, runs."""
    name = row["controller"]
    return [
        _scenario_cell(row),
        row["n_agents"],
        "faithful `sequential`" if name == "sequential" else f"`{name}`",
        _fmt(row.get("budget"), "d"),
        row["seeds"],
    ]


def _scenario_cell(row: dict[str, Any]) -> str:
    start_filter = row.get("start_filter")
    if start_filter is None:
        return row["scenario"]
    return f"{row['scenario']}, {START_FILTERS.get(start_filter, start_filter)}"


def load_outcomes(path: str | Path) -> list[dict[str, Any]]:
    """Outcomes recorded one JSON object a line (``benchmarks/beyond_the_paper.py``).

    Raises:
        FileNotFoundError: no file at ``path``.
        ValueError: a line that is not a JSON object, or outcomes the table cannot aggregate,
            naming the file and the line or field.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"outcomes file {str(path)!r} is not UTF-8 text ({exc})") from None
    outcomes = []
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            outcome = json.loads(line)
        except json.JSONDecodeError as exc:
            raise ValueError(
                f"outcomes file {str(path)!r}, line {number}: not JSON ({exc})"
            ) from None
        if not isinstance(outcome, dict):
            raise ValueError(f"outcomes file {str(path)!r}, line {number}: not a JSON object")
        outcomes.append(outcome)
    if not outcomes:
        raise ValueError(f"outcomes file {str(path)!r} records no outcome")
    try:
        aggregate(outcomes)
    except KeyError as exc:
        raise ValueError(
            f"outcomes file {str(path)!r}: an outcome lacks the field {exc.args[0]!r} "
            "(record it with benchmarks/beyond_the_paper.py)"
        ) from None
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"outcomes file {str(path)!r}: a field has the wrong type ({exc})"
        ) from None
    return outcomes


def _cell(text: Any) -> str:
    """A markdown table cell: pipes escaped, on one line."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _fmt(value: float | None, spec: str) -> str:
    return "—" if value is None else format(value, spec)


def claims_table(results: Sequence[claims.ClaimResult]) -> str:
    """The markdown table claim / paper's statement / measured / verdict."""
    lines = [
        "| # | claim | paper's statement | our measured numbers | margin | verdict |",
        "|---|---|---|---|---|---|",
    ]
    for k, r in enumerate(results, 1):
        claim = r.claim + (f" ([figure]({r.figure.name}))" if r.figure is not None else "")
        verdict = r.verdict if r.verdict == "reproduced" else f"**{r.verdict}**"
        cells = [str(k), claim, r.paper_statement, r.summary, claim_margin(r.measured), verdict]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def _walk(value: Any) -> Iterator[dict[str, Any]]:
    """Every dict nested in ``value`` (itself included)."""
    if isinstance(value, dict):
        yield value
        for v in value.values():
            yield from _walk(v)
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from _walk(v)


def claim_margin(measured: dict[str, Any]) -> str:
    """The margins a claim holds by, read from every run it measured.

    ``barrier``: the smallest distance (mm) of a CONFINED link to psi's barriers d1 -+ eta over
    every step of every run (negative: crossed); ``compactness``: the smallest final
    compactness; ``angle error``: the largest deviation from 60 degrees of an angle inside an
    in-band triangle. A measure no run of the claim records is left out.
    """
    barrier, compact, angle = [], [], []
    for d in _walk(measured):
        lo, hi = d.get("confined_min"), d.get("confined_max")
        if isinstance(lo, float) and isinstance(hi, float) and math.isfinite(lo + hi):
            barrier.append(claims.barrier_margin_mm(lo, hi))
        if isinstance(d.get("compactness"), float):
            compact.append(d["compactness"])
        if isinstance(d.get("triangle_angle_error_deg"), float):
            angle.append(d["triangle_angle_error_deg"])
    parts = []
    if barrier:
        parts.append(f"barrier {min(barrier):.1f} mm")
    if compact:
        parts.append(f"compactness >= {min(compact):.2f}")
    if angle:
        parts.append(f"angle error <= {max(angle):.2f} deg")
    return "; ".join(parts) or "—"


def why_notes(results: Sequence[claims.ClaimResult]) -> str:
    """One paragraph per claim that did not fully reproduce (empty when all did)."""
    notes = []
    for k, r in enumerate(results, 1):
        if r.verdict != "reproduced":
            notes.append(f"**{k}. {r.claim}: {r.verdict}.** {r.why}")
    return "\n\n".join(notes)


def extended_table(rows: Sequence[dict[str, Any]]) -> str:
    """The markdown table of :func:`aggregate`'s rows."""
    header = ["scenario", "N", "controller", "budget (steps)", "seeds"]
    header += [title for _, title, _ in EXTENDED_COLUMNS] + ["converged", "time to converge (s)"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [
            *_cell_key(r),
            *(format(r[key], spec) for key, _, spec in EXTENDED_COLUMNS),
            f"{r['converged']}/{r['seeds']}",
            _fmt(r["converge_time_s"], ".0f"),
        ]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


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


def render_report(
    results: Sequence[claims.ClaimResult],
    rows: Sequence[dict[str, Any]],
    *,
    plan: Plan,
    elapsed_s: float,
    params: dict[str, Any],
    workers: int = 1,
    on_ray: bool = False,
    source: str | None = None,
    figure: Path | None = None,
) -> str:
    """The text of ``REPRODUCTION.md``: claims, why notes, beyond table, figures, parameters."""
    out = _claims_section(
        results, plan=plan, elapsed_s=elapsed_s, workers=workers, on_ray=on_ray
    )
    out += _d1_section()
    out += _extended_section(rows, plan=plan, params=params, source=source, figure=figure)
    out += _figures_section(results)
    out += _parameters_section(params)
    return "\n".join(out)


def _claims_section(
    results: Sequence[claims.ClaimResult],
    *,
    plan: Plan,
    elapsed_s: float,
    workers: int,
    on_ray: bool = False,
) -> list[str]:
    """The report's title, how it was made, the verdict counts, the claim table, the why notes."""
    counts = {v: sum(r.verdict == v for r in results) for v in claims.VERDICTS}
    command = "swarm-env reproduce --out DIR" + (" --quick" if plan.label == "quick" else "")
    if on_ray:
        where = "as Ray tasks"
    else:
        where = f"with {workers} worker process{'es' if workers > 1 else ''}"
    out = [
        "# Reproduction of *Distributed control of compact formations for multi-robot swarms*",
        "",
    ]
    if plan.label == "quick":
        out += [
            "> **QUICK MODE.** Fewer seeds, shortened budgets and N = "
            + ", ".join(map(str, plan.ext_agents))
            + " only in the extended table: a check of the pipeline, not the reported numbers. "
            "Run without `--quick` for those.",
            "",
        ]
    out += [
        f"Generated by `{command}` ({plan.label} plan) in {elapsed_s:.0f} s {where}. Every "
        "number below is "
        "measured by `baselines/claims.py`, the same code `tests/test_paper_claims.py` asserts "
        "on, with the env's and the controllers' defaults (listed at the end); nothing is tuned "
        "per claim. A verdict is `reproduced` when every check of the claim holds, `partial` "
        "when some do, `not reproduced` when none does.",
        "",
        f"**{counts['reproduced']} reproduced, {counts['partial']} partial, "
        f"{counts['not reproduced']} not reproduced** (of {len(results)} claims).",
        "",
        "## Claims",
        "",
        claims_table(results),
        "",
    ]
    notes = why_notes(results)
    if notes:
        out += ["## Why some claims did not fully reproduce", "", notes, ""]
    return out


def _extended_section(
    rows: Sequence[dict[str, Any]],
    *,
    plan: Plan,
    params: dict[str, Any],
    source: str | None = None,
    figure: Path | None = None,
) -> list[str]:
    """The "beyond the paper" section: what the tables measure, the tables, the figure."""
    budget = params["env"]["max_steps"] if plan.ext_max_steps is None else plan.ext_max_steps
    used = sorted({s for r in rows if not r.get("start_filter") for s in r.get("seed_list", ())})
    seeds = claims.format_seeds(used) if used else "no seeds"
    filtered = sorted({s for r in rows if r.get("start_filter") for s in r.get("seed_list", ())})
    if filtered:
        seeds += (
            f"; the rows on starts without four mutually linked robots take the first such "
            f"seeds from {filtered[0]} ({len(filtered)} seeds up to {filtered[-1]}, listed in "
            "claims.json)"
        )
    origin = (
        f"The runs were recorded by `benchmarks/beyond_the_paper.py` into `{source}` (the same "
        "`baselines.claims.formation_outcome` this command runs) and read back here."
        if source
        else "The runs were made by this command."
    )
    out = [
        "## Beyond the paper: faithful vs `lattice` at any N",
        "",
        "The theory stops at N = 4. Faithful `sequential` is eq. (5.2) as the paper states it; "
        "`lattice` (baselines/lattice.py, off by default; derivation in "
        "docs/beyond_the_paper.md) keeps eq. (3.2)'s potentials and eq. (4.2)'s angle term and "
        "adds a capped gamma, a lattice spring to d1 on links inside (d1 - eta, d2], angle terms "
        "between angularly adjacent neighbours only (with the centre's reaction), a damping by "
        "the links' stiffness and a safeguard that keeps every confined link inside psi's "
        "barrier in each sampled step. Its defaults were tuned on seeds 1000-1039 only; the "
        f"rows below are held-out seeds ({seeds}), one run each of at most the row's budget "
        f"of steps ({budget} steps = {budget * params['env']['dt']:g} s unless the row says "
        "otherwise). Every run integrates with the env's barrier guard "
        "(`EnvConfig.barrier_guard`), which halves a robot's step whenever it would carry a "
        "protected link across its barrier, so no law can break Theorem 3.2's invariant in the "
        f"sampled loop; the last column says in how many runs it acted. {origin} A run stops "
        f"when every commanded speed stays below {params['env']['convergence_speed']:g} m/s "
        "for the loop's window. The "
        "measures are the env's, at the end of the run: compactness is the links in psi's band "
        "(d1 - eta, d1 + eta) over a(N) = floor(3N - sqrt(12N - 3)), the most unit-distance "
        "pairs N points can have (1.0: the triangular lattice); in G is the share of runs in "
        "which every robot is a vertex of an in-band triangle (G(d1, d2)); in band triangle is "
        "the share of robots that are; the triangle angle error is the largest deviation of an "
        "angle of an in-band triangle from 60 deg. Links lost counts the protected links "
        "broken during the run (held since the reset or CONFINED: what Theorem 3.2 keeps); "
        "new links dropped counts the NEW links that appeared and broke again, each pair once. "
        "Centroid drift is the distance between the swarm's centroid at the start and at the "
        "end; the time to converge averages the converged runs only.",
        "",
        extended_table(rows),
        "",
        "The same runs with 95 % intervals (Wilson for the share in G, Student t for the mean "
        "compactness). The barrier margin is the smallest distance of any CONFINED link to "
        "psi's barriers d1 -+ eta over every step of every run. A start holding four mutually "
        "linked robots cannot end with all six of their links in the band without breaking a "
        "link held since reset (a protected link): that bounds both in G and compactness.",
        "",
        beyond_table(rows),
        "",
    ]
    if figure is not None:
        caption = (
            "Final formations of random clusters (first held-out seed of each controller) "
            "beside the densest lattice; dark: links in psi's band, light: other links within d2."
        )
        out += [f"![{caption}]({figure.name})", "", f"*{caption}*", ""]
    return out


D1_CHOICE_TABLE = Path(__file__).resolve().parents[1] / "benchmarks" / "results" / "d1_choice.md"
"""Measured by ``benchmarks/d1_choice.py`` (not rerun here)."""


def _d1_section() -> list[str]:
    """Case 2's d1: the measured choice between d1 = 1.0 and a d1 that keeps A2-A3 in I(d1)."""
    out = [
        "## Case 2 and the choice of d1",
        "",
        "Case 2's A2-A3 link starts at 1.044 m, outside I(d1) at d1 = 1.0, which Theorems 3.2 "
        "and 5.1 assume. A d1 in [1.044, d2 - eta) puts it inside, which at d2 = 1.1 needs "
        "eta <= 0.055. Measured (`benchmarks/d1_choice.py`): at d1 = 1.045, eta = 0.05 every "
        "case starts in I(d1), but the faithful law's sampled loop crosses psi's inner barrier "
        "in Case 2 by 6.5 mm; at d1 = 1.0 the barrier holds by 1.4 mm. The report keeps d1 = 1.0 "
        "with the env's rule stated: a link first seen beyond d1 + switch_tol starts NEW (the "
        "paper's t** needs beta(0) > d2**2, which A2-A3 does not have), is protected because it "
        "is held at reset, and is CONFINED at step 2 (1.016 m) and kept.",
        "",
    ]
    if D1_CHOICE_TABLE.is_file():
        out += [D1_CHOICE_TABLE.read_text(encoding="utf-8").strip(), ""]
    return out


def _figures_section(results: Sequence[claims.ClaimResult]) -> list[str]:
    """Every drawn figure with its caption, in file-name order."""
    out = ["## Figures", ""]
    for r in sorted(results, key=lambda r: "" if r.figure is None else r.figure.name):
        if r.figure is not None:
            caption = FIGURE_CAPTIONS.get(r.claim_id, r.claim)
            out += [f"![{caption}]({r.figure.name})", "", f"*{caption}*", ""]
    return out


def _parameters_section(params: dict[str, Any]) -> list[str]:
    """The env defaults and every reported controller's parameters."""
    out = [
        "## Parameters",
        "",
        "Env (`swarm_env.EnvConfig` defaults): "
        + ", ".join(f"`{k} = {v!r}`" for k, v in params["env"].items())
        + ".",
        "",
    ]
    for name, p in params["controllers"].items():
        listed = ", ".join(f"`{k} = {v}`" for k, v in p.items()) or "none"
        out.append(f"* `{name}`: {listed}")
    out.append("")
    return out


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return value.name
    raise TypeError(f"not JSON serialisable: {value!r}")


def run_claims(
    plan: Plan, out_dir: Path, bar: Progress, *, ray_address: str | None = None
) -> list[claims.ClaimResult]:
    """Every claim of ``plan`` in report order, each with its figure drawn into ``out_dir``.

    Here the claims share one :class:`baselines.claims.Runs` memo, which the figures read too; it
    is freed on return, before the extended table's process pool forks. With ``ray_address``
    each claim is one Ray task with its own memo (runs are deterministic, so the numbers are the
    same); it draws its figure where it runs and returns the PNG, written here.
    """
    tasks = claim_tasks(plan)
    if ray_address is not None:
        jobs = [(fn, kwargs) for _, fn, kwargs in tasks]
        done = run_tasks(
            _claim_task, jobs, ray_address=ray_address,
            on_done=lambda k, _: bar.advance(tasks[k][0]),
        )
        results = []
        for result, png in done:
            if png is not None:
                path = out_dir / FIGURES[result.claim_id]
                path.write_bytes(png)
                result = replace(result, figure=path)
            results.append(result)
        return results
    memo = claims.Runs()
    results = []
    for label, fn, kwargs in tasks:
        result = fn(runs=memo, **kwargs)
        draw = figures.DRAWERS.get(result.claim_id)
        if draw is not None:
            result = replace(result, figure=draw(memo, out_dir / FIGURES[result.claim_id]))
        results.append(result)
        bar.advance(label)
    return results


def _claim_task(
    fn: Callable[..., claims.ClaimResult], kwargs: dict[str, Any]
) -> tuple[claims.ClaimResult, bytes | None]:
    """One claim with its own memo, and its figure's PNG bytes (``None`` without a figure)."""
    import tempfile

    memo = claims.Runs()
    result = fn(runs=memo, **kwargs)
    draw = figures.DRAWERS.get(result.claim_id)
    if draw is None:
        return result, None
    with tempfile.TemporaryDirectory() as folder:
        path = draw(memo, Path(folder) / FIGURES[result.claim_id])
        png = None if path is None else Path(path).read_bytes()
    return replace(result, figure=None), png


def run_extended(
    tasks: Sequence[tuple[str, str, int, int, int | None]],
    workers: int,
    bar: Progress,
    *,
    ray_address: str | None = None,
) -> list[dict[str, Any]]:
    """The outcome of every run of the extended-vs-faithful table, in ``tasks`` order: here, in
    a pool of ``workers`` processes, or one Ray task per run with ``ray_address``."""
    return run_tasks(
        claims.formation_outcome, tasks, workers=workers, ray_address=ray_address,
        on_done=lambda k, _: bar.advance(_task_label(tasks[k])),
    )


def _task_label(task: tuple[str, str, int, int, int | None]) -> str:
    return f"{task[1]} on {task[0]}, N = {task[2]}, seed {task[3]}"


def reproduce(
    out_dir: str | Path,
    *,
    quick: bool = False,
    progress: bool = True,
    workers: int = 1,
    ray_address: str | None = None,
    beyond: str | Path | None = None,
) -> Path:
    """Run every claim and the extended table; write the report and figures into ``out_dir``.

    Args:
        out_dir: output folder, created if needed; existing report files are overwritten.
        quick: run :data:`QUICK_PLAN` (labelled as such in the report) instead of
            :data:`FULL_PLAN`.
        progress: show a progress bar (tqdm if importable, else lines on stderr).
        workers: processes for the extended table's runs, ``>= 1`` (1: in this process).
        ray_address: run each claim and each run of the extended table as one Ray task there
            (``auto``, ``HOST:PORT`` or ``local``; :func:`baselines.tasks.run_tasks`) instead;
            the numbers are the same. Needs the ``ray`` extra.
        beyond: a JSON-lines file of recorded outcomes (``benchmarks/beyond_the_paper.py``) to
            build the "beyond the paper" table from, instead of running the plan's cells.

    Returns:
        The path of ``REPRODUCTION.md``.
    """
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plan = QUICK_PLAN if quick else FULL_PLAN
    runs_of_table = [] if beyond is not None else extended_tasks(plan)
    # Read the recorded outcomes before any claim runs: a bad file costs nothing.
    recorded = None if beyond is None else load_outcomes(beyond)
    bar = Progress(len(claim_tasks(plan)) + len(runs_of_table), enabled=progress)
    try:
        results = run_claims(plan, out, bar, ray_address=ray_address)
        if recorded is None:
            outcomes = run_extended(runs_of_table, workers, bar, ray_address=ray_address)
        else:
            outcomes = recorded
    finally:
        bar.close()
    rows = aggregate(outcomes)
    figure = figures.fig_final_formations(
        outcomes, out / BEYOND_FIGURE, agents=BEYOND_FIGURE_AGENTS
    )
    params = parameters()
    text = render_report(
        results,
        rows,
        plan=plan,
        elapsed_s=time.perf_counter() - start,
        params=params,
        workers=workers,
        on_ray=ray_address is not None,
        source=None if beyond is None else Path(beyond).name,
        figure=figure,
    )
    report = out / REPORT_NAME
    report.write_text(text, encoding="utf-8")
    payload = {
        "plan": asdict(plan),
        "parameters": params,
        "claims": [asdict(r) for r in results],
        "extended": {
            "rows": rows,
            "runs": [{k: v for k, v in o.items() if k != "final_positions"} for o in outcomes],
        },
    }
    (out / JSON_NAME).write_text(
        json.dumps(payload, indent=1, default=_json_default) + "\n", encoding="utf-8"
    )
    return report
