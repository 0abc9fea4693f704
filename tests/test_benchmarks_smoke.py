"""The benchmark script runs end to end at tiny sizes and writes its reports (no timing checked)."""

from __future__ import annotations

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
    assert "## ParallelEnv step vs MPE2 simple_spread_v3" in report
    assert "## Batch engine vs VMAS dispersion (CPU)" in report
    pytest.importorskip("matplotlib")
    assert (tmp_path / "scaling.png").stat().st_size > 0
