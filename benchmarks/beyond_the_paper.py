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
    python benchmarks/beyond_the_paper.py --tasks   # both tasks side by side, and Cases 1 and 2

``--tasks`` scores the two tasks side by side (:data:`TASK_ROWS`: ``lattice`` and ``extended``
under ``protect="links"``, ``lattice-connect`` and ``lattice`` under ``protect="connectivity"``)
through :func:`baselines.scoring.score` on random clusters (:data:`TASK_SIZES`) and the fresh
seeds :data:`TASK_SEED_BASE` up, mean ± 95 % CI (:func:`baselines.scoring.summarise`), and runs
Cases 1 and 2 (:data:`CASE_ROWS`) for the hops from the base station to the operator. It writes
``benchmarks/results/beyond_the_paper_tasks.json`` (every episode, resumed from) and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

import swarm_env
from baselines.protocol import make_controller
from baselines.reproduction.beyond import formation_outcome
from baselines.reproduction.measures import has_k4, in_band_triangle
from baselines.reproduction.plan import HELD_OUT_SEEDS  # the seeds the table reports
from baselines.rollout import rollout
from baselines.scoring import DEFAULT_MAX_STEPS, score, summarise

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

TASKS_RESULTS = Path(__file__).parent / "results" / "beyond_the_paper_tasks.json"
"""Every episode of ``--tasks`` (the markdown report is written beside it, ``.md``)."""
CONNECTIVITY_RESULTS = Path(__file__).parent / "results" / "connectivity_task"
"""``swarm-env evaluate --env protect=connectivity`` results of ``lattice-connect`` and
``lattice`` on random clusters, seeds 30000 up, 1500 steps: reused for the connectivity rows
when their controller, N, seeds and budget match (``--no-reuse`` reruns them)."""
TASK_ROWS: tuple[tuple[str, str], ...] = (
    ("lattice", "links"),
    ("extended", "links"),
    ("lattice-connect", "connectivity"),
    ("lattice", "connectivity"),
)
"""(controller, ``EnvConfig.protect``) of the side-by-side table: the any-N law and the paper's
extended law on the paper's task, the connectivity task's law and ``lattice`` on the other."""
TASK_SEED_BASE = 30000
"""First seed of the side-by-side table: the connectivity task's fresh seeds, never used to build
or tune any law in it (``lattice`` was tuned on :data:`TUNING_SEEDS`; ``lattice-connect``'s
thresholds were set while inspecting seed 20002, so 20000-20019 are not blind for it)."""
TASK_SIZES: tuple[tuple[int, int], ...] = ((7, 20), (10, 20), (20, 20), (50, 10), (100, 4))
"""(N, seeds) of the side-by-side table: fewer seeds at N = 50 and 100 to keep it affordable."""
TASK_BUDGET = DEFAULT_MAX_STEPS
"""Steps per episode of the side-by-side table (the evaluation budget; runs stop once settled)."""
TASK_COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("compactness", "compactness", 3),
    ("in_G", "in G", 2),
    ("links_lost", "protected links lost", 2),
    ("connectivity_lost", "connectivity lost", 2),
    ("relays_reachable", "relays reachable", 2),
    ("components", "components", 2),
)
"""(episode metric, column heading, decimals) of the side-by-side table, mean ± 95 % CI."""
CASES: tuple[str, ...] = ("paper_case_1", "paper_case_2")
"""The paper's cases with relays (Table 1, Fig. 9): a base station and an operator."""
CASE_ROWS: tuple[tuple[str, str], ...] = (
    ("sequential", "links"),
    ("lattice", "links"),
    ("lattice-connect", "connectivity"),
)
"""(controller, ``EnvConfig.protect``) of the Cases table: the faithful law and ``lattice`` on
the paper's task, ``lattice-connect`` on the connectivity task."""
CASE_BUDGET: int | None = None
"""Steps of a Case run: ``None`` runs to the env's horizon (``EnvConfig.max_steps``), stopping
once settled, as the Table 1 reproduction does."""


def _json_safe(value: Any) -> Any:
    """NaN as ``None``, so the file is strict JSON (:func:`mean_ci` leaves ``None`` out)."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def reused_episodes(
    controller: str, protect: str, n: int, seeds: list[int], budget: int
) -> tuple[list[dict], str] | None:
    """The episodes of a connectivity-task cell in :data:`CONNECTIVITY_RESULTS`, and the file's
    name, when one recorded this controller at this N on these seeds (a prefix of its seeds) and
    budget; ``None`` otherwise (or under ``protect="links"``, which those files do not hold)."""
    if protect != "connectivity" or not CONNECTIVITY_RESULTS.is_dir():
        return None
    for path in sorted(CONNECTIVITY_RESULTS.glob("random_cluster*.json")):
        data = json.loads(path.read_text())
        episodes = data.get("episodes", {}).get(controller, {}).get(str(n))
        if (
            data.get("scenario") == "random_cluster"
            and data.get("max_steps") == budget
            and episodes
            and list(data["seeds"][: len(seeds)]) == seeds
            and len(episodes) >= len(seeds)
        ):
            return episodes[: len(seeds)], f"{CONNECTIVITY_RESULTS.name}/{path.name}"
    return None


def task_cells(
    out: Path, sizes: tuple[tuple[int, int], ...], budget: int, reuse: bool
) -> list[dict]:
    """Score every (row of :data:`TASK_ROWS`, N) not yet in ``out``, saving after each cell."""
    data = json.loads(out.read_text()) if out.exists() else {}
    cells: list[dict] = data.get("cells", [])
    for n, count in sizes:
        seeds = list(range(TASK_SEED_BASE, TASK_SEED_BASE + count))
        for controller, protect in TASK_ROWS:
            key = (controller, protect, n, seeds, budget)
            if any(
                (c["controller"], c["protect"], c["n_agents"], c["seeds"], c["budget"]) == key
                for c in cells
            ):
                continue
            found = reused_episodes(controller, protect, n, seeds, budget) if reuse else None
            if found is None:
                episodes = score(
                    lambda env, name=controller: make_controller(name, env), n, seeds,
                    max_steps=budget, env_overrides={"protect": protect},
                )
                source = "run"
            else:
                episodes, source = found
            cells.append({
                "controller": controller, "protect": protect, "n_agents": n, "seeds": seeds,
                "budget": budget, "source": source,
                "episodes": [{k: _json_safe(v) for k, v in e.items()} for e in episodes],
            })
            out.write_text(json.dumps({**data, "cells": cells}, indent=1) + "\n")
            s = summarise(episodes)
            print(
                "tasks", controller, protect, n, len(seeds), source,
                *(f"{k}={s[k]['mean']:.3f}" for k, _, _ in TASK_COLUMNS), flush=True,
            )
    return cells


def case_outcome(case: str, controller: str, protect: str, budget: int | None) -> dict:
    """One Case run: hops from the base at the start and after compaction (robots then relays,
    -1 unreachable, from ``env.metrics()``), and the run's connectivity measures."""
    horizon = {} if budget is None else {"max_steps": budget}
    env = swarm_env.parallel_env(scenario=case, protect=protect, **horizon)
    env.reset(seed=0)
    start = env.metrics()
    r = rollout(env, make_controller(controller, env), seed=0, max_steps=budget)
    m = r.final_metrics
    return {
        "case": case, "controller": controller, "protect": protect, "steps": int(r.n_steps),
        "converged": r.converged, "relay_names": list(env.relay_names), "n_agents": env.n_agents,
        "hops_start": start["hops_from_base"], "hops_end": m["hops_from_base"],
        **{k: float(m[k]) for k in (
            "relays_reachable", "connectivity_lost", "links_lost", "components", "compactness",
            "in_G",
        )},
    }


def _cell(summary: dict[str, float], digits: int) -> str:
    mean, ci = summary["mean"], summary["ci"]
    if not math.isfinite(mean):
        return "–"
    return f"{mean:.{digits}f}" if not math.isfinite(ci) else f"{mean:.{digits}f} ± {ci:.{digits}f}"


def _hops(h: int) -> str:
    return "unreachable" if h < 0 else str(h)


def tasks_markdown(cells: list[dict], cases: list[dict]) -> str:
    """The side-by-side table (one row per controller, task and N) and the Cases table."""
    seeds = sorted({s for c in cells for s in c["seeds"]})
    budgets = sorted({c["budget"] for c in cells})
    head = ["N", "task (`protect`)", "controller", "runs"] + [h for _, h, _ in TASK_COLUMNS]
    lines = [
        "# Beyond the paper: the two tasks side by side",
        "",
        "Generated by `python benchmarks/beyond_the_paper.py --tasks`. `protect=\"links\"` is the "
        "paper's task (Theorem 3.2: every link held at reset and every CONFINED link must "
        "survive); `protect=\"connectivity\"` lets a link break while the network of robots and "
        "relays stays connected. Random clusters, seeds "
        f"{seeds[0]}-{seeds[-1]} (the first k of them per N, k = `runs`), "
        f"{'/'.join(map(str, budgets))} steps per episode (a run stops once settled), "
        "the env's default config otherwise; mean ± 95 % CI (Student t, "
        "`baselines.scoring.mean_ci`). `protected links lost` counts links held since reset or "
        "CONFINED that broke (charged only under `links`); `connectivity lost` the events in "
        "which a robot or a reachable relay was cut off; `relays reachable` is 1 by definition "
        "here (random clusters have no relays). Source `run`: scored by this script; otherwise "
        "the episodes were reused from the named `swarm-env evaluate` result (same controller, "
        "seeds, budget and task).",
        "",
        "| " + " | ".join(head + ["source"]) + " |",
        "|" + "---|" * (len(head) + 1),
    ]
    order = {row: i for i, row in enumerate(TASK_ROWS)}

    def place(c: dict) -> tuple[int, int]:
        return c["n_agents"], order.get((c["controller"], c["protect"]), len(order))

    for c in sorted(cells, key=place):
        s = summarise(c["episodes"])
        lines.append(
            f"| {c['n_agents']} | {c['protect']} | `{c['controller']}` | {len(c['episodes'])} | "
            + " | ".join(_cell(s[k], d) for k, _, d in TASK_COLUMNS)
            + f" | {c['source']} |"
        )
    if cases:
        lines += [
            "",
            "## Cases 1 and 2: hops from the base station to the operator",
            "",
            "The paper's Cases 1 and 2 (Table 1, Fig. 9): four robots, a base station and an "
            "operator (relays that do not move). One deterministic run per row (no interval), "
            "to the env's horizon or until settled; hops from `env.metrics()[\"hops_from_base\"]` "
            "(`unreachable`: no path in the d2-graph of robots and relays). `sequential` (the "
            "faithful law) and `lattice` on the links task, `lattice-connect` on the "
            "connectivity task.",
            "",
            "| case | task (`protect`) | controller | steps | base→operator hops, start | "
            "base→operator hops, end | max robot hops to the base, end | relays reachable | "
            "connectivity lost | protected links lost | compactness | in G |",
            "|" + "---|" * 12,
        ]
        for c in cases:
            n, op = c["n_agents"], c["n_agents"] + c["relay_names"].index("operator")
            robots = c["hops_end"][:n]
            lines.append(
                f"| {c['case']} | {c['protect']} | `{c['controller']}` | {c['steps']} | "
                f"{_hops(c['hops_start'][op])} | {_hops(c['hops_end'][op])} | "
                f"{'unreachable' if min(robots) < 0 else max(robots)} | "
                f"{c['relays_reachable']:.2f} | {c['connectivity_lost']:.0f} | "
                f"{c['links_lost']:.0f} | {c['compactness']:.3f} | {bool(c['in_G'])} |"
            )
    return "\n".join(lines) + "\n"


def run_tasks(
    out: Path, sizes: tuple[tuple[int, int], ...], budget: int, case_budget: int | None,
    reuse: bool = True, cases: bool = True,
) -> str:
    """``--tasks``: score the side-by-side cells and the Cases, write ``out`` and its ``.md``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    cells = task_cells(out, sizes, budget, reuse)
    outcomes = [
        case_outcome(case, controller, protect, case_budget)
        for case in (CASES if cases else ())
        for controller, protect in CASE_ROWS
    ]
    data = json.loads(out.read_text()) if out.exists() else {"cells": cells}
    out.write_text(json.dumps({**data, "cases": outcomes}, indent=1) + "\n")
    text = tasks_markdown(cells, outcomes)
    out.with_suffix(".md").write_text(text)
    return text


def parse_sizes(raw: list[str]) -> tuple[tuple[int, int], ...]:
    """``N:SEEDS`` items (e.g. ``7:20``) as (N, seed count) pairs."""
    try:
        sizes = tuple((int(n), int(k)) for n, k in (item.split(":") for item in raw))
    except ValueError as exc:
        raise SystemExit(f"--sizes takes N:SEEDS items such as 7:20, got {raw!r}") from exc
    if any(n < 2 or k < 1 for n, k in sizes):
        raise SystemExit(f"--sizes needs N >= 2 and SEEDS >= 1, got {raw!r}")
    return sizes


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
    parser.add_argument(
        "--tasks", action="store_true",
        help="score both tasks side by side and Cases 1 and 2 (hops to the operator), and stop",
    )
    parser.add_argument("--tasks-out", type=Path, default=TASKS_RESULTS)
    parser.add_argument(
        "--sizes", nargs="+", default=[f"{n}:{k}" for n, k in TASK_SIZES],
        help="N:SEEDS cells of --tasks (default: %(default)s)",
    )
    parser.add_argument("--task-budget", type=int, default=TASK_BUDGET)
    parser.add_argument(
        "--case-budget", type=int, default=CASE_BUDGET,
        help="steps of a Case run (default: the env's horizon)",
    )
    parser.add_argument(
        "--no-reuse", action="store_true",
        help="score the connectivity rows instead of reading benchmarks/results/"
        "connectivity_task (cells already in --tasks-out are kept)",
    )
    parser.add_argument("--no-cases", action="store_true", help="skip Cases 1 and 2")
    args = parser.parse_args()
    if args.tasks:
        print(run_tasks(
            args.tasks_out, parse_sizes(args.sizes), args.task_budget, args.case_budget,
            reuse=not args.no_reuse, cases=not args.no_cases,
        ))
        return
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
