"""benchmarks/robustness.py: the fault filter and its merge (the table itself: the smoke test)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "robustness.py"


def _module():  # noqa: ANN202 - a script loaded as a module
    spec = importlib.util.spec_from_file_location("robustness_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_fault_filter_runs_only_those_faults_and_merge_replaces_only_their_rows(
    tmp_path: Path,
) -> None:
    robustness = _module()
    base = ["--seeds", "1", "--levels", "1", "--max-steps", "20", "--workers", "1",
            "--out", str(tmp_path)]
    assert robustness.main(["--controller", "zero", "--controller", "random", *base]) == 0
    before = json.loads((tmp_path / "robustness.json").read_text())["rows"]
    assert robustness.main(["--controller", "zero", "--fault", "d2_spread", "--merge", *base]) == 0
    after = json.loads((tmp_path / "robustness.json").read_text())["rows"]
    key = [(r["controller"], r["fault"], r["level"]) for r in before]
    assert sorted(key) == sorted((r["controller"], r["fault"], r["level"]) for r in after)
    # The rows not run are kept as they were; the one run is the new run's.
    untouched = [r for r in before if (r["controller"], r["fault"]) != ("zero", "d2_spread")]
    assert all(r in after for r in untouched)
    alone = robustness.run(["zero"], [20000], 1, 20, 1, ["d2_spread"])
    assert {r["fault"] for r in alone["rows"]} == {"d2_spread"}
    with pytest.raises(ValueError, match="unknown fault"):
        robustness.run(["zero"], [20000], 1, 20, 1, ["dust"])
