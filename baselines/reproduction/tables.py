"""The report's tables: the claim table, the extended-vs-faithful tables and their statistics.

:func:`aggregate` turns the extended table's per-run outcomes
(:func:`baselines.reproduction.beyond.formation_outcome`, run here or recorded by
``benchmarks/beyond_the_paper.py`` and read back with :func:`load_outcomes`) into one row per
cell; the ``*_table`` functions format rows and claim results as markdown.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from baselines.reproduction.measures import barrier_margin_mm
from baselines.reproduction.verdict import ClaimResult
from baselines.scoring import mean_ci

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
        compact = mean_ci([o["compactness"] for o in runs])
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
                # scoring's half-width is NaN below two runs; this table has always shown 0 there.
                "compactness_ci": compact["ci"] if compact["n"] >= 2 else 0.0,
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


def _margin_mm(o: dict[str, Any]) -> float | None:
    """Smallest distance (mm) of a run's CONFINED links to psi's barriers (negative: crossed)."""
    lo, hi = o.get("confined_min_m"), o.get("confined_max_m")
    if lo is None or hi is None:
        return None
    return barrier_margin_mm(lo, hi)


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


def claims_table(results: Sequence[ClaimResult]) -> str:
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
            barrier.append(barrier_margin_mm(lo, hi))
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


def why_notes(results: Sequence[ClaimResult]) -> str:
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
