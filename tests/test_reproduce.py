"""Tests of baselines.reproduction's report and ``swarm-env reproduce``: one quick end-to-end
report, units."""

from __future__ import annotations

import argparse
import io
import json
import re
import sys
from pathlib import Path
from typing import Any

import pytest

from baselines.reproduction import plan, report, reproduce, tables
from baselines.reproduction.cli import add_reproduce_command
from baselines.reproduction.d1_choice import D1Choice
from baselines.reproduction.verdict import VERDICTS, ClaimResult
from baselines.tasks import Progress

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

REPO_ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MAX_FIGURE_BYTES = 500_000
"""Figures are committed with the report: each stays under 500 kB."""
QUICK_WORKERS = 2
"""The quick run spreads its extended runs over a pool, so the pool path is exercised too."""


def parser() -> argparse.ArgumentParser:
    """A parser with only the reproduce subcommand (independent of installed entry points)."""
    p = argparse.ArgumentParser(prog="swarm-env")
    add_reproduce_command(p.add_subparsers(dest="command", required=True))
    return p


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The quick report, written once through the CLI handler; (out dir, stdout)."""
    out = tmp_path_factory.mktemp("reproduction")
    args = parser().parse_args(
        [
            "reproduce",
            "--out",
            str(out),
            "--quick",
            "--no-progress",
            "--workers",
            str(QUICK_WORKERS),
        ]
    )
    stdout = io.StringIO()
    old, sys.stdout = sys.stdout, stdout
    try:
        assert args.func(args) == 0
    finally:
        sys.stdout = old
    return out, stdout.getvalue()


def table_rows(text: str, header: str) -> list[list[str]]:
    """Cells of the markdown table whose header row starts with ``header``."""
    lines = text.splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith(header))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]])
    return rows


# ---------------------------------------------------------------------------------------------
# The quick end-to-end report.


def test_quick_report_is_written_and_labelled(quick_report: tuple[Path, str]) -> None:
    out, stdout = quick_report
    report = out / reproduce.REPORT_NAME
    assert stdout.strip() == f"report: {report}"
    text = report.read_text(encoding="utf-8")
    assert "QUICK MODE" in text.splitlines()[2]
    assert "--quick" in text


def test_quick_report_has_one_row_per_claim(quick_report: tuple[Path, str]) -> None:
    out, _ = quick_report
    text = (out / reproduce.REPORT_NAME).read_text(encoding="utf-8")
    rows = table_rows(text, "| # | claim |")
    payload = json.loads((out / reproduce.JSON_NAME).read_text(encoding="utf-8"))
    n_claims = len(plan.claim_tasks(plan.QUICK_PLAN))
    assert len(rows) == len(payload["claims"]) == n_claims
    for row, claim in zip(rows, payload["claims"], strict=True):
        assert len(row) == 6
        assert row[5].strip("*") == claim["verdict"] in VERDICTS
        assert claim["measured"]["checks"], claim["claim_id"]


def test_every_partial_claim_has_a_why_note(quick_report: tuple[Path, str]) -> None:
    out, _ = quick_report
    text = (out / reproduce.REPORT_NAME).read_text(encoding="utf-8")
    payload = json.loads((out / reproduce.JSON_NAME).read_text(encoding="utf-8"))
    not_reproduced = [c for c in payload["claims"] if c["verdict"] != "reproduced"]
    # The quick plan's cluster seeds 8 and 9 end outside F, and Table 1 never fully reproduces.
    assert {c["claim_id"] for c in not_reproduced} >= {"thm-3.2-random", "table-1"}
    for c in not_reproduced:
        assert c["why"] and c["why"] in text, c["claim_id"]


def test_quick_report_figures_exist_and_are_small(quick_report: tuple[Path, str]) -> None:
    out, _ = quick_report
    text = (out / reproduce.REPORT_NAME).read_text(encoding="utf-8")
    for name in reproduce.FIGURES.values():
        path = out / name
        data = path.read_bytes()
        assert data.startswith(PNG_SIGNATURE), name
        assert len(data) < MAX_FIGURE_BYTES, (name, len(data))
        assert f"]({name})" in text, name


def test_quick_extended_table_has_every_cell(quick_report: tuple[Path, str]) -> None:
    out, _ = quick_report
    text = (out / reproduce.REPORT_NAME).read_text(encoding="utf-8")
    rows = table_rows(text, "| scenario | N |")
    header = next(line for line in text.splitlines() if line.startswith("| scenario | N |"))
    columns = [c.strip() for c in header.split("|")[1:-1]]
    quick = plan.QUICK_PLAN
    expected = len(quick.ext_scenarios) * len(quick.ext_agents) * len(plan.EXTENDED_CONTROLLERS)
    assert len(rows) == expected
    assert {r[0] for r in rows} == set(quick.ext_scenarios)
    seeds = len(quick.ext_seeds)
    for r in rows:
        cell = dict(zip(columns, r, strict=True))
        for name in ("compactness", "in G", "in band triangle"):
            assert 0.0 <= float(cell[name]) <= 1.0, cell
        assert float(cell["links lost (protected)"]) >= 0, cell
        assert float(cell["new links dropped"]) >= 0, cell
        assert cell["converged"] in {f"{k}/{seeds}" for k in range(seeds + 1)}


# ---------------------------------------------------------------------------------------------
# Units.


def outcome(controller: str, seed: int, time_s: float | None, **values: float) -> dict[str, Any]:
    base = {
        "scenario": "chain",
        "controller": controller,
        "n_agents": 7,
        "seed": seed,
        "steps": 10,
        "compactness": 1.0,
        "in_G": 1.0,
        "fraction_in_band_triangle": 1.0,
        "triangle_angle_error_deg": 0.0,
        "mean_degree": 2.0,
        "links_lost": 0,
        "new_links_dropped": 0,
        "centroid_drift": 0.0,
        "converge_time_s": time_s,
    }
    return {**base, **values}


def test_aggregate_by_hand() -> None:
    rows = tables.aggregate(
        [
            outcome("sequential", 0, None, fraction_in_band_triangle=0.5, in_G=0.0, links_lost=2),
            outcome("sequential", 1, None, fraction_in_band_triangle=1.0, new_links_dropped=3),
            outcome("extended", 0, 10.0, centroid_drift=0.2),
            outcome("extended", 1, None, centroid_drift=0.4),
            outcome("extended", 2, 30.0, centroid_drift=0.6),
        ]
    )
    assert [r["controller"] for r in rows] == ["sequential", "extended"]
    seq, ext = rows
    assert seq["seeds"] == 2 and seq["converged"] == 0 and seq["converge_time_s"] is None
    assert seq["fraction_in_band_triangle"] == pytest.approx(0.75)
    assert seq["in_G"] == pytest.approx(0.5)
    assert seq["links_lost"] == pytest.approx(1.0)
    assert seq["new_links_dropped"] == pytest.approx(1.5)
    assert ext["seeds"] == 3 and ext["converged"] == 2
    # The time to converge averages the converged runs only.
    assert ext["converge_time_s"] == pytest.approx(20.0)
    assert ext["centroid_drift"] == pytest.approx(0.4)
    table = tables.extended_table(rows)
    assert "| 0/2 | — |" in table and "| 2/3 | 20 |" in table


def result(verdict: str, why: str = "", summary: str = "a |b| c") -> ClaimResult:
    return ClaimResult(
        claim_id=f"id-{verdict}",
        claim=f"claim {verdict}",
        paper_statement="statement",
        measured={"checks": {}},
        summary=summary,
        verdict=verdict,  # type: ignore[arg-type]
        why=why,
    )


def test_claims_table_escapes_pipes_and_marks_verdicts() -> None:
    table = tables.claims_table([result("reproduced"), result("partial", why="reason")])
    lines = table.splitlines()
    assert len(lines) == 4
    assert "a \\|b\\| c" in lines[2]
    assert lines[2].endswith("| — | reproduced |")
    assert lines[3].endswith("| **partial** |")


def test_why_notes_only_for_claims_not_fully_reproduced() -> None:
    notes = tables.why_notes(
        [result("reproduced"), result("not reproduced", why="no reason to hide")]
    )
    assert notes == "**2. claim not reproduced: not reproduced.** no reason to hide"
    assert tables.why_notes([result("reproduced")]) == ""


def d1_row(d1: float, controller: str, margin_mm: float, start_in_i: bool = True) -> dict:
    return {
        "d1": d1,
        "eta": 0.08 if d1 == 1.0 else 0.05,
        "case": 2,
        "controller": controller,
        "start_in_I": start_in_i,
        "longest_start_link": 1.05,
        "in_G": True,
        "links_lost": 0,
        "new_links_dropped": 0,
        "inner_margin_mm": margin_mm,
        "outer_margin_mm": 50.0,
        "margin_mm": margin_mm,
    }


def fake_d1_choice(alt_margin_mm: float = -3.2, default_margin_mm: float = 2.7) -> D1Choice:
    """A d1 comparison with made-up numbers: the report must show these, not typed-in ones."""
    watched = {
        "pair": [1, 2],
        "start_length": 1.0517,
        "start_phase": "NEW",
        "held_at_reset": True,
        "confined_step": 7,
        "confined_length": 1.0123,
        "dropped_steps": [],
        "final_length": 1.0,
        "final_phase": "CONFINED",
        "fate": "confined",
    }
    rows = (
        d1_row(1.0, "sequential", default_margin_mm, start_in_i=False),
        d1_row(1.045, "sequential", alt_margin_mm),
    )
    return D1Choice(rows=rows, watched=watched)


PARAMS = {"env": {"max_steps": 3000, "dt": 0.05, "convergence_speed": 1e-3}, "controllers": {}}


def test_full_report_is_not_labelled_quick() -> None:
    text = report.render_report(
        [result("reproduced")],
        [],
        plan=plan.FULL_PLAN,
        elapsed_s=1.0,
        params=PARAMS,
        d1=fake_d1_choice(),
    )
    assert "QUICK" not in text
    assert "`swarm-env reproduce --out DIR` (full plan)" in text
    assert "**1 reproduced, 0 partial, 0 not reproduced**" in text


def test_progress_falls_back_to_lines_without_tqdm(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "tqdm", None)  # makes `from tqdm import tqdm` fail
    stream = io.StringIO()
    bar = Progress(2, stream=stream)
    bar.advance("first")
    bar.advance("second")
    bar.close()
    lines = stream.getvalue().splitlines()
    assert [line.split(" (")[0] for line in lines] == ["[1/2] first", "[2/2] second"]


def test_progress_disabled_prints_nothing() -> None:
    stream = io.StringIO()
    bar = Progress(1, enabled=False, stream=stream)
    bar.advance("task")
    bar.close()
    assert stream.getvalue() == "" and bar.done == 1


@pytest.mark.parametrize("workers", [0, -1, 1.5, True])
def test_reproduce_rejects_bad_workers(workers: Any, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        reproduce.reproduce(tmp_path, workers=workers)
    assert not (tmp_path / reproduce.REPORT_NAME).exists()


def test_cli_requires_out() -> None:
    with pytest.raises(SystemExit):
        parser().parse_args(["reproduce"])
    args = parser().parse_args(["reproduce", "--out", "x"])
    assert args.out == Path("x") and not args.quick and args.workers == 1


def test_entry_point_is_declared() -> None:
    pyproject = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    commands = pyproject["project"]["entry-points"]["swarm_env.commands"]
    assert commands["reproduce"] == "baselines.reproduction.cli:add_reproduce_command"


def test_intervals_by_hand() -> None:
    lo, hi = tables.wilson(20, 20)
    assert hi == 1.0 and lo == pytest.approx(0.8389, abs=1e-4)
    lo, hi = tables.wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    # The compactness interval is baselines.scoring.mean_ci's, shown as 0 for a single run.
    (one,) = tables.aggregate([outcome("lattice", 0, 5.0)])
    assert one["compactness_ci"] == 0.0
    # t(0.975, 3) = 3.182; sd of 1, 2, 3, 4 = 1.291; sqrt(4) = 2.
    four = [outcome("lattice", s, 5.0, compactness=float(s + 1)) for s in range(4)]
    (row,) = tables.aggregate(four)
    assert row["compactness_ci"] == pytest.approx(2.054, abs=1e-3)


def test_beyond_table_from_recorded_outcomes(tmp_path: Path) -> None:
    runs = [
        outcome(
            "lattice", s, 5.0, confined_min_m=0.95, confined_max_m=1.03, start_clique_of_four=s == 1
        )
        for s in range(3)
    ]
    path = tmp_path / "outcomes.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in runs), encoding="utf-8")
    (row,) = tables.aggregate(tables.load_outcomes(path))
    assert row["links_lost_total"] == 0 and row["k4_starts"] == 1
    assert row["barrier_margin_mm"] == pytest.approx(30.0)
    assert row["seed_list"] == [0, 1, 2]
    table = tables.beyond_table([row])
    assert "| 1.00 [0.44, 1.00] | 1.000 ± 0.000 | 0 | 30.0 | 1/3 | 3/3 | 5 | guard off |" in table


def test_budgets_and_the_guard_split_the_rows() -> None:
    runs = [
        outcome("lattice", 0, 5.0, budget=3000, barrier_guard=True, guarded_steps=0),
        outcome("lattice", 1, 5.0, budget=3000, barrier_guard=True, guarded_steps=4),
        outcome("lattice", 0, 5.0, budget=9000, barrier_guard=True, guarded_steps=0),
        outcome("lattice", 0, 5.0, budget=3000),
    ]
    rows = tables.aggregate(runs)
    assert [(r["budget"], r["barrier_guard"], r["seeds"]) for r in rows] == [
        (3000, True, 2), (9000, True, 1), (3000, False, 1)
    ]
    assert [r["guarded_runs"] for r in rows] == [1, 0, 0]
    table = tables.beyond_table(rows)
    assert "| `lattice` | 3000 | 2 |" in table and len(table.splitlines()) == 5
    assert table.splitlines()[2].endswith("| 1/2 |")


def test_a_start_filter_is_its_own_row() -> None:
    runs = [outcome("lattice", 0, 5.0), outcome("lattice", 1, 5.0, start_filter="no_k4")]
    rows = tables.aggregate(runs)
    assert [r["start_filter"] for r in rows] == [None, "no_k4"]
    assert "| chain, no 4 mutually linked robots at the start | 7 |" in tables.beyond_table(rows)


def test_claim_margin_reads_every_run() -> None:
    measured = {
        "a": {"confined_min": 0.93, "confined_max": 1.0, "compactness": 0.9},
        "b": [{"confined_min": 0.95, "confined_max": 1.07, "triangle_angle_error_deg": 1.5}],
    }
    assert tables.claim_margin(measured) == (
        "barrier 10.0 mm; compactness >= 0.90; angle error <= 1.50 deg"
    )


def test_d1_section_is_filled_from_the_measured_choice() -> None:
    text = report.render_report(
        [], [], plan=plan.FULL_PLAN, elapsed_s=1.0, params=PARAMS, d1=fake_d1_choice()
    )
    section = text.split("## Case 2 and the choice of d1", 1)[1].split("\n## ", 1)[0]
    assert "A2-A3 link starts at 1.052 m" in section
    assert "crosses psi's inner barrier in Case 2 by 3.2 mm" in section
    assert "at d1 = 1.0 the barrier holds by 2.7 mm" in section
    assert "is CONFINED at step 7 (1.012 m) and kept" in section
    assert "| 1.045 | 0.05 | 2 | `sequential` | True | 1.050 | True | 0 | 0 | -3.2 |" in section
    held = report.render_report(
        [], [], plan=plan.FULL_PLAN, elapsed_s=1.0, params=PARAMS, d1=fake_d1_choice(4.0, -1.5)
    )
    assert "keeps psi's barrier in Case 2 by 4.0 mm" in held
    assert "at d1 = 1.0 psi's inner barrier is crossed by 1.5 mm" in held


def test_report_template_is_package_data() -> None:
    from importlib import resources

    assert resources.files("baselines.reproduction").joinpath(report.TEMPLATE).is_file()
    pyproject = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    package_data = pyproject["tool"]["setuptools"]["package-data"]
    assert report.TEMPLATE in package_data["baselines.reproduction"]


def test_every_template_placeholder_must_be_filled() -> None:
    with pytest.raises(KeyError):
        report.fill("phrase:default-held")
    with pytest.raises(KeyError, match="no block"):
        report.fill("no-such-block")
    assert report.fill("phrase:default-held", mm="1.0") == "the barrier holds by 1.0 mm"
