"""Held-out scoring of the any-N controller (``lattice``) against the faithful law (``sequential``).

Runs every cell of :data:`SCHEDULE` on the held-out seeds :data:`HELD_OUT_SEEDS` (disjoint from the
tuning seeds :data:`TUNING_SEEDS` the ``lattice`` defaults were chosen on), one process, one run
at a time, appending each run's outcome
(:func:`baselines.reproduction.beyond.formation_outcome`) as a JSON line to
``benchmarks/results/beyond_the_paper.jsonl``; a run already in the file is skipped, so an
interrupted job resumes. ``swarm-env reproduce --beyond FILE`` builds its
"beyond the paper" table from such a file.

    python benchmarks/beyond_the_paper.py
    python benchmarks/beyond_the_paper.py --split   # in G and compactness by kind of start
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import swarm_env
from baselines.reproduction.beyond import formation_outcome
from baselines.reproduction.measures import has_k4, in_band_triangle
from baselines.reproduction.plan import HELD_OUT_SEEDS  # the seeds the table reports

RESULTS = Path(__file__).parent / "results" / "beyond_the_paper.jsonl"
TUNING_SEEDS: tuple[int, ...] = tuple(range(1000, 1040))
"""Seeds the ``lattice`` defaults were tuned on, never scored: 1000-1009 for random clusters of
N = 7, 10, 20, 1000-1002 for N = 50, 1000-1004 for chains and stars of N = 10; the one-sided
angle term (``one_side``) was checked on 1000-1039 at N = 7 and 10, 1000-1019 at N = 20."""
BUDGET = 3000
"""Steps per run (150 s at the default dt), unless the cell names a longer one."""
LONG_BUDGET = 12000
"""Steps (600 s) of the cells that measure whether the 3000-step budget is what bounds a cell."""
SCHEDULE: tuple[tuple[str, str, int, int, int], ...] = (
    ("lattice", "random_cluster", 7, 20, BUDGET),
    ("lattice", "random_cluster", 10, 20, BUDGET),
    ("lattice", "random_cluster", 20, 20, BUDGET),
    ("lattice", "random_cluster", 50, 20, BUDGET),
    ("lattice", "random_cluster", 100, 20, BUDGET),
    ("lattice", "chain", 10, 20, BUDGET),
    ("lattice", "star", 10, 20, BUDGET),
    ("lattice", "chain", 20, 20, BUDGET),
    ("lattice", "star", 20, 20, BUDGET),
    ("sequential", "random_cluster", 7, 20, BUDGET),
    ("sequential", "random_cluster", 10, 20, BUDGET),
    ("sequential", "random_cluster", 20, 20, BUDGET),
    ("sequential", "random_cluster", 50, 20, BUDGET),
    ("sequential", "random_cluster", 100, 20, BUDGET),
    ("lattice", "chain", 20, 10, LONG_BUDGET),
    ("lattice", "star", 20, 10, LONG_BUDGET),
    ("lattice", "random_cluster", 20, 10, LONG_BUDGET),
)
K4_FREE_SCHEDULE: tuple[tuple[str, str, int, int, int], ...] = (
    ("lattice", "random_cluster", 10, 20, BUDGET),
    ("lattice", "random_cluster", 20, 20, BUDGET),
    ("lattice", "random_cluster", 50, 20, BUDGET),
    ("sequential", "random_cluster", 20, 20, BUDGET),
)
"""Cells scored on the starts without four mutually linked robots (:func:`k4_free_seeds`), where
the protection rule does not rule G out: what the law reaches where the start allows it."""
K4_FREE_FIRST_SEED = 8000
"""First seed scanned for starts without four mutually linked robots: disjoint from the tuning
seeds and from :data:`HELD_OUT_SEEDS`. (Seeds 6000-7256 scored an earlier ``lattice`` whose
failures were diagnosed to design the one-sided angle term, so they are no longer held out.)"""
K4_FREE_SCAN = 4000
"""Seeds scanned at most per N (at N = 50 about 1 start in 40 has no such clique)."""
"""(controller, scenario, N, held-out seeds, budget) in the order they run: the cells the issue's
targets name first, the faithful comparison after, the long budgets last (the job resumes).
Every run integrates with the env's barrier guard (``EnvConfig.barrier_guard``); the runs
recorded before the guard existed are kept in ``beyond_the_paper_unguarded.jsonl``."""


def done(path: Path) -> set[tuple[str, str, int, int, int]]:
    """(scenario, controller, N, seed, budget) of the guarded runs already in ``path``."""
    if not path.exists():
        return set()
    rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return {
        (r["scenario"], r["controller"], r["n_agents"], r["seed"], r["budget"])
        for r in rows
        if r.get("barrier_guard")
    }


def run_cell(
    out: Path, have: set, controller: str, scenario: str, n: int, seeds: list[int], budget: int,
    start_filter: str | None = None,
) -> None:
    """Run the cell's seeds not yet in ``out``, appending one JSON line per run."""
    for seed in seeds:
        if (scenario, controller, n, seed, budget) in have:
            continue
        row = formation_outcome(scenario, controller, n, seed, budget, barrier_guard=True)
        if start_filter is not None:
            row["start_filter"] = start_filter
        have.add((scenario, controller, n, seed, budget))
        with out.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(
            scenario, controller, n, seed, start_filter or "", row["in_G"],
            round(row["compactness"], 3), row["links_lost"], row["guarded_steps"], flush=True,
        )


def k4_free_seeds(n_agents: int, count: int) -> list[int]:
    """The first ``count`` seeds from :data:`K4_FREE_FIRST_SEED` whose ``random_cluster`` start
    (the env's reset, so the same start the run gets) holds no four mutually linked robots."""
    env = swarm_env.parallel_env(scenario="random_cluster", n_agents=n_agents)
    found = []
    for seed in range(K4_FREE_FIRST_SEED, K4_FREE_FIRST_SEED + K4_FREE_SCAN):
        env.reset(seed=seed)
        if not has_k4(env.swarm_state.positions[0]):
            found.append(seed)
            if len(found) == count:
                return found
    raise RuntimeError(
        f"only {len(found)} of {count} starts without a K4 at N = {n_agents} in "
        f"{K4_FREE_SCAN} seeds"
    )


def split_table(rows: list[dict]) -> str:
    """In G and mean compactness per cell, split by whether the start holds a K4."""
    groups: dict[tuple, list[dict]] = {}
    for o in rows:
        key = (
            o["controller"], o["scenario"], o["n_agents"], o.get("budget") or BUDGET,
            bool(o["start_clique_of_four"]),
        )
        groups.setdefault(key, []).append(o)
    lines = [
        "| controller | scenario | N | budget (steps) | start | runs | in G | compactness (mean) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (controller, scenario, n, budget, k4), runs in sorted(groups.items()):
        in_g = sum(r["in_G"] for r in runs) / len(runs)
        compact = sum(r["compactness"] for r in runs) / len(runs)
        kind = "with 4 mutually linked robots" if k4 else "without"
        lines.append(
            f"| `{controller}` | {scenario} | {n} | {budget} | {kind} | {len(runs)} | {in_g:.2f} | "
            f"{compact:.3f} |"
        )
    return "\n".join(lines)


def left_out(final_positions: list, d1: float, eta: float, d2: float) -> tuple[int, int]:
    """(robots in no in-band triangle, those of them holding a link shorter than d1 - eta)."""
    q = np.asarray(final_positions)
    dist = np.linalg.norm(q[:, None] - q[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    in_triangle = in_band_triangle(q)
    short = ((dist <= d1 - eta) & (dist <= d2)).any(axis=1)
    return int((~in_triangle).sum()), int((~in_triangle & short).sum())


def diagnose_table(rows: list[dict]) -> str:
    """Why runs end outside G: the robots left out of in-band triangles, and how many of them
    hold a link shorter than ``d1 - eta`` (a DISPERSING pair that cannot reach d1 without
    breaking a confined link: caged) rather than only links in or above the band (dangling)."""
    c = swarm_env.EnvConfig()
    groups: dict[tuple, list[tuple[int, int]]] = {}
    for o in rows:
        if o["in_G"]:
            continue
        key = (
            o["controller"], o["scenario"], o["n_agents"], o.get("budget") or BUDGET,
            o.get("start_filter") or ("K4" if o["start_clique_of_four"] else "no K4"),
        )
        groups.setdefault(key, []).append(left_out(o["final_positions"], c.d1, c.eta, c.d2))
    lines = [
        "| controller | scenario | N | budget (steps) | start | runs outside G | robots left out "
        "per run | of them with a link shorter than d1 - eta |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (controller, scenario, n, budget, start), counts in sorted(groups.items(), key=str):
        out = sum(k for k, _ in counts)
        short = sum(s for _, s in counts)
        share = f"{short / out:.0%}" if out else "—"
        lines.append(
            f"| `{controller}` | {scenario} | {n} | {budget} | {start} | {len(counts)} | "
            f"{out / len(counts):.1f} | {share} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument(
        "--split", action="store_true", help="print the K4 split of the recorded runs and stop"
    )
    parser.add_argument(
        "--diagnose", action="store_true",
        help="print why the recorded runs outside G are there, and stop",
    )
    parser.add_argument(
        "--k4-free-only", action="store_true",
        help="run only the cells on starts without four mutually linked robots",
    )
    parser.add_argument(
        "--skip-k4-free", action="store_true",
        help="run only the cells on the held-out seeds (e.g. beside a --k4-free-only job)",
    )
    args = parser.parse_args()
    if args.split or args.diagnose:
        lines = args.out.read_text().splitlines()
        rows = [json.loads(line) for line in lines if line.strip()]
        print(split_table(rows) if args.split else diagnose_table(rows))
        return
    args.out.parent.mkdir(parents=True, exist_ok=True)
    have = done(args.out)
    if not args.k4_free_only:
        for controller, scenario, n, seeds, budget in SCHEDULE:
            run_cell(args.out, have, controller, scenario, n, list(HELD_OUT_SEEDS[:seeds]), budget)
    for controller, scenario, n, seeds, budget in () if args.skip_k4_free else K4_FREE_SCHEDULE:
        run_cell(
            args.out, have, controller, scenario, n, k4_free_seeds(n, seeds), budget, "no_k4"
        )


if __name__ == "__main__":
    main()
