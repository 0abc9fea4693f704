"""A claim's result and the one rule that turns its named checks into a verdict.

The verdict follows from named checks on the measured values (``measured["checks"]``): all hold
-> ``reproduced``, some -> ``partial``, none -> ``not reproduced`` (:func:`judge`). Every verdict
other than ``reproduced`` carries a ``why`` note built from the measured numbers;
:meth:`ClaimResult.from_checks` assembles a claim's result from its checks, once for all claims.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

Verdict = Literal["reproduced", "partial", "not reproduced"]
VERDICTS: tuple[str, ...] = ("reproduced", "partial", "not reproduced")

Checks = dict[str, bool]
"""Check name (what must hold, in words) -> whether it held."""


def judge(checks: Checks) -> Verdict:
    """All checks hold: ``reproduced``; some: ``partial``; none: ``not reproduced``."""
    if all(checks.values()):
        return "reproduced"
    return "partial" if any(checks.values()) else "not reproduced"


def failed(checks: Checks) -> str:
    """``Failed checks: a; b.``, or empty when every check held."""
    names = [name for name, ok in checks.items() if not ok]
    return "Failed checks: " + "; ".join(names) + "." if names else ""


def unexpected(checks: Checks) -> str:
    """The why note of a claim that reproduced when the suite was written."""
    return (
        f"{failed(checks)} This claim reproduced when tests/test_paper_claims.py was written; "
        "a change in the controllers or the env has broken it."
    )


@dataclass(frozen=True)
class ClaimResult:
    """One claim as measured.

    Attributes:
        claim_id: stable short id (e.g. ``thm-4.3``).
        claim: what is tested, in a few words.
        paper_statement: the paper's statement, paraphrased, with its section.
        measured: the measured numbers (JSON-friendly), ``checks`` among them.
        summary: the measured numbers in one line, for the report.
        verdict: ``reproduced``, ``partial`` or ``not reproduced``.
        figure: the claim's figure, when one was drawn (the report sets it from
            :mod:`baselines.reproduction.figures`; a claim function leaves it ``None``).
        why: why the claim did not fully reproduce; required unless ``reproduced``.
    """

    claim_id: str
    claim: str
    paper_statement: str
    measured: dict[str, Any]
    summary: str
    verdict: Verdict
    figure: Path | None = None
    why: str = ""

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")
        if self.verdict != "reproduced" and not self.why.strip():
            raise ValueError(f"claim {self.claim_id!r} is {self.verdict!r}: a why note is required")

    @classmethod
    def from_checks(
        cls,
        *,
        claim_id: str,
        claim: str,
        paper_statement: str,
        measured: dict[str, Any],
        checks: Checks,
        summary: str,
        verdict: Verdict | None = None,
        why: Callable[[Checks], str] = unexpected,
    ) -> ClaimResult:
        """A claim's result from its checks: the verdict by :func:`judge`, the why note by ``why``.

        Args:
            claim_id, claim, paper_statement, summary: as the attributes.
            measured: the measured numbers; ``checks`` is added as their last entry.
            checks: the claim's named checks.
            verdict: a claim's own stricter verdict, where its statement names one (for example
                a decisive check); ``None``: :func:`judge`'s.
            why: the why note from the checks, called only when the verdict is not
                ``reproduced``; by default :func:`unexpected`.
        """
        verdict = judge(checks) if verdict is None else verdict
        return cls(
            claim_id=claim_id,
            claim=claim,
            paper_statement=paper_statement,
            measured={**measured, "checks": checks},
            summary=summary,
            verdict=verdict,
            why="" if verdict == "reproduced" else why(checks),
        )
