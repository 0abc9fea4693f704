"""``swarm-env reproduce``: every claim of the paper measured, judged and written up in one report.

:func:`reproduce` runs every claim of the plan (:mod:`baselines.reproduction.plan`; the claim
logic lives once, in the section modules, shared with ``tests/test_paper_claims.py``) with the
env's and the controllers' defaults, draws each claim's figure with
:mod:`baselines.reproduction.figures` from the same runs, measures Case 2's choice of d1
(:mod:`baselines.reproduction.d1_choice`), then runs the extended-vs-faithful comparison beyond
the paper, and writes into ``out_dir``:

* ``REPRODUCTION.md``: the claim table (claim, the paper's statement, our measured numbers,
  verdict), a "why" note for each claim that did not fully reproduce, the choice of d1, the
  extended-vs-faithful table, the figures and the parameters (:mod:`baselines.reproduction.report`);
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
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np

from baselines.reproduction import d1_choice, figures
from baselines.reproduction.beyond import formation_outcome
from baselines.reproduction.d1_choice import D1Choice
from baselines.reproduction.plan import (
    FULL_PLAN,
    QUICK_PLAN,
    Plan,
    RunTask,
    claim_tasks,
    extended_tasks,
    parameters,
)
from baselines.reproduction.report import render_report
from baselines.reproduction.runs import Runs
from baselines.reproduction.tables import aggregate, load_outcomes
from baselines.reproduction.verdict import ClaimResult
from baselines.tasks import Progress, run_tasks

__all__ = ["reproduce"]

REPORT_NAME = "REPRODUCTION.md"
JSON_NAME = "claims.json"
FIGURES: dict[str, str] = {
    "table-1": "fig09_cases_1_2.png",
    "thm-4.3": "fig10_case_3.png",
    "thm-4.4": "fig11_case_4.png",
    "case-5": "fig12_case_5.png",
}
"""Claim id -> file name of its figure (drawn by :data:`baselines.reproduction.figures.DRAWERS`)."""
BEYOND_FIGURE = "fig_beyond_final_formations.png"
"""Final formations at N = 20 and 100 beside the densest lattice."""
BEYOND_FIGURE_AGENTS: tuple[int, ...] = (20, 100)
D1_LABEL = "Case 2's choice of d1"
"""Progress label of the d1 comparison, measured after the claims."""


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
) -> tuple[list[ClaimResult], D1Choice]:
    """Every claim of ``plan`` in report order, each with its figure drawn into ``out_dir``, and
    the measured choice of d1.

    Here the claims share one :class:`~baselines.reproduction.runs.Runs` memo, which the figures
    and the d1 comparison read too; it is freed on return, before the extended table's process
    pool forks. With ``ray_address`` each claim is one Ray task with its own memo (runs are
    deterministic, so the numbers are the same); it draws its figure where it runs and returns
    the PNG, written here; the d1 comparison then runs here.
    """
    tasks = claim_tasks(plan)
    if ray_address is not None:
        jobs = [(fn, kwargs) for _, fn, kwargs in tasks]
        done = run_tasks(
            _claim_task,
            jobs,
            ray_address=ray_address,
            on_done=lambda k, _: bar.advance(tasks[k][0]),
        )
        results = []
        for result, png in done:
            if png is not None:
                path = out_dir / FIGURES[result.claim_id]
                path.write_bytes(png)
                result = replace(result, figure=path)
            results.append(result)
        choice = d1_choice.measure()
        bar.advance(D1_LABEL)
        return results, choice
    memo = Runs()
    results = []
    for label, fn, kwargs in tasks:
        result = fn(runs=memo, **kwargs)
        draw = figures.DRAWERS.get(result.claim_id)
        if draw is not None:
            result = replace(result, figure=draw(memo, out_dir / FIGURES[result.claim_id]))
        results.append(result)
        bar.advance(label)
    choice = d1_choice.measure(runs=memo)
    bar.advance(D1_LABEL)
    return results, choice


def _claim_task(
    fn: Callable[..., ClaimResult], kwargs: dict[str, Any]
) -> tuple[ClaimResult, bytes | None]:
    """One claim with its own memo, and its figure's PNG bytes (``None`` without a figure)."""
    import tempfile

    memo = Runs()
    result = fn(runs=memo, **kwargs)
    draw = figures.DRAWERS.get(result.claim_id)
    if draw is None:
        return result, None
    with tempfile.TemporaryDirectory() as folder:
        path = draw(memo, Path(folder) / FIGURES[result.claim_id])
        png = None if path is None else Path(path).read_bytes()
    return replace(result, figure=None), png


def run_extended(
    tasks: Sequence[RunTask],
    workers: int,
    bar: Progress,
    *,
    ray_address: str | None = None,
) -> list[dict[str, Any]]:
    """The outcome of every run of the extended-vs-faithful table, in ``tasks`` order: here, in
    a pool of ``workers`` processes, or one Ray task per run with ``ray_address``."""
    return run_tasks(
        formation_outcome,
        tasks,
        workers=workers,
        ray_address=ray_address,
        on_done=lambda k, _: bar.advance(_task_label(tasks[k])),
    )


def _task_label(task: RunTask) -> str:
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
        quick: run :data:`~baselines.reproduction.plan.QUICK_PLAN` (labelled as such in the
            report) instead of :data:`~baselines.reproduction.plan.FULL_PLAN`.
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
    bar = Progress(len(claim_tasks(plan)) + 1 + len(runs_of_table), enabled=progress)
    try:
        results, choice = run_claims(plan, out, bar, ray_address=ray_address)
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
        d1=choice,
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
