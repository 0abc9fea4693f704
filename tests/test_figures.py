"""Tests of baselines.reproduction.figures: the figures draw from the claims' runs; the claims
draw nothing."""

from __future__ import annotations

import inspect
import subprocess
import sys
from pathlib import Path

import pytest

from baselines.reproduction import figures, plan, report, reproduce, section_4
from baselines.reproduction.runs import Runs

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_every_report_figure_has_a_drawer() -> None:
    assert set(figures.DRAWERS) == set(reproduce.FIGURES) == set(report.figure_captions())


@pytest.mark.parametrize("task", plan.claim_tasks(plan.FULL_PLAN), ids=lambda t: t[0])
def test_claim_functions_take_no_figure(task: tuple) -> None:
    _, fn, _ = task
    assert "figure" not in inspect.signature(fn).parameters, fn.__name__


def test_claims_import_neither_figures_nor_the_report_nor_matplotlib() -> None:
    """The layers contract in pyproject.toml checks this statically; here, at run time."""
    code = (
        "import sys\n"
        "import baselines.reproduction.section_3, baselines.reproduction.section_4\n"
        "import baselines.reproduction.section_6, baselines.reproduction.beyond\n"
        "print(sorted(m for m in ('baselines.reproduction.figures', "
        "'baselines.reproduction.report', 'baselines.reproduction.reproduce', "
        "'baselines.reproduction.cli', 'baselines.cli', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_figure_reuses_the_claims_runs(tmp_path: Path) -> None:
    memo = Runs()
    result = section_4.thm_4_3_case_3(runs=memo)
    assert result.figure is None
    cached = dict(memo.cache)
    path = figures.fig_10_case_3(memo, tmp_path / "sub" / "fig10.png")
    assert path == tmp_path / "sub" / "fig10.png"
    assert path.read_bytes().startswith(PNG_SIGNATURE)
    assert memo.cache == cached  # drawn from the claim's run, nothing re-run


def test_frames_of_has_the_run_stages() -> None:
    run = Runs().get("paper_case_3", "sequential")
    panels = figures.frames_of(run.env, run.result, "t")
    r = run.result
    assert r.dispersion_step  # Case 3 disperses, then compacts: three stages
    assert [p.title for p in panels] == [
        "t: initial",
        f"t: after dispersion (step {r.dispersion_step})",
        f"t: final (step {r.n_steps})",
    ]
