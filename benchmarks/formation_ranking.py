"""The formation ranking of the default reward: what ``env.formation_value()`` says of each shape.

Builds the canonical formations of :mod:`swarm_env.formations` at N = 4, 7, 10 and 20 with
``positions=``, each at spacing d1 and squeezed below the band (0.9 d1 and 0.12 m), and writes
the value, the compactness score and the G(d1, d2) membership of each, ranked, to
``benchmarks/results/formation_ranking.md`` (the table quoted in the README and docs/reward.md).
It measures no time, so its numbers hold on any machine.

    python benchmarks/formation_ranking.py [--out DIR] [--reward KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import swarm_env
from swarm_env.formations import FORMATIONS
from swarm_env.metrics import max_unit_pairs

RESULTS_DIR = Path(__file__).parent / "results"
SIZES: tuple[int, ...] = (4, 7, 10, 20)
SPACINGS: tuple[float, ...] = (1.0, 0.9, 0.12)
"""Link lengths (m): d1, just below the band (d1 - eta = 0.92), the squeezed blob."""


def rank(n: int, reward: dict[str, Any] | None = None) -> list[dict[str, Any]]:
    """Every canonical formation of N robots with its value and measures, best first."""
    rows = []
    for name, build in FORMATIONS.items():
        for spacing in SPACINGS:
            env = swarm_env.parallel_env(positions=build(n, spacing), reward=reward or {})
            env.reset(seed=0)
            m = env.metrics()
            rows.append({
                "n": n, "formation": name, "spacing_m": spacing,
                "value": env.formation_value(), "band_links": int(m["band_links"]),
                "compactness": m["compactness"], "in_G": bool(m["in_G"]),
                "links": int(m["links"]),
            })
    return sorted(rows, key=lambda r: -r["value"])


def markdown(tables: dict[int, list[dict[str, Any]]]) -> str:
    """The ranking tables as markdown."""
    lines = ["# Formation ranking of the default reward", "",
             "Written by `benchmarks/formation_ranking.py`; value = `env.formation_value()`.", ""]
    for n, rows in tables.items():
        lines += [f"## N = {n} (a(N) = {max_unit_pairs(n)})", "",
                  "| rank | formation | spacing (m) | value | band links | compactness | in G |",
                  "|---|---|---|---|---|---|---|"]
        for i, r in enumerate(rows, 1):
            lines.append(
                f"| {i} | {r['formation']} | {r['spacing_m']:.2f} | {r['value']:.2f} | "
                f"{r['band_links']} | {r['compactness']:.3f} | {'yes' if r['in_G'] else 'no'} |"
            )
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=RESULTS_DIR, help="output folder")
    parser.add_argument("--reward", nargs="*", default=[], metavar="KEY=VALUE",
                        help="RewardConfig overrides (numbers, or mode=state)")
    ns = parser.parse_args(argv)
    reward: dict[str, Any] = {}
    for item in ns.reward:
        key, _, value = item.partition("=")
        reward[key] = value if key == "mode" else float(value)
    tables = {n: rank(n, reward) for n in SIZES}
    ns.out.mkdir(parents=True, exist_ok=True)
    (ns.out / "formation_ranking.md").write_text(markdown(tables))
    (ns.out / "formation_ranking.json").write_text(json.dumps(tables, indent=1) + "\n")
    print(markdown(tables))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
