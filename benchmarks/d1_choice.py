"""Case 2's d1: the default d1 = 1.0 against a d1 that puts Table 1's A2-A3 link inside I(d1).

Table 1's Case 2 starts with the A2-A3 link at 1.044 m. With d1 = 1.0 that start is outside
I(d1) (Theorems 3.2 and 5.1 assume every linked pair within d1); a d1 in [1.044, d2 - eta)
would put it inside, which at d2 = 1.1 needs eta < 0.056. This runs the paper's five cases with
the paper's controllers at both choices (eta = 0.08 and 0.05, switch_tol = min(0.02, eta / 2))
and writes ``benchmarks/results/d1_choice.md``: whether each start is in I(d1), whether the run
ends in G, protected links lost, and the smallest distance of a CONFINED link to psi's barriers
(negative: crossed) for the faithful law and for ``lattice``.

    python benchmarks/d1_choice.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import swarm_env
from baselines import make_controller, rollout

OUT = Path(__file__).parent / "results" / "d1_choice.md"
CHOICES: tuple[tuple[float, float], ...] = ((1.0, 0.08), (1.045, 0.05))
"""(d1, eta) pairs (m): the default, and the smallest d1 >= 1.044 with the widest eta it allows."""
CASE_CONTROLLER = {1: "sequential", 2: "sequential", 3: "sequential", 4: "sequential-variable"}
CASE_CONTROLLER[5] = "sequential"


def row(d1: float, eta: float, case: int, controller: str) -> str:
    env = swarm_env.parallel_env(
        scenario=f"paper_case_{case}", d1=d1, eta=eta, switch_tol=min(0.02, eta / 2)
    )
    env.reset(seed=0)
    p = env.swarm_state.positions[0]
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    linked = (d > 0) & (d <= env.config.d2)
    r = rollout(env, make_controller(controller, env), seed=0)
    m = r.final_metrics
    margin = 1000 * min(
        np.nanmin(r.confined_min) - (d1 - eta), (d1 + eta) - np.nanmax(r.confined_max)
    )
    return (
        f"| {d1:g} | {eta:g} | {case} | `{controller}` | {bool((d[linked] <= d1).all())} | "
        f"{d[linked].max():.3f} | {bool(m['in_G'])} | {int(m['links_lost'])} | "
        f"{int(m['new_links_dropped'])} | {margin:.1f} |"
    )


def main() -> None:
    lines = [
        "| d1 (m) | eta (m) | case | controller | start in I(d1) | longest start link (m) | "
        "in G | protected links lost | new links dropped | barrier margin (mm) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for d1, eta in CHOICES:
        for case, controller in sorted(CASE_CONTROLLER.items()):
            lines.append(row(d1, eta, case, controller))
        lines.append(row(d1, eta, 2, "lattice"))
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
