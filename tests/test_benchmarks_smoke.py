"""The benchmark script runs end to end at tiny sizes and writes its reports (no timing checked)."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "run.py"
QUICK_RUN_TIMEOUT_S = 120


@pytest.mark.smoke
def test_quick_benchmark_writes_its_reports(tmp_path: Path) -> None:
    # The peers run when installed (the bench extra) and are reported missing otherwise.
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=QUICK_RUN_TIMEOUT_S,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    results = json.loads((tmp_path / "results.json").read_text())
    for section in ("parallel", "batch", "scaling", "crossover"):
        assert results[section], section
    assert all(r["seconds"] > 0 for r in results["parallel"])
    assert all(r["env_steps_per_s"] > 0 for r in results["batch"])
    report = (tmp_path / "results.md").read_text()
    assert "## ParallelEnv step vs MPE2 simple_spread" in report
    assert "## Batch engine vs VMAS dispersion (CPU)" in report
    pytest.importorskip("matplotlib")
    assert (tmp_path / "scaling.png").stat().st_size > 0


INFOS_MODES_SCRIPT = SCRIPT.parent / "infos_modes.py"


@pytest.mark.smoke
def test_infos_modes_benchmark_times_every_mode(tmp_path: Path) -> None:
    from swarm_env.config import INFOS_MODES

    out = tmp_path / "infos_modes.json"
    done = subprocess.run(
        [sys.executable, str(INFOS_MODES_SCRIPT), "--quick", "--out", str(out)],
        capture_output=True, text=True, timeout=QUICK_RUN_TIMEOUT_S, check=False,
    )
    assert done.returncode == 0, done.stderr
    rows = json.loads(out.read_text())["rows"]
    assert rows and all(row[mode] > 0 for row in rows for mode in INFOS_MODES)
    report = out.with_suffix(".md").read_text()
    assert all(f"`{mode}` (ms)" in report for mode in INFOS_MODES)


ROBUSTNESS = SCRIPT.parent / "robustness.py"


@pytest.mark.smoke
def test_robustness_table_runs_and_names_the_first_loss(tmp_path: Path) -> None:
    # Two scripted controllers under the mildest level of each fault, two seeds, a short budget.
    done = subprocess.run(
        [sys.executable, str(ROBUSTNESS), "--controller", "random", "--controller", "zero",
         "--seeds", "2", "--levels", "1", "--max-steps", "60", "--workers", "1",
         "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=QUICK_RUN_TIMEOUT_S, check=False,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads((tmp_path / "robustness.json").read_text())
    faults = {row["fault"] for row in result["rows"]}
    assert faults == {"none", "position_noise_std", "d2_spread", "failure_rate", "message_loss"}
    assert result["seeds"] == [20000, 20001]
    table = (tmp_path / "robustness.md").read_text()
    assert "First level at which a protected link is lost" in table
    # zero never moves, so it never loses a link at any level.
    summary = table.split("First level at which a protected link is lost")[1]
    (zero_row,) = [line for line in summary.splitlines() if line.startswith("| `zero` |")]
    assert zero_row.count("none up to") == 4


def _benchmark_module(name: str):
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(SCRIPT.parent))


@pytest.mark.parametrize(
    ("start", "end", "others", "quiet"),
    [
        (0.3, 0.9, None, True),
        (1.0, 0.2, None, False),
        (0.2, 1.4, None, False),
        (None, 0.2, None, False),
        # The load average at the end counts the run's own threads; others' load does not.
        (0.2, 1.9, 0.1, True),
        (0.2, 0.5, 1.2, False),
        (1.3, 0.5, 0.1, False),
    ],
)
def test_a_loaded_run_is_marked_not_quiet(
    start: float | None, end: float, others: float | None, quiet: bool
) -> None:
    report = _benchmark_module("report")
    results = json.loads((SCRIPT.parent / "results" / "results.json").read_text())
    results["machine"]["load_average"] = None if start is None else [start, start, start]
    results["load_average_end"] = [end, end, end]
    results.pop("others_load", None)
    if others is not None:
        results["others_load"] = others
    assert report.is_quiet(results) is quiet
    assert ("**Not a quiet run**" in report.markdown(results)) is (not quiet)


def test_others_load_is_the_cpu_other_processes_used() -> None:
    measure = _benchmark_module("measure")
    start = {"wall": 100.0, "busy": 500.0, "own": 20.0}
    # 10 s: the machine did 14 CPU-seconds of work, 11 of them this process's.
    end = {"wall": 110.0, "busy": 514.0, "own": 31.0}
    assert measure.others_load(start, end) == pytest.approx(0.3)
    assert measure.others_load(start, {"wall": 110.0, "busy": 510.0, "own": 31.0}) == 0.0
    assert measure.others_load(None, start) is None
    assert measure.others_load(start, start) is None
    clock = measure.cpu_clock()
    if clock is not None:  # Linux
        assert clock["busy"] > 0 and clock["own"] > 0


BEYOND = SCRIPT.parent / "beyond_the_paper.py"


@pytest.mark.smoke
def test_beyond_the_paper_tasks_table_has_both_tasks_and_the_cases(tmp_path: Path) -> None:
    # N = 4, one seed, 20 steps: every (controller, task) row and both Cases, not the numbers.
    out = tmp_path / "tasks.json"
    done = subprocess.run(
        [sys.executable, str(BEYOND), "--tasks", "--sizes", "4:1", "--task-budget", "20",
         "--case-budget", "20", "--no-reuse", "--tasks-out", str(out)],
        capture_output=True, text=True, timeout=QUICK_RUN_TIMEOUT_S, check=False,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(out.read_text())
    rows = {(c["controller"], c["protect"]) for c in result["cells"]}
    assert rows == {("lattice", "links"), ("extended", "links"),
                    ("lattice-connect", "connectivity"), ("lattice", "connectivity")}
    assert all(c["seeds"] == [30000] and c["source"] == "run" for c in result["cells"])
    assert {c["case"] for c in result["cases"]} == {"paper_case_1", "paper_case_2"}
    table = out.with_suffix(".md").read_text()
    tasks_head, cases_head = (line for line in table.splitlines() if line.startswith("| N |")
                              or line.startswith("| case |"))
    for column in ("compactness", "in G", "protected links lost", "connectivity lost",
                   "relays reachable", "components"):
        assert f"| {column} |" in tasks_head, column
    for column in ("base→operator hops, end", "max robot hops to the base, end",
                   "relays reachable", "connectivity lost"):
        assert f"| {column} |" in cases_head, column
    # Case 1 starts with the operator 4 hops from the base (Section 6.1).
    start = "| paper_case_1 | links | `sequential` |"
    (case_1,) = [line for line in table.splitlines() if line.startswith(start)]
    assert case_1.split(" | ")[4] == "4"
