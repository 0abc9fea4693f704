"""The ParallelEnv step for each ``EnvConfig.infos`` mode, in one run.

Supplements ``benchmarks/run.py`` (which times the default ``infos="full"``): at large N one env's
step spends much of its time building one info dict per robot, so this measures the same step,
start and actions (``measure.bench_parallel``'s alternating random actions) with ``"team"`` (one
shared dict of team metrics) and ``"none"`` (empty dicts). Usage::

    python benchmarks/infos_modes.py [--out benchmarks/results/infos_modes.json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import measure as bench  # noqa: E402

import swarm_env  # noqa: E402
from swarm_env.config import INFOS_MODES  # noqa: E402

NS = (4, 20, 10_000)
"""The ParallelEnv sizes of ``benchmarks/run.py``'s rows and its N = 10 000 goal."""
ACTION_SETS = 2
"""Alternating action sets, as in ``measure.bench_scaling`` (a swarm that oscillates in place)."""


def step_seconds(n: int, infos: str, budget: bench.Budget) -> float:
    """Median ParallelEnv step (s) at N robots with ``infos``."""
    steps = bench.calls_needed(budget)
    env = swarm_env.parallel_env(scenario=bench.SCENARIO, n_agents=n, max_steps=steps + 1,
                                 infos=infos)
    env.reset(seed=bench.SEED)
    actions = np.random.default_rng(bench.SEED).uniform(-1.0, 1.0, (ACTION_SETS, n, 2))
    dicts = [dict(zip(env.possible_agents, a.astype(np.float32), strict=True)) for a in actions]
    seconds, _ = bench.median_seconds(lambda t: env.step(dicts[t % ACTION_SETS]), budget)
    return seconds


def markdown(results: dict[str, Any]) -> str:
    load = results["load_average_start"]
    lines = [
        "# ParallelEnv step by `infos` mode",
        "",
        f"1-minute load {load[0]:.1f} at the start; other processes used "
        f"{results['others_load']:.2f} cores on average during the run. Medians of timed steps "
        "after warm-up, `random_cluster`, seed 0, two alternating random action sets.",
        "",
        "| N | " + " | ".join(f'`{m}` (ms)' for m in INFOS_MODES) + " |",
        "|---|" + "---|" * len(INFOS_MODES),
    ]
    for row in results["rows"]:
        cells = " | ".join(f"{row[m] * bench.MS_PER_S:.3f}" for m in INFOS_MODES)
        lines.append(f"| {row['n']:,} | {cells} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=bench.RESULTS_DIR / "infos_modes.json")
    parser.add_argument("--quick", action="store_true", help="tiny budget and sizes (smoke run)")
    args = parser.parse_args(argv)
    budget = bench.QUICK if args.quick else bench.FULL
    ns = NS[:1] if args.quick else NS
    results: dict[str, Any] = {"machine": bench.machine(), "load_average_start": os.getloadavg()}
    clock = bench.cpu_clock()
    results["rows"] = []
    for n in ns:
        row: dict[str, Any] = {"n": n}
        for mode in INFOS_MODES:
            row[mode] = step_seconds(n, mode, budget)
        results["rows"].append(row)
        print(row, flush=True)
    results["others_load"] = bench.others_load(clock, bench.cpu_clock())
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    args.out.with_suffix(".md").write_text(markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
