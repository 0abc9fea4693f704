"""The held-out report seeds: the starts every evaluation table reports, never trained on.

The whole seed plan (training, validation, the report) is in :mod:`training.args`, which
re-exports these names; they live here, with no imports, so that a table of scripted
controllers (``benchmarks/robustness.py``) reads them without importing ``training``.
"""

from __future__ import annotations

REPORT_SEED_BASE: int = 20_000
"""First seed of the held-out evaluation report (the default of ``swarm-env evaluate``)."""
REPORT_SEED_COUNT: int = 20
"""Seeds of the held-out report: the learning targets (issue 8) are means over >= 20 seeds."""


def report_seeds() -> list[int]:
    """The held-out seeds of the evaluation report (:data:`REPORT_SEED_BASE` up)."""
    return list(range(REPORT_SEED_BASE, REPORT_SEED_BASE + REPORT_SEED_COUNT))
