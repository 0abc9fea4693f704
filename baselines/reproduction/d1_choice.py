"""Case 2's d1: the default d1 = 1.0 against a d1 that puts Table 1's A2-A3 link inside I(d1).

Table 1's Case 2 starts with the A2-A3 link at 1.044 m. With d1 = 1.0 that start is outside
I(d1) (Theorems 3.2 and 5.1 assume every linked pair within d1); a d1 in [1.044, d2 - eta)
would put it inside. :func:`measure` runs the paper's five cases with the paper's controllers
at both choices (:data:`CHOICES`, switch_tol = min(0.02, eta / 2)) and Case 2 with ``lattice``:
whether each start is in I(d1), whether the run ends in G, protected links lost, and the smallest
distance of a CONFINED link to psi's barriers (negative: crossed). The report's "choice of d1"
section is filled from it, and ``benchmarks/d1_choice.py`` writes the same table to
``benchmarks/results/d1_choice.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.reproduction.measures import link_history
from baselines.reproduction.runs import Runs, memo
from baselines.reproduction.tolerances import CONFIG, TABLE_1_WATCHED_LINKS

CHOICES: tuple[tuple[float, float], ...] = ((1.0, 0.08), (1.045, 0.05))
"""(d1, eta) pairs (m): the default, and the smallest d1 >= 1.044 with the widest eta it allows."""
CASE_CONTROLLER: dict[int, str] = {
    1: "sequential",
    2: "sequential",
    3: "sequential",
    4: "sequential-variable",
    5: "sequential",
}
"""The controller each paper case is run with (Case 4 needs the variable gain to reach G)."""
WATCHED_CASE = 2
"""The case whose start link lies outside I(d1) at the default d1."""
EXTRA_CONTROLLER = "lattice"
"""Run on :data:`WATCHED_CASE` at each choice beside the faithful law."""
SWITCH_TOL_MAX = 0.02
"""(m) switch_tol at each choice: this, or eta / 2 when smaller (it must stay below eta)."""


@dataclass(frozen=True)
class D1Choice:
    """The measured choice of d1.

    Attributes:
        rows: one per (d1, eta, case, controller), in :data:`CHOICES` order (see :func:`row`).
        watched: :func:`~baselines.reproduction.measures.link_history` of Case 2's A2-A3 link
            in the faithful law's run at the default d1.
    """

    rows: tuple[dict[str, Any], ...]
    watched: dict[str, Any]

    def find(self, d1: float, case: int, controller: str) -> dict[str, Any]:
        """The row of ``controller`` on ``case`` at ``d1``."""
        for r in self.rows:
            if (r["d1"], r["case"], r["controller"]) == (d1, case, controller):
                return r
        raise KeyError(f"no d1 choice row for d1 = {d1}, case {case}, {controller!r}")


def overrides(d1: float, eta: float) -> dict[str, float]:
    """The EnvConfig fields that differ from the defaults at (d1, eta): a default run is shared."""
    wanted = {"d1": d1, "eta": eta, "switch_tol": min(SWITCH_TOL_MAX, eta / 2)}
    return {k: v for k, v in wanted.items() if getattr(CONFIG, k) != v}


def row(runs: Runs, d1: float, eta: float, case: int, controller: str) -> dict[str, Any]:
    """One run of the comparison: the start against I(d1), the end, the barrier margins (mm)."""
    run = runs.get(f"paper_case_{case}", controller, **overrides(d1, eta))
    r = run.result
    p = r.positions[0]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    linked = (d > 0) & (d <= run.env.config.d2)
    m = r.final_metrics
    inner = 1000 * (float(np.nanmin(r.confined_min)) - (d1 - eta))
    outer = 1000 * ((d1 + eta) - float(np.nanmax(r.confined_max)))
    return {
        "d1": d1,
        "eta": eta,
        "case": case,
        "controller": controller,
        "start_in_I": bool((d[linked] <= d1).all()),
        "longest_start_link": float(d[linked].max()),
        "in_G": bool(m["in_G"]),
        "links_lost": int(m["links_lost"]),
        "new_links_dropped": int(m["new_links_dropped"]),
        "inner_margin_mm": inner,
        "outer_margin_mm": outer,
        "margin_mm": min(inner, outer),
    }


def measure(*, runs: Runs | None = None) -> D1Choice:
    """Every row of the comparison and the watched link's history (the default runs are shared
    with the claims through ``runs``)."""
    m = memo(runs)
    rows = []
    for d1, eta in CHOICES:
        for case, controller in sorted(CASE_CONTROLLER.items()):
            rows.append(row(m, d1, eta, case, controller))
        rows.append(row(m, d1, eta, WATCHED_CASE, EXTRA_CONTROLLER))
    (pair,) = TABLE_1_WATCHED_LINKS[f"paper_case_{WATCHED_CASE}"]
    run = m.get(f"paper_case_{WATCHED_CASE}", CASE_CONTROLLER[WATCHED_CASE])
    return D1Choice(rows=tuple(rows), watched=link_history(run.result, *pair))


def table(choice: D1Choice) -> str:
    """The markdown table of :func:`measure`'s rows."""
    lines = [
        "| d1 (m) | eta (m) | case | controller | start in I(d1) | longest start link (m) | "
        "in G | protected links lost | new links dropped | barrier margin (mm) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in choice.rows:
        lines.append(
            f"| {r['d1']:g} | {r['eta']:g} | {r['case']} | `{r['controller']}` | "
            f"{r['start_in_I']} | {r['longest_start_link']:.3f} | {r['in_G']} | "
            f"{r['links_lost']} | {r['new_links_dropped']} | {r['margin_mm']:.1f} |"
        )
    return "\n".join(lines)
