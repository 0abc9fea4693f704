"""Regression: golden values on fixed seeds (tests/golden/regression.json).

The golden file is written by ``tests/golden/regenerate.py`` from the functions of
``tests/golden/cases.py`` that this test calls; a failure here means a behaviour change, intended
or not. Tolerances are at round-off level, so any change of the dynamics, the scenarios, the
observations, the metrics or the rewards shows.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))

from cases import CASES  # noqa: E402

GOLDEN = json.loads((Path(__file__).parent / "golden" / "regression.json").read_text())
ROUND_OFF = 1e-9
"""Absolute tolerance (m, or reward units): a few ulps of the accumulated float64 arithmetic."""
FLOAT32_ROUND_OFF = 1e-6
"""Observation entries are float32: a few of its ulps at the scale of a few metres."""


def _compare(actual: Any, golden: Any, path: str, atol: float) -> None:
    if isinstance(golden, dict):
        assert set(actual) == set(golden), path
        for key in golden:
            tol = FLOAT32_ROUND_OFF if key.startswith("obs") else atol
            _compare(actual[key], golden[key], f"{path}/{key}", tol)
    elif isinstance(golden, list):
        assert len(actual) == len(golden), path
        for i, (a, g) in enumerate(zip(actual, golden, strict=True)):
            _compare(a, g, f"{path}[{i}]", atol)
    elif isinstance(golden, float) or isinstance(actual, float):
        if math.isinf(golden):
            assert actual == golden, path
        else:
            assert actual == pytest.approx(golden, abs=atol), path
    else:
        assert actual == golden, path


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden_case(name: str) -> None:
    _compare(CASES[name](), GOLDEN[name], name, ROUND_OFF)


def test_every_golden_value_has_a_case() -> None:
    assert set(GOLDEN) == set(CASES)
