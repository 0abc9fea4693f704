"""Case 2's d1: the default d1 = 1.0 against a d1 that puts Table 1's A2-A3 link inside I(d1).

Table 1's Case 2 starts with the A2-A3 link at 1.044 m. With d1 = 1.0 that start is outside
I(d1) (Theorems 3.2 and 5.1 assume every linked pair within d1); a d1 in [1.044, d2 - eta)
would put it inside, which at d2 = 1.1 needs eta < 0.056. This runs the paper's five cases with
the paper's controllers at both choices (eta = 0.08 and 0.05, switch_tol = min(0.02, eta / 2))
and writes ``benchmarks/results/d1_choice.md``: whether each start is in I(d1), whether the run
ends in G, protected links lost, and the smallest distance of a CONFINED link to psi's barriers
(negative: crossed) for the faithful law and for ``lattice``. The measurement is
:mod:`baselines.reproduction.d1_choice`'s, which ``swarm-env reproduce`` reruns for its report.

    python benchmarks/d1_choice.py
"""

from __future__ import annotations

from pathlib import Path

from baselines.reproduction import d1_choice

OUT = Path(__file__).parent / "results" / "d1_choice.md"


def main() -> None:
    text = d1_choice.table(d1_choice.measure())
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text + "\n", encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
